"""hexmap on pyvista datasets: ``grid.hexmap.check/weights/locate/sample``.

With hexmap installed, pyvista (>= 0.48) finds the ``hexmap`` accessor through its
``pyvista.accessors`` entry point, so ``import pyvista`` is all it takes; this example does
not even import hexmap.  It checks a hex mesh, gives it conforming weights as rational
Bézier cells, probes both the linear and the rational file exactly along a line, and
compares with pyvista's own ``sample`` (VTK's probe).

Run: ``python docs/examples/pyvista_accessor.py [OUT_DIR]`` (``--plot`` to see the line).
"""

import sys
from pathlib import Path

import numpy as np
import pyvista as pv

DATA = Path(__file__).resolve().parents[2] / "data"


def temperature(points):
    """``data/projective_grid.vtu``'s field, an affine function: its exact value anywhere."""
    return 20 + 5 * points[:, 0] - 3 * points[:, 1] + 2 * points[:, 2]


def main(out_dir, plot=False):
    out_dir = Path(out_dir)
    grid = pv.read(DATA / "projective_grid.vtu")

    checked = grid.hexmap.check()                        # cell data status, max_warp, ...
    n_config1 = int(checked.field_data["n_config1_cells"][0])

    rational = grid.hexmap.weights(strategy="conforming", bezier=True)   # VTK type 79 cells
    rational.save(out_dir / "rational.vtu")

    line = pv.Line(grid.bounds[::2], grid.bounds[1::2], resolution=200)
    exact = pv.read(out_dir / "rational.vtu").hexmap.sample(line)   # valid, cell_id, stu, ...
    inside = exact["valid"].astype(bool)
    points = np.asarray(exact.points, dtype=np.float64)
    vtk_probe = line.sample(rational)                   # VTK's probe of the same cells
    vtk_inside = vtk_probe["vtkValidPointMask"].astype(bool)
    both = inside & vtk_inside

    located = grid.hexmap.locate(points[inside][:5])      # cell_id and stu per point
    if plot:
        exact.plot(scalars="temperature")
    return {
        "n_config1_cells": n_config1,
        "n_rational_cells": rational.n_cells,
        "n_inside": int(inside.sum()),
        "hexmap_max_error": float(np.abs(exact["temperature"][inside]
                                         - temperature(points[inside])).max()),
        "vtk_n_inside": int(vtk_inside.sum()),
        "vtk_max_error": float(np.abs(vtk_probe["temperature"][both]
                                      - temperature(points[both])).max()),
        "located_cells": located["cell_id"].tolist(),
    }


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--plot"]
    print(main(args[0] if args else ".", plot="--plot" in sys.argv))

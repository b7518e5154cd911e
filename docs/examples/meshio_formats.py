"""hexmap with meshio's formats: a hex mesh in XDMF (or Gmsh, Exodus, Abaqus, MED) in and out.

meshio users hold ``meshio.Mesh`` objects; hexmap reads and writes the same files
(``hexmap.read`` / ``hexmap.write`` use meshio for every non-VTK format).  The example writes
a meshio mesh of hexahedra with a point field to XDMF, reads it with hexmap, checks it,
gives it weights, hands them back to meshio as cell data (written and read again), then
samples the field exactly at points.

Run: ``python docs/examples/meshio_formats.py [OUT_DIR]``.
"""

import sys
from pathlib import Path

import meshio
import numpy as np

import hexmap
from hexmap.meshing.samples import projective_grid


def main(out_dir):
    out_dir = Path(out_dir)
    grid, _ = projective_grid((4, 3, 2), seed=5)          # planar faces, non-affine cells
    field = 1 + grid.points @ np.array([2.0, -1.0, 0.5])   # affine: sampled exactly
    meshio.write(out_dir / "mesh.xdmf", meshio.Mesh(grid.points, [("hexahedron", grid.cells)],
                                                    point_data={"f": field}))

    mesh = hexmap.read(out_dir / "mesh.xdmf")              # meshio reads it for hexmap
    report = hexmap.check_mesh(mesh, quality=False)
    res = hexmap.assign_weights(mesh, strategy="conforming")
    # Back to meshio: the weights as (n, 8) cell data of the same hexahedra (MED keeps
    # 8-component cell data; meshio's XDMF and Gmsh writers refuse it, Exodus drops it).
    meshio.write(out_dir / "weighted.med", meshio.Mesh(
        mesh.points, [("hexahedron", mesh.cells)], cell_data={"weights": [res.weights]}))

    back = meshio.read(out_dir / "weighted.med")
    weights = np.concatenate(back.cell_data["weights"])
    rng = np.random.default_rng(0)
    points = rng.uniform(mesh.points.min(axis=0), mesh.points.max(axis=0), size=(500, 3))
    sampled = hexmap.sample(mesh, points, weights=res.weights)
    inside = sampled["valid"].astype(bool)
    exact = 1 + points[inside] @ np.array([2.0, -1.0, 0.5])
    return {"n_cells": mesh.n_cells, "ok": report.ok,
            "weights_round_trip": float(np.abs(weights - res.weights).max()),
            "n_inside": int(inside.sum()),
            "max_error": float(np.abs(sampled["f"][inside] - exact).max())}


if __name__ == "__main__":
    print(main(sys.argv[1] if len(sys.argv) > 1 else "."))

"""Free-form deformation with an exact inverse, and fields in parametric space.

Run: python docs/examples/ffd.py  (writes into a temporary folder)

1. Fit a plane lattice around an object (a sphere), edit two of its planes.
2. Deform the object; map it back with the deformed lattice's closed-form inverse.
3. Deform again through a third lattice: deformations compose.
4. Parametric space of the lattice: index coordinates (I + s, J + t, K + u), a field
   pulled onto a regular index grid and pushed back to physical points.
"""

import tempfile
from pathlib import Path

import numpy as np
import pyvista as pv

import hexmap


def main(out_dir=None):
    out = Path(out_dir or tempfile.mkdtemp(prefix="hexmap-ffd-"))
    sphere = pv.Sphere(radius=0.4, theta_resolution=48, phi_resolution=48)
    points = np.asarray(sphere.points, dtype=np.float64)
    size = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))

    # 1. A 4x4x4 lattice around the object; plane edits keep every cell birational.
    source = hexmap.PlaneLattice.around(points, (4, 4, 4), padding=0.1)
    target = (source.move_plane("k", 3, offset=0.12, tilt=(0.1, 0.0, 0.0))
                    .move_plane("i", 1, offset=-0.05))
    target.check()                       # raises if an edit folds the lattice
    hexmap.write(out / "src.vtu", source.to_mesh())
    hexmap.write(out / "dst.vtu", target.to_mesh())

    # 2. Forward and exact inverse.
    ffd = hexmap.Deformation(source, target)
    deformed = ffd.forward(points)
    back = ffd.inverse(deformed)
    sphere.points = deformed
    sphere.save(out / "deformed.vtp")

    # 3. Composition: source -> target -> further equals source -> further.
    further = target.move_plane("j", 2, offset=0.05, tilt=(0.0, 0.0, 0.05))
    two_steps = hexmap.deform(deformed, target, further)
    one_step = hexmap.deform(points, source, further)

    # 4. Parametric space of the source lattice.
    space = hexmap.ParametricSpace(source)
    index = space.to_parametric(points).index          # (k, 3) in [0, 4]^3
    field = lambda x: np.sin(3 * x[:, 0]) + x[:, 1] * x[:, 2]        # noqa: E731
    straight = space.pull(field, to="index", samples_per_cell=8)     # RegularGrid
    pushed = space.push(straight, points)["field"]
    affine = space.push(lambda X: 2 * X[:, 0] - X[:, 2], points)["field"]

    return {
        "moved": float(np.abs(deformed - points).max()) / size,
        "round_trip": float(np.abs(back - points).max()) / size,
        "composition": float(np.abs(two_steps - one_step).max()) / size,
        "index_range": (float(np.nanmin(index)), float(np.nanmax(index))),
        "pull_push_error": float(np.abs(pushed - field(points)).max()),
        "affine_push_error": float(np.abs(affine - (2 * index[:, 0] - index[:, 2])).max()),
        "straight_dims": straight.dims,
        "out": out,
    }


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key}: {value}")

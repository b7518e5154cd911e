"""Quickstart: check a mesh, assign birational weights, locate points, transfer a field.

Run: python docs/examples/quickstart.py  (writes into a temporary folder)
"""

import tempfile
from pathlib import Path

import numpy as np

import hexmap
from hexmap.meshing import samples


def main(out_dir=None):
    out = Path(out_dir or tempfile.mkdtemp(prefix="hexmap-quickstart-"))
    # A projective image of a 6x5x4 box grid: planar faces, convex cells, exact oracle.
    mesh, h = samples.projective_grid((6, 5, 4), seed=3, strength=0.6)
    hexmap.write(out / "grid.vtu", mesh)

    mesh = hexmap.read(out / "grid.vtu")
    report = hexmap.check_mesh(mesh, quality=False)
    assert report.ok, report.problems

    # Theorem 2 weights, per cell ("closest": as near 1 as possible) and mesh-wide.
    w = hexmap.hexahedral_weights(mesh.corners)
    conf = hexmap.conforming_weights(mesh.points, mesh.cells)

    # The closed-form inverse undoes the rational map to round-off.
    rng = np.random.default_rng(0)
    stu = rng.random((mesh.n_cells, 3))
    x = hexmap.forward(mesh.corners, w.weights, stu)
    round_trip = np.abs(hexmap.inverse(mesh.corners, w.weights, x) - stu).max()

    # Exact point location: which cell, which (s, t, u).
    loc = hexmap.Locator(mesh, weights=conf.weights)
    box_points = rng.random((1000, 3))                       # preimages in the unit box
    points = samples.apply_homography(h, box_points)
    cell_ids, stu = loc.locate(points)
    ijk = np.minimum((box_points * [6, 5, 4]).astype(int), [5, 4, 3])
    expected = ijk[:, 0] + 6 * (ijk[:, 1] + 5 * ijk[:, 2])

    # Transfer an affine field: exact in both coordinate modes.
    mesh.point_data["f"] = mesh.points @ [1.0, -2.0, 0.5] + 3.0
    sampled = hexmap.sample(mesh, points, weights=conf.weights)
    transfer_error = np.abs(sampled["f"] - (points @ [1.0, -2.0, 0.5] + 3.0)).max()
    return {
        "n_cells": mesh.n_cells,
        "round_trip": float(round_trip),
        "face_mismatch": float(conf.face_mismatch.max()),
        "misplaced": int(np.count_nonzero(cell_ids != expected)),
        "transfer_error": float(transfer_error),
    }


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key:>15}: {value}")

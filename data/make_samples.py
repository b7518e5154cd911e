"""Regenerate the sample meshes in this folder: ``python data/make_samples.py``.

Every file is made from a formula (hexmap.meshing.samples) with a fixed seed, so running this again
gives the same files.  See README.md for what each is and what ``hexmap check`` says.
"""

import os

import numpy as np

import hexmap
from hexmap.meshing import samples
from hexmap.io import write_points

HERE = os.path.dirname(os.path.abspath(__file__))
SEED = 2023


def projective():
    """6 x 5 x 4 cells: the unit-cube grid under a projective map (Configuration 1)."""
    mesh, h = samples.projective_grid((6, 5, 4), seed=SEED, strength=0.35)
    # A point field to transfer: affine, so `hexmap transfer` reproduces it exactly.
    mesh.point_data["temperature"] = 20.0 + mesh.points @ np.array([5.0, -3.0, 2.0])
    return mesh, h


def warped():
    """A 5 x 5 x 5 box grid (graded) with three interior points moved: 24 cells and their
    faces stop being planar; the rest stay Configuration 1."""
    spacing = [np.linspace(0, 2, 6), np.geomspace(1, 3, 6) - 1, np.linspace(0, 1, 6) ** 1.3]
    mesh = samples.box_grid((5, 5, 5), spacing=spacing)
    pts = mesh.points.copy()
    rng = np.random.default_rng(SEED)
    for ijk in ((1, 1, 1), (3, 2, 2), (2, 4, 3)):
        pid = ijk[0] + 6 * (ijk[1] + 6 * ijk[2])
        pts[pid] += rng.normal(0.0, 0.03, 3)
    return hexmap.Mesh(pts, mesh.cells, structured_shape=mesh.structured_shape)


def mixed():
    """A 4 x 4 x 2 box grid of hexahedra, a layer of wedges on top (each top quad extruded
    and split into two prisms), pyramids under the bottom faces and tetrahedra on the x = 1
    side (each side quad with an apex outside, cut into two tetrahedra)."""
    shape = (4, 4, 2)
    pts = samples.grid_points(shape, bounds=((0, 1), (0, 1), (0, 0.5)))
    cells = samples.grid_cells(shape)
    ni, nj, nk = shape

    def pid(i, j, k):
        return i + (ni + 1) * (j + (nj + 1) * k)

    extra = []

    def add(p):
        extra.append(p)
        return len(pts) + len(extra) - 1

    top = {(i, j): add([i / ni, j / nj, 0.7]) for i in range(ni + 1) for j in range(nj + 1)}
    wedges, pyramids, tets = [], [], []
    for i in range(ni):
        for j in range(nj):
            a, b, c, d = pid(i, j, nk), pid(i + 1, j, nk), pid(i + 1, j + 1, nk), pid(i, j + 1, nk)
            A, B, C, D = top[i, j], top[i + 1, j], top[i + 1, j + 1], top[i, j + 1]
            # VTK wedge: (0, 1, 2) counter-clockwise seen from (3, 4, 5) (positive volume).
            wedges += [[a, b, c, A, B, C], [a, c, d, A, C, D]]
            apex = add([(i + 0.5) / ni, (j + 0.5) / nj, -0.15])
            q = [pid(i, j, 0), pid(i + 1, j, 0), pid(i + 1, j + 1, 0), pid(i, j + 1, 0)]
            # VTK pyramid: base (0..3) with its right-hand normal pointing to the apex 4.
            pyramids.append([q[0], q[3], q[2], q[1], apex])
    for j in range(nj):
        for k in range(nk):
            q = [pid(ni, j, k), pid(ni, j + 1, k), pid(ni, j + 1, k + 1), pid(ni, j, k + 1)]
            apex = add([1.15, (j + 0.5) / nj, (k + 0.5) / nk * 0.5])
            # VTK tetra: (0, 1, 2) with its right-hand normal pointing to point 3.
            tets += [[q[0], q[1], q[2], apex], [q[0], q[2], q[3], apex]]
    points = np.vstack([pts, np.array(extra)])
    return hexmap.Mesh(points, cells, other_cells=[("wedge", np.array(wedges)),
                                                   ("pyramid", np.array(pyramids)),
                                                   ("tetra", np.array(tets))])


def inverted():
    """A 3 x 3 x 3 box grid where cell 13 (the centre) lists its corners top face first:
    that cell is inverted (mirror image), and its six faces disagree in orientation with
    the neighbours."""
    mesh = samples.box_grid((3, 3, 3))
    cells = mesh.cells.copy()
    cells[13] = cells[13][[4, 5, 6, 7, 0, 1, 2, 3]]
    return hexmap.Mesh(mesh.points, cells, structured_shape=None)


def query_points(mesh, h):
    """Points for ``hexmap locate``: 40 inside the projective grid (images of random
    reference points, with the exact cell id and (s, t, u)) and 10 outside."""
    rng = np.random.default_rng(SEED)
    shape = np.array(mesh.structured_shape)
    x = rng.uniform(0.02, 0.98, (40, 3))
    ijk = np.minimum((x * shape).astype(int), shape - 1)
    stu = x * shape - ijk
    cell = ijk[:, 0] + shape[0] * (ijk[:, 1] + shape[1] * ijk[:, 2])
    inside = samples.apply_homography(h, x)
    y = rng.uniform(0.0, 1.0, (10, 3))                 # one coordinate out of [0, 1]
    axis = rng.integers(0, 3, 10)
    y[np.arange(10), axis] = 0.5 + rng.choice([-1, 1], 10) * rng.uniform(0.55, 0.9, 10)
    outside = samples.apply_homography(h, y)
    points = np.vstack([inside, outside])
    cell_id = np.concatenate([cell, np.full(10, -1)])
    ref = np.vstack([stu, np.full((10, 3), np.nan)])
    return points, {"cell_id": cell_id, "s": ref[:, 0], "t": ref[:, 1], "u": ref[:, 2]}


def main():
    mesh, h = projective()
    hexmap.write(os.path.join(HERE, "projective_grid.vtu"), mesh)
    hexmap.write(os.path.join(HERE, "projective_grid.vts"), mesh)
    np.savetxt(os.path.join(HERE, "projective_grid_homography.txt"), h, fmt="%.17g",
               header="4x4 projective map x -> (A x + b) / (c.x + d) of the unit-cube grid; "
                      "rows: [A | b], [c | d]")
    pts, arrays = query_points(mesh, h)
    write_points(os.path.join(HERE, "points.csv"), pts, arrays)
    hexmap.write(os.path.join(HERE, "warped.vtu"), warped())
    hexmap.write(os.path.join(HERE, "mixed.vtu"), mixed())
    hexmap.write(os.path.join(HERE, "inverted.vtu"), inverted())
    for name in sorted(os.listdir(HERE)):
        if not name.endswith((".py", ".md")):
            print(f"{name:32} {os.path.getsize(os.path.join(HERE, name)):>8} bytes")


if __name__ == "__main__":
    main()

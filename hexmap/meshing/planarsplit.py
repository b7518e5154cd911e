"""The exact fallback of planarizing: refine hexahedra into hexahedra planar by construction.

Each hexahedron is cut into 12 tetrahedra: its centroid ``C`` (the mean of its 8 corners)
joined to the 2 triangles of each of its 6 faces.  Each quadrilateral face is cut along the
diagonal through its smallest global point id (the minimal-vertex-index rule, Dompierre et
al. 1999), so the two cells sharing a face cut it the same way and the tetrahedral mesh is
conforming.  Every tetrahedron is then split into 4 hexahedra as :func:`hexmap.tets_to_hexes`
does (corner, 3 edge midpoints, 3 face centroids, centroid): those are planar and convex
by construction, i.e. in Configuration 1.  One hexahedron becomes 48.

The cut needs every cell to be star-shaped from its centroid (every one of its 12
tetrahedra positively oriented); a cell that is not (inverted, or badly non-convex) is not
split and is reported in ``skipped_cells`` (its tetrahedra would overlap their neighbours).

Point data: every new point is an average of input points (face diagonals need none), and
its data is the same average, so affine fields are reproduced exactly; arrays come back as
float64.  Cell data: each output cell carries its input cell's values; ``source_cell`` says
which one (its id in the input file, ``Mesh.file_ids``, as ParaView numbers it).  Non-hexahedral cells are kept unchanged (their points keep their ids).
"""

from typing import NamedTuple

import numpy as np

from hexmap.cell import reference as ref
from hexmap.errors import InvalidArgumentError
from hexmap.mesh.mesh import Mesh

from .tetsplit import tet_volumes, tets_to_hexes

__all__ = ["SplitResult", "split_to_planar"]


class SplitResult(NamedTuple):
    """Result of :func:`split_to_planar`.

    mesh : Mesh, the refined mesh (cell data ``source_cell``).
    n_cells_before, n_cells_after : int.
    skipped_cells : (k,) int64, input cells not split (module docstring): they are dropped
        from ``mesh``, so the refined mesh has a hole there -- fix them first.
    """

    mesh: Mesh
    n_cells_before: int
    n_cells_after: int
    skipped_cells: np.ndarray

    @property
    def growth(self):
        """Output cells per input cell."""
        return self.n_cells_after / max(self.n_cells_before, 1)


def hexes_to_tets(points, cells):
    """``(p, 3)`` points, ``(n, 8)`` hexahedra -> ``(centroids (n, 3), tets (12 n, 4),
    ok (n,) bool)``; tet vertex ``p + c`` is the centroid of cell ``c``; ``ok`` is False for
    cells with a tetrahedron of non-positive volume."""
    n, p = cells.shape[0], points.shape[0]
    quads = cells[:, ref.FACES]                                   # (n, 6, 4), CCW outside
    first = np.argmin(quads, axis=2)
    rolled = np.take_along_axis(quads, (first[..., None] + np.arange(4)) % 4, axis=2)
    # Triangles (q0, q1, q2), (q0, q2, q3), counter-clockwise seen from outside.
    tri = np.stack([rolled[..., [0, 1, 2]], rolled[..., [0, 2, 3]]], axis=2).reshape(n, 12, 3)
    centre = np.broadcast_to((p + np.arange(n))[:, None, None], (n, 12, 1))
    # Outward triangle normal and the centroid inside: (a, c, b, C) is positively oriented.
    tets = np.concatenate([tri[..., [0, 2, 1]], centre], axis=2).reshape(-1, 4)
    centroids = points[cells].mean(axis=1)
    vol = tet_volumes(np.concatenate([points, centroids]), tets).reshape(n, 12)
    scale = np.ptp(points[cells], axis=1).max(axis=1) ** 3
    return centroids, tets, (vol > 1e-12 * scale[:, None]).all(axis=1)


def split_to_planar(mesh):
    """Refine every hexahedron into 48 hexahedra in Configuration 1 (module docstring).

    Parameters
    ----------
    mesh : Mesh

    Returns
    -------
    SplitResult
    """
    if not isinstance(mesh, Mesh):
        raise InvalidArgumentError(f"`mesh` must be a hexmap.Mesh; got {type(mesh).__name__}.")
    points, cells = mesh.points, mesh.cells
    n, p = cells.shape[0], points.shape[0]
    centroids, tets, ok = hexes_to_tets(points, cells)
    keep = np.repeat(ok, 12)
    tets, tet_cell = tets[keep], np.repeat(np.arange(n), 12)[keep]
    if not len(tets):
        raise InvalidArgumentError(f"{mesh.source or 'mesh'}: no cell can be split (every "
                                   "cell is inverted or not star-shaped from its centroid).")
    new_points, hexes = tets_to_hexes(np.concatenate([points, centroids]), tets)
    parent = np.repeat(tet_cell, 4)

    point_data = {}
    for name, arr in mesh.point_data.items():
        a = np.asarray(arr, dtype=np.float64)
        flat = a.reshape(p, -1)
        flat = np.concatenate([flat, flat[cells].mean(axis=1)])
        k = flat.shape[1]
        cols = np.concatenate([flat, np.zeros((flat.shape[0], (-k) % 3))], axis=1)
        # tets_to_hexes averages its "points" over the same entities: reuse it per 3 columns.
        out = np.concatenate([tets_to_hexes(cols[:, j:j + 3], tets, flat="keep")[0]
                              for j in range(0, cols.shape[1], 3)], axis=1)[:, :k]
        point_data[name] = out.reshape((len(new_points),) + a.shape[1:])
    cell_data = {name: np.asarray(arr)[parent] for name, arr in mesh.cell_data.items()}
    cell_data["source_cell"] = mesh.file_ids[parent].astype(np.int64)   # the input file's id
    out = Mesh(new_points, hexes, point_data=point_data, cell_data=cell_data,
               other_cells=mesh.other_cells, source=mesh.source,
               other_cell_data=mesh.other_cell_data)
    return SplitResult(out, n, int(hexes.shape[0]), np.flatnonzero(~ok))

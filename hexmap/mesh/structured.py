"""Structured grids: recognising a hex mesh as an ``NI x NJ x NK`` grid, and regular grids
of point samples (VTK images).

:func:`mesh_grid` gives the integer grid coordinates ``(I, J, K)`` of a mesh's points from
its ``structured_shape``, its ``ijk`` point data, or its connectivity alone
(:func:`grid_coordinates`); :class:`RegularGrid` holds samples on an axis-aligned grid
(a ``.vti``: a CT volume in physical space, or a field over a mesh's index space) with
trilinear interpolation.
"""

import numpy as np

from hexmap._validation import check_points
from hexmap.cell import reference as ref
from hexmap.errors import InvalidArgumentError


class RegularGrid:
    """Point samples on a regular axis-aligned grid (a VTK image, ``.vti``).

    Parameters
    ----------
    origin : (3,) float
    spacing : (3,) float, positive
    dims : (3,) int
        Points per axis, each >= 2.
    point_data : dict of str -> (p, ...) array
        Arrays in VTK point order (``x`` fastest), ``p = prod(dims)``.

    Over index space (``origin = 0``, ``spacing = 1 / m``) it holds a parametric field;
    in physical space, an image.
    """

    def __init__(self, origin, spacing, dims, point_data=None):
        for name, value in (("origin", origin), ("spacing", spacing), ("dims", dims)):
            if np.size(value) != 3:     # was numpy's "cannot reshape array of size 2"
                raise InvalidArgumentError(f"a RegularGrid's `{name}` must be 3 numbers (x, y, "
                                           f"z); got {np.asarray(value).tolist()!r}.")
        self.origin = np.asarray(origin, dtype=np.float64).reshape(3)
        self.spacing = np.asarray(spacing, dtype=np.float64).reshape(3)
        self.dims = tuple(int(d) for d in np.asarray(dims).reshape(3))
        if min(self.dims) < 2 or not (self.spacing > 0).all() or \
                not np.isfinite(np.r_[self.origin, self.spacing]).all():
            raise InvalidArgumentError(f"a RegularGrid needs dims >= 2 and finite spacing > 0 "
                                       f"on every axis; got dims {self.dims}, spacing "
                                       f"{self.spacing.tolist()}.")
        self.point_data = {}
        for name, arr in (point_data or {}).items():
            arr = np.asarray(arr)
            if len(arr) != self.n_points:
                raise InvalidArgumentError(f"point data {name!r} has {len(arr)} rows; the grid "
                                           f"{self.dims} has {self.n_points} points.")
            self.point_data[name] = arr

    @property
    def n_points(self):
        return int(np.prod(self.dims))

    @property
    def points(self):
        """``(p, 3) float`` grid points, ``x`` fastest."""
        axes = [self.origin[a] + self.spacing[a] * np.arange(self.dims[a]) for a in range(3)]
        z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)

    def copy(self, point_data=None):
        return RegularGrid(self.origin, self.spacing, self.dims,
                           dict(self.point_data) if point_data is None else point_data)

    def interpolate(self, points, names=None, outside=np.nan):
        """Trilinear interpolation of point data at ``(k, 3)`` points.

        Points beyond the grid (more than 1e-9 spacings) get ``outside``.  Returns
        ``{name: (k, ...) float64}``.
        """
        points = check_points(points)
        names = list(self.point_data) if names is None else list(names)
        g = (points - self.origin) / self.spacing
        dims = np.array(self.dims)
        ok = np.isfinite(g).all(axis=1) & (g >= -1e-9).all(axis=1) & \
            (g <= dims - 1 + 1e-9).all(axis=1)
        g = np.clip(np.nan_to_num(g), 0, dims - 1)
        base = np.minimum(np.floor(g).astype(np.int64), dims - 2)
        f = g - base
        out = {}
        for name in names:
            if name not in self.point_data:
                raise InvalidArgumentError(f"the grid has no point data {name!r}; it has "
                                           f"{sorted(self.point_data)}.")
            arr = np.asarray(self.point_data[name], dtype=np.float64)
            vals = arr.reshape(self.dims[2], self.dims[1], self.dims[0], -1)
            res = np.zeros((len(points), vals.shape[-1]))
            for v in range(8):
                i, j, k = ref.IJK[v]
                w = (f[:, 0] if i else 1 - f[:, 0]) * (f[:, 1] if j else 1 - f[:, 1]) * \
                    (f[:, 2] if k else 1 - f[:, 2])
                res += w[:, None] * vals[base[:, 2] + k, base[:, 1] + j, base[:, 0] + i]
            res[~ok] = outside
            out[name] = res.reshape((len(points),) + arr.shape[1:])
        return out

    def __repr__(self):
        return (f"RegularGrid(dims={self.dims}, origin={self.origin.tolist()}, "
                f"spacing={self.spacing.tolist()}, fields={sorted(self.point_data)})")


def _face_pairs(cells):
    """Interior faces as ``(cell_a, face_a, cell_b, face_b)`` rows (face ids 0..5)."""
    n = len(cells)
    quads = cells[:, ref.FACES]                                     # (n, 6, 4)
    keys = np.sort(quads, axis=2).reshape(-1, 4)
    order = np.lexsort(keys.T[::-1])
    sk = keys[order]
    same = (sk[1:] == sk[:-1]).all(axis=1)
    a, b = order[:-1][same], order[1:][same]
    return np.stack([a // 6, a % 6, b // 6, b % 6], axis=1) if n else np.zeros((0, 4), int)


def grid_coordinates(cells, n_points):
    """Recognise a hex mesh's connectivity as a structured grid.

    Walks face neighbours from cell 0, a whole front of cells at a time, giving each
    point integer grid coordinates: crossing face ``f`` of a placed cell, the neighbour's
    four far corners are its face corners shifted by one along the grid axis normal to the
    face.  Then every cell must be a unit cube of the grid (its local axes a signed
    permutation of the grid's), the points distinct and ``NI x NJ x NK`` cells on
    ``(NI+1)(NJ+1)(NK+1)`` points.  Pure topology: the geometry is not looked at.

    Parameters
    ----------
    cells : (n, 8) int, VTK order
    n_points : int

    Returns
    -------
    (p, 3) int64 or None
        Grid coordinates ``(I, J, K)`` of every point (``-1`` rows for points in no cell),
        minimum 0 on each axis; None when the mesh is not one grid (disconnected, a face
        shared by more than 2 cells, a point at two grid places, cells missing, ...).
    """
    cells = np.asarray(cells, dtype=np.int64)
    n = len(cells)
    pairs = _face_pairs(cells)
    slots = np.r_[pairs[:, 0] * 6 + pairs[:, 1], pairs[:, 2] * 6 + pairs[:, 3]]
    if len(pairs) and np.bincount(slots).max() > 1:
        return None                                       # non-manifold face
    nbr = np.full((n, 6), -1, dtype=np.int64)             # neighbour across each face
    nbr_face = np.full((n, 6), -1, dtype=np.int64)        # and the face's index in it
    nbr[pairs[:, 0], pairs[:, 1]], nbr_face[pairs[:, 0], pairs[:, 1]] = pairs[:, 2], pairs[:, 3]
    nbr[pairs[:, 2], pairs[:, 3]], nbr_face[pairs[:, 2], pairs[:, 3]] = pairs[:, 0], pairs[:, 1]
    partner = np.empty((6, 4), dtype=np.int64)            # corner across the cell from a face
    for f in range(6):
        flip = np.zeros(3, dtype=np.int64)
        flip[ref.FACE_AXIS[f]] = 1
        partner[f] = ref.IJK_TO_VTK[tuple((ref.IJK[ref.FACES[f]] ^ flip).T)]
    G = np.zeros((n_points, 3), dtype=np.int64)
    G[cells[0]] = ref.IJK
    done = np.zeros(n, dtype=bool)
    done[0] = True
    front = np.array([0])
    while front.size:
        c = np.repeat(front, 6)
        f = np.tile(np.arange(6), len(front))
        d = nbr[c, f]
        keep = d >= 0
        keep[keep] = ~done[d[keep]]
        c, f, d = c[keep], f[keep], d[keep]
        d, first = np.unique(d, return_index=True)        # each new cell reached once
        c, f = c[first], f[first]
        if not d.size:
            break
        gf = G[cells[c[:, None], ref.FACES[f]]]           # (m, 4, 3) face corners
        flat = (gf == gf[:, :1]).all(axis=1)              # (m, 3) axes constant on the face
        if not (flat.sum(axis=1) == 1).all():
            return None
        axis = np.argmax(flat, axis=1)
        gc = G[cells[c]]
        rows = np.arange(len(c))
        step = np.where(gf[rows, 0, axis] == gc[rows, :, axis].max(axis=1), 1, -1)
        fb = nbr_face[c, f]
        own = cells[d[:, None], ref.FACES[fb]]            # the same 4 points, d's order
        far = cells[d[:, None], partner[fb]]
        gnew = G[own]
        gnew[rows, :, axis] += step[:, None]
        G[far] = gnew
        done[d] = True
        front = d
    if not done.all():
        return None
    used = np.zeros(n_points, dtype=bool)
    used[cells.ravel()] = True
    G -= G[used].min(axis=0)
    shape = G[used].max(axis=0)
    if int(np.prod(shape)) != n or int(np.prod(shape + 1)) != int(used.sum()):
        return None
    gu = G[used]
    key = gu[:, 0] + (shape[0] + 1) * (gu[:, 1] + (shape[1] + 1) * gu[:, 2])
    if np.bincount(key).max() > 1 or _axis_maps(G[cells]) is None:
        return None                                       # two points at one grid place
    G[~used] = -1
    return G


def _axis_maps(gc):
    """``(n, 8, 3)`` grid coordinates of cell corners -> ``(n, 3, 3)`` signed permutations
    ``M`` with ``gc[:, v] = gc[:, 0] + M @ IJK[v]``, or None if some cell is not a unit cube."""
    M = np.stack([gc[:, 1] - gc[:, 0], gc[:, 3] - gc[:, 0], gc[:, 4] - gc[:, 0]], axis=2)
    if not (np.abs(M).sum(axis=1) == 1).all() or not (np.abs(M).sum(axis=2) == 1).all():
        return None
    pred = gc[:, :1] + np.einsum("nab,vb->nva", M, ref.IJK)
    return M if np.array_equal(pred, gc) else None


def mesh_grid(mesh):
    """Grid coordinates ``(p, 3) int`` of a mesh's points, or None when it is not a grid.

    Tried in order: ``mesh.structured_shape`` (``.vts``, PlaneLattice meshes, files hexmap
    wrote), point data ``ijk`` (written by ``hexmap lattice``), the connectivity
    (:func:`grid_coordinates`).
    """
    shape = mesh.structured_shape
    if shape is not None and np.prod(np.add(shape, 1)) == mesh.n_points:
        ni, nj, nk = shape
        k, j, i = np.meshgrid(np.arange(nk + 1), np.arange(nj + 1), np.arange(ni + 1),
                              indexing="ij")
        G = np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1)
        if _axis_maps(G[mesh.cells]) is not None:
            return G
    if "ijk" in mesh.point_data:
        G = np.asarray(mesh.point_data["ijk"])
        if G.shape == (mesh.n_points, 3) and np.issubdtype(G.dtype, np.number) and \
                np.array_equal(G, np.round(G)):
            G = G.astype(np.int64)
            if _axis_maps(G[mesh.cells]) is not None and G.min() == 0 and \
                    int(np.prod(G.max(axis=0))) == mesh.n_cells:
                return G
    return grid_coordinates(mesh.cells, mesh.n_points)

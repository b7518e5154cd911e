"""Face topology of a hexahedral mesh: every quadrilateral face once, and who shares it.

:func:`unique_faces` matches the ``6 n`` faces of ``n`` cells by their sets of 4 point ids
(vectorised: sort the 4 ids of each face, then one ``lexsort`` on two int64 keys; from
:data:`hexmap.cell.geometry.COMPILED_MIN_CELLS` cells on, the same keys by the kernel of
:mod:`hexmap.mesh._face_kernels`), so a million cells take a second or two.  Faces are
matched by point *ids*: two cells whose faces coincide geometrically but use duplicate
points are not connected (see :meth:`hexmap.Mesh.duplicate_points`).

A face shared by two cells is an interior face; by one cell, a boundary face; by more than
two, a *non-manifold* face (the mesh is broken there; :attr:`Faces.nonmanifold` lists them).
In a consistently oriented mesh the two cells of an interior face run through its corners
in opposite cyclic directions; :attr:`Faces.same_direction` flags the faces where they do
not (one of the two cells is inverted or the connectivity is mis-ordered).
"""

import numpy as np

from hexmap.cell import reference as ref
from hexmap.errors import InvalidArgumentError


class Faces:
    """The unique faces of a hexahedral mesh (result of :func:`unique_faces`).

    Attributes
    ----------
    faces : (f, 4) int64
        Point ids of each face, in the cyclic order of :data:`reference.FACES` as seen from
        its first cell ``face_cells[:, 0]`` (counter-clockwise seen from outside that cell).
    face_cells : (f, 2) int64
        The cells that share each face, smallest cell id first; the second is ``-1`` on the
        boundary.  For non-manifold faces these are the two smallest of the cell ids.
    face_local : (f, 2) int64
        Local face index 0..5 (:data:`reference.FACE_NAMES` order) of the face in each of
        ``face_cells``; ``-1`` where there is no cell.
    cell_faces : (n, 6) int64
        Face id of each of the six faces of each cell.
    n_face_cells : (f,) int64
        How many cell faces map to each face: 1 boundary, 2 interior, > 2 non-manifold.
    same_direction : (f,) bool
        True on interior faces whose two cells traverse the 4 corners in the same cyclic
        direction (inconsistent orientation); False elsewhere.
    """

    def __init__(self, faces, face_cells, face_local, cell_faces, n_face_cells,
                 same_direction):
        self.faces = faces
        self.face_cells = face_cells
        self.face_local = face_local
        self.cell_faces = cell_faces
        self.n_face_cells = n_face_cells
        self.same_direction = same_direction

    @property
    def n_faces(self):
        return self.faces.shape[0]

    @property
    def boundary(self):
        """(f,) bool: faces of exactly one cell."""
        return self.n_face_cells == 1

    @property
    def interior(self):
        """(f,) bool: faces shared by exactly two cells."""
        return self.n_face_cells == 2

    @property
    def nonmanifold(self):
        """(k,) int64: ids of faces shared by more than two cells."""
        return np.flatnonzero(self.n_face_cells > 2)

    def cells_of_face(self, face):
        """All cell ids that share face ``face`` (also for non-manifold faces), ascending."""
        return np.unique(np.flatnonzero((self.cell_faces == face).any(axis=1)))

    def __repr__(self):
        return (f"Faces({self.n_faces} faces: {int(self.boundary.sum())} boundary, "
                f"{int(self.interior.sum())} interior, {self.nonmanifold.size} non-manifold)")


def unique_rows(keys):
    """``(k, r) int`` rows -> (unique rows ``(u, r)`` in lexicographic order, inverse ``(k,)``).

    One ``lexsort``; rows are compared as given, so sort each row first to match sets of ids
    (edges, triangles).  Quadrilateral faces of hexahedra have their own, faster keys:
    :func:`unique_faces`.
    """
    keys = np.asarray(keys)
    if len(keys) == 0:
        return keys.reshape(0, keys.shape[1]), np.zeros(0, dtype=np.int64)
    order = np.lexsort(keys.T[::-1])
    s = keys[order]
    new = np.ones(len(s), dtype=bool)
    new[1:] = np.any(s[1:] != s[:-1], axis=1)
    group = np.cumsum(new) - 1
    inverse = np.empty(len(keys), dtype=np.int64)
    inverse[order] = group
    return s[new], inverse


def _sorted_keys(quads, base):
    """``(k, 4) int`` quads -> two int64 keys of their sorted ids and the traversal
    direction (True when, after rotating the smallest id first, the next id is smaller
    than the previous one: independent of the starting corner, flipped by reversal)."""
    a, b, c, d = quads.T
    lo1, hi1 = np.minimum(a, b), np.maximum(a, b)
    lo2, hi2 = np.minimum(c, d), np.maximum(c, d)
    mid1, mid2 = np.maximum(lo1, lo2), np.minimum(hi1, hi2)
    s0, s3 = np.minimum(lo1, lo2), np.maximum(hi1, hi2)
    s1, s2 = np.minimum(mid1, mid2), np.maximum(mid1, mid2)
    k_hi = s0.astype(np.int64) * base + s1
    k_lo = s2.astype(np.int64) * base + s3
    first = np.argmin(quads, axis=1)
    rows = np.arange(quads.shape[0])
    direction = quads[rows, (first + 1) % 4] < quads[rows, (first + 3) % 4]
    return k_hi, k_lo, direction


def _check_cells(cells):
    cells = np.asarray(cells)
    if cells.ndim != 2 or cells.shape[1] != 8:
        raise InvalidArgumentError(f"`cells` must have shape (n, 8); got {cells.shape}.")
    if not np.issubdtype(cells.dtype, np.integer):
        raise InvalidArgumentError(f"`cells` must hold integer point ids; got {cells.dtype}.")
    return cells


def _sorted_faces(cells, chunk=200_000):
    """The ``6 n`` faces of ``n >= 1`` cells (row ``r = 6 c + l``: face ``l`` of cell ``c``)
    sorted by their sets of point ids: ``(order, new, direction)``, ``order`` the rows in
    sorted order (stable: ascending within a set), ``new[i]`` whether ``order[i]`` starts a
    set, ``direction`` each row's traversal direction (:func:`_sorted_keys`)."""
    n = cells.shape[0]
    m = 6 * n
    base = int(cells.max()) + 1
    if base >= 3_000_000_000:
        raise InvalidArgumentError(f"`cells` point ids must be below 3e9; got {base - 1}.")
    k_hi = np.empty(m, dtype=np.int64)
    k_lo = np.empty(m, dtype=np.int64)
    direction = np.empty(m, dtype=bool)
    from hexmap.cell.geometry import compiled_for
    if compiled_for(n) and int(cells.min()) >= 0:
        # the same keys and directions compiled (numpy's took ~1.3 s per 1e6 cells)
        from hexmap._validation import kernel_array

        from ._face_kernels import face_keys
        face_keys(kernel_array(cells, np.int64), base, k_hi, k_lo, direction)
    else:
        # int32 where the ids fit (faster), else int64: uint64 ids would promote the keys
        # to float64, where ids beyond 2^53 (and sums of them) are not exact
        cells = cells.astype(np.int32 if base < 2 ** 31 else np.int64, copy=False)
        for s in range(0, n, chunk):          # keys built block by block
            quads = cells[s:s + chunk][:, ref.FACES].reshape(-1, 4)
            r = slice(6 * s, 6 * s + quads.shape[0])
            k_hi[r], k_lo[r], direction[r] = _sorted_keys(quads, base)
    order = np.lexsort((k_lo, k_hi))
    ks = k_hi[order]
    new = np.empty(m, dtype=bool)
    new[0] = True
    np.not_equal(ks[1:], ks[:-1], out=new[1:])
    ks = k_lo[order]
    new[1:] |= ks[1:] != ks[:-1]
    return order, new, direction


def exposed_faces(cells):
    """The faces through which a mesh's cells can be seen from outside: ``(k,) int64`` rows
    ``r = 6 c + l`` (face ``l`` of cell ``c``), ascending.

    A face is *covered* when exactly one other face has the same 4 point ids, traversed
    in the opposite cyclic direction (so, for cells that are not inverted, a cell on the
    other side of it); every other face is exposed: the boundary, the faces of hanging
    nodes and other non-conforming joins, non-manifold faces (three or more cells), the
    faces a duplicated cell shares, and faces through duplicate points (matched by ids
    only).  So the boundary of the union of non-inverted cells lies in the exposed faces,
    which is what the nearest-cell search needs
    (:meth:`hexmap.query.locator.Locator._near_candidates`; a cell and its mirror image
    would cover each other, but the Locator refuses inverted cells).  One sort of the
    faces, as :func:`unique_faces`, without its tables (~0.7 s per 1e6 cells).
    """
    cells = _check_cells(cells)
    n = cells.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    order, new, direction = _sorted_faces(cells)
    m = 6 * n
    starts = np.flatnonzero(new)
    counts = np.diff(np.append(starts, m))
    covered_set = counts == 2
    a = order[starts[covered_set]]
    b = order[starts[covered_set] + 1]
    covered_set[covered_set] = direction[a] != direction[b]
    covered = np.repeat(covered_set, counts)        # per sorted position
    return np.sort(order[~covered]).astype(np.int64, copy=False)


def unique_faces(cells, chunk=200_000):
    """Every quadrilateral face of a hexahedral mesh once, with the cells that share it.

    Parameters
    ----------
    cells : (n, 8) int
        Hexahedra in VTK_HEXAHEDRON order.
    chunk : int
        Cells per block when building the sort keys (bounds temporary memory).

    Returns
    -------
    Faces
        See :class:`Faces`.  Face ids are ordered by the sorted point ids of the face.
    """
    cells = _check_cells(cells)
    n = cells.shape[0]
    m = 6 * n
    if n == 0:
        empty = np.zeros((0, 2), dtype=np.int64)
        return Faces(np.zeros((0, 4), np.int64), empty, empty.copy(),
                     np.zeros((0, 6), np.int64), np.zeros(0, np.int64), np.zeros(0, bool))
    order, new, direction = _sorted_faces(cells, chunk)
    starts = np.flatnonzero(new)
    n_faces = starts.size
    counts = np.diff(np.append(starts, m))
    group = np.cumsum(new, dtype=np.int64)
    group -= 1
    cell_faces = np.empty(m, dtype=np.int64)
    cell_faces[order] = group
    cell_faces = cell_faces.reshape(n, 6)

    # lexsort is stable, so within a group the rows (6 c + l) come in ascending order.
    first = order[starts]
    shared = np.flatnonzero(counts >= 2)
    second = order[starts[shared] + 1]
    face_cells = np.full((n_faces, 2), -1, dtype=np.int64)
    face_local = np.full((n_faces, 2), -1, dtype=np.int64)
    face_cells[:, 0], face_local[:, 0] = np.divmod(first, 6)
    face_cells[shared, 1], face_local[shared, 1] = np.divmod(second, 6)
    faces = cells[face_cells[:, 0, None], ref.FACES[face_local[:, 0]]].astype(np.int64)

    same_direction = np.zeros(n_faces, dtype=bool)
    two = counts[shared] == 2
    same_direction[shared[two]] = direction[first[shared[two]]] == direction[second[two]]
    return Faces(faces, face_cells, face_local, cell_faces, counts.astype(np.int64),
                 same_direction)

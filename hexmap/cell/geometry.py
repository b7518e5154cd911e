"""Pure per-cell geometry on ``(n, 8, 3)`` corners: face planes, planarity, Configuration 1.

Every function here is vectorised over cells, never mutates its inputs, and reports
degenerate rows through masks rather than exceptions.  Corners are in VTK_HEXAHEDRON order
(see :mod:`hexmap.cell.reference`).

Best-fit plane of a quadrilateral face
--------------------------------------
For a face with corners ``q0, q1, q2, q3`` (cyclic), hexmap uses the plane through the
centroid ``c = (q0 + q1 + q2 + q3) / 4`` normal to the cross product of the diagonals,
``m = (q2 - q0) x (q3 - q1)``.  Because ``m`` is orthogonal to both diagonals, the four
corners are at the *same* distance ``h`` from this plane, alternately above and below it:
it is the plane midway between the two diagonal lines, and ``h`` (half the distance between
the diagonal lines) is the smallest possible largest distance of the corners from a plane
separating the diagonals.  ``h`` is the face's absolute *warp*; ``h / L`` with ``L`` the
longer diagonal is its relative warp.  For a planar face ``h = 0`` and the plane is exact.
"""

import numpy as np

from hexmap._validation import check_tol, corner_array, corner_rows
from hexmap.tolerances import TOL

from . import reference as ref

#: From this many cells on :func:`cell_geometry` runs its compiled kernel; below, numpy
#: costs less than numba's import and first cache load (~1-1.5 s a process).
COMPILED_MIN_CELLS = 20_000


def compiled_for(n, min_cells=None):
    """Whether a job on ``n`` cells takes the compiled cell kernels by default: from
    ``min_cells`` (default :data:`COMPILED_MIN_CELLS`, read now) cells on, except on first use, where up to
    :data:`hexmap._kernel_cache.COLD_CELLS` cells stay in numpy while the kernels of
    ``hexmap weights`` are neither cached nor compiled (numpy ~2 s for 27,000 cells, the
    compile ~20 s).  Every default below reads it, so a subset of a mesh takes the path of
    the whole within a process."""
    from hexmap import _kernel_cache
    if n < (COMPILED_MIN_CELLS if min_cells is None else min_cells):
        return False
    return n > _kernel_cache.COLD_CELLS or _kernel_cache.ready(["weights"])

#: Cell classification codes returned by :func:`classify_cells` (defined in ``reference``).
CONFIG1, NONPLANAR, NONCONVEX, INVERTED, DEGENERATE = (
    ref.CONFIG1, ref.NONPLANAR, ref.NONCONVEX, ref.INVERTED, ref.DEGENERATE)

STATUS_NAMES = {CONFIG1: "config1", NONPLANAR: "nonplanar", NONCONVEX: "nonconvex",
                INVERTED: "inverted", DEGENERATE: "degenerate"}


def face_corners(corners):
    """``(n, 8, 3) float`` corners -> ``(n, 6, 4, 3) float`` corners of each face."""
    return corners[:, ref.FACES, :]


def cell_sizes(corners):
    """``(n, 8, 3) float`` -> ``(n,) float``: the longest of the 4 main diagonals.

    This is the length scale every relative cell tolerance refers to.
    """
    diag = corners[:, ref.MAIN_DIAGONALS[:, 1], :] - corners[:, ref.MAIN_DIAGONALS[:, 0], :]
    return np.sqrt(np.max(np.einsum("nij,nij->ni", diag, diag), axis=1))


def face_planes(corners, tol=TOL):
    """Inward-oriented best-fit planes of the six faces.

    Parameters
    ----------
    corners : (n, 8, 3) float
        Cell corners in VTK order.

    Returns
    -------
    planes : (n, 6, 4) float
        ``a = (a0, a1, a2, a3)`` per face in :data:`reference.FACE_NAMES` order with
        ``a(x) = a0 + a1 x + a2 y + a3 z`` the signed distance to the face's best-fit plane,
        positive on the inner side of a positively oriented cell (the outward normal of the
        VTK face ordering, negated).  Unit normals ``(a1, a2, a3)``.
    valid : (n, 6) bool
        False where a face is degenerate (its diagonals are parallel or of zero length);
        its plane is then NaN.
    """
    tol = check_tol(tol)
    q = face_corners(corner_array(corners))
    centroid = q.mean(axis=2)
    m = np.cross(q[:, :, 2] - q[:, :, 0], q[:, :, 3] - q[:, :, 1])
    norm = np.linalg.norm(m, axis=-1)
    d02 = np.linalg.norm(q[:, :, 2] - q[:, :, 0], axis=-1)
    d13 = np.linalg.norm(q[:, :, 3] - q[:, :, 1], axis=-1)
    valid = norm > tol.degenerate * np.maximum(d02 * d13, np.finfo(float).tiny)
    with np.errstate(invalid="ignore", divide="ignore"):
        normal = -m / norm[..., None]
    normal[~valid] = np.nan
    a0 = -np.einsum("nfi,nfi->nf", normal, centroid)
    return np.concatenate([a0[..., None], normal], axis=-1), valid


def evaluate_planes(planes, points):
    """``(..., 4)`` planes at ``(..., 3)`` points (broadcast) -> ``(...)`` values ``a(x)``."""
    return planes[..., 0] + np.einsum("...i,...i->...", planes[..., 1:], points)


def planarity_residuals(corners):
    """Warp of every face.

    Parameters
    ----------
    corners : (n, 8, 3) float

    Returns
    -------
    absolute : (n, 6) float
        ``h``: distance of each face corner from the face's best-fit plane (module docstring).
    relative : (n, 6) float
        ``h / L``, ``L`` the face's longer diagonal (NaN for zero-size faces).
    """
    q = face_corners(corner_array(corners))
    return quad_warps(q)


def quad_warps(q):
    """``(..., 4, 3)`` quadrilaterals -> (absolute, relative) warps ``(...)`` (see module doc)."""
    e02 = q[..., 2, :] - q[..., 0, :]
    e13 = q[..., 3, :] - q[..., 1, :]
    m = np.cross(e02, e13)
    norm = np.linalg.norm(m, axis=-1)
    length = np.maximum(np.linalg.norm(e02, axis=-1), np.linalg.norm(e13, axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        # The corners are at +-h; h = |m . (q1 - q0)| / (2 |m|).
        h = np.abs(np.einsum("...i,...i->...", m, q[..., 1, :] - q[..., 0, :])) / (2 * norm)
        h = np.where(norm > 0, h, np.nan)
        rel = h / length
    return h, rel


def vertex_plane_distances(corners, planes):
    """Signed distance of each corner from the three face planes that do not contain it.

    Parameters
    ----------
    corners : (n, 8, 3) float
    planes : (n, 6, 4) float, from :func:`face_planes`

    Returns
    -------
    (n, 8, 3) float
        Entry ``[c, v, a]`` is ``plane(x_v)`` for the face ``FACES_NOT_CONTAINING[v, a]``
        (the face at the opposite side of corner ``v`` along axis ``a``).
    """
    pl = planes[:, ref.FACES_NOT_CONTAINING, :]          # (n, 8, 3, 4)
    return evaluate_planes(pl, corners[:, :, None, :])


def signed_volumes(corners):
    """``(n, 8, 3)`` -> ``(n,)``: volume of each cell as 6 tetrahedra (negative if inverted)."""
    c = np.asarray(corners, dtype=np.float64)
    tets = ref.DIAGONAL_TETS
    a = c[:, tets[:, 1]] - c[:, tets[:, 0]]
    b = c[:, tets[:, 2]] - c[:, tets[:, 0]]
    d = c[:, tets[:, 3]] - c[:, tets[:, 0]]
    return np.einsum("nti,nti->n", np.cross(a, b), d) / 6.0


class CellClassification:
    """Result of :func:`classify_cells`: arrays per cell, face and vertex.

    Attributes
    ----------
    status : (n,) int8
        :data:`CONFIG1`, :data:`NONPLANAR`, :data:`NONCONVEX`, :data:`INVERTED` or
        :data:`DEGENERATE` (the first failing test in the order degenerate, inverted,
        nonplanar, nonconvex).
    warp_abs, warp_rel : (n, 6) float
        Face warps (:func:`planarity_residuals`).
    planar : (n, 6) bool
    margins : (n, 8, 3) float
        :func:`vertex_plane_distances` divided by the cell size (relative).
    min_margin : (n,) float
        The smallest relative margin; Configuration 1 needs it above ``tol.convexity``.
    worst_vertex, worst_face : (n,) int
        Corner (VTK index) and face (index into FACE_NAMES) where ``min_margin`` occurs.
    volume : (n,) float
        Signed volume.
    size : (n,) float
        Longest main diagonal (:func:`cell_sizes`).
    min_edge : (n,) float
        The shortest edge divided by ``size``; at most ``tol.degenerate`` makes the cell
        degenerate (collapsed edge).
    shortest_edge : (n,) int
        Index into :data:`reference.EDGES` of the shortest edge.
    collapsed : (n,) bool
        ``min_edge <= tol.degenerate``.
    """

    def __init__(self, **arrays):
        self.__dict__.update(arrays)

    @property
    def config1(self):
        """(n,) bool: cells where Theorem 2 applies."""
        return self.status == CONFIG1

    def reason(self, cell):
        """One line saying why cell ``cell`` is or is not in Configuration 1."""
        s = int(self.status[cell])
        if s == CONFIG1:
            return "configuration 1 (planar, strictly convex)"
        if s == DEGENERATE:
            if self.collapsed[cell]:
                a, b = ref.EDGES[int(self.shortest_edge[cell])]
                return (f"degenerate (edge {a}-{b} has relative length "
                        f"{self.min_edge[cell]:.3g})")
            return "degenerate (zero-size face or zero volume)"
        if s == INVERTED:
            return f"inverted (signed volume {self.volume[cell]:.3g} < 0)"
        if s == NONPLANAR:
            f = int(np.nanargmax(self.warp_rel[cell]))
            return (f"face {ref.FACE_NAMES[f]} is not planar (relative warp "
                    f"{self.warp_rel[cell, f]:.3g})")
        v, f = int(self.worst_vertex[cell]), int(self.worst_face[cell])
        return (f"vertex {v} is not strictly inside the plane of face {ref.FACE_NAMES[f]} "
                f"(relative distance {self.min_margin[cell]:.3g})")


def classify_cells(corners, tol=TOL):
    """Classify cells against Configuration 1 of the paper (Theorem 2).

    Configuration 1: all six faces planar (relative warp <= ``tol.planarity``) and every
    corner strictly on the inner side of the three face planes that do not contain it
    (relative distance > ``tol.convexity``).  Equivalently: a strictly convex hexahedron
    with planar quadrilateral faces.

    Parameters
    ----------
    corners : (n, 8, 3) float

    Returns
    -------
    CellClassification
    """
    tol = check_tol(tol)
    return _classify(corner_array(corners), tol)[0]


def _classify(corners, tol):
    """:func:`classify_cells` and the face planes it computed on the way (local frame)."""
    corners = np.asarray(corners, dtype=np.float64)
    n = corners.shape[0]
    # Work relative to each cell's first corner: results do not depend on position.
    local = corners - corners[:, :1, :]
    size = cell_sizes(local)
    planes, face_ok = face_planes(local, tol=tol)
    warp_abs, warp_rel = planarity_residuals(local)
    planar = np.nan_to_num(warp_rel, nan=np.inf) <= tol.planarity
    volume = signed_volumes(local)
    with np.errstate(invalid="ignore", divide="ignore"):
        margins = vertex_plane_distances(local, planes) / size[:, None, None]
    flat = np.nan_to_num(margins, nan=-np.inf).reshape(n, 24)
    worst = np.argmin(flat, axis=1) if n else np.zeros(0, dtype=np.int64)
    min_margin = flat[np.arange(n), worst]
    worst_vertex = worst // 3
    worst_face = ref.FACES_NOT_CONTAINING[worst_vertex, worst % 3]

    # A collapsed edge (two coincident corners) makes the cell degenerate even when its
    # faces keep non-parallel diagonals and its volume stays positive.
    edges = local[:, ref.EDGES[:, 1]] - local[:, ref.EDGES[:, 0]]
    edge_len = np.sqrt(np.einsum("nei,nei->ne", edges, edges))
    shortest_edge = np.argmin(edge_len, axis=1) if n else np.zeros(0, dtype=np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        min_edge = edge_len[np.arange(n), shortest_edge] / size
    collapsed = ~(min_edge > tol.degenerate)
    degenerate = ~face_ok.all(axis=1) | ~(np.abs(volume) > tol.degenerate * size ** 3) | collapsed
    status = np.full(n, NONCONVEX, dtype=np.int8)
    status[min_margin > tol.convexity] = CONFIG1
    status[~planar.all(axis=1)] = NONPLANAR
    status[volume < 0] = INVERTED
    status[degenerate] = DEGENERATE
    cls = CellClassification(status=status, warp_abs=warp_abs, warp_rel=warp_rel,
                             planar=planar, margins=margins, min_margin=min_margin,
                             worst_vertex=worst_vertex, worst_face=worst_face,
                             volume=volume, size=size, min_edge=min_edge,
                             shortest_edge=shortest_edge, collapsed=collapsed)
    return cls, planes


#: Cells per kernel call when a ``progress`` callback is given (a parallel launch costs
#: ~0.3 ms; 16 calls for 1e6 cells).
PROGRESS_BLOCK = 1 << 16


def blocks_of(n, progress):
    """Row slices covering ``0..n``: one without ``progress``, else of
    :data:`PROGRESS_BLOCK` rows (the kernels fill rows of preallocated outputs, so a block
    is a slice of each: the same bits as one call)."""
    step = n if progress is None else PROGRESS_BLOCK
    return [slice(lo, min(lo + step, n)) for lo in range(0, n, max(step, 1))] or [slice(0, 0)]


def classify_rows(points, cells, tol=TOL):
    """The classification of ``points[cells]`` by the path :func:`compiled_for` picks: the
    kernel (:func:`classify_compiled`, no margins) or :func:`classify_cells` (whose margins
    come along), so that a small mesh, or a moderate one on first use, compiles nothing."""
    if compiled_for(len(cells)):
        return classify_compiled(points, cells, tol=tol, margins=False)
    return classify_cells(np.asarray(points, dtype=np.float64)[np.asarray(cells)], tol=tol)


def classify_compiled(points, cells, tol=TOL, margins=True, planes=False, progress=None):
    """:func:`classify_cells` of ``points[cells]`` by the compiled kernel.

    Same arrays and the same :class:`CellClassification` as the numpy function (equal up to
    round-off in the last bits), 20-50x faster and without large temporaries.

    Parameters
    ----------
    points : (p, 3) float
    cells : (n, 8) int
        VTK_HEXAHEDRON order.
    margins : bool
        ``False`` leaves out the ``(n, 8, 3)`` margins (``None``), the largest array.
    planes : bool
        Also return the ``(n, 6, 4)`` inward face planes of :func:`face_planes`, in each
        cell's local frame (origin = corner 0): ``(classification, planes)``.
    progress : callable(fraction) or None
        Called with the fraction of cells done after each block of
        :data:`PROGRESS_BLOCK` cells.
    """
    from hexmap._validation import kernel_array

    from ._kernels import classify_kernel
    keep = bool(margins)
    points = kernel_array(points, np.float64)
    cells = kernel_array(cells, np.int64)
    n = cells.shape[0]
    planes_out = np.empty((n if planes else 0, 6, 4))
    out = dict(status=np.empty(n, np.int8), warp_abs=np.empty((n, 6)),
               warp_rel=np.empty((n, 6)), planar=np.empty((n, 6), bool),
               margins=np.empty((n if keep else 0, 8, 3)), min_margin=np.empty(n),
               worst_vertex=np.empty(n, np.int64), worst_face=np.empty(n, np.int64),
               volume=np.empty(n), size=np.empty(n), min_edge=np.empty(n),
               shortest_edge=np.empty(n, np.int64), collapsed=np.empty(n, bool))
    names = ("status", "warp_abs", "warp_rel", "planar", "margins", "min_margin",
             "worst_vertex", "worst_face", "volume", "size", "min_edge", "shortest_edge",
             "collapsed")
    for sl in blocks_of(n, progress):
        rows = {k: out[k][sl] if len(out[k]) else out[k] for k in names}
        classify_kernel(points, cells[sl], float(tol.planarity), float(tol.convexity),
                        float(tol.degenerate), keep, *(rows[k] for k in names), bool(planes),
                        planes_out[sl] if planes else planes_out)
        if progress is not None:
            progress(sl.stop / max(n, 1))
    if not keep:
        out["margins"] = None
    cls = CellClassification(**out)
    return (cls, planes_out) if planes else cls


def cell_geometry(corners, tol=TOL, margins=False, compiled=None):
    """Classification and face planes of every cell in one pass (the fast path).

    Parameters
    ----------
    corners : (n, 8, 3) float
    margins : bool
        Keep the ``(n, 8, 3)`` margins in the classification (else ``None``).
    compiled : bool, optional
        The compiled kernel (True) or :func:`classify_cells` and :func:`face_planes` in
        numpy (False, equal up to round-off in the last bits).  Default: compiled from
        :data:`COMPILED_MIN_CELLS` cells on, as :func:`hexmap.cell.weights.corner_determinants`
        chooses, so that a small job does not import numba.

    Returns
    -------
    classification : CellClassification, as :func:`classify_cells`.
    planes : (n, 6, 4) float
        :func:`face_planes` of each cell **in its local frame** (``x - corners[:, 0]``).

    The compiled kernel (:func:`classify_compiled`): the formulas of :func:`classify_cells`
    and :func:`face_planes` without their large temporaries.
    """
    corners = np.ascontiguousarray(corners, dtype=np.float64)
    n = corners.shape[0]
    if compiled is None:
        compiled = compiled_for(n)
    if not compiled:
        cls, planes = _classify(corners, tol)
        if not margins:
            cls.margins = None
        return cls, planes
    points, cells = corner_rows(corners)
    return classify_compiled(points, cells, tol=tol, margins=margins, planes=True)


def polytope_distances(x, corners, planes, eps):
    """Euclidean distance from points to convex hexahedra with planar faces, and the foot.

    Parameters
    ----------
    x : (m, 3) float, points (in each cell's local frame)
    corners : (m, 8, 3) float, the cell of each point (same frame)
    planes : (m, 6, 4) float, its inward unit-normal face planes (same frame)
    eps : (m,) float, inside tolerance (absolute)

    The nearest point of a convex polytope to an outside point lies in a face, on an edge
    or at a vertex: the projection onto a face plane counts when it satisfies the other
    five plane inequalities; edges are clamped segments.  Inside points get distance 0 and
    themselves as foot.  Returns ``(dist (m,), foot (m, 3))``.
    """
    m = x.shape[0]
    S = planes[:, :, 0] + np.einsum("mfi,mi->mf", planes[:, :, 1:], x)        # (m, 6)
    feet = [corners]                                                         # vertices
    a, b = corners[:, ref.EDGES[:, 0]], corners[:, ref.EDGES[:, 1]]                  # (m, 12, 3)
    ab = b - a
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.einsum("mei,mei->me", x[:, None, :] - a, ab) / np.einsum("mei,mei->me", ab, ab)
    feet.append(a + np.clip(np.nan_to_num(t), 0.0, 1.0)[..., None] * ab)
    proj = x[:, None, :] - S[..., None] * planes[:, :, 1:]                   # (m, 6, 3)
    Sp = planes[:, None, :, 0] + np.einsum("mgi,mfi->mfg", planes[:, :, 1:], proj)
    Sp[:, np.arange(6), np.arange(6)] = 0.0
    ok = Sp.min(axis=2) >= -eps[:, None]
    feet.append(np.where(ok[..., None], proj, np.nan))
    feet = np.concatenate(feet, axis=1)                                      # (m, 26, 3)
    d = np.sqrt(((feet - x[:, None, :]) ** 2).sum(axis=2))
    d = np.where(np.isfinite(d), d, np.inf)
    k = np.argmin(d, axis=1)
    dist = d[np.arange(m), k]
    foot = feet[np.arange(m), k]
    inside = S.min(axis=1) >= -eps
    dist[inside] = 0.0
    foot[inside] = x[inside]
    return dist, foot + 0.0

"""Exact point location: a multi-level bin index, the face-plane inside test, the closed form.

A :class:`Locator` precomputes, once per mesh, the per-cell birational maps
(:class:`hexmap.cell.maps.BirationalMaps`: face planes, the quadric terms of Theorem 3
cells, the constants of the closed forms) and a spatial index; :meth:`Locator.locate` then finds, for each point, the cell that contains it and its
reference coordinates ``stu`` with no iteration.  :func:`locate` is the one-shot form.

Inside test and tolerance
-------------------------
With ``S_f(x) = planes[c, f, 0] + planes[c, f, 1:] . (x - origin[c])`` the signed distance of
``x`` from face ``f`` of cell ``c`` (positive inside), ``x`` is *inside* ``c`` iff
``S_f(x) >= -tol.inside * size[c]`` for all six faces, ``size[c]`` the cell's longest main
diagonal.  So points on faces, edges, vertices and the mesh boundary are inside, and so are
points up to ``1e-10`` cell sizes (the default ``TOL.inside``) outside; the rule does not
depend on where the mesh sits (coordinates are taken relative to each cell's corner 0).
Far from the origin the coordinates themselves are rounded by more than that (at 1e6, an
ulp is 1.2e-10: 4.7e-10 of a 0.25 cell), so the tolerance is at least
:data:`INSIDE_ULPS` ulps of the cell's largest ``|coordinate|`` (``eps = max(tol.inside *
size, INSIDE_ULPS * 2**-52 * max |x|)``): a point computed on the boundary and rounded
stays inside, as it does near the origin.

A Theorem 3 cell (Configuration 2: one pair of opposite faces are doubly ruled quadrics)
uses the same rule on its four planar faces; on each curved face ``D_k(x) = 0`` the value
``D_k`` must be at least ``-tol.inside * size * |grad D_k|`` — its first-order distance to
the curved face, so points on a curved face are inside and the tolerance means what it
means on a planar face.  Where two cells' weights disagree on a shared curved face their
images leave a gap (points there are in no cell: ``-1``, or ``outside="nearest"``) or
overlap (the lowest id wins); ``hexmap weights --strategy conforming`` reports the face
mismatch.  The nearest-cell search measures the distance to the polytope that bounds a
Theorem 3 cell from outside (its curved faces replaced by planes), a lower bound there.

Tie-break rule
--------------
A point inside several cells (on a shared face, edge or vertex, or within the tolerance of
one) gets the **lowest cell id** among all cells whose inside test passes.  The result does
not depend on the index layout, the chunk size, the number of threads or the order the
Locator keeps its rows in (cells renumbered along a Z-order curve where the mesh's order is
not local, :data:`ORDER_MIN_CELLS`: ids are the mesh's own everywhere but in the kernel's
rows, and the kernel compares them).

Spatial index
-------------
See :mod:`hexmap.query.index` (the bins) and ``docs/locate.md`` (measurements).
"""

import sys
import threading
import time
from typing import NamedTuple, Optional

import numpy as np

from hexmap import _kernel_cache
from hexmap._validation import (
    check_points,
    check_tol,
    check_weights,
    corner_rows,
    corners_of,
    kernel_array,
)
from hexmap.cell import reference as ref
from hexmap.cell import weights as _weights
from hexmap.cell.geometry import compiled_for, polytope_distances
from hexmap.cell.mapping import forward
from hexmap.cell.maps import QREC_WIDTH, TRILINEAR, BirationalMaps
from hexmap.cell.weights import (
    constants_from_weights,
    corner_determinants,
    interaction_from_determinants,
    weights_from_determinants,
)
from hexmap.errors import InvalidArgumentError
from hexmap.tolerances import TOL

from .index import CellIndex, tolerance_margins

#: Points processed per chunk: bounds the temporaries (~100 bytes per point of a chunk);
#: large chunks group more points per cell, which is what makes locating fast.
CHUNK_SIZE = 1 << 20

#: Cells per leaf of the nearest-cell search's box tree (:class:`NearTree`).
NEAR_LEAF_SIZE = 4

#: Points searched per cell of the mesh (over a Locator's life) from which the nearest-cell
#: tree holds only the cells that can be nearest (:meth:`Locator._near_candidates`): finding
#: them costs ~1 us a cell (~30 ms at 27,000 cells in a new process, with its kernel's
#: load), and the smaller tree saves ~4-5 us a point.  From ``NEAR_SUBSET_CELLS`` cells on
#: at once: there the smaller tree's build saves what the sort costs (1.26-1.42 s against
#: 1.29-1.39 s for the first search on 1e6 cells).
NEAR_SUBSET_POINTS = 0.125
NEAR_SUBSET_CELLS = 1 << 17

#: Up to this many points a chunk is located serially in input order (no grouping, no
#: parallel region): a 1-point locate then costs ~0.05 ms instead of 3 region launches.
SERIAL_POINTS = 512

#: ``engine="auto"`` (the default): a mesh of up to this many cells is indexed in numpy
#: (:mod:`hexmap.query._numpy_build`), and chunks of up to :data:`SMALL_POINTS` points on it
#: are located in numpy, so that a small job never imports numba (~0.3-0.5 s) nor loads its
#: kernels (~0.5-1 s more per process; ``bench/bench_cold.py``).  Larger inputs, or the same
#: mesh with more points, take the compiled kernels.
SMALL_CELLS = 4096
SMALL_POINTS = 4096

#: ... until the numpy path has spent this many seconds in the process: then the kernels,
#: whose import and load (~1-1.5 s) the time saved pays for (so many small calls cost at
#: most ~2x what the better choice in hindsight would have).
SMALL_SECONDS = 0.5

#: ... and the nearest cells of up to this many (outside point, cell) pairs are found in
#: numpy, every pair bounded by its face planes, the pairs within the bound measured
#: (:meth:`Locator._nearest_pairs`, ~0.1-0.3 us a pair).
NEAREST_NUMPY_PAIRS = 1 << 20

#: First use (``engine="auto"``): while numba has neither cached nor compiled the build
#: kernels (after an install or an upgrade, :func:`hexmap._kernel_cache.ready`), a mesh of
#: up to :data:`hexmap._kernel_cache.COLD_CELLS` cells is indexed in numpy too (~35 us a
#: cell: 3.6 s for 97,000 cells, where compiling the build takes ~70 s), and its points are
#: located in numpy (~5-10 us a point) while the locate kernels are not ready either ...
#: until the numpy path has spent this many seconds in the process: a longer job then
#: compiles the kernels (1-2.5 minutes once), which it pays for.
COLD_SECONDS = 20.0

#: ... and, while the nearest-cell kernels are not ready, up to this many (outside point,
#: cell) pairs are searched in numpy (~5-20 ns a pair, in blocks; compiling the search
#: takes 1.5-4 minutes).
COLD_NEAREST_PAIRS = 1 << 27

#: The inside tolerance of a cell is at least this many units of round-off (``2**-52``) of
#: its largest ``|coordinate|``: the rounding of a point computed on a face (half an ulp)
#: and of the corners its face planes come from (as much again), with a margin.  Below
#: ``tol.inside * size`` (the rule) for any cell within ~1e5 of its size from the origin.
INSIDE_ULPS = 4.0

#: :meth:`Locator._fallback_floor` looks at the fallback cells whose round-off floor is
#: above ``1 / FALLBACK_FLOOR_REACH`` of their tolerance (elsewhere only a corner Jacobian this
#: ill-conditioned would make it matter, and such cells keep ``tol.inside * size``).
FALLBACK_FLOOR_REACH = 1e3

#: Points per block of the numpy path's location (:meth:`Locator._inside_numpy`): its
#: temporaries are ~1 kB a point.
NUMPY_POINTS_BLOCK = 1 << 15
_numpy_spent = [0.0]


def inverse_jacobian_floor(corners, size):
    """``(m,)`` the round-off floor of the inside tolerance of trilinear-fallback cells of
    ``corners (m, 8, 3)`` and sizes ``size (m,)`` (:meth:`Locator._fallback_floor`):
    ``INSIDE_ULPS`` ulps of their largest ``|coordinate|`` times ``size * max_v |J_v^-1|``
    (Frobenius), 0 where that is not finite.  Also the partition's halo
    (:func:`hexmap.query.partition.cell_reach`), so that it reaches as far as the test.
    In (m, 8) arrays of components, the cross products written out: np.cross and einsum
    over (m, 8, 3, 3) edges took ~3 s per 1e6 cells (+50% of the build of a mesh of
    fallback cells away from the origin), this ~0.85 s."""
    unit = INSIDE_ULPS * np.finfo(np.float64).eps
    nb = ref.CORNER_NEIGHBOURS
    X, Y, Z = (np.ascontiguousarray(corners[:, :, i]) for i in range(3))

    def edge(k):                      # the edges from each corner to its k-th neighbour
        j = nb[:, k]
        return X[:, j] - X, Y[:, j] - Y, Z[:, j] - Z

    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = edge(0), edge(1), edge(2)
    with np.errstate(all="ignore"):
        tx, ty, tz = by * cz - bz * cy, bz * cx - bx * cz, bx * cy - by * cx      # b x c
        det = ax * tx + ay * ty + az * tz
        n2 = tx * tx + ty * ty + tz * tz
        tx, ty, tz = cy * az - cz * ay, cz * ax - cx * az, cx * ay - cy * ax      # c x a
        n2 += tx * tx + ty * ty + tz * tz
        tx, ty, tz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx      # a x b
        n2 += tx * tx + ty * ty + tz * tz
        flat = corners.reshape(len(corners), -1)
        top = np.maximum(flat.max(axis=1), -flat.min(axis=1))
        want = unit * top * size * np.sqrt((n2 / (det * det)).max(axis=1))
    return np.where(np.isfinite(want), want, 0.0)


def _kernels_loaded():
    """Whether this process has imported the location kernels (and so numba)."""
    return "hexmap.query._kernels" in sys.modules


def _ready(*groups):
    """Whether the kernels of ``groups`` (:data:`hexmap._kernel_cache.KERNEL_GROUPS`) run
    without compiling."""
    return _kernel_cache.ready(groups)


def _point_kernels(k):
    """The kernel groups that locate a chunk of ``k`` points."""
    return ("locate_few",) if k <= SERIAL_POINTS else ("locate_many", "locate_flags")


#: Cells per block of the Locator's build where the Theorem 2 weights are numpy's (given
#: weights, or meshes below ``COMPILED_MIN_CELLS``): its temporaries, ~600 bytes a cell,
#: stay in cache.  Otherwise the build is one compiled pass, no blocks.
BUILD_BLOCK = 1 << 16

#: Points per bucket when grouping a chunk's points in space before locating them.
BUCKET_POINTS = 32

#: From this many cells the compiled build may renumber the cells internally along a
#: Z-order curve of their centres (:meth:`Locator._cell_order`), so that the rows a bucket
#: of points tests lie in few pages; below, the rows fit the caches anyway.  It does so
#: where the mesh's own order is not local: where windows of ``ORDER_WINDOW`` consecutive
#: cells spread (:func:`_order_spread`) over more than ``ORDER_SPREAD`` of what a random
#: order's do (a shuffled 1e6-cell grid: 1.5x faster locating and a faster build; a grid
#: in its own order: no faster, 0.2-0.3 s more build; docs/locate.md).
ORDER_MIN_CELLS = 1 << 16
ORDER_WINDOW = 64
ORDER_SPREAD = 0.1
#: Windows sampled by :func:`_order_spread` (evenly over the cells).
ORDER_WINDOWS = 256


def _order_spread(points, cells, lo, h, w, windows=ORDER_WINDOWS):
    """How far a mesh's order is from local: the median, over ``windows`` windows of ``w``
    consecutive cells, of the number of bins of side ``h`` in the box of their centres
    (the midpoints of their corner 0 - corner 6 diagonals), over ``w``.  About 1 for a
    structured grid in its own order or cells along a Z-order curve, ``n / w`` for a random
    order of ``n`` cells (the whole box); NaN where a centre is not finite."""
    n = len(cells)
    starts = np.linspace(0, n - w, windows).astype(np.int64)
    idx = (starts[:, None] + np.arange(w)).ravel()
    c = 0.5 * (points[cells[idx, 0]] + points[cells[idx, 6]])
    q = np.floor((c - lo) / h).reshape(windows, w, 3)
    vol = np.prod(q.max(axis=1) - q.min(axis=1) + 1, axis=1)
    return float(np.median(vol / w))

#: Newton (``coords="trilinear"``) stops when its step is below this in reference
#: coordinates (and the residual below 1e-13 of the cell size): ~50 ulps of a unit value.
#: With the residual below that, a step that stops shrinking (round-off of an
#: ill-conditioned Jacobian) also counts as converged (``_kernels.trilinear_newton``).
NEWTON_STEP_TOL = 1e-14

#: Newton iteration limit for ``coords="trilinear"`` (quadratic convergence from the
#: birational solution takes 3-6 steps; the limit only stops points that cannot converge).
NEWTON_MAX_ITER = 20

_COORDS = ("birational", "trilinear")
_OUTSIDE = ("none", "nearest", "error")


class LocateResult:
    """Result of :meth:`Locator.locate`; unpacks as ``cell_ids, stu = result``.

    Attributes
    ----------
    cell_ids : (k,) int64
        The containing cell (tie-break: lowest id), ``-1`` outside (or the nearest cell
        with ``outside="nearest"``; then ``inside`` is False).
    stu : (k, 3) float
        Reference coordinates in the requested system; NaN where ``cell_ids == -1``.
    inside : (k,) bool
        True where the exact inside test passed.
    distance : (k,) float
        0 inside; with ``outside="nearest"`` the Euclidean distance from the point to the
        nearest cell (for a Theorem 2 cell, to that convex cell; for a trilinear-fallback
        or Theorem 3 cell, to the convex polytope of its face planes, which holds the cell:
        a lower bound of the distance to the cell itself); NaN otherwise.
    exact : (k,) bool
        True where the point's cell has a closed-form inverse (Theorem 2 or 3): its inside
        test and ``stu`` are round-off exact; False in a trilinear-fallback cell (Newton,
        converged to ~1e-13 of the cell size) and where ``cell_ids == -1``.
    iterations : (k,) int
        Newton iterations for ``coords="trilinear"`` (0 for ``"birational"``).
    converged : (k,) bool
        Newton converged (always True where located with ``"birational"``).
    finite : (k,) bool
        False for points with a NaN or infinite coordinate (never located).
    coords : str
    """

    def __init__(self, **arrays):
        self.__dict__.update(arrays)

    def __iter__(self):
        return iter((self.cell_ids, self.stu))

    @property
    def n_points(self):
        return len(self.cell_ids)

    def summary(self):
        """dict of counts: points, found (inside), nearest, outside, non-finite, unconverged,
        exact and approximate (assigned a trilinear-fallback cell)."""
        found = int(self.inside.sum())
        assigned = int((self.cell_ids >= 0).sum())
        exact = int(self.exact.sum())
        return {"points": self.n_points, "found": found, "nearest": assigned - found,
                "exact": exact, "approximate": assigned - exact,
                "outside": self.n_points - assigned, "nonfinite": int((~self.finite).sum()),
                "unconverged": int(((self.cell_ids >= 0) & ~self.converged).sum()),
                "max_iterations": int(self.iterations.max(initial=0))}


class LocatedChunk(NamedTuple):
    """One chunk of :meth:`Locator.iter_chunks`.

    Attributes
    ----------
    rows : slice
        The chunk's points in the caller's array.
    order : (m,) int64 or None
        Row ``q`` of the arrays below is point ``rows.start + order[q]``; None: input order.
    cell_ids : (m,) int64
    stu : (m, 3) float
    inside : (m,) bool
    converged : (m,) bool
        As in :class:`LocateResult`.
    """

    rows: slice
    order: Optional[np.ndarray]
    cell_ids: np.ndarray
    stu: np.ndarray
    inside: np.ndarray
    converged: np.ndarray


def _check_options(coords, outside, chunk_size, max_iter=NEWTON_MAX_ITER):
    if coords not in _COORDS:
        raise InvalidArgumentError(f"`coords` must be one of {_COORDS}; got {coords!r}.")
    if outside not in _OUTSIDE:
        raise InvalidArgumentError(f"`outside` must be one of {_OUTSIDE}; got {outside!r}.")
    _whole_number(max_iter, "max_iter")
    return coords, outside, _whole_number(chunk_size, "chunk_size")


#: The largest ``chunk_size`` / ``max_iter`` taken (they reach the kernels as int64).
_MAX_WHOLE = 1 << 62


def _whole_number(value, name):
    """``value`` as an int in ``1 .. 2^62`` (an integer of any kind, a 0-d integer array, or
    a float with no fractional part such as ``1e6``), else an InvalidArgumentError naming
    ``name``."""
    import operator
    v = None
    if not isinstance(value, (bool, np.bool_)):
        try:
            v = operator.index(value)               # int, numpy integers, 0-d int arrays
        except TypeError:
            if isinstance(value, (float, np.floating)) and np.isfinite(value) and \
                    float(value).is_integer():
                v = int(value)
    if v is None or not 1 <= v <= _MAX_WHOLE:
        raise InvalidArgumentError(f"`{name}` must be a whole number from 1 to 2^62; got "
                                   f"{value!r}.")
    return v


def _aligned_empty(shape, align=64):
    """Float64 array whose data start on an ``align``-byte boundary (whole cache lines per
    row), uninitialised."""
    n = int(np.prod(shape))
    raw = np.empty(n + align // 8, dtype=np.float64)
    off = (-raw.ctypes.data % align) // 8
    return raw[off:off + n].reshape(shape)


#: Most (point, cell) pairs measured at once by the nearest search: its memory bound.
NEAREST_PAIRS = 1 << 16
#: ``bin_scale`` range: below, a cell touches up to ``(1 + ceil(1 / bin_scale))**3`` bins
#: (9,261 at 0.05), so the index outgrows the mesh; above, one bin holds most cells.
BIN_SCALE_RANGE = (0.05, 100.0)


def _points_cells(mesh):
    """``(points (p, 3) float64, cells (n, 8) int64)`` of a mesh (its own arrays, no copy
    when they have those types) or of ``(n, 8, 3)`` corners (``cells`` numbering them)."""
    if hasattr(mesh, "points") and isinstance(getattr(mesh, "cells", None), np.ndarray) \
            and not isinstance(mesh, np.ndarray):     # not meshio's list of cell blocks
        points = np.ascontiguousarray(mesh.points, dtype=np.float64)
        cells = np.ascontiguousarray(mesh.cells, dtype=np.int64)
        if cells.ndim == 2 and cells.shape[1] == 8 and len(cells) and points.ndim == 2 \
                and points.shape[1] == 3:
            return points, cells
    return corner_rows(corners_of(mesh))


def _check_bin_scale(bin_scale):
    lo, hi = BIN_SCALE_RANGE
    ok = isinstance(bin_scale, (int, float, np.floating, np.integer)) and \
        not isinstance(bin_scale, bool)
    if not (ok and np.isfinite(bin_scale) and lo <= bin_scale <= hi):
        raise InvalidArgumentError(
            f"`bin_scale` must be a number in [{lo}, {hi}] (bin size relative to a cell's "
            f"extent: smaller makes each cell touch up to (1 + 1/bin_scale)^3 bins, larger puts "
            f"most cells in one bin; default None: 1.0, 1.5 where cells fill their boxes); got "
            f"{bin_scale!r}.")


def _plane_polytope_boxes(planes, eps):
    """Boxes ``(m, 3)`` lo and hi (in each cell's frame) of the polytopes
    ``S_f >= -eps`` of ``planes (m, 6, 4)``: the box of their vertices, the feasible
    intersections of three planes; infinite where a pair of opposite faces is not opposed
    (the polytope may be unbounded) or no vertex is found."""
    import itertools
    m = len(planes)
    lo, hi = np.full((m, 3), np.inf), np.full((m, 3), -np.inf)
    sh = planes.copy()
    sh[:, :, 0] += eps[:, None]
    for a, b, c in itertools.combinations(range(6), 3):
        A = sh[:, [a, b, c], 1:]
        rhs = -sh[:, [a, b, c], 0]
        det = np.linalg.det(A)
        ok = np.abs(det) > 1e-12
        v = np.full((m, 3), np.nan)
        if ok.any():
            v[ok] = np.linalg.solve(A[ok], rhs[ok][:, :, None])[:, :, 0]
        with np.errstate(invalid="ignore"):
            s = sh[:, :, 0] + np.einsum("mfi,mi->mf", sh[:, :, 1:], v)
            feas = ok & (s >= -1e-9 * (1 + np.abs(v).max(axis=1))[:, None]).all(axis=1)
        lo[feas] = np.minimum(lo[feas], v[feas])
        hi[feas] = np.maximum(hi[feas], v[feas])
    opposed = (np.einsum("mfi,mfi->mf", planes[:, 0::2, 1:], planes[:, 1::2, 1:]) < -0.5)
    bad = ~opposed.all(axis=1) | ~np.isfinite(lo).all(axis=1) | ~np.isfinite(hi).all(axis=1)
    lo[bad], hi[bad] = -np.inf, np.inf
    return lo, hi


class NearTree:
    """The box tree of the nearest-cell search (:func:`hexmap.query._kernels.nearest_tree`).

    Cells sorted along a Z-order curve of their box centres, ``leaf_size`` per leaf, the
    leaves padded to a power of two ``P`` and the tree complete in heap order (node ``k``
    has children ``2k+1`` and ``2k+2``), each node the box of its cells.  A cell's box holds
    every point :func:`hexmap.query._kernels._polytope_distance` may return for it: its
    corners' box, with the vertices of its face planes' polytope where those planes are not
    through the corners (``curved``: trilinear-fallback and Theorem 3 cells), grown by the
    tolerance margin.  ``slack``
    is, per cell, how far its corners may lie beyond its own face planes (warped and
    Theorem 3 cells), at least the inside tolerance ``eps``, plus a round-off margin; where
    a cell's planes are not finite unit normals it is infinite (no plane bound).  The
    round-off margins are ``1e-9 size``, ``size`` each cell's corner-box diagonal unless
    given (at least its longest main diagonal).  The rows may be those of some of a mesh's
    ``n_cells`` cells, ``ids`` theirs (the Locator's candidates): ``cells`` holds ids and
    ``slack`` is by id.  About 110 bytes per cell in the tree: boxes of the cells (48) and
    of the nodes (<= 48), ids and slack (8 bytes per cell of the mesh).
    """

    def __init__(self, corners, origin, planes, eps, size=None, curved=None,
                 leaf_size=NEAR_LEAF_SIZE, ids=None, n_cells=None):
        from ._kernels import near_cell_bounds
        n = len(corners)
        # the corners' boxes and how far they lie beyond the face planes, in one compiled
        # pass (numpy's reductions over the corners and einsum took ~0.4-0.7 s at 27,000
        # cells, more than 2,500 outside points' search)
        lo, hi, lowest, norm2 = np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n)
        near_cell_bounds(corners, origin, planes, lo, hi, lowest, norm2)
        if size is None:
            # the scale of the round-off margins: the corner box's diagonal, at least the
            # longest main diagonal (Locator.size, whose first computation costs ~50 ms at
            # 27,000 cells), so the margins are at least as wide; the sum in numpy's order
            # of sum(axis=1), column by column (the axis-1 reduction of (n, 3) took 4x as long)
            d = hi - lo
            size = np.sqrt((d[:, 0] ** 2 + d[:, 1] ** 2) + d[:, 2] ** 2)
            del d
        grow = tolerance_margins(planes, eps) + 1e-9 * size
        if curved is not None and curved.any():
            # warped (fallback) and Theorem 3 cells: their face planes are not through the
            # corners, so a face projection may lie beyond the corners' box
            plo, phi = _plane_polytope_boxes(planes[curved], eps[curved])
            lo[curved] = np.minimum(lo[curved], plo + origin[curved])
            hi[curved] = np.maximum(hi[curved], phi + origin[curved])
        # grown boxes, their Morton keys, the stable order of the keys, the boxes in that
        # order and the nodes' boxes: compiled (numpy's steps took ~1.5 s per 1e6 cells)
        from ._near_kernels import MORTON_BITS, near_tree_boxes, near_tree_keys
        from ._order_kernels import cell_order
        keys, ext = np.empty(n, dtype=np.int64), np.empty(n)
        near_tree_keys(lo, hi, np.ascontiguousarray(grow, dtype=np.float64), keys, ext)
        order = cell_order(keys, 3 * MORTON_BITS)
        del keys
        self.leaf_size = int(leaf_size)
        n_leaf = max(1, -(-n // self.leaf_size))
        p = 1 << int(np.ceil(np.log2(n_leaf)))
        self.cell_box, self.node_box = np.empty((n, 6)), np.empty((2 * p - 1, 6))
        near_tree_boxes(lo, hi, order, self.leaf_size, self.cell_box, self.node_box)
        # S_f at the corners (lowest): how far they lie beyond the cell's own face planes
        from ._numpy_points import near_slack
        slack = near_slack(lowest, norm2, eps, size)
        if ids is None:
            self.cells, self.slack = order, slack
        else:                   # the rows of some cells: ids in tree order, slack by id
            self.cells = np.ascontiguousarray(ids, dtype=np.int64)[order]
            self.slack = np.full(n_cells, np.inf)        # read only for the tree's cells
            self.slack[ids] = slack
        self.cell_extent = float(np.median(ext)) if n else 1.0

    @property
    def nbytes(self):
        return sum(a.nbytes for a in (self.cells, self.cell_box, self.node_box, self.slack))


class Locator:
    """Precomputed exact point location on a hexahedral mesh (Theorem 2 and 3 cells).

    Parameters
    ----------
    mesh : Mesh or (n, 8, 3) float corners
    weights : (n, 8) float, optional
        Birational weights per cell, of Theorem 2 (Configuration 1) or Theorem 3
        (Configuration 2) — each cell is tested; by default computed by the theorem that
        applies, strategy ``"closest"`` (:class:`hexmap.cell.maps.BirationalMaps`).
    tol : Tolerances
        ``tol.inside`` sets the inside test (module docstring).
    strict : bool
        False (default): cells of neither theorem (warped or non-convex faces, but with
        positive corner Jacobians) take the trilinear map, located by Newton as VTK does
        (seeded at the centre and the octant centres, converged to ~1e-13 of the cell
        size, checked for a positive Jacobian); :attr:`LocateResult.exact` tells which
        points got those cells.  True: refuse such a mesh (:class:`NotBirationalError`),
        so that every answer is round-off exact.
    engine : {"auto", "numba", "numpy"}
        ``"numba"``: the compiled kernels.  ``"numpy"``: the reference path, in numpy
        throughout (slower; kept for benchmarks and checks).  ``"auto"`` (default): numpy
        for a mesh of up to :data:`SMALL_CELLS` cells and its chunks of up to
        :data:`SMALL_POINTS` points, where importing and loading numba would cost more than
        the work (until the process has loaded the kernels anyway, or spent
        :data:`SMALL_SECONDS` in that numpy path); the kernels otherwise.  First use (the
        kernels neither in numba's cache nor compiled yet, after an install or an
        upgrade): numpy also for a mesh of up to :data:`hexmap._kernel_cache.COLD_CELLS`
        cells and its chunks of any size, until :data:`COLD_SECONDS` of numpy time,
        instead of minutes of compiling.  The
        engines give the same cells, and ``stu`` (and, from ``COMPILED_MIN_CELLS`` cells,
        the Theorem 2 weights) equal to round-off.
    bin_scale : float, optional
        Bin size over cell extent at each level.  None (default): 1.0, or 1.5 at a level
        whose cells fill their boxes (a box grid's, :data:`hexmap.query.index.FULL_BINS`),
        about 3-5 entries per cell (8 bytes each: the cell and its box within the bin) and
        a bin of 4 bytes per ~8-25 entries: 25-40 bytes of index per cell.  1.0: up to ~8
        entries per cell (a box grid's).  0.35: 18-57 entries per cell, 3-6x the index
        build time; the entries' boxes already keep the cells tested per point near 1-2,
        so smaller bins mostly cost memory.

    Attributes
    ----------
    rec : (n, 32) float
        What the kernel reads per cell, 256 bytes: corner 0 (3), ``eps`` (1), the six face
        planes (24), ``alpha, beta, gamma`` (3), the :attr:`qrec` row of a Theorem 3 or
        fallback cell (-1 for Theorem 2).  :attr:`origin`, :attr:`eps`, :attr:`planes` and
        :attr:`abg` are views of it (of a copy in the mesh's order, built on first use, where
        the rows are reordered).  Its rows (and the index's entries) are in the
        Locator's internal cell order: the mesh's, or where that is not local a Z-order
        (``_perm[i]`` is the cell of row ``i``); every other array and every id is the mesh's.
    qrec : (m, 32) float
        One row per Theorem 3 or fallback cell (:class:`hexmap.cell.maps.BirationalMaps`).
    exact : (n,) bool
    index : CellIndex
    points, cells : the mesh's own arrays (referenced, not copied)
    weights, corners, size, maps
        Derived on first use (not kept by the build): :meth:`memory` says what is held.
    """

    def __init__(self, mesh, weights=None, tol=TOL, engine="auto", bin_scale=None,
                 strict=False, _single_level=False, _compiled=None, _order=None):
        tol = check_tol(tol)
        if engine not in ("auto", "numba", "numpy"):
            raise InvalidArgumentError(
                f"`engine` must be 'auto', 'numba' or 'numpy'; got {engine!r}.")
        if bin_scale is not None:
            _check_bin_scale(bin_scale)
        points, cells = _points_cells(mesh)
        n = len(cells)
        weights_given = weights is not None
        if weights_given:
            weights = check_weights(weights, n)
        self.tol, self.engine, self.strict = tol, engine, bool(strict)
        # numpy build: the reference engine, a mesh too small for numba to pay, or (first
        # use) a moderate mesh while the build kernels are not compiled yet
        self._cold = engine == "auto" and SMALL_CELLS < n <= _kernel_cache.COLD_CELLS and \
            not _ready("locate")
        self._numpy_build = engine == "numpy" or (engine == "auto" and n <= SMALL_CELLS) \
            or self._cold
        self.points, self.cells = points, cells
        self._cell_ids = getattr(mesh, "file_ids", None)
        self._compiled = _compiled
        self._weights_given = weights if weights_given else None
        self._maps = self._corners = self._weights = self._size = self._rec_t = None
        # The kernel's rows in an internal order (cells along a Z-order curve, compiled
        # build of ORDER_MIN_CELLS cells or more; _order True / False forces it on / off):
        # _perm[i] (int32) is the public id of internal row i (None: the identity); rows in
        # an internal order take the kernel locate_points_public.  rec, qrec's pointers and the
        # index are in that internal order; everything else the Locator holds or returns
        # (exact, _others, corners, weights, maps, the nearest search, cell ids) is public.
        perm = None
        if not self._numpy_build and (_order if _order is not None else n >= ORDER_MIN_CELLS):
            perm = self._cell_order(points, cells, forced=bool(_order))
        if perm is not None:
            perm = perm.astype(np.int32 if n < 2 ** 31 else np.int64)
        self._perm, self._rank = perm, None
        self._prows = self._origin_public = None
        self._kcells = cells                                    # the build's cells
        if perm is not None:
            from ._order_kernels import permute_cells
            self._kcells = np.empty_like(cells)
            permute_cells(cells, perm, self._kcells)
        kweights = weights if perm is None or not weights_given else weights[perm]
        # One compiled pass over points[cells] (cell_records): the kernel's row per cell
        # (origin, eps, face planes), the classification, the bounding boxes, the tolerance
        # growth, D and, from D, the Theorem 2 weights, their rank test and alpha, beta,
        # gamma; no (n, 8, 3) corners, no (n, 8) temporaries.  Given weights, or a mesh
        # below COMPILED_MIN_CELLS cells (where D is numpy's, as corner_determinants
        # chooses for the whole mesh), take the numpy formulas instead, per block of
        # BUILD_BLOCK cells (the temporaries stay in cache).
        n = len(cells)
        self.rec = _aligned_empty((n, 32))        # every entry written by cell_records
        box, growth = np.empty((n, 6)), np.empty(n)
        t2 = np.empty(n, dtype=bool)
        if self._d_compiled() and not weights_given and not self._numpy_build:
            self._records(slice(0, n), box, growth, t2)
        else:
            for a in range(0, n, BUILD_BLOCK):
                sl = slice(a, min(n, a + BUILD_BLOCK))
                status, d = self._records(sl, box[sl], growth[sl])
                config1 = status == ref.CONFIG1
                w = (kweights[sl] if weights_given
                     else weights_from_determinants(d, config1).weights)
                ok = interaction_from_determinants(d, config1, w) <= tol.birational
                t2[sl] = ok
                idx = np.flatnonzero(ok)
                self.rec[a + idx, 28:31] = np.stack(constants_from_weights(d[idx], w[idx]),
                                                    axis=1)
                del d, w, idx, ok, status, config1
        del kweights
        # A tolerance below the coordinates' own round-off cannot be honoured: at 1e6 from
        # the origin, 4% of the points computed on the boundary of a grid of 0.25 cells
        # fell outside it after rounding (INSIDE_ULPS).  Per row, from its own box.
        with np.errstate(invalid="ignore"):
            # max |x| of the row's box (lo <= hi) without an (n, 6) temporary, column by
            # column: box.max(axis=1) and box.min(axis=1) took ~0.1 s per 1e6 cells (a
            # reduction over 6 strided values a row), these 5 whole-column passes ~0.04 s
            floor = np.maximum(box[:, 3], -box[:, 0])
            for k in (1, 2):
                np.maximum(floor, box[:, 3 + k], out=floor)
                np.maximum(floor, -box[:, k], out=floor)
            floor *= INSIDE_ULPS * np.finfo(np.float64).eps
        np.fmax(self.rec[:, 3], floor, out=self.rec[:, 3])
        del floor
        self._kcells = None
        if perm is None:
            self.exact = t2
        else:                       # t2 is in the rows' order, exact in the public one
            self.exact = np.empty_like(t2)
            self.exact[perm] = t2
            del t2
        # Every other cell (Theorem 3, the trilinear fallback, or refused): BirationalMaps
        # of those cells alone, which gives each row what it gives in the whole mesh.
        others = np.flatnonzero(~self.exact)           # public ids, increasing
        rows = others if perm is None or not others.size else self._rows_of(others)
        self._others, self._sub = others, None
        self.qrec = np.zeros((0, QREC_WIDTH))
        if others.size:
            names = others if self._cell_ids is None else np.asarray(self._cell_ids)[others]
            sub = BirationalMaps(points[cells[others]],
                                 weights[others] if weights_given else None, tol=tol,
                                 fallback=not strict, cell_ids=names,
                                 _compiled=self._d_compiled(), _n_total=n)
            self._sub = sub
            self.exact[others] = sub.exact
            self.rec[rows, 4:28] = sub.planes.reshape(-1, 24)
            self.rec[rows, 28:31] = sub.abg
            self.rec[rows, 31] = sub.qrow
            self.qrec = np.ascontiguousarray(sub.qrec)
            self._fallback_floor(sub, rows)
            growth_o = np.maximum(tolerance_margins(sub.planes, self.rec[rows, 3]),
                                  sub.reach)
        margin = self.rec[:, 3] * growth               # tolerance_margins of the planes
        del growth
        if others.size:
            margin[rows] = growth_o
        scale = max(-box.min(), box.max())            # the largest |coordinate|
        margin += 16 * np.finfo(float).eps * scale
        if self._numpy_build:
            from ._numpy_build import grow_boxes
        else:
            from ._kernels import grow_boxes
        extent, bounds = np.empty(n), np.empty(6)
        grow_boxes(box, margin, extent, bounds)
        box_lo, box_hi = box[:, :3], box[:, 3:]
        self.bbox = (bounds[:3].copy(), bounds[3:].copy())
        self.index = CellIndex(box_lo, box_hi, self.rec, bin_scale=bin_scale,
                               single_level=_single_level, extent=extent, bounds=bounds,
                               compiled=not self._numpy_build)
        # Beyond this distance inside a cell no other cell's tolerance zone can reach
        # (Euclidean bound of the corner displacement, see the kernel's docstring).
        self.deep = float(np.sqrt(3.0) * margin.max() * (1 + 1e-6))
        del box, box_lo, box_hi, margin, extent, rows
        self._tree = None
        self._near = None
        self._near_seen, self._near_whole = 0, True      # points searched; a tree of all
        self._work = None
        self._lock = threading.RLock()

    def _fallback_floor(self, sub, rows):
        """The round-off floor of the inside tolerance (:data:`INSIDE_ULPS`) in the
        trilinear-fallback cells of ``sub``, whose kernel test reads ``stu`` within
        ``eps / size``: the point's and the corners' rounding move ``stu`` by up to
        ``|J^-1|`` times as much (``J`` a corner's edge vectors), more than ``1 / size``
        along a short edge, so those rows' ``eps`` get ``floor * size * max |J_v^-1|``
        (Frobenius: ``|J^-1|^2 = (|b x c|^2 + |c x a|^2 + |a x b|^2) / det^2``), per block
        of cells."""
        fb = np.flatnonzero(sub.theorem == TRILINEAR)
        unit = INSIDE_ULPS * np.finfo(np.float64).eps
        # only where the round-off is within 1e3 of the tolerance: elsewhere the floor
        # needs a corner 1e3 times thinner than the cell to matter (no pass over most meshes)
        top = np.abs(self.rec[rows[fb], 0:3]).max(axis=1) + sub.size[fb]
        fb = fb[unit * top * FALLBACK_FLOOR_REACH > self.rec[rows[fb], 3]]
        for a in range(0, fb.size, BUILD_BLOCK):
            f = fb[a:a + BUILD_BLOCK]
            r = rows[f]
            self.rec[r, 3] = np.fmax(self.rec[r, 3],
                                     inverse_jacobian_floor(sub.corners[f], sub.size[f]))

    def _d_compiled(self):
        """Whether ``D`` takes the compiled path (as ``corner_determinants`` decides for
        the whole mesh, so that a subset gets the bits it has in the whole)."""
        if self.engine == "numpy" or self._cold:    # numpy throughout (first use: no
            return False                            # compiling of the weights kernels)
        if self._compiled is not None:
            return bool(self._compiled)
        return compiled_for(len(self.cells), _weights.COMPILED_MIN_CELLS)   # tests patch it

    def _cell_order(self, points, cells, forced=False):
        """The internal order of the cells (``perm (n,) int64``, internal row -> public
        id), or None to keep the mesh's order: the cells sorted by the Morton key of their
        centres (the midpoints of their corner 0 - corner 6 diagonals;
        :func:`hexmap.query._order_kernels.cell_keys`) on a grid of about one cell per bin
        (the points' bounding box cut into ~n cubes), by a stable radix sort, so cells close
        in space get close rows.  Unless ``forced``, only where the mesh's own order is not
        local already (:func:`_order_spread` above ``ORDER_SPREAD`` of a random order's):
        rows in a structured grid's order locate as fast (measured in docs/locate.md), and
        the ordering costs ~0.2-0.3 s of build per 1e6 cells."""
        from ._order_kernels import cell_keys, cell_order, point_bounds
        n = len(cells)
        if n < 2:
            return None
        pts = kernel_array(points, np.float64)
        cl = kernel_array(cells, np.int64)
        bounds = np.empty(6)
        point_bounds(pts, bounds)
        lo, ext = bounds[:3], np.maximum(bounds[3:] - bounds[:3], np.finfo(float).tiny)
        h = _bucket_side(ext, 1.0 / n)
        h = max(h, float(ext.max()) / (1 << 21), np.finfo(float).tiny)
        if not (np.isfinite(h) and np.isfinite(lo).all() and np.isfinite(ext).all()):
            return None
        if not forced:
            w = min(ORDER_WINDOW, n)
            if not _order_spread(pts, cl, lo, h, w) > ORDER_SPREAD * (n / w):
                return None
        bits = int(np.clip(np.ceil(np.log2(max(float(ext.max()) / h, 1.0))), 1, 21))
        keys = np.empty(n, dtype=np.int64)
        cell_keys(pts, cl, lo, 1.0 / h, bits, keys)
        perm = cell_order(keys, 3 * bits)
        del keys
        if (perm == np.arange(n)).all():
            return None
        return perm

    def _rows_of(self, c):
        """The rows of :attr:`rec` of public cell ids ``c`` (``c`` itself unless the cells
        are reordered)."""
        if self._perm is None:
            return c
        if self._rank is None:          # public id -> row, built on first use
            rank = np.empty(len(self._perm), dtype=self._perm.dtype)
            rank[self._perm] = np.arange(len(self._perm), dtype=rank.dtype)
            self._rank = rank
        return self._rank[c]

    def _public_rows(self):
        """The rows of :attr:`rec` in the public order: :attr:`rec` itself, or (reordered
        cells) a copy built on first use, 256 bytes a cell (the nearest-cell search)."""
        if self._perm is None:
            return self.rec
        if self._prows is None:
            self._prows = np.take(self.rec, self._rows_of(np.arange(self.n_cells)), axis=0)
        return self._prows

    def _records(self, sl, box, growth, t2=None):
        """Rows ``sl`` of :attr:`rec` (origin, eps, planes), ``box`` and ``growth`` filled
        (:func:`hexmap.query._kernels.cell_records`).  With ``t2`` (compiled ``D``): the
        Theorem 2 weights in the kernel, ``t2`` and ``rec[:, 28:31]`` filled, returns None.
        Otherwise returns ``status, d`` of those cells (``d`` by numpy when the mesh is below
        ``COMPILED_MIN_CELLS`` cells, as ``corner_determinants`` chooses for the whole
        mesh)."""
        cells = self._kcells[sl]
        m = len(cells)
        compiled_d = self._d_compiled()
        want_w = t2 is not None
        if self._numpy_build and not want_w:
            from . import _numpy_build
            status = _numpy_build.cell_records(self.points, cells, self.tol, self.rec[sl],
                                               box, growth)
            return status, corner_determinants(self.points[cells], compiled=compiled_d)
        from ._kernels import cell_records
        status = np.empty(m, dtype=np.int8)
        d = np.empty((m if compiled_d and not want_w else 0, 8))
        t = self.tol
        cell_records(kernel_array(self.points, np.float64), kernel_array(cells, np.int64), float(t.planarity), float(t.convexity),
                     float(t.degenerate), float(t.inside), float(t.birational),
                     compiled_d and not want_w, want_w, self.rec[sl], status,
                     t2 if want_w else np.empty(0, dtype=np.bool_), box, growth, d)
        if want_w:
            return None
        if not compiled_d:
            d = corner_determinants(self.points[cells], compiled=False)
        return status, d

    # -- what the kernels do not read: derived on first use ------------------------------
    @property
    def n_cells(self):
        return len(self.cells)

    @property
    def origin(self):
        """(n, 3) float: corner 0 of each cell, the frame of :attr:`planes` (a view of
        :attr:`rec`, or of its public-order copy where the cells are reordered)."""
        return self._public_rows()[:, 0:3]

    @property
    def eps(self):
        """(n,) float: the absolute inside tolerance ``tol.inside * size``, at least
        :data:`INSIDE_ULPS` ulps of the cell's coordinates (a view)."""
        return self._public_rows()[:, 3]

    @property
    def planes(self):
        """(n, 6, 4) float: the face planes in the frame of corner 0, the quadric faces of
        Theorem 3 cells and the faces of fallback cells by their bounding planes
        (:class:`hexmap.cell.maps.BirationalMaps`; a view of :attr:`rec`)."""
        return self._public_rows()[:, 4:28].reshape(-1, 6, 4)

    @property
    def abg(self):
        """(n, 3) float: the constants of each cell's closed form (a view)."""
        return self._public_rows()[:, 28:31]

    def _frame(self):
        """:attr:`origin` without the public copy of the rows: corner 0 of each cell, from
        :attr:`corners` (the same numbers; 24 bytes a cell) where the cells are
        reordered."""
        if self._perm is None:
            return self.rec[:, 0:3]
        if self._origin_public is None:
            self._origin_public = np.ascontiguousarray(self.corners[:, 0])
        return self._origin_public

    def _curved(self):
        """(n,) bool, public order: the cells whose face planes are not through their
        corners (trilinear fallback and Theorem 3), whose rows point into :attr:`qrec`."""
        return ~self.exact | (self.rec[self._rows_of(np.arange(self.n_cells)), 31] >= 0)

    @property
    def corners(self):
        """(n, 8, 3) float: ``points[cells]``, built on first use (192 bytes per cell: the
        nearest-cell search and the trilinear Newton read it)."""
        if self._corners is None:
            if self._numpy_build or not _ready("nearest"):
                self._corners = self.points[self.cells]
            else:                       # numpy's fancy indexing: ~0.7 s per 1e6 cells
                from ._near_kernels import gather_corners
                self._corners = np.empty((self.n_cells, 8, 3))
                gather_corners(kernel_array(self.points, np.float64),
                               kernel_array(self.cells, np.int64), self._corners)
        return self._corners

    @property
    def size(self):
        """(n,) float: each cell's longest main diagonal (recomputed on first use), the bits
        of ``cell_geometry(corners).size`` without the rest of the classification (which
        took ~2 us a cell: 0.1 s of a 43k-cell ``transfer``)."""
        if self._size is None:
            n = self.n_cells
            if not compiled_for(n):     # cell_geometry's choice: numpy's classification
                from hexmap.cell.geometry import cell_sizes
                self._size = cell_sizes(self.corners - self.corners[:, :1, :])
            elif not self._numpy_build and _ready("trilinear"):
                from ._near_kernels import cell_sizes_local
                self._size = np.empty(n)
                cell_sizes_local(kernel_array(self.corners, np.float64), self._size)
            else:                       # the size kernel not compiled: the classification's
                from hexmap.cell.geometry import cell_geometry
                self._size = cell_geometry(self.corners, tol=self.tol)[0].size
        return self._size

    @property
    def weights(self):
        """(n, 8) float: the birational weights of each cell (1 in fallback cells); computed
        again on first use (``D`` and the Theorem 2 weights), not kept by the build."""
        if self._weights is None:
            if self._weights_given is not None:
                w = self._weights_given.copy()
            else:
                d = corner_determinants(self.points[self.cells], compiled=self._d_compiled())
                w = weights_from_determinants(d, self.exact).weights
            if self._sub is not None:
                w[self._others] = self._sub.weights
            self._weights = w
        return self._weights

    @property
    def maps(self):
        """:class:`hexmap.cell.maps.BirationalMaps` of the whole mesh, built on first use
        (the same arrays the locator's rows come from)."""
        if self._maps is None:
            self._maps = BirationalMaps(self.corners, self._weights_given, tol=self.tol,
                                        fallback=not self.strict, cell_ids=self._cell_ids,
                                        _compiled=False if self.engine == "numpy"
                                        else self._compiled)
        return self._maps

    def memory(self):
        """dict: bytes held per array, beyond the mesh's own ``points`` and ``cells``
        (shared views counted once; the lazy arrays only once built).  Where the cells are
        reordered (:data:`ORDER_MIN_CELLS`): ``order``, 4 bytes a cell, and once used
        ``rank`` (4, its inverse), ``prows`` (256, the rows in the mesh's order: the
        nearest-cell search) and ``origin_public`` (24: ``coords="trilinear"``)."""
        out = {"rec": self.rec.base.nbytes if self.rec.base is not None else self.rec.nbytes,
               "qrec": self.qrec.nbytes, "exact": self.exact.nbytes}
        for name, arr in zip(("grid_origin", "bin_size", "lo", "dims", "hashed", "key_off",
                              "keys", "bin_off", "start", "entries"), self.index.kernel_args()):
            out["index." + name] = arr.nbytes
        if self._perm is not None:      # the cells' internal order (ORDER_MIN_CELLS)
            out["order"] = self._perm.nbytes
            for name in ("_rank", "_prows", "_origin_public"):
                if getattr(self, name) is not None:
                    out[name.strip("_")] = getattr(self, name).nbytes
        if self._sub is not None:
            out["others"] = self._others.nbytes
            out["sub_maps"] = sum(v.nbytes for v in vars(self._sub).values()
                                  if isinstance(v, np.ndarray))
        for name in ("_corners", "_weights", "_size", "_rec_t"):
            if getattr(self, name) is not None:
                out[name[1:]] = getattr(self, name).nbytes
        if self._maps is not None:
            out["maps"] = sum(v.nbytes for v in vars(self._maps).values()
                              if isinstance(v, np.ndarray))
        if self._near is not None:
            out["near_index"] = self._near.nbytes
        if self._work is not None:
            out["workspace"] = sum(a.nbytes for a in self._work)
        return out

    def stats(self):
        """dict: index layout and memory per cell (``index_bytes_per_cell``: the bin index;
        ``total_bytes_per_cell``: every array the locator keeps beyond the mesh's points and
        cells, :meth:`memory`)."""
        st = self.index.stats(self.n_cells)
        st["total_bytes_per_cell"] = sum(self.memory().values()) / self.n_cells
        return st

    # -- the two kernels: found cells (exact) and nearest cells --------------------------
    def _sorted_inside(self, pts):
        """Locate one chunk in the kernel's point order (numba engine).

        Returns ``order (k,)``, the points in that order ``(k, 3)``, and their cell ids and
        birational ``stu``: row ``q`` is input point ``order[q]`` (``order`` None: input
        order, for up to SERIAL_POINTS points, located serially).  The points are grouped
        by bucket of a coarse grid (~BUCKET_POINTS points per bucket) so that neighbours
        reuse cached bins and cells (2-3x faster on random points than the input order).
        ``self.last_tests`` keeps the number of cells tested per point (diagnostics).
        """
        from ._kernels import gather_rows, spatial_order
        k = len(pts)
        if k <= SERIAL_POINTS:              # too few to group or to share between threads
            sorted_pts = np.ascontiguousarray(pts, dtype=np.float64)
            _, cell_s, stu_s, tested_s = self._workspace(k)
            self._locate_kernel(True)(sorted_pts, *self.index.kernel_args(), self.rec,
                                      self.qrec, self.deep, *self._kernel_ids(), cell_s, stu_s,
                                      tested_s)
            self.last_tests = tested_s
            return None, sorted_pts, cell_s, stu_s
        lo, hi = self.bbox
        ext = np.maximum(hi - lo, np.finfo(float).tiny)
        h = _bucket_side(ext, BUCKET_POINTS / max(k, 1))
        h = max(h, float(ext.max()) / 1024, np.finfo(float).tiny)
        dims = np.clip(np.ceil(ext / h).astype(np.int64), 1, 1024)
        order = spatial_order(pts, lo, 1.0 / h, dims, _threads())
        sorted_pts, cell_s, stu_s, tested_s = self._workspace(k)
        gather_rows(pts, order, sorted_pts)
        self._locate_kernel(False)(sorted_pts, *self.index.kernel_args(), self.rec, self.qrec,
                                   self.deep, *self._kernel_ids(), cell_s, stu_s, tested_s)
        self.last_tests = tested_s
        return order, sorted_pts, cell_s, stu_s

    def _locate_kernel(self, serial):
        """The locate kernel for the rows' order: :func:`~hexmap.query._kernels.locate_points`
        (or its serial twin) on rows in the mesh's order, ``locate_points_public`` on rows
        in an internal order (it takes :meth:`_kernel_ids`' public ids)."""
        from . import _kernels
        name = "locate_points" + ("" if self._perm is None else "_public")
        return getattr(_kernels, name + ("_serial" if serial else ""))

    def _kernel_ids(self):
        """The extra argument of :meth:`_locate_kernel`'s kernel: none, or the public ids."""
        return () if self._perm is None else (self._perm,)

    def _workspace(self, k):
        """Per-locator temporaries for ``k`` points (sorted points, cell ids, stu, test
        counts), reused across chunks and calls: fresh 100 MB allocations per call cost
        more in page faults than the kernel itself.  Views; valid until the next call."""
        w = self._work
        if w is None or len(w[1]) < k:
            w = self._work = (np.empty((k, 3)), np.empty(k, dtype=np.int64),
                              np.empty((k, 3)), np.empty(k, dtype=np.int64))
        return w[0][:k], w[1][:k], w[2][:k], w[3][:k]

    def _numpy_for(self, k):
        """Whether ``k`` points are located (inside and nearest) in numpy, not by kernels:
        the numpy engine, or ``"auto"`` on a mesh indexed in numpy, either while this
        process has not loaded the kernels (once it has, they are faster at any size) or,
        first use, while the kernels that would locate them are not compiled (until
        :data:`COLD_SECONDS` of numpy time)."""
        if self.engine != "auto":
            return self.engine == "numpy"
        if not self._numpy_build:
            return False
        if k <= SMALL_POINTS and _numpy_spent[0] < SMALL_SECONDS and not _kernels_loaded():
            return True
        return _numpy_spent[0] < COLD_SECONDS and not _ready(*_point_kernels(k))

    def _inside(self, pts, cell, stu):
        """Locate ``pts`` exactly; write ``cell (k,)`` and ``stu (k, 3)`` in input order.
        Returns whether that took the numpy path (:meth:`_numpy_for`)."""
        if self._numpy_for(len(pts)):
            t = time.perf_counter()
            for a in range(0, len(pts), NUMPY_POINTS_BLOCK):
                sl = slice(a, a + NUMPY_POINTS_BLOCK)
                cell[sl], stu[sl] = self._inside_numpy(pts[sl])
            _numpy_spent[0] += time.perf_counter() - t
            return True
        from ._kernels import scatter_results
        order, _, cell_s, stu_s = self._sorted_inside(pts)
        if order is None:
            cell[:], stu[:] = cell_s, stu_s
        else:
            scatter_results(order, cell_s, stu_s, cell, stu)
        return False

    def _inside_numpy(self, pts):
        """Same result as the numba kernel, with numpy temporaries (k, candidates)."""
        ix = self.index
        k = len(pts)
        best = np.full(k, np.iinfo(np.int64).max)
        finite = np.isfinite(pts).all(axis=1)
        safe = np.where(finite[:, None], pts, ix.grid_origin)
        for L in range(len(ix.bin_size)):
            # bounds in floats first: a far point's bin does not fit an int64
            bf = np.floor((safe - ix.grid_origin) / ix.bin_size[L]) - ix.lo[L]
            ok = finite & (bf >= 0).all(axis=1) & (bf < ix.dims[L]).all(axis=1)
            b = np.where(ok[:, None], bf, 0).astype(np.int64)
            key = b[:, 0] + ix.dims[L, 0] * (b[:, 1] + ix.dims[L, 1] * b[:, 2])
            if ix.hashed[L]:
                kk = ix.keys[ix.key_off[L]:ix.key_off[L + 1]]
                pos = np.minimum(np.searchsorted(kk, key), len(kk) - 1)
                ok &= kk[pos] == key
                key = pos
            p = np.flatnonzero(ok)
            g = ix.bin_off[L] + key[p]
            lo, hi = ix.start[g], ix.start[g + 1]
            cnt = hi - lo
            pp = np.repeat(p, cnt)
            e = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(lo, cnt)
            row = ix.cells_of(e)
            c = row if self._perm is None else self._perm[row]      # public ids
            S = self._face_distances(pts[pp], c)
            hit = (S >= -self.rec[row, 3, None]).all(axis=1)
            np.minimum.at(best, pp[hit], c[hit])
        cell = np.where(best == np.iinfo(np.int64).max, -1, best)
        stu = np.full((k, 3), np.nan)
        f = cell >= 0
        stu[f] = self._closed_form(pts[f], cell[f])
        return cell, stu

    def _face_distances(self, pts, c):
        """``(m, 6)``: the face distances of ``pts (m, 3)`` in cells ``c (m,)``, as the kernel
        tests them (:meth:`BirationalMaps.face_values`; the numpy engine asks the whole
        mesh's maps, ``"auto"`` the rows of :attr:`rec` and the maps of the other cells)."""
        if self.engine == "numpy":
            return self.maps.face_values(pts, c)[1]
        dist, qrow, _ = self._plane_values_of(pts, self._rows_of(c))
        special = np.flatnonzero(qrow >= 0)
        if special.size:
            fallback = self._fallback_rows(qrow, special)
            if fallback.size:       # the kernel's test: planes, then its Newton, in bits
                rec, conv, stu = self._fallback_newton(pts[fallback], c[fallback])
                tol = (rec[:, 3] * self.qrec[rec[:, 31].astype(np.int64), 26])[:, None]
                with np.errstate(invalid="ignore"):
                    ok = ((dist[fallback] >= -rec[:, 3:4]).all(axis=1) & conv
                          & ((stu >= -tol) & (stu <= 1.0 + tol)).all(axis=1))
                dist[fallback] = np.where(ok, 0.0, -np.inf)[:, None]
            special = np.setdiff1d(special, fallback, assume_unique=True)
        if special.size:
            rows = np.searchsorted(self._others, c[special])
            dist[special] = self._sub.face_values(pts[special], rows)[1]
        return dist

    def _fallback_newton(self, pts, c):
        """``(rec rows, converged, stu)`` of ``pts`` in the trilinear-fallback cells ``c``:
        the kernel's Newton, in numpy (:func:`_numpy_points.trilinear_cell_stu`)."""
        from ._numpy_points import trilinear_cell_stu
        rec = self.rec[self._rows_of(c)]
        return (rec,) + trilinear_cell_stu(rec, self.qrec, pts)

    def _fallback_rows(self, qrow, special):
        """The entries of ``special`` (indices into ``qrow``, the rows' :attr:`qrec`
        pointers) that are trilinear-fallback cells (the others: Theorem 3)."""
        from hexmap.cell.maps import TRILINEAR_ROW
        return special[self.qrec[qrow[special].astype(np.int64), 27] == TRILINEAR_ROW]

    def _closed_form(self, pts, c):
        """``stu`` of ``pts (m, 3)`` in cells ``c (m,)``: each cell's theorem's closed form
        (:meth:`BirationalMaps.inverse`, the same numpy formulas on the rows of :attr:`rec`,
        so the whole mesh's maps are not built for it)."""
        if self.engine == "numpy":
            # (not where the maps happen to be built: their sums are in another order, so
            # stu changed in the last bits once something had asked for loc.maps)
            return self.maps.inverse(pts, c)
        pts = np.asarray(pts, dtype=np.float64)
        c = np.asarray(c, dtype=np.int64)
        if len(c) <= _ROWS_BLOCK:
            return self._closed_form_rows(pts, c)
        out = np.empty((len(c), 3))
        for a in range(0, len(c), _ROWS_BLOCK):      # the gathered rows: 256 B a point
            out[a:a + _ROWS_BLOCK] = self._closed_form_rows(pts[a:a + _ROWS_BLOCK],
                                                            c[a:a + _ROWS_BLOCK])
        return out

    def _closed_form_rows(self, pts, c):
        raw, qrow, abg = self._plane_values_of(pts, self._rows_of(c))
        special = np.flatnonzero(qrow >= 0)
        fallback = self._fallback_rows(qrow, special) if special.size else special
        if fallback.size:           # the kernel's Newton, and its closed form of s, 1 - s
            stu = self._fallback_newton(pts[fallback], c[fallback])[2]
            raw[fallback, 0::2], raw[fallback, 1::2] = stu, 1.0 - stu
            special = np.setdiff1d(special, fallback, assume_unique=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = raw[:, 0::2] / (raw[:, 0::2] - abg * raw[:, 1::2])
        if special.size:
            rows = np.searchsorted(self._others, c[special])
            out[special] = self._sub.inverse(pts[special], rows)
        return out

    def _plane_values_of(self, pts, rows):
        """The face-plane values ``(m, 6)`` of ``pts (m, 3)`` in the cells of ``rows (m,)``
        of :attr:`rec` (internal rows, :meth:`_rows_of`), each ``a0 + a1 x + a2 y + a3 z``
        in the frame of corner 0, summed in the kernel's order (``_kernels._plane_test``),
        so a Theorem 2 cell's ``stu`` comes out with the kernel's bits; with each row's
        :attr:`qrec` pointer ``(m,)`` (-1: Theorem 2) and ``alpha, beta, gamma`` ``(m, 3)``.
        A mesh indexed in numpy (at most ``COLD_CELLS`` cells) reads :attr:`rec` by column
        from a (32, n) copy kept once built (:meth:`memory`): 1-D gathers and whole-column
        sums, 3-4x faster than (m, 6) strided views of gathered rows.  A larger one gathers
        rows (here only for the closed form of located or nearest points), with no copy."""
        if not self._numpy_build:
            rec = np.take(self.rec, rows, axis=0)
            return _plane_values(rec, pts), rec[:, 31], rec[:, 28:31]
        if self._rec_t is None:
            self._rec_t = np.ascontiguousarray(self.rec.T)
        col = self._rec_t
        x = [pts[:, i] - col[i][rows] for i in range(3)]
        out = np.empty((6, len(rows)))
        for f in range(6):
            a = 4 + 4 * f
            out[f] = col[a][rows] + col[a + 1][rows] * x[0] + col[a + 2][rows] * x[1] \
                + col[a + 3][rows] * x[2]
        return out.T, col[31][rows], col[28:31][:, rows].T

    def _exact_of(self, cid):
        """:attr:`exact` of each cell id, False for -1 (a gather with no index arrays: the
        boolean-mask form took ~25 ms per 1e6 points)."""
        if not len(self.exact):
            return np.zeros(len(cid), dtype=bool)
        return np.take(self.exact, cid, mode="clip") & (cid >= 0)

    def _nearest(self, pts):
        """The cell nearest to each point (exact Euclidean distance), for points in none.

        The distance to a cell is the distance to the convex polytope bounded by its six
        face planes (:func:`polytope_distances`); ties go to the lowest cell id.  Returns cell
        ids, the birational coordinates of the nearest point of that cell, and the distance.
        The numba engine searches a box tree of the cells (:class:`NearTree`), measuring
        only the cells that a box or face-plane bound does not put beyond the best distance
        so far (:func:`hexmap.query._kernels.nearest_tree`); points are sorted in space and
        handled in blocks of one chunk, so memory is bounded by the chunk.  The numpy
        engine is the reference, :meth:`_nearest_numpy`.
        """
        if self.engine == "numpy":
            return self._nearest_numpy(pts)
        pairs = len(pts) * self.n_cells
        if self._numpy_for(len(pts)) and (pairs <= NEAREST_NUMPY_PAIRS or (
                pairs <= COLD_NEAREST_PAIRS and not _ready("nearest"))):
            return self._nearest_pairs(pts)
        from numba import get_num_threads

        from hexmap.cell import reference as ref

        from ._kernels import nearest_tree, spatial_order
        pts = np.ascontiguousarray(pts, dtype=np.float64)
        m = len(pts)
        tree = self._near_tree(m)
        lo = pts.min(axis=0) if m else np.zeros(3)
        with np.errstate(over="ignore"):                    # points near +-1e308
            ext = np.minimum(pts.max(axis=0) - lo, np.finfo(float).max) if m else np.zeros(3)
        # buckets of about a cell, or larger so that there are at most ~m / 8 of them
        h = max(tree.cell_extent, _bucket_side(ext, 8 / max(m, 1)))
        with np.errstate(over="ignore"):
            dims = np.ceil(np.minimum(ext / h, 1024.0)).astype(np.int64)
        dims = np.clip(dims + 1, 1, 1024)
        order = spatial_order(pts, lo, 1.0 / h, dims, _threads())   # neighbours in turn
        best, dist, foot = np.empty(m, dtype=np.int64), np.empty(m), np.empty((m, 3))
        nearest_tree(pts[order], tree.node_box, tree.leaf_size, tree.cells, tree.cell_box,
                     tree.slack, tree.cell_extent, self.corners, self.origin, self.planes, self.eps,
                     np.ascontiguousarray(ref.EDGES), get_num_threads(), best, dist, foot)
        out_c, out_d, out_f = np.empty_like(best), np.empty_like(dist), np.empty_like(foot)
        out_c[order], out_d[order], out_f[order] = best, dist, foot
        stu = np.clip(np.nan_to_num(self._closed_form(out_f, out_c), nan=0.5), 0.0, 1.0)
        return out_c, stu, out_d

    def _nearest_pairs(self, pts):
        """:meth:`_nearest` of a small job in numpy: every (point, cell) pair bounded, the
        pairs within the bound measured with the kernel's distance bits
        (:func:`hexmap.query._numpy_points.nearest_cells`), so the same cells, distances
        and ``stu`` as the box-tree search."""
        from hexmap.cell import reference as ref

        from ._numpy_points import corner_boxes, nearest_cells
        t = time.perf_counter()
        pts = np.ascontiguousarray(pts, dtype=np.float64)
        # NearTree's cell boxes: the face planes of fallback and Theorem 3 cells reach
        # beyond their corners
        lo, hi, grow = corner_boxes(self.corners, self.planes, self.eps)
        curved = self._curved()
        if curved.any():
            plo, phi = _plane_polytope_boxes(self.planes[curved], self.eps[curved])
            lo[curved] = np.minimum(lo[curved], plo + self.origin[curved])
            hi[curved] = np.maximum(hi[curved], phi + self.origin[curved])
        cell, dist, foot = nearest_cells(pts, self.corners, self.origin, self.planes, self.eps,
                                         np.asarray(ref.EDGES), lo - grow[:, None],
                                         hi + grow[:, None])
        stu = np.clip(np.nan_to_num(self._closed_form(foot, cell), nan=0.5), 0.0, 1.0)
        _numpy_spent[0] += time.perf_counter() - t
        return cell, stu, dist

    def _near_tree(self, points=None):
        """The box tree of the nearest-cell search (:class:`NearTree`), built on first use.

        Its cells are those that can be nearest to a point in none (:meth:`_near_candidates`)
        on meshes of ``NEAR_SUBSET_CELLS`` cells or more, and on smaller ones once
        ``NEAR_SUBSET_POINTS`` points per cell are searched over the Locator's life
        (``points``: how many this call searches; None: at once), so that a few points do
        not pay for the candidates' sort; every cell before that (the same answers)."""
        if points is not None:
            self._near_seen += points
        subset = points is None or self.n_cells >= NEAR_SUBSET_CELLS or \
            self._near_seen >= NEAR_SUBSET_POINTS * self.n_cells
        if self._near is None or (subset and self._near_whole):
            ids = self._near_candidates() if subset else None
            # the face planes of fallback and Theorem 3 cells reach beyond their corners
            curved = self._curved()
            if ids is None:
                self._near = NearTree(self.corners, self.origin, self.planes, self.eps,
                                      curved=curved)
            else:
                # gathered rows viewed as the Locator's own (one compiled signature)
                rows = self._public_rows()[ids]
                self._near = NearTree(self.corners[ids], rows[:, 0:3],
                                      rows[:, 4:28].reshape(-1, 6, 4), rows[:, 3],
                                      curved=curved[ids], ids=ids, n_cells=self.n_cells)
            self._near_whole = not subset
        return self._near

    def _near_candidates(self):
        """The ids of the cells that can be nearest to a point inside none (ascending), or
        None where that is every cell.

        A point ``p`` in no cell is nearest to a point ``q`` of the boundary of the union of
        the cells (the segment from ``p`` to a nearer point would enter a cell first), and
        that boundary lies in the *exposed* faces
        (:func:`hexmap.mesh.topology.exposed_faces`: a face another cell covers from the
        other side, with the same 4 point ids, hides what is behind it).  A cell ``C``
        holding ``q`` has a vertex on an exposed face: take the smallest face, edge or
        vertex ``s`` of ``C`` that holds ``q``, and go round ``s`` from cell to cell through
        the faces that hold ``s``.  If each is covered, the cells close up around ``s``
        (none is inverted: the Locator refuses those) and ``q`` is inside the union; so one
        is exposed, and it holds the points of ``s``, which are vertices of ``C``.  So the
        candidates are the cells with a vertex on an exposed face, and every
        trilinear-fallback and Theorem 3 cell (its distance is that of the polytope of its
        face planes, which reaches beyond the cell): on a structured ``k^3`` grid
        ``1 - (1 - 2/k)^3`` of the cells.  Faces are matched by point ids, so faces through
        duplicate points are exposed (more cells kept), and a mesh given by corners, or with
        8 points per cell or more, keeps every cell.  The nearest distances are those of a
        search over every cell; so are the cells, but where several lie at one distance
        within round-off (points ~1e13 mesh sizes away and beyond) the one returned depends
        on the tree.  ~0.9 s per 1e6 cells (a sort of the faces), not paid where no face
        could be matched.
        """
        n = self.n_cells
        if len(self.points) >= 8 * n:          # no point shared: no face can be covered
            return None
        from hexmap.mesh.topology import exposed_faces
        rows = exposed_faces(self.cells)
        on = np.zeros(len(self.points), dtype=bool)
        on[self.cells[rows[:, None] // 6, ref.FACES[rows % 6]].ravel()] = True
        cand = on[self.cells].any(axis=1)
        cand |= self._curved()
        ids = np.flatnonzero(cand)
        if len(ids) == 0 or len(ids) == n:      # none (ids wrapped around) or every cell
            return None
        return ids

    def _nearest_numpy(self, pts, k_near=8):
        """:meth:`_nearest` with a k-d tree of centroids and numpy distances.

        Candidates: the ``k_near`` cells with the closest centroids give a first distance
        ``d``; every cell whose centroid is within ``d + R`` (``R`` the largest
        centroid-to-corner radius) could be nearer, and all of them are measured.  The
        distance to a cell is the distance to the convex polytope bounded by its six face
        planes (:func:`polytope_distances`); ties go to the lowest cell id.  Returns cell ids,
        the birational coordinates of the nearest point of that cell, and the distance.
        """
        if self._tree is None:
            from scipy.spatial import cKDTree
            centroids = self.corners.mean(axis=1)
            self._tree = cKDTree(centroids)
            self._radius = float(np.sqrt(((self.corners - centroids[:, None, :]) ** 2)
                                         .sum(axis=2)).max())
        m = len(pts)
        k_near = min(k_near, self.n_cells)
        _, cand = self._tree.query(pts, k=k_near)
        cand = np.asarray(cand).reshape(m, k_near)
        cand = np.where(cand < self.n_cells, cand, 0)    # none found (overflow): cell 0
        with np.errstate(over="ignore", invalid="ignore"):   # 1e300: inf, handled below
            d0, _ = self._polytope(np.repeat(pts, k_near, axis=0), cand.ravel())
        d0 = d0.reshape(m, k_near).min(axis=1)
        best = cand[:, 0].astype(np.int64)
        dist = np.full(m, np.inf)
        foot = pts.copy()
        finite = np.isfinite(d0)
        # A point so far away that distances overflow: every cell is as far; keep the one
        # with the nearest centroid.
        if (~finite).any():
            with np.errstate(over="ignore", invalid="ignore"):
                _, f = self._polytope(pts[~finite], best[~finite])
            foot[~finite] = f
        # relative slack too: ~1e16 mesh sizes away d0 + R rounds to d0, and the centroid
        # that gave d0 could fall outside its own ball (an empty ball: IndexError)
        bound = np.where(finite, (d0 + self._radius) * (1 + 1e-12), 0.0)
        rows_all = np.flatnonzero(finite)
        counts = self._tree.query_ball_point(pts[rows_all], bound[rows_all], return_length=True)
        # Blocks of points whose candidate pairs stay under NEAREST_PAIRS: memory is bounded
        # whatever the points (a far point's ball holds every cell).
        start = 0
        while start < len(rows_all):
            stop = start + max(1, int(np.searchsorted(np.cumsum(counts[start:]),
                                                      NEAREST_PAIRS, side="right")))
            rows = rows_all[start:stop]
            balls = self._tree.query_ball_point(pts[rows], bound[rows])
            if stop - start == 1 and counts[start] > NEAREST_PAIRS:    # one far point
                i, ball = rows[0], np.sort(np.asarray(balls[0], dtype=np.int64))
                for a in range(0, len(ball), NEAREST_PAIRS):
                    c = ball[a:a + NEAREST_PAIRS]
                    dd, ff = self._polytope(np.repeat(pts[i:i + 1], len(c), axis=0), c)
                    j = int(np.argmin(dd))          # first minimum: the lowest cell id
                    if dd[j] < dist[i]:
                        dist[i], best[i], foot[i] = dd[j], c[j], ff[j]
            else:
                n_ball = counts[start:stop]
                r = np.repeat(rows, n_ball)
                c = np.concatenate([np.asarray(b, dtype=np.int64) for b in balls])
                dd, ff = self._polytope(pts[r], c)
                # per point: smallest distance, then lowest cell id
                order = np.lexsort((c, dd, r))
                first = order[np.r_[True, r[order][1:] != r[order][:-1]]]
                dist[r[first]], best[r[first]], foot[r[first]] = dd[first], c[first], ff[first]
            start = stop
        stu = np.clip(np.nan_to_num(self._closed_form(foot, best), nan=0.5), 0.0, 1.0)
        return best, stu, dist

    def _polytope(self, pts, c):
        """Distances ``(m,)`` and nearest points ``(m, 3)`` of ``pts`` to cells ``c``, within
        each cell's :attr:`eps` (its round-off floor included, as the compiled search)."""
        origin = self.origin[c]
        dist, foot = polytope_distances(pts - origin, self.corners[c] - origin[:, None],
                                        self.maps.planes[c], self.eps[c])
        return dist, foot + origin

    # -- public --------------------------------------------------------------------------
    def locate(self, points, coords="birational", outside="none", chunk_size=CHUNK_SIZE,
               progress=None, max_iter=NEWTON_MAX_ITER):
        """Find the cell containing each point and its reference coordinates.

        Parameters
        ----------
        points : (k, 3) float
        coords : {"birational", "trilinear"}
            ``"birational"``: the closed-form inverse of the cell's rational map.
            ``"trilinear"``: the ordinary trilinear coordinates (VTK cells, Q1 elements),
            by Newton from the birational solution in the found cell.
        outside : {"none", "nearest", "error"}
            Points inside no cell: ``-1`` and NaN; or the nearest cell with clamped
            coordinates (``inside`` False, ``distance`` set); or an
            :class:`InvalidArgumentError` naming the first such point.  Points with NaN or
            infinite coordinates are never located (``-1``, ``finite`` False), and raise
            with ``"error"``.
        chunk_size : int
            Points per chunk (bounds temporary memory).
        progress : callable, optional
            Called as ``progress(points_done)`` after each chunk.
        max_iter : int
            Newton iteration limit for ``"trilinear"``.

        Returns
        -------
        LocateResult
            Unpacks as ``cell_ids (k,) int64, stu (k, 3) float``.

        Examples
        --------
        >>> import hexmap
        >>> from hexmap.meshing.samples import box_grid
        >>> loc = hexmap.Locator(box_grid((2, 2, 2)))
        >>> cell_ids, stu = loc.locate([[0.25, 0.25, 0.75], [2.0, 0.5, 0.5]])
        >>> cell_ids.tolist(), stu[0].round(12).tolist()
        ([4, -1], [0.5, 0.5, 0.5])
        >>> res = loc.locate([[2.0, 0.5, 0.5]], outside="nearest")
        >>> int(res.cell_ids[0]), bool(res.inside[0]), float(res.distance[0])
        (1, False, 1.0)
        """
        with self._lock:                # the workspace is shared: one call at a time
            return self._locate(points, coords, outside, chunk_size, progress, max_iter)

    def iter_chunks(self, points, coords="birational", outside="none", chunk_size=CHUNK_SIZE,
                    max_iter=NEWTON_MAX_ITER):
        """Locate ``points`` chunk by chunk, for consumers that can use any row order.

        Yields one :class:`LocatedChunk` per chunk of ``chunk_size`` points.  With
        ``outside="none"`` and the kernels its rows come in the locator's spatial order
        (row ``q`` is point ``chunk.start + chunk.order[q]``), which is what makes gathering
        per-cell data afterwards fast; otherwise ``order`` is None and rows are in input
        order.  The arguments mean what they mean in :meth:`locate`.  The locator is locked
        while the iteration runs (its workspace is shared), so finish or close the iterator
        before another call.
        """
        coords, outside, chunk_size = _check_options(coords, outside, chunk_size, max_iter)
        pts_all = check_points(points)
        grouped = outside == "none"
        with self._lock:
            for a in range(0, len(pts_all), chunk_size):
                sl = slice(a, min(a + chunk_size, len(pts_all)))
                if grouped and not self._numpy_for(sl.stop - sl.start):
                    order, spts, cid, stu = self._sorted_inside(pts_all[sl])
                    inside = cid >= 0
                    converged = inside
                    if coords == "trilinear":
                        stu, _, converged = self._trilinear(spts, cid, stu, max_iter)
                    yield LocatedChunk(sl, order, cid, stu, inside, converged)
                else:
                    res = self._locate(pts_all[sl], coords, outside, chunk_size, None, max_iter)
                    yield LocatedChunk(sl, None, res.cell_ids, res.stu, res.inside,
                                       res.converged)

    def _locate(self, points, coords, outside, chunk_size, progress, max_iter):
        coords, outside, chunk_size = _check_options(coords, outside, chunk_size, max_iter)
        pts_all = check_points(points)
        k = len(pts_all)
        cell_ids = np.empty(k, dtype=np.int64)
        stu = np.empty((k, 3))
        distance = np.empty(k)
        iterations = np.zeros(k, dtype=np.int64)
        converged = np.empty(k, dtype=bool)
        inside = np.empty(k, dtype=bool)
        finite = np.ones(k, dtype=bool)
        exact = np.empty(k, dtype=bool)     # self.exact of each point's cell, False for -1
        for a in range(0, k, chunk_size):
            sl = slice(a, min(a + chunk_size, k))
            pts, cid, s = pts_all[sl], cell_ids[sl], stu[sl]
            numpy_path = self._inside(pts, cid, s)
            ins = inside[sl]
            if numpy_path or len(pts) <= SERIAL_POINTS:     # no parallel region for a few
                np.greater_equal(cid, 0, out=ins)
                n_in = int(ins.sum())
                miss = np.flatnonzero(~ins)
                finite[a + miss] = np.isfinite(pts[miss]).all(axis=1)
                distance[sl] = 0.0
                distance[a + miss] = np.nan
                converged[sl] = ins
                exact[sl] = self._exact_of(cid)
            else:                   # the same flags in one compiled pass
                from ._pass_kernels import chunk_flags
                n_in = chunk_flags(pts, cid, self.exact if len(self.exact) else np.zeros(1, bool),
                                   ins, finite[sl], distance[sl], converged[sl], exact[sl])
            if outside == "error" and n_in < len(pts):
                first = a + int(np.flatnonzero(~ins)[0])
                why = ("has a NaN or infinite coordinate" if not finite[first]
                       else "is inside no cell (beyond the tolerance)")
                raise InvalidArgumentError(
                    f"point {first} {pts_all[first].tolist()} {why}; use outside='nearest' or "
                    "'none' to accept such points.")
            target = pts
            if outside == "nearest" and n_in < len(pts):
                miss = np.flatnonzero(~ins & finite[sl])
                if miss.size:
                    cid[miss], s[miss], distance[a + miss] = self._nearest(pts[miss])
                    exact[a + miss] = self._exact_of(cid[miss])
                    if coords == "trilinear":
                        target = pts.copy()
                        c = cid[miss]
                        target[miss] = forward(self.corners[c], self.weights[c], s[miss])
            if coords == "trilinear":
                s[:], iterations[sl], converged[sl] = self._trilinear(target, cid, s, max_iter)
                if outside == "nearest":
                    nz = ~ins & (cid >= 0)
                    s[nz] = np.clip(s[nz], 0.0, 1.0)
            elif outside == "nearest":
                converged[sl] = cid >= 0
            if progress is not None:
                progress(sl.stop)
        return LocateResult(cell_ids=cell_ids, stu=stu, inside=inside, distance=distance,
                            iterations=iterations, converged=converged, finite=finite,
                            exact=exact, coords=coords)

    def _trilinear(self, pts, cid, stu0, max_iter):
        k = len(pts)
        if self._numpy_for(k):              # a small job: numpy, the kernel's bits
            from ._numpy_points import trilinear_newton
        else:
            from ._kernels import trilinear_newton
        out = np.empty((k, 3))
        it = np.empty(k, dtype=np.int64)
        conv = np.empty(k, dtype=np.bool_)
        trilinear_newton(np.ascontiguousarray(pts), cid, np.ascontiguousarray(stu0),
                         self.corners, self._frame(), self.size, int(max_iter),
                         NEWTON_STEP_TOL, out, it, conv)
        return out, it, conv


def _threads():
    """numba's thread count now (the compiled engine only: numba is loaded)."""
    from hexmap._numba import numba
    return numba.get_num_threads()


def _bucket_side(ext, volume_share):
    """``cbrt(prod(ext) * volume_share)``: the side of a cube holding ``volume_share`` of
    the box of extents ``ext (3,)``, by factors so that extents near the float limit do not
    overflow."""
    return float(np.cbrt(ext[0]) * np.cbrt(ext[1]) * np.cbrt(ext[2]) * np.cbrt(volume_share))


def _plane_values(rec, pts):
    """``(m, 6)``: the six face-plane values of ``pts (m, 3)`` in the cells of the rows
    ``rec (m, 32)``, in the kernel's order (:meth:`Locator._plane_values_of`)."""
    x = pts - rec[:, 0:3]
    return (rec[:, 4:28:4] + rec[:, 5:28:4] * x[:, 0:1] + rec[:, 6:28:4] * x[:, 1:2]
            + rec[:, 7:28:4] * x[:, 2:3])


#: Points per block of :meth:`Locator._closed_form` (its temporaries: ~570 B a point).
_ROWS_BLOCK = 1 << 16


def locate(mesh, points, weights=None, coords="birational", outside="none", tol=TOL,
           strict=False):
    """One-shot :meth:`Locator.locate`: ``cell_ids, stu = hexmap.locate(mesh, points)``."""
    return Locator(mesh, weights=weights, tol=tol, strict=strict).locate(
        points, coords=coords, outside=outside)

"""Groups of points within a distance of each other (transitively), in memory linear in
the number of points.

A k-d tree's pair query lists every pair within the distance, so a group of ``g`` points
that are not bit-identical but within the distance of each other (round-off) costs ``g^2 / 2``
pairs: 10,000 of them took 2.8 GB and 16 s (``bench/bench_memory.py``).  Here:

1. only the points with another point within the distance are kept (every other point is
   alone; memory O(n)): the points sorted by their projection on one direction, each
   compared with the next ones while their projections stay within the distance (a k-d
   tree's nearest-neighbour query of every point where many project that close);
2. those are binned on a grid of cells of side ``distance / 2``: two points of one cell are
   closer than ``0.87 distance``, so a cell is one group without looking at its pairs;
3. neighbouring cells (up to 3 apart per axis, round-off included) are joined (union-find)
   when one pair of their points is within the distance, each pair of cells tested once and
   the test stopped at the first such pair; cells already joined are not tested.

Time is ``n log n`` for coincident groups; a pair of cells holding ``a`` and ``b`` points
that are not joined costs ``a * b`` distance tests (two dense clumps between 1 and 2.6
distances apart), memory stays linear.
"""

import numpy as np

#: Cells per axis beyond which keys would lose integer precision (then the k-d tree's
#: pair query is used: only a distance below the coordinates' own round-off gets there).
_MAX_KEY = float(2 ** 52)
#: Cells searched on each side per axis: 2 (distance = 2 cells) plus 1 for round-off.
_REACH = 3
#: Lags of the projection prefilter (:func:`_with_neighbour`) before the k-d tree instead.
_MAX_LAGS = 16


def equal_rows(points):
    """``(unique (u, 3), labels (m,) int64)`` of ``points (m, 3)``: the rows with equal
    coordinates (``==``: ``-0.0`` equals ``0.0``, a NaN row equals none) share a label,
    ``unique[labels]`` gives each row back; the groups of ``np.unique(points, axis=0,
    return_inverse=True)``, by one ``lexsort`` of the columns (numpy's sort of structured
    rows took 2.1 s per 1e6 points here, this ~0.3 s)."""
    points = np.asarray(points, dtype=np.float64)
    m = len(points)
    if m == 0:
        return points.reshape(0, 3), np.zeros(0, dtype=np.int64)
    order = np.lexsort((points[:, 2], points[:, 1], points[:, 0]))
    s = points[order]
    new = np.empty(m, dtype=bool)
    new[0] = True
    new[1:] = (s[1:, 0] != s[:-1, 0]) | (s[1:, 1] != s[:-1, 1]) | (s[1:, 2] != s[:-1, 2])
    labels = np.empty(m, dtype=np.int64)
    labels[order] = np.cumsum(new) - 1
    return s[new], labels


def close_groups(points, distance):
    """``(m,) int64`` group label of each row of ``points (m, 3)`` (distinct rows): rows
    within ``distance`` (``<=``, Euclidean) of each other, transitively, share a label."""
    points = np.asarray(points, dtype=np.float64)
    m = len(points)
    labels = np.arange(m, dtype=np.int64)
    if m < 2 or not distance > 0:
        return labels
    # 1.7e308: squares would overflow.  A power of two, so that dividing by it is exact and
    # a distance equal to ``distance`` stays equal (a unit grid at distance 1 is one group);
    # 2^(e-1) <= top < 2^e, so the scaled points are below 2 and the scale stays finite.
    top = float(np.abs(points).max())
    scale = float(np.ldexp(1.0, np.frexp(top)[1] - 1)) if top > 0 and np.isfinite(top) else 1.0
    p, d = points / scale, distance / scale
    cand = _with_neighbour(p, d)
    if cand is None:                # clusters of near-equal rows: the k-d tree's query
        from scipy.spatial import cKDTree
        bound = np.nextafter(d, np.inf) * (1 + 1e-12)    # the tree's bound is strict
        near, _ = cKDTree(p).query(p, k=2, distance_upper_bound=bound, workers=-1)
        cand = np.flatnonzero(near[:, 1] <= d)
    if len(cand) == 0:
        return labels
    q = p[cand]
    keys = np.floor((q - q.min(axis=0)) / (d / 2))
    if not keys.max() < _MAX_KEY:
        return _tree_groups(p, d, labels)
    keys = keys.astype(np.int64)
    order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))
    keys = keys[order]
    new = np.ones(len(keys), dtype=bool)
    new[1:] = (keys[1:] != keys[:-1]).any(axis=1)
    start = np.append(np.flatnonzero(new), len(keys)).astype(np.int64)
    cell_keys = np.ascontiguousarray(keys[start[:-1]])
    parent = np.arange(len(cell_keys), dtype=np.int64)
    from ._kernels import join_cells, roots_of  # numba only when points are close
    join_cells(cell_keys, start, np.ascontiguousarray(q[order]), d, _REACH, parent)
    roots = roots_of(parent)
    cell_of = np.repeat(np.arange(len(cell_keys)), np.diff(start))
    labels[cand[order]] = m + roots[cell_of]
    return labels


def _with_neighbour(p, d):
    """The rows of ``p (m, 3)`` that have another row within ``d`` (and possibly a few more
    that are just beyond it: the grid below decides), ascending.  Rows sorted by their
    projection on a fixed direction ``u`` (not along an axis, so grid points project
    apart): two rows within ``d`` project within ``d`` (``|u| = 1``), so each row is
    compared with the rows that follow it in that order while their projections stay
    within ``d``, one lag at a time (numpy passes: usually one or two lags).  This replaced a
    k-d tree's nearest-neighbour query of every row (2-3 s per 1e6 points here), which
    still runs where more than :data:`_MAX_LAGS` rows project within ``d`` of one another
    (a cloud of near-equal points): returns None then."""
    u = np.array([0.5773502691896258, 0.5773502691896257, 0.5773502691896257])
    u = u + np.array([0.0123, -0.0456, 0.0333])          # off the main diagonal too
    u /= np.sqrt(u @ u)
    proj = p @ u
    order = np.argsort(proj, kind="stable")
    s = proj[order]
    q = p[order]
    reach = d * (1 + 1e-9) + 4 * np.finfo(float).eps * np.abs(s).max(initial=0.0)
    near = np.zeros(len(p), dtype=bool)
    lag = 1
    while lag < len(p):
        pair = np.flatnonzero(s[lag:] - s[:-lag] <= reach)   # sorted: none beyond this lag
        if not len(pair):
            break
        if lag > _MAX_LAGS:         # runs of near-equal projections: let the tree decide
            return None
        diff = q[pair + lag] - q[pair]
        with np.errstate(over="ignore", invalid="ignore"):
            close = np.sqrt((diff[:, 0] ** 2 + diff[:, 1] ** 2) + diff[:, 2] ** 2) \
                <= d * (1 + 1e-9)
        near[order[pair[close]]] = True
        near[order[pair[close] + lag]] = True
        lag += 1
    return np.flatnonzero(near)


def _tree_groups(p, d, labels):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree
    pairs = cKDTree(p).query_pairs(d, output_type="ndarray")
    if len(pairs):
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                           shape=(len(p), len(p)))
        labels = connected_components(graph, directed=False)[1].astype(np.int64)
    return labels

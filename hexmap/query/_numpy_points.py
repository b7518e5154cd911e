"""Per-point kernels in numpy, for small jobs: trilinear Newton and the field transfers.

The companion of :mod:`hexmap.query._numpy_build`: a small mesh (up to
:data:`hexmap.query.locator.SMALL_CELLS` cells) with up to
:data:`hexmap.query.locator.SMALL_POINTS` points is located in numpy (``Locator(engine=
"auto")``), and these functions finish the job the same way, so that ``hexmap locate
--coords trilinear`` or ``hexmap transfer`` of a small job never imports numba (~1-1.5 s of
fixed cost per process).  Each is the twin of the kernel of :mod:`hexmap.query._kernels` of
the same name: same arguments, the same floating-point operations in the same order, so the
same bits (``tests/test_kernels.py`` checks each pair); numba compiles without fast-math, so
no operation is fused there either.
"""

import numpy as np

#: (point, cell) pairs bounded, or measured, at once by :func:`nearest_cells`: the
#: temporaries (8 bytes a pair each) stay in cache, and below the allocator's threshold
#: for fresh pages.
PAIRS_BLOCK = 1 << 13


def _basis(s, t, u):
    """``_kernels._trilinear_basis`` on arrays (VTK corner order)."""
    a0, b0, c0 = 1.0 - s, 1.0 - t, 1.0 - u
    return (a0 * b0 * c0, s * b0 * c0, s * t * c0, a0 * t * c0,
            a0 * b0 * u, s * b0 * u, s * t * u, a0 * t * u)


def _det3(a, b, c, d, e, f, g, h, i):
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _newton_step(q, X, Y, Z, s, t, u):
    """``_kernels._newton_step`` for rows: ``q (m, 8, 3)``, the others ``(m,)``; the step is
    computed everywhere (meaningless where ``det`` is 0 or not finite, as in the kernel)."""
    a0, b0, c0 = 1.0 - s, 1.0 - t, 1.0 - u
    bw = _basis(s, t, u)
    ds = (-b0 * c0, b0 * c0, t * c0, -t * c0, -b0 * u, b0 * u, t * u, -t * u)
    dt = (-a0 * c0, -s * c0, s * c0, a0 * c0, -a0 * u, -s * u, s * u, a0 * u)
    du = (-a0 * b0, -s * b0, -s * t, -a0 * t, a0 * b0, s * b0, s * t, a0 * t)
    r0, r1, r2 = X.copy(), Y.copy(), Z.copy()
    zero = np.zeros_like(s)
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = (zero.copy() for _ in range(9))
    for v in range(8):
        qx, qy, qz = q[:, v, 0], q[:, v, 1], q[:, v, 2]
        r0 -= bw[v] * qx
        r1 -= bw[v] * qy
        r2 -= bw[v] * qz
        j00 += ds[v] * qx
        j01 += dt[v] * qx
        j02 += du[v] * qx
        j10 += ds[v] * qy
        j11 += dt[v] * qy
        j12 += du[v] * qy
        j20 += ds[v] * qz
        j21 += dt[v] * qz
        j22 += du[v] * qz
    rn = np.maximum(np.maximum(np.abs(r0), np.abs(r1)), np.abs(r2))
    det = _det3(j00, j01, j02, j10, j11, j12, j20, j21, j22)
    with np.errstate(divide="ignore", invalid="ignore"):
        d0 = _det3(r0, j01, j02, r1, j11, j12, r2, j21, j22) / det
        d1 = _det3(j00, r0, j02, j10, r1, j12, j20, r2, j22) / det
        d2 = _det3(j00, j01, r0, j10, j11, r1, j20, j21, r2) / det
    return rn, det, d0, d1, d2


def trilinear_newton(points, cell_ids, stu0, corners, origin, size, max_iter, step_tol,
                     stu_out, iters_out, conv_out):
    """Twin of :func:`hexmap.query._kernels.trilinear_newton`: every point's Newton runs
    the kernel's loop (same tests, same order), the points still iterating as one array."""
    stu_out[...] = np.nan
    iters_out[...] = 0
    conv_out[...] = False
    rows = np.flatnonzero(cell_ids >= 0)
    c = cell_ids[rows]
    q = corners[c] - origin[c][:, None, :]
    xl = points[rows] - origin[c]
    s, t, u = (stu0[rows, a].astype(np.float64) for a in range(3))
    res_tol = 1e-13 * size[c]
    prev = np.full(len(rows), np.inf)
    it = np.zeros(len(rows), dtype=np.int64)
    done = np.zeros(len(rows), dtype=bool)
    live = np.ones(len(rows), dtype=bool)          # still in the kernel's while loop
    for _ in range(int(max_iter)):
        a = np.flatnonzero(live)
        if a.size == 0:
            break
        rn, det, d0, d1, d2 = _newton_step(q[a], xl[a, 0], xl[a, 1], xl[a, 2],
                                           s[a], t[a], u[a])
        singular = (det == 0.0) | ~np.isfinite(det)
        done[a[singular]] = rn[singular] <= res_tol[a[singular]]
        live[a[singular]] = False
        go = ~singular
        a, rn, d0, d1, d2 = a[go], rn[go], d0[go], d1[go], d2[go]
        step = np.maximum(np.maximum(np.abs(d0), np.abs(d1)), np.abs(d2))
        it[a] += 1
        passed = rn <= res_tol[a]
        floor = passed & (step > step_tol) & (step >= 0.5 * prev[a])
        done[a[floor]] = True                       # round-off floor: keep that iterate
        live[a[floor]] = False
        move = ~floor
        a, step, passed = a[move], step[move], passed[move]
        s[a] += d0[move]
        t[a] += d1[move]
        u[a] += d2[move]
        fin = (step <= step_tol) & passed
        done[a[fin]] = True
        live[a[fin]] = False
        prev[a] = step
    stu_out[rows, 0], stu_out[rows, 1], stu_out[rows, 2] = s, t, u
    iters_out[rows] = it
    conv_out[rows] = done


#: :func:`hexmap.query._kernels._trilinear_solve`'s limits (``TRI_MAX_ITER``,
#: ``TRI_RESIDUAL``, ``TRI_STEP`` there; a test keeps them equal).
TRI_MAX_ITER = 30
TRI_RESIDUAL = 1e-13
TRI_STEP = 1e-14


def _trilinear_solve(q, X, Y, Z, s, t, u):
    """Twin of ``_kernels._trilinear_solve`` for rows (``q (m, 8, 3)``, the others
    ``(m,)``, ``s, t, u`` updated in place): ``converged (m,)``, each row leaving the loop
    where the kernel's would."""
    conv = np.zeros(len(X), dtype=bool)
    live = np.ones(len(X), dtype=bool)
    prev = np.full(len(X), np.inf)
    for _ in range(TRI_MAX_ITER):
        a = np.flatnonzero(live)
        if not a.size:
            break
        rn, det, d0, d1, d2 = _newton_step(q[a], X[a], Y[a], Z[a], s[a], t[a], u[a])
        passed = rn <= TRI_RESIDUAL
        singular = (det == 0.0) | ~np.isfinite(det)
        conv[a[singular]] = passed[singular] & (det[singular] > 0.0)
        step = np.maximum(np.maximum(np.abs(d0), np.abs(d1)), np.abs(d2))
        bad = ~singular & ~np.isfinite(step)
        floor = ~singular & ~bad & passed & (step > TRI_STEP) & (step >= 0.5 * prev[a])
        conv[a[floor]] = det[floor] > 0.0        # round-off floor: the iterate that passed
        live[a[singular | bad | floor]] = False
        go = ~(singular | bad | floor)
        b = a[go]
        s[b] += d0[go]
        t[b] += d1[go]
        u[b] += d2[go]
        fin = go & passed & (step <= TRI_STEP)
        conv[a[fin]] = det[fin] > 0.0
        live[a[fin]] = False
        prev[b] = step[go]
    return conv


def trilinear_cell_stu(rec, qrec, pts):
    """Twin of the Newton half of ``_kernels._trilinear_test``: ``(converged (m,), stu (m,
    3))`` of ``pts (m, 3)`` in trilinear-fallback cells whose :attr:`Locator.rec` rows are
    ``rec (m, 32)`` (``qrec`` the locator's, rows ``rec[:, 31]``): Newton in the cell's
    scaled frame from the centre, then the 8 octant centres; the first seed that converges
    wins (NaN where none does).  The same bits as the kernel's."""
    row = qrec[rec[:, 31].astype(np.int64)]
    q = row[:, :24].reshape(-1, 8, 3)
    inv = row[:, 26]
    X = (pts[:, 0] - rec[:, 0]) * inv
    Y = (pts[:, 1] - rec[:, 1]) * inv
    Z = (pts[:, 2] - rec[:, 2]) * inv
    conv = np.zeros(len(pts), dtype=bool)
    stu = np.full((len(pts), 3), np.nan)
    # the kernel's seeds, in its order: the centre, then the octant centres
    from hexmap.cell.mapping import TRILINEAR_SEEDS
    todo = np.arange(len(pts))
    for seed in TRILINEAR_SEEDS:
        if not todo.size:
            break
        s, t, u = (np.full(len(todo), v) for v in seed)
        ok = _trilinear_solve(q[todo], X[todo], Y[todo], Z[todo], s, t, u)
        stu[todo[ok]] = np.stack([s[ok], t[ok], u[ok]], axis=1)
        conv[todo[ok]] = True
        todo = todo[~ok]
    return conv, stu


def interpolate(cell_ids, stu, weights, rational, cells, values, fill, out):
    """Twin of :func:`hexmap.query._kernels.interpolate`:
    ``out[p] = sum_v R_v(stu[p]) values[cells[c, v]]``, ``fill`` where ``c < 0``."""
    ok = cell_ids >= 0
    c = cell_ids[ok]
    bw = _basis(stu[ok, 0], stu[ok, 1], stu[ok, 2])
    if rational:
        w = weights[c]
        tot = np.zeros(len(c))
        for v in range(8):
            tot += bw[v] * w[:, v]
        scale = 1.0 / tot
    acc = np.zeros((len(c), values.shape[1]))
    for v in range(8):
        b = bw[v] * w[:, v] if rational else bw[v] * 1.0
        acc += b[:, None] * values[cells[c, v]]
    out[ok] = acc * scale[:, None] if rational else acc * 1.0
    out[~ok] = fill


def gather_cells(cell_ids, values, fill, out):
    """Twin of :func:`hexmap.query._kernels.gather_cells`: ``out[p] = values[cell_ids[p]]``,
    ``fill`` where ``cell_ids[p] < 0``."""
    out[...] = values[np.maximum(cell_ids, 0)]
    out[cell_ids < 0] = fill


def scatter_rows(order, src, out):
    """Twin of :func:`hexmap.query._kernels.scatter_rows`: ``out[order] = src``."""
    out[order] = src


def map_sorted(order, pts, cell, stu, corners, origin, weights, out, cell_out):
    """Twin of :func:`hexmap.query._kernels.map_sorted` (the deformation's forward map):
    ``out[order[q]]`` is the rational map of cell ``cell[q]`` at ``stu[q]``, the same sums in
    the same order; rows in no cell keep their point."""
    cell_out[order] = cell
    ok = cell >= 0
    res = np.array(pts, dtype=np.float64, copy=True)
    c = cell[ok]
    if len(c):
        bw = _basis(stu[ok, 0], stu[ok, 1], stu[ok, 2])
        o = origin[c]
        den = np.zeros(len(c))
        acc = np.zeros((len(c), 3))
        for v in range(8):
            wb = weights[c, v] * bw[v]
            den = den + wb
            for a in range(3):
                acc[:, a] = acc[:, a] + wb * (corners[c, v, a] - o[:, a])
        res[ok] = acc / den[:, None] + o
    out[order] = res


def polytope_distances(pts, cells, corners, origin, planes, eps, edges):
    """:func:`hexmap.query._kernels._polytope_distance` of the pairs ``(pts[i], cells[i])``
    (``pts (m, 3)``, ``cells (m,)``): the same candidates (vertices, clamped edges, face
    projections within ``eps`` of the other planes) in the same order, the same operations,
    so the same distance and foot bits.  Returns ``(distance (m,), foot (m, 3))``."""
    o = origin[cells]
    q = corners[cells] - o[:, None, :]                   # the kernel's corner - origin
    pl = planes[cells]
    e = eps[cells]
    p = pts - o
    px, py, pz = p[:, 0], p[:, 1], p[:, 2]

    def plane(f, x, y, z):
        return pl[:, f, 0] + pl[:, f, 1] * x + pl[:, f, 2] * y + pl[:, f, 3] * z

    inside = np.ones(len(cells), dtype=bool)
    for f in range(6):
        inside &= ~(plane(f, px, py, pz) < -e)
    best = np.full(len(cells), np.inf)
    fx = fy = fz = np.zeros(len(cells))

    def offer(d, x, y, z, ok=None):
        nonlocal best, fx, fy, fz
        better = d < best if ok is None else ok & (d < best)
        best = np.where(better, d, best)
        fx, fy, fz = np.where(better, x, fx), np.where(better, y, fy), np.where(better, z, fz)

    for v in range(8):
        ax, ay, az = q[:, v, 0], q[:, v, 1], q[:, v, 2]
        offer(np.sqrt((ax - px) ** 2 + (ay - py) ** 2 + (az - pz) ** 2), ax, ay, az)
    for a, b in edges:
        ax, ay, az = q[:, a, 0], q[:, a, 1], q[:, a, 2]
        ux, uy, uz = q[:, b, 0] - ax, q[:, b, 1] - ay, q[:, b, 2] - az
        uu = ux * ux + uy * uy + uz * uz
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(uu > 0, ((px - ax) * ux + (py - ay) * uy + (pz - az) * uz) / uu, 0.0)
        t = np.minimum(np.maximum(t, 0.0), 1.0)
        qx, qy, qz = ax + t * ux, ay + t * uy, az + t * uz
        offer(np.sqrt((qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2), qx, qy, qz)
    for f in range(6):
        s = plane(f, px, py, pz)
        qx, qy, qz = px - s * pl[:, f, 1], py - s * pl[:, f, 2], pz - s * pl[:, f, 3]
        ok = np.ones(len(cells), dtype=bool)
        for g in range(6):
            if g != f:
                ok &= ~(plane(g, qx, qy, qz) < -e)
        offer(np.sqrt((qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2), qx, qy, qz, ok)
    foot = np.column_stack([fx + o[:, 0], fy + o[:, 1], fz + o[:, 2]])
    best[inside] = 0.0
    foot[inside] = pts[inside]
    return best, foot


def plane_slack(corners, origin, planes, eps):
    """``(n,)``: per cell, how far below 0 the face values ``S_f`` of every point that
    :func:`polytope_distances` may return can go -- its corners' lowest face value, at
    least ``eps``, plus ``1e-9`` of the corner box's diagonal for round-off; infinite where
    a plane is not finite or its normal is longer than 1 (no bound).  The numpy form of
    :class:`hexmap.query.locator.NearTree`'s ``slack``."""
    rel = corners - origin[:, None, :]
    with np.errstate(invalid="ignore", over="ignore"):
        s = planes[:, None, :, 0] + (planes[:, None, :, 1] * rel[:, :, None, 0]
                                     + planes[:, None, :, 2] * rel[:, :, None, 1]
                                     + planes[:, None, :, 3] * rel[:, :, None, 2])
        lowest = s.min(axis=(1, 2))
        norm2 = (planes[:, :, 1:] ** 2).sum(axis=2).max(axis=1)
    size = np.sqrt((np.ptp(corners, axis=1) ** 2).sum(axis=1))
    return np.where(np.isfinite(planes).all(axis=(1, 2)), near_slack(lowest, norm2, eps, size),
                    np.inf)


def near_slack(lowest, norm2, eps, size):
    """The slack of :class:`hexmap.query.locator.NearTree` (and :func:`plane_slack`) from
    each cell's lowest face value at its corners, its largest squared normal, ``eps`` and
    its size: ``max(-lowest, 0, eps) + 1e-9 size``, infinite where that is not finite
    (a NaN plane) or a normal is longer than 1 (no plane bound then)."""
    with np.errstate(invalid="ignore", over="ignore"):
        slack = np.maximum(np.maximum(-lowest, 0.0), eps) + 1e-9 * size
        ok = np.isfinite(slack) & (np.sqrt(norm2) <= 1 + 1e-9)
    return np.ascontiguousarray(np.where(ok, slack, np.inf))


def _measured(pts, cells, *rows):
    """:func:`polytope_distances` of the pairs, ``PAIRS_BLOCK`` at a time."""
    d, f = np.empty(len(cells)), np.empty((len(cells), 3))
    for a in range(0, len(cells), PAIRS_BLOCK):
        sl = slice(a, a + PAIRS_BLOCK)
        d[sl], f[sl] = polytope_distances(pts[sl], cells[sl], *rows)
    return d, f


def corner_boxes(corners, planes, eps):
    """``(lo, hi, grow)``: per cell its corners' box ``(n, 3)`` each and the margin ``(n,)``
    that :class:`hexmap.query.locator.NearTree` grows it by (the tolerance margin and
    ``1e-9`` of the box's diagonal), in numpy."""
    from ._numpy_build import corner_growth
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    size = np.sqrt(((hi - lo) ** 2).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        grow = eps * corner_growth(planes) + 1e-9 * size
    return lo, hi, grow


def nearest_cells(pts, corners, origin, planes, eps, edges, box_lo, box_hi):
    """The nearest cell of each point of ``pts (m, 3)``: the least
    :func:`polytope_distances`, ties to the lowest cell id -- the nearest-cell search
    kernel's answer, bit for bit, in numpy for small jobs.

    Every (point, cell) pair gets two lower bounds of the distance: the gap to the cell's
    box ``box_lo, box_hi (n, 3)``, which holds every foot :func:`polytope_distances` may
    return (:class:`hexmap.query.locator.NearTree`'s cell boxes) and the face-plane bound ``max_f -(S_f + slack)`` (a foot
    ``q`` of the cell has ``S_f(q) >= -slack`` and unit normals, so ``|p - q| >= -(S_f(p) +
    slack)``; :func:`plane_slack`).  The 4 cells with the nearest boxes give a distance
    ``ub``, and every cell whose bound is not above ``ub`` is measured (equal distances
    included, so the lowest id among them wins).  Returns ``(cell (m,), distance (m,),
    foot (m, 3))``."""
    m, n = len(pts), len(corners)
    if m == 0:
        return np.empty(0, dtype=np.int64), np.empty(0), np.empty((0, 3))
    slack = plane_slack(corners, origin, planes, eps)
    step = max(1, PAIRS_BLOCK // max(n, 1))               # points per block of pairs
    blocks = [slice(a, min(m, a + step)) for a in range(0, m, step)]

    def gaps(sl):                                         # (k, n) distances to the boxes
        gap2 = np.zeros((sl.stop - sl.start, n))
        for i in range(3):
            x = pts[sl, None, i]
            g = np.maximum(np.maximum(box_lo[:, i] - x, x - box_hi[:, i]), 0.0)
            gap2 += g * g
        return np.sqrt(gap2)

    # pass 1: the 4 cells of nearest boxes give each point a distance ub (the distances of
    # all points' pairs at once: numpy's cost per call, not per pair, dominates small calls)
    k0 = min(n, 4)
    seed = np.concatenate([np.argpartition(gaps(sl), k0 - 1, axis=1)[:, :k0] for sl in blocks])
    d0, f0 = _measured(np.repeat(pts, k0, axis=0), seed.ravel(), corners, origin, planes,
                       eps, edges)
    ub = d0.reshape(m, k0).min(axis=1)
    # pass 2: the pairs whose box is not provably farther than ub ...
    rs, cs = [], []
    for sl in blocks:
        r, c = np.nonzero(~(gaps(sl) > ub[sl, None]))
        rs.append(r + sl.start)
        cs.append(c)
    r, c = np.concatenate(rs), np.concatenate(cs)
    # ... nor their face planes, are measured
    o, pl, x = origin[c], planes[c], pts[r]
    lb = np.zeros(len(c))
    with np.errstate(invalid="ignore"):
        for f in range(6):
            s = pl[:, f, 0] + pl[:, f, 1] * (x[:, 0] - o[:, 0]) \
                + pl[:, f, 2] * (x[:, 1] - o[:, 1]) + pl[:, f, 3] * (x[:, 2] - o[:, 2])
            lb = np.fmax(lb, -(s + slack[c]))                 # NaN: no bound from it
    keep = ~(lb > ub[r])
    r, c = r[keep], c[keep]
    d, f = _measured(pts[r], c, corners, origin, planes, eps, edges)
    # ... and the seeds, measured already: ~1e13 mesh sizes away and beyond, the rounding
    # of S_f (~1e-16 of the distance) outweighs the slack, the bound of every cell can
    # exceed ub -- the seeds' own included -- and such a point had no pair left: the
    # result came back short (a shape mismatch in Locator.locate, outside="nearest")
    r = np.concatenate([r, np.repeat(np.arange(m), k0)])
    c = np.concatenate([c, seed.ravel()])
    d, f = np.concatenate([d, d0]), np.concatenate([f, f0])
    order = np.lexsort((c, d, r))                         # per point: least d, then lowest id
    first = order[np.flatnonzero(np.r_[True, np.diff(r[order]) != 0])]
    return c[first], d[first], f[first]

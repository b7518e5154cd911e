"""Compiled twins of the per-cell formulas: one cell per loop iteration, no temporaries.

Every kernel here is a plain loop over the formula of a documented numpy function, which
stays the reference (``tests/test_kernels.py`` runs each against its twin at sizes that
reach every branch):

- :func:`classify_kernel`: :func:`hexmap.cell.geometry.classify_cells` and
  :func:`hexmap.cell.geometry.face_planes` in one pass;
- :func:`corner_determinants_kernel`: :func:`hexmap.cell.weights.corner_determinants`;
- :func:`theorem2_weights_kernel`: :func:`hexmap.cell.weights.weights_from_determinants`
  of those determinants (strategies ``closest`` and ``unit``), in the same pass;
- :func:`deviation_kernel`: :func:`hexmap.cell.deviation.trilinear_distances`.

The kernel pattern of hexmap (here and in :mod:`hexmap.query._kernels`): a module that
imports numba (through :mod:`hexmap._numba`) at the top and holds only ``@njit`` functions
of arrays and the constants of :mod:`hexmap.cell.reference`; the public function that
needs it imports the module inside its body, so ``import hexmap`` never loads numba.  Why kernels: the numpy path builds
``(n, 8, 3, 4)`` temporaries and takes 5-15 s for 1e6 cells on a 2-core machine; the kernels
take well under a second (``bench/bench_check.py``, ``bench/bench_weights.py``).
"""

import numpy as np

from hexmap._numba import njit, prange
from hexmap.cell import reference as ref

#: Compilation options shared by the kernels of this module (cached on disk).
_OPTIONS = dict(parallel=True, cache=True, error_model="numpy")

_BIG = np.finfo(np.float64).max
_TINY = np.finfo(np.float64).tiny
#: The design matrix of :mod:`hexmap.cell.weights` and its pseudo-inverse (defined here as
#: there, for the kernels: that module imports this one lazily).
_DESIGN = np.concatenate([np.ones((8, 1)), ref.IJK.astype(np.float64)], axis=1)
_DESIGN_PINV = np.linalg.pinv(_DESIGN)


@njit(**_OPTIONS)
def classify_kernel(points, cells, planarity, convexity, degenerate, keep_margins, status,
                     warp_abs, warp_rel, planar, margins, min_margin, worst_vertex, worst_face,
                     volume, size, min_edge, shortest_edge, collapsed, keep_planes, planes_out):
    """``geometry.classify_cells`` of cell ``c`` of ``cells (n, 8)`` into row ``c`` of each
    output (see ``geometry.classify_compiled``), one cell per loop iteration."""
    faces_, not_containing, edges_ = ref.FACES, ref.FACES_NOT_CONTAINING, ref.EDGES
    tets, diag = ref.DIAGONAL_TETS, ref.MAIN_DIAGONALS
    big, tiny = _BIG, _TINY
    n = cells.shape[0]
    for c in prange(n):
        x = np.empty((8, 3))
        for v in range(8):
            for i in range(3):
                x[v, i] = points[cells[c, v], i] - points[cells[c, 0], i]
        sz2 = 0.0
        for d in range(4):
            a, b = diag[d, 0], diag[d, 1]
            s2 = 0.0
            for i in range(3):
                s2 += (x[b, i] - x[a, i]) ** 2
            sz2 = max(sz2, s2)
        sz = np.sqrt(sz2)
        size[c] = sz
        planes = np.empty((6, 4))
        face_ok = True
        all_planar = True
        for f in range(6):
            q0, q1, q2, q3 = faces_[f, 0], faces_[f, 1], faces_[f, 2], faces_[f, 3]
            ax, ay, az = x[q2, 0] - x[q0, 0], x[q2, 1] - x[q0, 1], x[q2, 2] - x[q0, 2]
            bx, by, bz = x[q3, 0] - x[q1, 0], x[q3, 1] - x[q1, 1], x[q3, 2] - x[q1, 2]
            m0 = ay * bz - az * by
            m1 = az * bx - ax * bz
            m2 = ax * by - ay * bx
            norm = np.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
            d02 = np.sqrt(ax * ax + ay * ay + az * az)
            d13 = np.sqrt(bx * bx + by * by + bz * bz)
            ok = norm > degenerate * max(d02 * d13, tiny)
            face_ok = face_ok and ok
            if ok:
                n0, n1, n2 = -m0 / norm, -m1 / norm, -m2 / norm
                cx = (x[q0, 0] + x[q1, 0] + x[q2, 0] + x[q3, 0]) / 4
                cy = (x[q0, 1] + x[q1, 1] + x[q2, 1] + x[q3, 1]) / 4
                cz = (x[q0, 2] + x[q1, 2] + x[q2, 2] + x[q3, 2]) / 4
                planes[f, 0] = -(n0 * cx + n1 * cy + n2 * cz)
                planes[f, 1], planes[f, 2], planes[f, 3] = n0, n1, n2
            else:
                planes[f, :] = np.nan
            if keep_planes:
                for i in range(4):
                    planes_out[c, f, i] = planes[f, i]
            if norm > 0:
                h = abs(m0 * (x[q1, 0] - x[q0, 0]) + m1 * (x[q1, 1] - x[q0, 1])
                        + m2 * (x[q1, 2] - x[q0, 2])) / (2 * norm)
            else:
                h = np.nan
            warp_abs[c, f] = h
            rel = h / max(d02, d13)
            warp_rel[c, f] = rel
            planar[c, f] = rel <= planarity
            all_planar = all_planar and rel <= planarity
        vol = 0.0
        for t in range(6):
            o, i1, i2, i3 = tets[t, 0], tets[t, 1], tets[t, 2], tets[t, 3]
            ax, ay, az = x[i1, 0] - x[o, 0], x[i1, 1] - x[o, 1], x[i1, 2] - x[o, 2]
            bx, by, bz = x[i2, 0] - x[o, 0], x[i2, 1] - x[o, 1], x[i2, 2] - x[o, 2]
            dx, dy, dz = x[i3, 0] - x[o, 0], x[i3, 1] - x[o, 1], x[i3, 2] - x[o, 2]
            vol += ((ay * bz - az * by) * dx + (az * bx - ax * bz) * dy
                    + (ax * by - ay * bx) * dz)
        vol /= 6.0
        volume[c] = vol
        best = np.inf
        best_k = 0
        for v in range(8):
            for k in range(3):
                pf = not_containing[v, k]
                mg = (planes[pf, 0] + planes[pf, 1] * x[v, 0] + planes[pf, 2] * x[v, 1]
                      + planes[pf, 3] * x[v, 2]) / sz
                if keep_margins:
                    margins[c, v, k] = mg
                # as np.nan_to_num(margins, nan=-inf): NaN first, +-inf clipped
                if np.isnan(mg):
                    key = -np.inf
                elif mg == np.inf:
                    key = big
                elif mg == -np.inf:
                    key = -big
                else:
                    key = mg
                if (v == 0 and k == 0) or key < best:
                    best = key
                    best_k = 3 * v + k
        min_margin[c] = best
        worst_vertex[c] = best_k // 3
        worst_face[c] = not_containing[best_k // 3, best_k % 3]
        emin = np.inf
        e_k = 0
        for e in range(12):
            a0, b0 = edges_[e, 0], edges_[e, 1]
            ln = np.sqrt((x[b0, 0] - x[a0, 0]) ** 2 + (x[b0, 1] - x[a0, 1]) ** 2
                         + (x[b0, 2] - x[a0, 2]) ** 2)
            if ln < emin:
                emin = ln
                e_k = e
        me = emin / sz
        min_edge[c] = me
        shortest_edge[c] = e_k
        col = not (me > degenerate)
        collapsed[c] = col
        st = ref.NONCONVEX
        if best > convexity:
            st = ref.CONFIG1
        if not all_planar:
            st = ref.NONPLANAR
        if vol < 0:
            st = ref.INVERTED
        if (not face_ok) or (not (abs(vol) > degenerate * sz ** 3)) or col:
            st = ref.DEGENERATE
        status[c] = st


@njit(**_OPTIONS)
def corner_determinants_kernel(points, cells, out):
    """``weights.corner_determinants`` of ``points[cells]`` into ``out (n, 8)``, one cell
    per iteration."""
    for c in prange(cells.shape[0]):
        for v in range(8):
            out[c, v] = _corner_determinant(points, cells, c, v)


@njit(cache=True, inline="always", error_model="numpy")
def _corner_determinant(points, cells, c, v):
    """``D_v`` of cell ``c`` (``weights.corner_determinants``): the signed, normalised
    squared determinant of the three edges at corner ``v``."""
    nb, sign = ref.CORNER_NEIGHBOURS, ref.CORNER_SIGNS
    p = cells[c, v]
    a, b, q = cells[c, nb[v, 0]], cells[c, nb[v, 1]], cells[c, nb[v, 2]]
    sx, sy, sz = points[a, 0] - points[p, 0], points[a, 1] - points[p, 1], points[a, 2] - points[p, 2]
    tx, ty, tz = points[b, 0] - points[p, 0], points[b, 1] - points[p, 1], points[b, 2] - points[p, 2]
    ux, uy, uz = points[q, 0] - points[p, 0], points[q, 1] - points[p, 1], points[q, 2] - points[p, 2]
    tu0, tu1, tu2 = ty * uz - tz * uy, tz * ux - tx * uz, tx * uy - ty * ux
    us0, us1, us2 = uy * sz - uz * sy, uz * sx - ux * sz, ux * sy - uy * sx
    st0, st1, st2 = sy * tz - sz * ty, sz * tx - sx * tz, sx * ty - sy * tx
    det = sx * tu0 + sy * tu1 + sz * tu2
    den = (np.sqrt(tu0 * tu0 + tu1 * tu1 + tu2 * tu2)
           * np.sqrt(us0 * us0 + us1 * us1 + us2 * us2)
           * np.sqrt(st0 * st0 + st1 * st1 + st2 * st2))
    return sign[v] * det * det / den


#: Cells per chunk of the parallel loop in :func:`theorem2_weights_kernel` and
#: :func:`deviation_kernel`: their scratch arrays are allocated once per chunk, not per cell.
CHUNK = 256


@njit(**_OPTIONS)
def theorem2_weights_kernel(points, cells, valid, unit, weights, abg):
    """``weights_from_determinants(corner_determinants(points[cells]), valid)`` for the
    ``closest`` strategy (``unit=False``) or ``unit`` (``unit=True``): row ``c`` of
    ``weights (n, 8)`` and ``abg (n, 3)`` (alpha, beta, gamma), NaN where not ``valid[c]``.

    One pass per cell: ``D`` by the formula of :func:`corner_determinants_kernel` (the same
    bits), ``log|D|``, ``theta`` (closest: ``-pinv(X) log|D|``; unit: ``theta0 = -log|D_0|``,
    ``theta_a = -log|D_a| - theta0`` at corners 1, 3, 4), ``w = exp(log|D| + X theta)``
    and ``constants_from_weights``, in the order of
    :func:`hexmap.query._kernels.cell_records`.  Compiled ``log``/``exp`` and sums are not
    numpy's (SIMD ``log``, einsum's summation order): equal to the numpy path to round-off
    (a few ulps), not bit for bit.
    """
    pinv, design = _DESIGN_PINV, _DESIGN
    n = cells.shape[0]
    for chunk in prange((n + CHUNK - 1) // CHUNK):
        dv = np.empty(8)
        la = np.empty(8)
        wv = np.empty(8)
        th = np.empty(4)
        for c in range(chunk * CHUNK, min(n, (chunk + 1) * CHUNK)):
            if not valid[c]:
                for v in range(8):
                    weights[c, v] = np.nan
                for i in range(3):
                    abg[c, i] = np.nan
                continue
            for v in range(8):
                dv[v] = _corner_determinant(points, cells, c, v)
                la[v] = np.log(np.abs(dv[v]))
            if unit:                    # _free_to_theta of free = 1: log 1 - log|D|
                th[0] = 0.0 - la[0]
                th[1] = (0.0 - la[1]) - th[0]
                th[2] = (0.0 - la[3]) - th[0]
                th[3] = (0.0 - la[4]) - th[0]
            else:
                for j in range(4):
                    s = 0.0
                    for v in range(8):
                        s += la[v] * pinv[j, v]
                    th[j] = -s
            for v in range(8):
                s = 0.0
                for j in range(4):
                    s += th[j] * design[v, j]
                wv[v] = np.exp(la[v] + s)
                weights[c, v] = wv[v]
            c0 = wv[0] / dv[0]
            abg[c, 0] = wv[1] / dv[1] / c0
            abg[c, 1] = wv[3] / dv[3] / c0
            abg[c, 2] = wv[4] / dv[4] / c0


@njit(cache=True, error_model="numpy")
def _size2(points, cells, c):
    """Squared longest main diagonal of cell ``c``: ``size ** 2`` of :func:`classify_kernel`
    (the same operations in the same order, and without the fused multiply-adds of
    :func:`deviation_kernel`, so the same bits)."""
    diag = ref.MAIN_DIAGONALS
    p0 = cells[c, 0]
    sz2 = 0.0
    for d in range(4):
        a, b = cells[c, diag[d, 0]], cells[c, diag[d, 1]]
        s2 = 0.0
        for i in range(3):
            s2 += ((points[b, i] - points[p0, i]) - (points[a, i] - points[p0, i])) ** 2
        sz2 = max(sz2, s2)
    return sz2


#: Cells interpolated side by side in :func:`deviation_kernel`: its sample loops run over
#: this many cells at once (structure of arrays), which the compiler turns into SIMD
#: instructions (4 cells per instruction with AVX2), 1.7x faster than a cell at a time.
LANES = 32


@njit(parallel=True, cache=True, error_model="numpy", fastmath={"contract"})
def deviation_kernel(points, cells, weights, lex, x, out):
    """``deviation.trilinear_distances`` of cell ``c`` of ``cells (n, 8)`` into ``out[c]``:
    ``max |phi_w - phi_1|`` over the tensor grid ``x`` (NaN sticks), divided by the cell's
    longest main diagonal (``size`` of :func:`classify_kernel`, the same bits:
    :func:`_size2`), in the cell's local frame (corner 0 at the origin).

    The channels ``(w p, w, p)`` of :data:`LANES` cells side by side (the last index of
    every scratch array is the cell) are interpolated along ``s`` for one ``s`` sample,
    then along ``t`` for one ``(s, t)`` line, whose ``u`` samples need one division each
    (``phi_w = (w p) * (1 / w)``); each of these loops runs over the cells, so it is
    vectorized.  The sample loop keeps no branch: its largest value is a select, and a sum
    of the values, NaN when any is, makes NaN stick.  Multiply-adds may be fused
    (``fastmath={"contract"}``): equal to the numpy engine to round-off.
    """
    n, S = cells.shape[0], x.shape[0]
    for chunk in prange((n + CHUNK - 1) // CHUNK):
        cv = np.empty((8, 7, LANES))             # channels at the corners
        h = np.empty((2, 2, 7, LANES))           # interpolated along s (one s sample)
        q = np.empty((14, LANES))                # then along t: one (s, t) line, q0 and dq
        best = np.empty(LANES)
        acc = np.empty(LANES)
        hi = min(n, (chunk + 1) * CHUNK)
        for lo in range(chunk * CHUNK, hi, LANES):
            m = min(LANES, hi - lo)
            for ln in range(m):
                c = lo + ln
                p0 = cells[c, 0]
                for v in range(8):
                    pv = cells[c, v]
                    wv = weights[c, v]
                    for i in range(3):
                        li = points[pv, i] - points[p0, i]
                        cv[v, i, ln] = wv * li
                        cv[v, 4 + i, ln] = li
                    cv[v, 3, ln] = wv
                best[ln] = 0.0
                acc[ln] = 0.0
            for a in range(S):
                xa = x[a]
                for j in range(2):
                    for k in range(2):
                        v0, v1 = lex[0, j, k], lex[1, j, k]
                        for ch in range(7):
                            for ln in range(m):
                                h[j, k, ch, ln] = cv[v0, ch, ln] + xa * (cv[v1, ch, ln]
                                                                         - cv[v0, ch, ln])
                for b in range(S):
                    xb = x[b]
                    for ch in range(7):
                        for ln in range(m):
                            t0 = h[0, 0, ch, ln] + xb * (h[1, 0, ch, ln] - h[0, 0, ch, ln])
                            t1 = h[0, 1, ch, ln] + xb * (h[1, 1, ch, ln] - h[0, 1, ch, ln])
                            q[ch, ln] = t0
                            q[7 + ch, ln] = t1 - t0
                    for e in range(S):
                        u = x[e]
                        for ln in range(m):
                            r = 1.0 / (q[3, ln] + u * q[10, ln])
                            ex = (q[0, ln] + u * q[7, ln]) * r - (q[4, ln] + u * q[11, ln])
                            ey = (q[1, ln] + u * q[8, ln]) * r - (q[5, ln] + u * q[12, ln])
                            ez = (q[2, ln] + u * q[9, ln]) * r - (q[6, ln] + u * q[13, ln])
                            d2 = ex * ex + ey * ey + ez * ez
                            bl = best[ln]
                            best[ln] = d2 if d2 > bl else bl
                            acc[ln] += d2
            for ln in range(m):
                c = lo + ln
                bl = best[ln]
                if acc[ln] != acc[ln]:           # some sample was NaN: it sticks
                    bl = np.nan
                out[c] = np.sqrt(bl) / np.sqrt(_size2(points, cells, c))

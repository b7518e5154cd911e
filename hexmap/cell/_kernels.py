"""Compiled (numba) per-cell geometry: the formulas of :func:`geometry.classify_cells` and
:func:`geometry.face_planes` in one pass, one cell per loop iteration, no large temporaries.

numba is imported on first use only, so ``import hexmap`` stays light.  Why a kernel: the
numpy path builds ``(n, 8, 3, 4)`` temporaries and takes 5-15 s for 1e6 cells on a 2-core
machine; the kernel takes well under a second (``bench/bench_check.py``,
``bench/bench_weights.py``).  ``tests/test_check.py`` compares both paths array by array.
"""

import numpy as np

from . import reference as ref
from hexmap.errors import MissingDependencyError
from .geometry import CONFIG1, DEGENERATE, INVERTED, NONCONVEX, NONPLANAR, CellClassification
from hexmap.tolerances import TOL

#: Loop of the kernel; becomes ``numba.prange`` when the kernel is compiled.
prange = range

_FACES = ref.FACES.copy()
_NOT_CONTAINING = ref.FACES_NOT_CONTAINING.copy()
_EDGES = ref.EDGES.copy()
_TETS = np.array([[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6],        # geometry.signed_volumes
                  [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]], dtype=np.int64)
_DIAG = np.array([[0, 6], [1, 7], [2, 4], [3, 5]], dtype=np.int64)   # geometry.cell_sizes
_BIG = np.finfo(np.float64).max
_TINY = np.finfo(np.float64).tiny


def _classify_kernel(points, cells, planarity, convexity, degenerate, keep_margins, status,
                     warp_abs, warp_rel, planar, margins, min_margin, worst_vertex, worst_face,
                     volume, size, min_edge, shortest_edge, collapsed, keep_planes, planes_out):
    """Cell ``c`` of ``cells (n, 8)`` into row ``c`` of each output (see classify_compiled)."""
    faces_, not_containing, edges_, tets, diag = _FACES, _NOT_CONTAINING, _EDGES, _TETS, _DIAG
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
        st = NONCONVEX
        if best > convexity:
            st = CONFIG1
        if not all_planar:
            st = NONPLANAR
        if vol < 0:
            st = INVERTED
        if (not face_ok) or (not (abs(vol) > degenerate * sz ** 3)) or col:
            st = DEGENERATE
        status[c] = st



_compiled = None


def compiled_kernel():
    """The numba-compiled ``_classify_kernel`` (compiled once, cached on disk), or None."""
    global _compiled, prange
    if _compiled is None:
        try:
            import numba
        except ImportError:
            return None
        prange = numba.prange
        _compiled = numba.njit(parallel=True, cache=True, error_model="numpy")(_classify_kernel)
    return _compiled


def classify_compiled(points, cells, tol=TOL, margins=True, planes=False):
    """:func:`geometry.classify_cells` of ``points[cells]`` by a compiled (numba) kernel.

    Same arrays and the same :class:`geometry.CellClassification` as the numpy function
    (equal up to round-off in the last bits), 20-50x faster and without large temporaries.
    ``margins=False`` leaves out the ``(n, 8, 3)`` margins (``None``), the largest array.
    With ``planes=True`` returns ``(classification, planes)``: the ``(n, 6, 4)`` inward face
    planes of :func:`geometry.face_planes`, in each cell's local frame (origin = corner 0).
    """
    kernel = compiled_kernel()
    if kernel is None:
        raise MissingDependencyError("the compiled check needs numba: pip install numba "
                                     "(or pass engine='numpy').")
    keep = bool(margins)
    points = np.ascontiguousarray(points, dtype=np.float64)
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    n = cells.shape[0]
    planes_out = np.empty((n if planes else 0, 6, 4))
    out = dict(status=np.empty(n, np.int8), warp_abs=np.empty((n, 6)),
               warp_rel=np.empty((n, 6)), planar=np.empty((n, 6), bool),
               margins=np.empty((n if keep else 0, 8, 3)), min_margin=np.empty(n),
               worst_vertex=np.empty(n, np.int64), worst_face=np.empty(n, np.int64),
               volume=np.empty(n), size=np.empty(n), min_edge=np.empty(n),
               shortest_edge=np.empty(n, np.int64), collapsed=np.empty(n, bool))
    kernel(points, cells, float(tol.planarity), float(tol.convexity),
           float(tol.degenerate), keep, out["status"], out["warp_abs"], out["warp_rel"],
           out["planar"], out["margins"], out["min_margin"], out["worst_vertex"],
           out["worst_face"], out["volume"],
           out["size"], out["min_edge"], out["shortest_edge"], out["collapsed"],
           bool(planes), planes_out)
    if not keep:
        out["margins"] = None
    cls = CellClassification(**out)
    return (cls, planes_out) if planes else cls


_NEIGHBOURS = np.stack([ref.IJK_TO_VTK[1 - ref.IJK[:, 0], ref.IJK[:, 1], ref.IJK[:, 2]],
                        ref.IJK_TO_VTK[ref.IJK[:, 0], 1 - ref.IJK[:, 1], ref.IJK[:, 2]],
                        ref.IJK_TO_VTK[ref.IJK[:, 0], ref.IJK[:, 1], 1 - ref.IJK[:, 2]]],
                       axis=1)
_SIGN = (1 - 2 * ((ref.IJK.sum(axis=1)) % 2)).astype(np.float64)


def _corner_determinants_kernel(points, cells, out):
    """``weights.corner_determinants`` of ``points[cells]``, one cell per iteration."""
    nb, sign = _NEIGHBOURS, _SIGN
    for c in prange(cells.shape[0]):
        for v in range(8):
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
            out[c, v] = sign[v] * det * det / den


_compiled_cdet = None


def corner_determinants_compiled(points, cells):
    """``weights.corner_determinants`` by a compiled kernel, or None when numba is missing."""
    global _compiled_cdet
    if _compiled_cdet is None:
        if compiled_kernel() is None:        # sets prange to numba.prange
            return None
        import numba
        _compiled_cdet = numba.njit(parallel=True, cache=True, error_model="numpy")(
            _corner_determinants_kernel)
    points = np.ascontiguousarray(points, dtype=np.float64)
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    out = np.empty((cells.shape[0], 8))
    _compiled_cdet(points, cells, out)
    return out

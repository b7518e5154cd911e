"""Compiled kernel of :mod:`hexmap.deform` (imported on first use, like ``_kernels``)."""

from numba import njit, prange


@njit(cache=True, parallel=True)
def map_sorted(order, pts, cell, stu, local, origin, weights, out, cell_out):
    """``out[order[q]] = phi_c(stu[q])`` with the rational map of cell ``c = cell[q]``
    (corners ``local[c] + origin[c]``, weights ``weights[c]``); points in no cell (``c < 0``)
    are copied.  ``cell_out[order[q]] = c``."""
    for q in prange(order.shape[0]):
        p = order[q]
        c = cell[q]
        cell_out[p] = c
        if c < 0:
            for a in range(3):
                out[p, a] = pts[q, a]
            continue
        s, t, u = stu[q, 0], stu[q, 1], stu[q, 2]
        bs = (1.0 - s, s)
        bt = (1.0 - t, t)
        bu = (1.0 - u, u)
        den = 0.0
        x = 0.0
        y = 0.0
        z = 0.0
        for v in range(8):
            i = (v & 1) ^ ((v >> 1) & 1)          # VTK corner v -> (i, j, k)
            j = (v >> 1) & 1
            k = (v >> 2) & 1
            wb = weights[c, v] * bs[i] * bt[j] * bu[k]
            den += wb
            x += wb * local[c, v, 0]
            y += wb * local[c, v, 1]
            z += wb * local[c, v, 2]
        out[p, 0] = x / den + origin[c, 0]
        out[p, 1] = y / den + origin[c, 1]
        out[p, 2] = z / den + origin[c, 2]

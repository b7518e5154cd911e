"""The Locator's build in numpy: the same rows and the same index as the compiled kernels,
for meshes too small for numba to pay.

A process that has not loaded numba pays ~0.3-0.5 s to import it and ~0.5-1 s more for
its registries at the first cached kernel (``bench/bench_cold.py``), whatever the size of
the input.  Up to :data:`hexmap.query.locator.SMALL_CELLS` cells these functions build the
index faster than that, so ``Locator(mesh)`` of a small mesh, and its locate of up to
:data:`hexmap.query.locator.SMALL_POINTS` points, never import numba.  Each function is the
twin of a kernel of :mod:`hexmap.query._kernels` (same arguments, same formulas in the same
order where the bits matter); ``tests/test_kernels.py`` checks each pair.
"""

import numpy as np

from hexmap.cell import reference as ref
from hexmap.cell.geometry import cell_geometry

#: What a degenerate corner's growth counts as (``cell_records``' value for a singular
#: corner frame).
SINGULAR_GROWTH = 1e6


def cell_records(points, cells, tol, rec, box, growth):
    """Twin of :func:`hexmap.query._kernels.cell_records` without ``d``: fills ``rec``,
    ``box`` and ``growth`` of ``cells (m, 8)`` and returns their classification codes."""
    corners = points[cells]
    cls, planes = cell_geometry(corners, tol=tol, compiled=False)
    rec[:, 0:3] = corners[:, 0]
    rec[:, 3] = tol.inside * cls.size
    rec[:, 4:28] = planes.reshape(-1, 24)
    rec[:, 28:31] = 0.0
    rec[:, 31] = -1.0
    box[:, :3] = corners.min(axis=1)
    box[:, 3:] = corners.max(axis=1)
    growth[:] = corner_growth(planes)
    return cls.status


def corner_growth(planes):
    """Twin of :func:`hexmap.query._kernels.corner_growth`: ``max_v |N_v^{-1} (1,1,1)|_inf``
    by Cramer's rule over the three unit normals ``N_v`` of the faces at each corner."""
    normals = planes[:, ref.FACES_CONTAINING, 1:]            # (m, 8, 3 faces, 3)
    a, b, e = normals[:, :, 0], normals[:, :, 1], normals[:, :, 2]
    c23, c31, c12 = np.cross(b, e), np.cross(e, a), np.cross(a, b)
    det = np.einsum("mvi,mvi->mv", a, c23)
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.abs(c23 + c31 + c12).max(axis=2) / np.abs(det)
    g[~np.isfinite(g)] = SINGULAR_GROWTH
    return g.max(axis=1) if len(g) else np.zeros(0)


def level_entries(ids, lo_box, hi_box, dims, grid_origin, h, lvl_lo, rec):
    """Twin of :func:`hexmap.query._kernels.level_entries`: ``(key, cell, depth)`` of every
    bin each cell ``ids[i]`` covers and does not lie entirely beyond a face of, cells in
    ascending order, bins in ``z, y, x`` loop order within a cell."""
    lo = np.floor((lo_box[ids] - grid_origin) / h).astype(np.int64) - lvl_lo
    hi = np.floor((hi_box[ids] - grid_origin) / h).astype(np.int64) - lvl_lo
    span = hi - lo + 1
    count = span.prod(axis=1)
    cell = np.repeat(np.asarray(ids, dtype=np.int64), count)
    j = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    sx, sy = np.repeat(span[:, 0], count), np.repeat(span[:, 1], count)
    ix = np.repeat(lo[:, 0], count) + j % sx
    iy = np.repeat(lo[:, 1], count) + (j // sx) % sy
    iz = np.repeat(lo[:, 2], count) + j // (sx * sy)
    r = rec[cell]
    cx = grid_origin[0] + (ix + lvl_lo[0] + 0.5) * h - r[:, 0]
    cy = grid_origin[1] + (iy + lvl_lo[1] + 0.5) * h - r[:, 1]
    cz = grid_origin[2] + (iz + lvl_lo[2] + 0.5) * h - r[:, 2]
    keep = np.ones(len(cell), dtype=bool)
    dmin = np.full(len(cell), np.inf)
    for f in range(6):
        o = 4 + 4 * f
        v = r[:, o] + r[:, o + 1] * cx + r[:, o + 2] * cy + r[:, o + 3] * cz
        dmin = np.fmin(dmin, v)                         # the kernel's min() skips a NaN
        reach = 0.5 * h * (np.abs(r[:, o + 1]) + np.abs(r[:, o + 2]) + np.abs(r[:, o + 3]))
        keep &= ~(v + reach * (1.0 + 1e-12) < -2.0 * r[:, 3])
    key = ix + dims[0] * (iy + dims[1] * iz)
    return key[keep], cell[keep].astype(np.int32), (dmin[keep] / h).astype(np.float32)


def sorted_bins(bins, cell, priority):
    """Twin of ``fill_bins`` + ``sort_bins``: the entries' cells grouped by bin (ascending),
    by decreasing priority within a bin, ties in entry order."""
    return cell[np.lexsort((-priority, bins))]


def level_bins(ids, lo_box, hi_box, dims, grid_origin, h, lvl_lo, rec):
    """One index level as :class:`hexmap.query.index.CellIndex` builds it from the kernels
    (``level_bins``, or for a hashed level ``level_entries`` and ``np.unique``, then
    ``sort_bins``): ``start (n_bins + 1,)``, the bins' cells ``(entries,) int32`` and the
    level's sorted keys (None for a dense level)."""
    n_dense = int(dims[0]) * int(dims[1]) * int(dims[2])   # Python ints: no int64 wrap
    key, cell, depth = level_entries(ids, lo_box, hi_box, dims, grid_origin, h, lvl_lo, rec)
    ukeys = None
    if n_dense > 4 * len(key) + 4096:                  # hashed: the keys that occur
        ukeys, bins = np.unique(key, return_inverse=True)
        n_bins = len(ukeys)
    else:
        bins, n_bins = key, n_dense
    start = np.zeros(n_bins + 1, dtype=np.int64)
    np.cumsum(np.bincount(bins, minlength=n_bins), out=start[1:])
    return start, sorted_bins(bins, cell, depth), ukeys


def entry_codes(start, cell, lo_box, hi_box, dims, keys, grid_origin, h, lvl_lo):
    """Twin of :func:`hexmap.query._kernels.entry_codes`: the level's entries, int64 (the
    cell id, and above it the cell's box within its bin in steps of ``h / ENTRY_STEPS``)."""
    from ._layout import ENTRY_STEPS
    n_bins = len(start) - 1
    b = np.repeat(np.arange(n_bins), np.diff(start))
    key = np.asarray(keys)[b] if len(keys) else b
    g = np.stack([key % dims[0], (key // dims[0]) % dims[1], key // (dims[0] * dims[1])],
                 axis=1) + lvl_lo
    c = np.asarray(cell, dtype=np.int64)
    code = np.zeros(len(c), dtype=np.int64)
    with np.errstate(invalid="ignore"):
        for side, box, beyond, shift in ((0, lo_box, 0, 0), (1, hi_box, ENTRY_STEPS - 1, 16)):
            t = (box[c] - grid_origin) / h
            f = np.floor(t)
            step = np.minimum(((t - f) * ENTRY_STEPS).astype(np.int64), ENTRY_STEPS - 1)
            inside = (f >= g) if side == 0 else (f <= g)
            q = np.where(inside, step, beyond)
            for a in range(3):
                code |= q[:, a] << (shift + 5 * a)
    return (code << 32) | c


def grow_boxes(box, margin, extent, bounds):
    """Twin of :func:`hexmap.query._kernels.grow_boxes`: ``box (n, 6)`` grown by ``margin``
    in place, its longest sides into ``extent`` and the overall bounds into ``bounds``."""
    box[:, :3] -= margin[:, None]
    box[:, 3:] += margin[:, None]
    np.max(box[:, 3:] - box[:, :3], axis=1, out=extent)
    bounds[:3] = box[:, :3].min(axis=0, initial=np.inf)
    bounds[3:] = box[:, 3:].max(axis=0, initial=-np.inf)

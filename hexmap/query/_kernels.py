"""Numba kernels for point location (compiled on first use, cached on disk).

Why numba: locating 1e6 points needs ~1e7 candidate face-plane tests; the numpy path in
:mod:`hexmap.query.locator` (``engine="numpy"``) does the same work with (k, candidates, 6)
temporaries and runs 10-40x slower (``bench/bench_locate.py`` prints both), too slow to
beat VTK's locators by 10x.  Every kernel here mirrors a documented numpy formula, its twin
in ``tests/test_kernels.py``; the pattern is that of :mod:`hexmap.cell._kernels`.

Index layout (built by :class:`hexmap.query.index.CellIndex`)
--------------------------------------------------------
Level ``L`` has bin size ``bin_size[L]``, grid origin ``grid_origin`` (shared), integer
bin offset ``lo[L] (3,)`` and dims ``dims[L] (3,)``.  The bin with integer coordinates
``(ix, iy, iz)`` (relative to ``lo[L]``) has key ``ix + dims0 * (iy + dims1 * iz)``.  Dense
levels (``hashed[L] == 0``) use the key as bin number; hashed levels look it up in the
sorted ``keys[key_off[L]:key_off[L + 1]]`` and use its position.  Bin ``b`` of level ``L``
holds ``entries[start[bin_off[L] + b] : start[bin_off[L] + b + 1]]``, likeliest first: each
entry (int64) is a cell id (low 32 bits) and, above it, the cell's box within the bin
rounded outward to :data:`ENTRY_STEPS` steps a side (:func:`entry_codes`), so that a point
outside that box skips the cell without reading its row (:func:`_entry_holds`).
"""

import numpy as np

from hexmap._numba import njit, prange
from hexmap.cell import reference as ref

#: Cells or bins per iteration of the build kernels' parallel loops (their scratch arrays
#: are allocated once per chunk).
BUILD_CHUNK = 1024

#: The rank test of the Theorem 2 weights in :func:`cell_records` is skipped (it passes)
#: where every ``log|D|`` and every ``log w = log|D| + X theta`` is within +-RANK_SAFE_LOG
#: and the tolerance is at least RANK_SAFE_TOL.  Then the weights are normal numbers
#: (``exp(-708)`` is the smallest) and the test's value, the non-affine part of
#: ``log(w / |D|)``, is round-off: ``X theta`` (with the computed ``theta``) is exactly
#: affine in ``(i, j, k)``, and each ``log(w / |D|)`` is within ~4e-12 of it (the rounding
#: of its four terms, each below 4 * 1400, then of the logs, the exp and the division);
#: ``I - P`` (absolute row sums 1.5) keeps that below 6e-12, far below 1e-9.
RANK_SAFE_LOG = 700.0
RANK_SAFE_TOL = 1e-9

#: :data:`hexmap.cell.weights.DESIGN`, ``DESIGN_PINV`` and ``AFFINE_PROJECTOR``, the same
#: formulas on :data:`hexmap.cell.reference.IJK` (kernel modules import only ``reference``;
#: ``tests/test_kernels.py`` checks they are equal).
_DESIGN = np.concatenate([np.ones((8, 1)), ref.IJK.astype(np.float64)], axis=1)
_DESIGN_PINV = np.linalg.pinv(_DESIGN)
_AFFINE_PROJECTOR = _DESIGN @ _DESIGN_PINV


@njit(cache=True)
def fill_bins(bin_of_entry, cell, priority, start, cell_out, priority_out):
    """Counting sort of entries by bin (stable): ``cell_out[start[b]:start[b + 1]]`` are the
    cells of bin ``b`` in entry order, ``priority_out`` alongside (``start`` from a
    bincount)."""
    pos = start[:-1].copy()
    for e in range(bin_of_entry.shape[0]):
        b = bin_of_entry[e]
        cell_out[pos[b]] = cell[e]
        priority_out[pos[b]] = priority[e]
        pos[b] += 1


#: Bins with more cells than this are sorted by a merge sort, the others by insertion.
SORT_INSERTION_MAX = 64


@njit(cache=True, parallel=True)
def sort_bins(start, cell, priority):
    """Within each bin, order the cells by decreasing ``priority`` (ties keep their order,
    a NaN priority goes last: the order of a stable sort of ``-priority``).  Both arrays
    are permuted in place.  A bin of up to SORT_INSERTION_MAX cells (nearly all: 8-12 on
    average at ``bin_scale`` 1) takes an insertion sort in place; a larger one (small cells
    in a level's large bins) a stable merge sort, whose temporaries cost more than an
    insertion sort of a few dozen cells (they took most of the sort on a projective grid,
    where bins of 17-64 cells are common)."""
    n_bins = start.shape[0] - 1
    for b in prange(n_bins):
        lo, hi = start[b], start[b + 1]
        if hi - lo > SORT_INSERTION_MAX:
            order = np.argsort(-priority[lo:hi], kind="mergesort")
            cs = cell[lo:hi].copy()
            ps = priority[lo:hi].copy()
            for i in range(hi - lo):
                cell[lo + i] = cs[order[i]]
                priority[lo + i] = ps[order[i]]
            continue
        for i in range(lo + 1, hi):
            c = cell[i]
            pr = priority[i]
            pr_nan = np.isnan(pr)
            j = i - 1
            # move past the cells whose -priority sorts after this one's (NaN last)
            while j >= lo and (priority[j] < pr or (np.isnan(priority[j]) and not pr_nan)):
                cell[j + 1] = cell[j]
                priority[j + 1] = priority[j]
                j -= 1
            cell[j + 1] = c
            priority[j + 1] = pr


@njit(cache=True, inline="always")
def _entry_test(c, ix, iy, iz, grid_origin, h, lvl_lo, rec):
    """(keep, depth) of the entry of cell ``c`` in bin ``(ix, iy, iz)`` (see level_entries)."""
    half = 0.5 * h
    cx = grid_origin[0] + (ix + lvl_lo[0] + 0.5) * h - rec[c, 0]
    cy = grid_origin[1] + (iy + lvl_lo[1] + 0.5) * h - rec[c, 1]
    cz = grid_origin[2] + (iz + lvl_lo[2] + 0.5) * h - rec[c, 2]
    dmin = np.inf
    for f in range(6):
        o = 4 + 4 * f
        v = rec[c, o] + rec[c, o + 1] * cx + rec[c, o + 2] * cy + rec[c, o + 3] * cz
        dmin = min(dmin, v)
        reach = half * (abs(rec[c, o + 1]) + abs(rec[c, o + 2]) + abs(rec[c, o + 3]))
        if v + reach * (1.0 + 1e-12) < -2.0 * rec[c, 3]:
            return False, 0.0
    return True, dmin / h


@njit(cache=True, inline="always")
def _bin_range(c, lo_box, hi_box, grid_origin, h, lvl_lo):
    """Integer bin range (relative to ``lvl_lo``) covered by the box of cell ``c``."""
    x0 = np.int64(np.floor((lo_box[c, 0] - grid_origin[0]) / h)) - lvl_lo[0]
    y0 = np.int64(np.floor((lo_box[c, 1] - grid_origin[1]) / h)) - lvl_lo[1]
    z0 = np.int64(np.floor((lo_box[c, 2] - grid_origin[2]) / h)) - lvl_lo[2]
    x1 = np.int64(np.floor((hi_box[c, 0] - grid_origin[0]) / h)) - lvl_lo[0]
    y1 = np.int64(np.floor((hi_box[c, 1] - grid_origin[1]) / h)) - lvl_lo[1]
    z1 = np.int64(np.floor((hi_box[c, 2] - grid_origin[2]) / h)) - lvl_lo[2]
    return x0, y0, z0, x1, y1, z1


@njit(cache=True, parallel=True)
def level_entries(ids, lo_box, hi_box, dims, grid_origin, h, lvl_lo, rec):
    """The (bin key, cell, depth) entries of one index level, in ascending cell order.

    Cell ``c = ids[i]`` covers the bins ``floor((lo_box[c] - grid_origin) / h) - lvl_lo ..
    floor((hi_box[c] - grid_origin) / h) - lvl_lo`` (inclusive); an entry is dropped when the bin box (side ``h``) lies entirely
    beyond one face plane: ``S_f(center) + (h / 2) |n_f|_1 < -eps[c]`` (conservative: a bin
    that meets the cell's tolerance zone is always kept).  ``depth = min_f S_f(center) / h``
    ranks the cells of a bin (how deep the bin's centre is inside the cell).  ``rec`` is
    the locator's row per cell (origin ``0:3``, eps ``3``, planes ``4:28``, as
    :func:`cell_records` writes it).
    """
    m = ids.shape[0]
    count = np.zeros(m + 1, dtype=np.int64)
    for i in prange(m):
        c = ids[i]
        n = 0
        x0, y0, z0, x1, y1, z1 = _bin_range(c, lo_box, hi_box, grid_origin, h, lvl_lo)
        for iz in range(z0, z1 + 1):
            for iy in range(y0, y1 + 1):
                for ix in range(x0, x1 + 1):
                    keep, d = _entry_test(c, ix, iy, iz, grid_origin, h, lvl_lo, rec)
                    if keep:
                        n += 1
        count[i + 1] = n
    for i in range(m):
        count[i + 1] += count[i]
    total = count[m]
    key = np.empty(total, dtype=np.int64)
    cell = np.empty(total, dtype=np.int32)
    depth = np.empty(total, dtype=np.float32)
    for i in prange(m):
        c = ids[i]
        e = count[i]
        x0, y0, z0, x1, y1, z1 = _bin_range(c, lo_box, hi_box, grid_origin, h, lvl_lo)
        for iz in range(z0, z1 + 1):
            for iy in range(y0, y1 + 1):
                for ix in range(x0, x1 + 1):
                    keep, d = _entry_test(c, ix, iy, iz, grid_origin, h, lvl_lo, rec)
                    if keep:
                        key[e] = ix + dims[0] * (iy + dims[1] * iz)
                        cell[e] = c
                        depth[e] = d
                        e += 1
    return key, cell, depth


@njit(cache=True, inline="always")
def _cell_bins(c, rec, grid_origin, h, lvl_lo, x0, y0, z0, x1, y1, z1, dims, keys, depths,
               with_depth):
    """The kept entries of cell ``c`` over its bin range: ``keys[:k]`` (and with
    ``with_depth`` ``depths[:k]``), returns ``k``.  The test and depth of
    :func:`_entry_test` with the same bits: ``S_f(centre) = ((p0 + n0 cx) + n1 cy) + n2 cz``
    summed in that order, the partial sums kept across the inner loops (x outermost), the
    six faces in scalars."""
    half = 0.5 * h
    thr = -2.0 * rec[c, 3]
    g = 1.0 + 1e-12
    r = rec[c]
    reach0 = half * (abs(r[5]) + abs(r[6]) + abs(r[7])) * g
    reach1 = half * (abs(r[9]) + abs(r[10]) + abs(r[11])) * g
    reach2 = half * (abs(r[13]) + abs(r[14]) + abs(r[15])) * g
    reach3 = half * (abs(r[17]) + abs(r[18]) + abs(r[19])) * g
    reach4 = half * (abs(r[21]) + abs(r[22]) + abs(r[23])) * g
    reach5 = half * (abs(r[25]) + abs(r[26]) + abs(r[27])) * g
    k = 0
    for ix in range(x0, x1 + 1):
        cx = grid_origin[0] + (ix + lvl_lo[0] + 0.5) * h - r[0]
        ax0 = r[4] + r[5] * cx
        ax1 = r[8] + r[9] * cx
        ax2 = r[12] + r[13] * cx
        ax3 = r[16] + r[17] * cx
        ax4 = r[20] + r[21] * cx
        ax5 = r[24] + r[25] * cx
        for iy in range(y0, y1 + 1):
            cy = grid_origin[1] + (iy + lvl_lo[1] + 0.5) * h - r[1]
            ay0 = ax0 + r[6] * cy
            ay1 = ax1 + r[10] * cy
            ay2 = ax2 + r[14] * cy
            ay3 = ax3 + r[18] * cy
            ay4 = ax4 + r[22] * cy
            ay5 = ax5 + r[26] * cy
            kb = ix + dims[0] * iy
            for iz in range(z0, z1 + 1):
                cz = grid_origin[2] + (iz + lvl_lo[2] + 0.5) * h - r[2]
                v0 = ay0 + r[7] * cz
                v1 = ay1 + r[11] * cz
                v2 = ay2 + r[15] * cz
                v3 = ay3 + r[19] * cz
                v4 = ay4 + r[23] * cz
                v5 = ay5 + r[27] * cz
                drop = ((v0 + reach0 < thr) or (v1 + reach1 < thr) or (v2 + reach2 < thr)
                        or (v3 + reach3 < thr) or (v4 + reach4 < thr) or (v5 + reach5 < thr))
                if not drop:
                    keys[k] = kb + dims[0] * (dims[1] * iz)
                    if with_depth:
                        dmin = min(min(min(min(min(min(np.inf, v0), v1), v2), v3), v4), v5)
                        depths[k] = dmin / h
                    k += 1
    return k


@njit(cache=True, parallel=True)
def level_bins(ids, lo_box, hi_box, dims, grid_origin, h, lvl_lo, rec, max_parts):
    """A dense index level in one go: :func:`level_entries` counting-sorted by bin, with no
    list of entries in between.

    Returns ``start (n_bins + 1,) int64``, ``cell (entries,) int32`` and ``priority
    (entries,) float32``: bin ``b`` (key ``ix + dims0 * (iy + dims1 * iz)``, every bin of
    the level's box) holds ``cell[start[b]:start[b + 1]]`` in ascending cell order and the
    depth of each entry alongside, what :func:`fill_bins` makes of :func:`level_entries`'s
    list (entries and their test are those of :func:`level_entries`; :func:`sort_bins`
    then orders each bin).  Where the level is to be hashed (``n_bins > 4 * entries +
    4096``, the rule of :class:`hexmap.query.index.CellIndex`) it returns empty arrays:
    ``start`` of length 0.

    The cells are cut into up to ``max_parts`` runs (fewer where each run's count row,
    4 bytes a bin, would outweigh 8 bytes an entry); a pass in parallel counts each run's
    entries per bin, the counts become each run's first slot in each bin, and a second
    pass writes the entries, each run in its own slots: the order within a bin is the
    cell order, whatever the number of threads.
    """
    m = ids.shape[0]
    n_bins = dims[0] * dims[1] * dims[2]
    width = np.empty(m, dtype=np.int64)     # bins in each cell's range
    for i in prange(m):
        x0, y0, z0, x1, y1, z1 = _bin_range(ids[i], lo_box, hi_box, grid_origin, h, lvl_lo)
        width[i] = (x1 - x0 + 1) * (y1 - y0 + 1) * (z1 - z0 + 1)
    bound = width.sum()                     # entries before the face test: an upper bound
    widest = width.max() if m else 0
    if n_bins > 4 * bound + 4096:           # hashed, whatever the face test drops
        return (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int32),
                np.zeros(0, dtype=np.float32))
    parts = max(1, min(max_parts, (2 * bound) // max(n_bins, 1), m))
    per = (m + parts - 1) // max(parts, 1)
    slot = np.zeros((parts, n_bins), dtype=np.int32)
    for p in prange(parts):
        keys, depths = np.empty(widest, dtype=np.int64), np.empty(widest)
        for i in range(p * per, min(m, (p + 1) * per)):
            c = ids[i]
            x0, y0, z0, x1, y1, z1 = _bin_range(c, lo_box, hi_box, grid_origin, h, lvl_lo)
            k = _cell_bins(c, rec, grid_origin, h, lvl_lo, x0, y0, z0, x1, y1, z1, dims, keys,
                           depths, False)
            for j in range(k):
                slot[p, keys[j]] += 1
    start = np.empty(n_bins + 1, dtype=np.int64)
    start[0] = 0
    for b in prange(n_bins):                # counts -> each run's offset within the bin
        t = 0
        for p in range(parts):
            k = slot[p, b]
            slot[p, b] = t
            t += k
        start[b + 1] = t
    for b in range(n_bins):
        start[b + 1] += start[b]
    total = start[n_bins]
    if n_bins > 4 * total + 4096:
        return (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int32),
                np.zeros(0, dtype=np.float32))
    cell = np.empty(total, dtype=np.int32)
    priority = np.empty(total, dtype=np.float32)
    for p in prange(parts):
        keys, depths = np.empty(widest, dtype=np.int64), np.empty(widest)
        for i in range(p * per, min(m, (p + 1) * per)):
            c = ids[i]
            x0, y0, z0, x1, y1, z1 = _bin_range(c, lo_box, hi_box, grid_origin, h, lvl_lo)
            k = _cell_bins(c, rec, grid_origin, h, lvl_lo, x0, y0, z0, x1, y1, z1, dims, keys,
                           depths, True)
            for j in range(k):
                kb = keys[j]
                e = start[kb] + slot[p, kb]
                slot[p, kb] += 1
                cell[e] = c
                priority[e] = depths[j]
    return start, cell, priority


#: Steps per bin side of an entry's box (:func:`entry_codes`): each of the box's six sides
#: is rounded outward to a multiple of ``bin / ENTRY_STEPS``, 4 bits; each of the point's and
#: the box's three coordinates takes a 5-bit field (4 bits and a guard bit above), so that
#: one subtraction compares three fields (:func:`_entry_holds`).
ENTRY_STEPS = 16
#: The guard bits of the three 5-bit fields.
ENTRY_GUARD = (1 << 4) | (1 << 9) | (1 << 14)
#: The three fields of a box corner (15 bits).
ENTRY_FIELDS = (1 << 15) - 1
#: The cell id in an entry's low bits.
ENTRY_CELL = (1 << 32) - 1
#: The code of a box that holds its whole bin (low sides 0, high sides 15).
ENTRY_WHOLE = ((ENTRY_STEPS - 1) * ((1 << 0) | (1 << 5) | (1 << 10))) << 16


@njit(cache=True, inline="always")
def _entry_step(t, f):
    """The step (0 .. ENTRY_STEPS - 1) of coordinate ``t`` (in bins) within bin ``f =
    floor(t)``: ``t - f`` is exact, the product by a power of two too, so the step is
    monotone in ``t`` within a bin."""
    return min(np.int64((t - f) * ENTRY_STEPS), ENTRY_STEPS - 1)


@njit(cache=True, inline="always")
def _entry_holds(entry, pq):
    """Whether the point of steps ``pq`` (:func:`_find_bin`) lies in the box of ``entry``:
    field by field ``pq >= lo`` and ``hi >= pq``, each subtraction leaving its field's guard
    bit set exactly when that holds (fields of 0..15, no borrow between fields)."""
    code = entry >> 32
    lo = code & ENTRY_FIELDS
    hi = (code >> 16) & ENTRY_FIELDS
    return (((pq | ENTRY_GUARD) - lo) & ((hi | ENTRY_GUARD) - pq) & ENTRY_GUARD) == ENTRY_GUARD


@njit(cache=True, parallel=True)
def entry_codes(start, cell, lo_box, hi_box, dims, keys, grid_origin, h, lvl_lo, out):
    """The entries of one index level: ``out[e] = code << 32 | cell[e]`` for the bins
    ``start (n_bins + 1,)`` of :func:`level_bins` (or of a hashed level, whose bin ``b`` has
    key ``keys[b]``; ``keys`` empty for a dense level, where ``b`` is the key).

    ``code`` holds the box ``lo_box[c], hi_box[c]`` of cell ``c`` within its bin, in steps
    of ``h / ENTRY_STEPS`` (:func:`_entry_step`, bits ``5a`` for the low side along axis
    ``a`` and ``16 + 5a`` for the high side): a side beyond the bin is the bin's own side, a
    side inside the bin the step that holds it, so the rounded box holds the box.  The
    coordinates in bins are ``(v - grid_origin) / h``, the kernel's expression for a point
    (:func:`_find_bin`), so a point in the box has its steps in the rounded box: the filter
    never drops a cell whose box holds the point.  A NaN side keeps the bin's side.  (A
    hashed level whose keys wrap around int64 cannot be decoded: the index gives its entries
    the whole bin instead, :data:`ENTRY_WHOLE`.)"""
    n_bins = start.shape[0] - 1
    hashed = keys.shape[0] > 0
    for b in prange(n_bins):
        key = keys[b] if hashed else np.int64(b)     # (prange's b unsigned: no float mix)
        g0 = key % dims[0] + lvl_lo[0]
        g1 = (key // dims[0]) % dims[1] + lvl_lo[1]
        g2 = key // (dims[0] * dims[1]) + lvl_lo[2]
        for e in range(start[b], start[b + 1]):
            c = cell[e]
            code = np.int64(0)
            for a in range(3):
                g = g0 if a == 0 else (g1 if a == 1 else g2)
                t = (lo_box[c, a] - grid_origin[a]) / h
                f = np.floor(t)
                q_lo = _entry_step(t, f) if f >= g else 0
                t = (hi_box[c, a] - grid_origin[a]) / h
                f = np.floor(t)
                q_hi = _entry_step(t, f) if f <= g else ENTRY_STEPS - 1
                code |= (q_lo << (5 * a)) | (q_hi << (16 + 5 * a))
            out[e] = (code << 32) | np.int64(c)


@njit(cache=True, inline="always")
def _min_nan(a, b):
    """``min(a, b)`` that keeps a NaN, as ``np.min`` does."""
    return b if (b < a or np.isnan(b)) else a


@njit(cache=True, parallel=True)
def grow_boxes(box, margin, extent, bounds):
    """Grow each cell's box ``(n, 6)`` (lo, hi) by ``margin (n,)`` in place; write its
    longest side into ``extent (n,)`` and the lo's minimum and hi's maximum over all cells
    into ``bounds (6,)``.  numpy's ``lo -= margin[:, None]``, ``(hi - lo).max(axis=1)``,
    ``lo.min(axis=0)`` and ``hi.max(axis=0)``, NaN kept as they keep it, in one pass (numpy
    takes ~50 ns a row on these 3-wide views: 0.7 s of a 1e6-cell build)."""
    n = box.shape[0]
    n_chunks = (n + BUILD_CHUNK - 1) // BUILD_CHUNK
    part = np.empty((max(n_chunks, 1), 6))
    part[:, :3] = np.inf
    part[:, 3:] = -np.inf
    for k in prange(n_chunks):
        for c in range(k * BUILD_CHUNK, min(n, (k + 1) * BUILD_CHUNK)):
            e = -np.inf
            for i in range(3):
                box[c, i] -= margin[c]
                box[c, 3 + i] += margin[c]
                side = box[c, 3 + i] - box[c, i]
                e = -_min_nan(-e, -side)
                part[k, i] = _min_nan(part[k, i], box[c, i])
                part[k, 3 + i] = -_min_nan(-part[k, 3 + i], -box[c, 3 + i])
            extent[c] = e
    for i in range(3):
        bounds[i] = np.inf
        bounds[3 + i] = -np.inf
        for k in range(n_chunks):
            bounds[i] = _min_nan(bounds[i], part[k, i])
            bounds[3 + i] = -_min_nan(-bounds[3 + i], -part[k, 3 + i])


@njit(cache=True, parallel=True)
def corner_growth(planes, faces_containing):
    """``(n,)``: ``max_v |N_v^{-1} (1, 1, 1)|_inf`` over the 8 corners of each cell.

    ``N_v`` holds the unit normals of the three faces at corner ``v``
    (``faces_containing[v]``); ``N^{-1} 1 = (n2 x n3 + n3 x n1 + n1 x n2) / det N`` is how far
    the corner moves when the three faces move out by 1.  Non-finite results become 1e6.
    """
    n = planes.shape[0]
    out = np.empty(n)
    for c in prange(n):
        g = 0.0
        for v in range(8):
            a = planes[c, faces_containing[v, 0]]
            b = planes[c, faces_containing[v, 1]]
            d = planes[c, faces_containing[v, 2]]
            # rows n1 = a[1:], n2 = b[1:], n3 = d[1:]
            x23 = b[2] * d[3] - b[3] * d[2]
            y23 = b[3] * d[1] - b[1] * d[3]
            z23 = b[1] * d[2] - b[2] * d[1]
            x31 = d[2] * a[3] - d[3] * a[2]
            y31 = d[3] * a[1] - d[1] * a[3]
            z31 = d[1] * a[2] - d[2] * a[1]
            x12 = a[2] * b[3] - a[3] * b[2]
            y12 = a[3] * b[1] - a[1] * b[3]
            z12 = a[1] * b[2] - a[2] * b[1]
            det = a[1] * x23 + a[2] * y23 + a[3] * z23
            m = max(abs(x23 + x31 + x12), max(abs(y23 + y31 + y12), abs(z23 + z31 + z12)))
            m = m / abs(det)
            if not np.isfinite(m):
                m = 1e6
            g = max(g, m)
        out[c] = g
    return out


#: Points per part of :func:`spatial_order`'s parallel counting sort (at least); its parts'
#: counts together hold at most a quarter as many entries as there are points (or one
#: part's: many buckets, as the nearest search's, leave the sort serial).
SORT_PART_POINTS = 32768


@njit(cache=True, parallel=True)
def spatial_order(points, lo, inv_h, dims, threads):
    """A permutation grouping ``points (k, 3)`` by bucket of a coarse grid (counting sort).

    Bucket ``floor((x - lo) * inv_h)`` clipped to ``dims``, row-major; points with a
    non-finite coordinate go last.  Locating the points of one bucket together keeps the
    few cells they touch in cache.  Stable, so the order is the same for any number of
    parts: the points are cut into contiguous parts (:data:`SORT_PART_POINTS` or more
    each, ``threads`` at most: the caller's ``numba.get_num_threads()``, which a cached
    kernel cannot call), each counts its buckets in parallel, and a part's points go after
    the same bucket's points of the parts before it (30 -> 23 ns a point on 1e6 points, 2
    threads).
    """
    k = points.shape[0]
    nb = dims[0] * dims[1] * dims[2]
    parts = max(min(threads, k // SORT_PART_POINTS, k // (4 * (nb + 1))), 1)
    step = (k + parts - 1) // parts
    key = np.empty(k, dtype=np.int64)
    count = np.zeros((parts, nb + 1), dtype=np.int64)
    for t in prange(parts):
        for p in range(t * step, min(k, (t + 1) * step)):
            x = points[p, 0]
            y = points[p, 1]
            z = points[p, 2]
            if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
                b = nb
            else:
                ix = min(max(np.int64((x - lo[0]) * inv_h), 0), dims[0] - 1)
                iy = min(max(np.int64((y - lo[1]) * inv_h), 0), dims[1] - 1)
                iz = min(max(np.int64((z - lo[2]) * inv_h), 0), dims[2] - 1)
                b = ix + dims[0] * (iy + dims[1] * iz)
            key[p] = b
            count[t, b] += 1
    first = np.zeros(nb + 1, dtype=np.int64)    # each bucket's first place, then its parts'
    for t in range(parts):                      # (row by row: contiguous)
        for b in range(nb + 1):
            first[b] += count[t, b]
    pos = 0
    for b in range(nb + 1):
        c = first[b]
        first[b] = pos
        pos += c
    for t in range(parts):
        for b in range(nb + 1):
            c = count[t, b]
            count[t, b] = first[b]
            first[b] += c
    order = np.empty(k, dtype=np.int64)
    for t in prange(parts):
        for p in range(t * step, min(k, (t + 1) * step)):
            b = key[p]
            order[count[t, b]] = p
            count[t, b] += 1
    return order


@njit(cache=True, parallel=True)
def gather_rows(points, order, out):
    """``out[q] = points[order[q]]`` for ``(k, 3)`` points (parallel)."""
    for q in prange(order.shape[0]):
        p = order[q]
        out[q, 0] = points[p, 0]
        out[q, 1] = points[p, 1]
        out[q, 2] = points[p, 2]


@njit(cache=True, parallel=True)
def scatter_results(order, cell_s, stu_s, cell, stu):
    """``cell[order[q]] = cell_s[q]`` and ``stu[order[q]] = stu_s[q]``: undo
    :func:`gather_rows`."""
    for q in prange(order.shape[0]):
        p = order[q]
        cell[p] = cell_s[q]
        stu[p, 0] = stu_s[q, 0]
        stu[p, 1] = stu_s[q, 1]
        stu[p, 2] = stu_s[q, 2]


@njit(cache=True, parallel=True)
def scatter_rows(order, src, out):
    """``out[order[q]] = src[q]`` for 2-D arrays (parallel)."""
    m = src.shape[1]
    for q in prange(order.shape[0]):
        p = order[q]
        for j in range(m):
            out[p, j] = src[q, j]


#: Cells per chunk of :func:`cell_records`: each step is a loop over the chunk's cells on
#: rows of one work array ``(_ROWS, RECORD_LANES)`` (structure of arrays), which the compiler
#: vectorizes (4 cells per instruction); 64 keeps the ~48 KB array in L1/L2.
RECORD_LANES = 64

#: :func:`cell_records` takes ``alpha, beta, gamma`` of a Configuration 1 cell without logs
#: where every ``|D_v| >= RECORD_FAST_D`` (and the tolerance is at least RANK_SAFE_TOL):
#: then ``|log|D|| <= 162`` and ``|log w| <= 1.5 * 162``, inside RANK_SAFE_LOG, so the rank
#: test passes, and the products of four ``|D|`` below neither overflow nor underflow.
RECORD_FAST_D = 1e-70

# rows of cell_records' work array (one column per cell of the chunk)
_XA = 0        # the corners, 3 v + i (24 rows)
_X = 24        # the corners minus corner 0 (24 rows)
_PL = 48       # the face planes, 4 f + i (24 rows)
_DV = 72       # D (8 rows)
_SZ = 80       # the longest main diagonal
_FOK = 81      # 1: every face is non-degenerate
_PLN = 82      # 1: every face is planar
_VOL = 83      # six times the volume
_NUM = 84      # the smallest S_f at a corner not on face f (the convexity margin, times sz)
_NAN = 85      # 1: one of those is NaN
_EM = 86       # the shortest edge, squared
_G = 87        # corner_growth
_LO = 88       # the box (3 + 3 rows)
_HI = 91
_ROWS = 94



@njit(cache=True, parallel=True, error_model="numpy")
def cell_records(points, cells, planarity, convexity, degenerate, inside, birational, want_d,
                 want_w, rec, status, t2, box, growth, d):
    """The per-cell rows of :class:`hexmap.Locator` in one pass over ``points[cells]``.

    Row ``c`` of ``rec (n, 32)`` gets corner 0 (``0:3``), ``eps = inside * size`` (3), the
    inward face planes in the frame of corner 0 (``4:28``), zeros (28:31) and -1 (31), as
    :func:`hexmap.cell.geometry.classify_compiled` computes them (the same formulas in the
    same order, so the same bits); ``status (n,)`` the classification code of
    :func:`hexmap.cell.geometry.classify_cells`; ``box (n, 6)`` the corners' min and max;
    ``growth (n,)`` :func:`corner_growth` of the planes; with ``want_d`` also ``d (n, 8)``,
    :func:`hexmap.cell.weights.corner_determinants` (the formula of
    ``corner_determinants_kernel``).  Nothing of size ``(n, 8, 3)`` is built.

    With ``want_w``, the Theorem 2 step too, per Configuration 1 cell and from its ``D``:
    the ``closest`` weights (:func:`hexmap.cell.weights.weights_from_determinants`:
    ``theta = -pinv(X) log|D|``, ``w = exp(log|D| + X theta)``), their rank test
    (:func:`hexmap.cell.weights.interaction_from_determinants` ``<= birational``) into
    ``t2 (n,)``, and where it passes ``alpha, beta, gamma``
    (:func:`hexmap.cell.weights.constants_from_weights`) into ``rec[c, 28:31]``.  Where
    every ``|D_v| >= RECORD_FAST_D`` (and ``birational >= RANK_SAFE_TOL``) the test passes
    and no log is taken: ``log(w_v / |D_v|) = -(P log|D|)_v``, ``P`` the affine fit over
    the 2^3 corners, whose ``i`` slope is the mean of ``log|D|`` over the ``i = 1`` corners
    minus that over ``i = 0``, so ``alpha = s_0 s_1 (|D_0 D_3 D_4 D_7| / |D_1 D_2 D_5
    D_6|)^(1/4)`` (``s_v`` the signs of ``D``), ``beta`` and ``gamma`` the same along ``j``
    and ``k``.  Elsewhere the logs, as ``weights_from_determinants``.  Either way they agree
    with numpy's to round-off (a few ulps), not bit for bit.  Without ``want_w``, ``t2`` is
    not written.

    Layout: per chunk of :data:`RECORD_LANES` cells, the corners are gathered into the rows
    of one work array (a column per cell) and each step is a loop over the chunk's cells,
    branch-free, so that it compiles to SIMD instructions: the same operations in the same
    order per cell, so the same bits as a cell at a time.  Two reductions are taken in a
    cheaper form that gives the same classification: the convexity margin is the smallest
    corner value divided once by the size (a correctly rounded division by a positive
    number is monotonic: ``min(a_i / sz) == min(a_i) / sz``; where ``sz`` is not positive
    and finite the cell is degenerate whatever the margin), and the shortest edge is the
    root of the smallest squared length.
    """
    faces_, not_containing, edges_ = ref.FACES, ref.FACES_NOT_CONTAINING, ref.EDGES
    tets, diag = ref.DIAGONAL_TETS, ref.MAIN_DIAGONALS
    nb, sign, fc = ref.CORNER_NEIGHBOURS, ref.CORNER_SIGNS, ref.FACES_CONTAINING
    pinv, design, projector = _DESIGN_PINV, _DESIGN, _AFFINE_PROJECTOR
    tiny = np.finfo(np.float64).tiny
    n = cells.shape[0]
    B = RECORD_LANES
    n_chunks = (n + B - 1) // B
    for chunk in prange(n_chunks):
        c0 = chunk * B
        m = min(n, c0 + B) - c0
        w = np.empty((_ROWS, B))
        la = np.empty(8)
        wv = np.empty(8)
        rv = np.empty(8)
        yv = np.empty(8)
        th = np.empty(4)
        # gather: corners (absolute and relative to corner 0), corner 0, box
        for j in range(m):
            c = c0 + j
            p0 = cells[c, 0]
            for i in range(3):
                rec[c, i] = points[p0, i]
            for v in range(8):
                pv = cells[c, v]
                for i in range(3):
                    w[_XA + 3 * v + i, j] = points[pv, i]
        for i in range(3):
            for j in range(m):
                w[_LO + i, j] = w[_XA + i, j]
                w[_HI + i, j] = w[_XA + i, j]
            for v in range(8):
                for j in range(m):
                    xv = w[_XA + 3 * v + i, j]
                    w[_LO + i, j] = min(w[_LO + i, j], xv)
                    w[_HI + i, j] = max(w[_HI + i, j], xv)
        for v in range(8):
            for i in range(3):
                for j in range(m):
                    w[_X + 3 * v + i, j] = w[_XA + 3 * v + i, j] - w[_XA + i, j]
        for j in range(m):
            w[_SZ, j] = 0.0
            w[_FOK, j] = 1.0
            w[_PLN, j] = 1.0
            w[_VOL, j] = 0.0
            w[_NUM, j] = np.inf
            w[_NAN, j] = 0.0
            w[_EM, j] = np.inf
            w[_G, j] = 0.0
        for k in range(4):
            a, b = diag[k, 0], diag[k, 1]
            for j in range(m):
                s2 = 0.0
                for i in range(3):
                    s2 += (w[_X + 3 * b + i, j] - w[_X + 3 * a + i, j]) ** 2
                w[_SZ, j] = max(w[_SZ, j], s2)
        for j in range(m):
            w[_SZ, j] = np.sqrt(w[_SZ, j])
        for f in range(6):
            q0, q1, q2, q3 = 3 * faces_[f, 0], 3 * faces_[f, 1], 3 * faces_[f, 2], 3 * faces_[f, 3]
            o = _PL + 4 * f
            for j in range(m):
                ax = w[_X + q2, j] - w[_X + q0, j]
                ay = w[_X + q2 + 1, j] - w[_X + q0 + 1, j]
                az = w[_X + q2 + 2, j] - w[_X + q0 + 2, j]
                bx = w[_X + q3, j] - w[_X + q1, j]
                by = w[_X + q3 + 1, j] - w[_X + q1 + 1, j]
                bz = w[_X + q3 + 2, j] - w[_X + q1 + 2, j]
                m0 = ay * bz - az * by
                m1 = az * bx - ax * bz
                m2 = ax * by - ay * bx
                norm = np.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
                d02 = np.sqrt(ax * ax + ay * ay + az * az)
                d13 = np.sqrt(bx * bx + by * by + bz * bz)
                ok = norm > degenerate * max(d02 * d13, tiny)
                n0, n1, n2 = -m0 / norm, -m1 / norm, -m2 / norm
                cx = (w[_X + q0, j] + w[_X + q1, j] + w[_X + q2, j] + w[_X + q3, j]) / 4
                cy = (w[_X + q0 + 1, j] + w[_X + q1 + 1, j] + w[_X + q2 + 1, j]
                      + w[_X + q3 + 1, j]) / 4
                cz = (w[_X + q0 + 2, j] + w[_X + q1 + 2, j] + w[_X + q2 + 2, j]
                      + w[_X + q3 + 2, j]) / 4
                pc = -(n0 * cx + n1 * cy + n2 * cz)
                w[o, j] = pc if ok else np.nan
                w[o + 1, j] = n0 if ok else np.nan
                w[o + 2, j] = n1 if ok else np.nan
                w[o + 3, j] = n2 if ok else np.nan
                hh = abs(m0 * (w[_X + q1, j] - w[_X + q0, j]) + m1 * (w[_X + q1 + 1, j] - w[_X + q0 + 1, j])
                         + m2 * (w[_X + q1 + 2, j] - w[_X + q0 + 2, j])) / (2 * norm)
                hh = hh if norm > 0 else np.nan
                rel = hh / max(d02, d13)
                w[_FOK, j] = w[_FOK, j] if ok else 0.0
                w[_PLN, j] = w[_PLN, j] if rel <= planarity else 0.0
        for t in range(6):
            o, i1, i2, i3 = 3 * tets[t, 0], 3 * tets[t, 1], 3 * tets[t, 2], 3 * tets[t, 3]
            for j in range(m):
                ax = w[_X + i1, j] - w[_X + o, j]
                ay = w[_X + i1 + 1, j] - w[_X + o + 1, j]
                az = w[_X + i1 + 2, j] - w[_X + o + 2, j]
                bx = w[_X + i2, j] - w[_X + o, j]
                by = w[_X + i2 + 1, j] - w[_X + o + 1, j]
                bz = w[_X + i2 + 2, j] - w[_X + o + 2, j]
                dx = w[_X + i3, j] - w[_X + o, j]
                dy = w[_X + i3 + 1, j] - w[_X + o + 1, j]
                dz = w[_X + i3 + 2, j] - w[_X + o + 2, j]
                w[_VOL, j] += ((ay * bz - az * by) * dx + (az * bx - ax * bz) * dy
                               + (ax * by - ay * bx) * dz)
        for v in range(8):
            for k in range(3):
                o = _PL + 4 * not_containing[v, k]
                for j in range(m):
                    a_ = (w[o, j] + w[o + 1, j] * w[_X + 3 * v, j] + w[o + 2, j] * w[_X + 3 * v + 1, j]
                          + w[o + 3, j] * w[_X + 3 * v + 2, j])
                    w[_NAN, j] = 1.0 if np.isnan(a_) else w[_NAN, j]
                    w[_NUM, j] = min(w[_NUM, j], a_)
        for e in range(12):
            a0, b0 = 3 * edges_[e, 0], 3 * edges_[e, 1]
            for j in range(m):
                ln2 = ((w[_X + b0, j] - w[_X + a0, j]) ** 2 + (w[_X + b0 + 1, j] - w[_X + a0 + 1, j]) ** 2
                       + (w[_X + b0 + 2, j] - w[_X + a0 + 2, j]) ** 2)
                w[_EM, j] = ln2 if ln2 < w[_EM, j] else w[_EM, j]
        for v in range(8):
            oa, ob, oe = _PL + 4 * fc[v, 0], _PL + 4 * fc[v, 1], _PL + 4 * fc[v, 2]
            for j in range(m):
                a1, a2, a3 = w[oa + 1, j], w[oa + 2, j], w[oa + 3, j]
                b1, b2, b3 = w[ob + 1, j], w[ob + 2, j], w[ob + 3, j]
                e1, e2, e3 = w[oe + 1, j], w[oe + 2, j], w[oe + 3, j]
                x23 = b2 * e3 - b3 * e2
                y23 = b3 * e1 - b1 * e3
                z23 = b1 * e2 - b2 * e1
                x31 = e2 * a3 - e3 * a2
                y31 = e3 * a1 - e1 * a3
                z31 = e1 * a2 - e2 * a1
                x12 = a2 * b3 - a3 * b2
                y12 = a3 * b1 - a1 * b3
                z12 = a1 * b2 - a2 * b1
                det = a1 * x23 + a2 * y23 + a3 * z23
                mm = max(abs(x23 + x31 + x12), max(abs(y23 + y31 + y12), abs(z23 + z31 + z12)))
                mm = mm / abs(det)
                if not np.isfinite(mm):
                    mm = 1e6
                w[_G, j] = max(w[_G, j], mm)
        if want_d or want_w:
            for v in range(8):
                p, a1, b1, q = 3 * v, 3 * nb[v, 0], 3 * nb[v, 1], 3 * nb[v, 2]
                sg = sign[v]
                for j in range(m):
                    sx = w[_XA + a1, j] - w[_XA + p, j]
                    sy = w[_XA + a1 + 1, j] - w[_XA + p + 1, j]
                    sz_ = w[_XA + a1 + 2, j] - w[_XA + p + 2, j]
                    tx = w[_XA + b1, j] - w[_XA + p, j]
                    ty = w[_XA + b1 + 1, j] - w[_XA + p + 1, j]
                    tz = w[_XA + b1 + 2, j] - w[_XA + p + 2, j]
                    ux = w[_XA + q, j] - w[_XA + p, j]
                    uy = w[_XA + q + 1, j] - w[_XA + p + 1, j]
                    uz = w[_XA + q + 2, j] - w[_XA + p + 2, j]
                    tu0, tu1, tu2 = ty * uz - tz * uy, tz * ux - tx * uz, tx * uy - ty * ux
                    us0, us1, us2 = uy * sz_ - uz * sy, uz * sx - ux * sz_, ux * sy - uy * sx
                    st0, st1, st2 = sy * tz - sz_ * ty, sz_ * tx - sx * tz, sx * ty - sy * tx
                    det = sx * tu0 + sy * tu1 + sz_ * tu2
                    den = (np.sqrt(tu0 * tu0 + tu1 * tu1 + tu2 * tu2)
                           * np.sqrt(us0 * us0 + us1 * us1 + us2 * us2)
                           * np.sqrt(st0 * st0 + st1 * st1 + st2 * st2))
                    w[_DV + v, j] = sg * det * det / den
        for j in range(m):
            c = c0 + j
            sz = w[_SZ, j]
            rec[c, 3] = inside * sz
            for i in range(3):
                box[c, i] = w[_LO + i, j]
                box[c, 3 + i] = w[_HI + i, j]
            for k in range(24):
                rec[c, 4 + k] = w[_PL + k, j]
            rec[c, 28] = rec[c, 29] = rec[c, 30] = 0.0
            rec[c, 31] = -1.0
            vol = w[_VOL, j] / 6.0
            me = np.sqrt(w[_EM, j]) / sz
            col = not (me > degenerate)
            st = ref.NONCONVEX
            if w[_NAN, j] == 0.0 and w[_NUM, j] / sz > convexity:
                st = ref.CONFIG1
            if w[_PLN, j] == 0.0:
                st = ref.NONPLANAR
            if vol < 0:
                st = ref.INVERTED
            if w[_FOK, j] == 0.0 or (not (abs(vol) > degenerate * sz ** 3)) or col:
                st = ref.DEGENERATE
            status[c] = st
            growth[c] = w[_G, j]
            if want_d:
                for v in range(8):
                    d[c, v] = w[_DV + v, j]
            if not want_w:
                continue
            ok = False
            if st == ref.CONFIG1:
                fast = birational >= RANK_SAFE_TOL
                for v in range(8):
                    if not (np.abs(w[_DV + v, j]) >= RECORD_FAST_D):
                        fast = False
                if fast:
                    a0_, a1_ = np.abs(w[_DV, j]), np.abs(w[_DV + 1, j])
                    a2_, a3_ = np.abs(w[_DV + 2, j]), np.abs(w[_DV + 3, j])
                    a4_, a5_ = np.abs(w[_DV + 4, j]), np.abs(w[_DV + 5, j])
                    a6_, a7_ = np.abs(w[_DV + 6, j]), np.abs(w[_DV + 7, j])
                    s0 = sign[0]
                    rec[c, 28] = s0 * sign[1] * np.sqrt(np.sqrt(
                        ((a0_ * a3_) * (a4_ * a7_)) / ((a1_ * a2_) * (a5_ * a6_))))
                    rec[c, 29] = s0 * sign[3] * np.sqrt(np.sqrt(
                        ((a0_ * a1_) * (a4_ * a5_)) / ((a2_ * a3_) * (a6_ * a7_))))
                    rec[c, 30] = s0 * sign[4] * np.sqrt(np.sqrt(
                        ((a0_ * a1_) * (a2_ * a3_)) / ((a4_ * a5_) * (a6_ * a7_))))
                    t2[c] = True
                    continue
                safe = birational >= RANK_SAFE_TOL
                for v in range(8):
                    la[v] = np.log(np.abs(w[_DV + v, j]))
                    if not (np.abs(la[v]) <= RANK_SAFE_LOG):
                        safe = False
                for jj in range(4):
                    s = 0.0
                    for v in range(8):
                        s += la[v] * pinv[jj, v]
                    th[jj] = -s
                for v in range(8):
                    s = 0.0
                    for jj in range(4):
                        s += th[jj] * design[v, jj]
                    yv[v] = la[v] + s
                    if not (np.abs(yv[v]) <= RANK_SAFE_LOG):
                        safe = False
                if safe:
                    ok = True
                    for v in (0, 1, 3, 4):
                        wv[v] = np.exp(yv[v])
                else:
                    for v in range(8):
                        wv[v] = np.exp(yv[v])
                        rv[v] = np.log(wv[v] / np.abs(w[_DV + v, j]))
                    ok = True
                    inter = 0.0
                    for v in range(8):
                        s = 0.0
                        for u in range(8):
                            s += rv[u] * projector[v, u]
                        r = rv[v] - s
                        if not (np.isfinite(r) and wv[v] > 0):
                            ok = False
                        inter = max(inter, np.abs(r))
                    ok = ok and inter <= birational
                if ok:
                    cw = wv[0] / w[_DV, j]
                    rec[c, 28] = wv[1] / w[_DV + 1, j] / cw
                    rec[c, 29] = wv[3] / w[_DV + 3, j] / cw
                    rec[c, 30] = wv[4] / w[_DV + 4, j] / cw
            t2[c] = ok


@njit(cache=True, inline="always")
def _find_bin(x, y, z, L, grid_origin, bin_size, lo, dims, hashed, key_off, keys):
    """``(bin, steps)`` of point ``(x, y, z)`` in level ``L``: the bin's number (-1 where the
    level has no such bin) and the point's steps within it in :func:`_entry_holds`' fields
    (:func:`entry_codes` computes a box's the same way)."""
    h = bin_size[L]
    tx = (x - grid_origin[0]) / h
    ty = (y - grid_origin[1]) / h
    tz = (z - grid_origin[2]) / h
    fx = np.floor(tx)
    fy = np.floor(ty)
    fz = np.floor(tz)
    ix = np.int64(fx) - lo[L, 0]
    iy = np.int64(fy) - lo[L, 1]
    iz = np.int64(fz) - lo[L, 2]
    if ix < 0 or iy < 0 or iz < 0 or ix >= dims[L, 0] or iy >= dims[L, 1] or iz >= dims[L, 2]:
        return -1, 0
    pq = _entry_step(tx, fx) | (_entry_step(ty, fy) << 5) | (_entry_step(tz, fz) << 10)
    key = ix + dims[L, 0] * (iy + dims[L, 1] * iz)
    if hashed[L] == 0:
        return key, pq
    a = key_off[L]
    b = key_off[L + 1]
    while a < b:                      # binary search in the level's sorted keys
        mid = (a + b) // 2
        if keys[mid] < key:
            a = mid + 1
        else:
            b = mid
    if a < key_off[L + 1] and keys[a] == key:
        return a - key_off[L], pq
    return -1, 0


@njit(cache=True, inline="always")
def _plane_test(rec, c, x, y, z):
    """Six face distances of ``(x, y, z)`` from cell ``c``; ``ok`` False at the first one
    below ``-eps``.  ``rec[c] = (origin (3), eps, planes (6 x 4), alpha, beta, gamma, 0)``:
    32 float64, so a row is 4 aligned cache lines and a rejection usually reads one."""
    r = rec[c]
    xl = x - r[0]
    yl = y - r[1]
    zl = z - r[2]
    lim = -r[3]
    v0 = r[4] + r[5] * xl + r[6] * yl + r[7] * zl
    v1 = v2 = v3 = v4 = v5 = 0.0
    ok = v0 >= lim
    if ok:
        v1 = r[8] + r[9] * xl + r[10] * yl + r[11] * zl
        ok = v1 >= lim
    if ok:
        v2 = r[12] + r[13] * xl + r[14] * yl + r[15] * zl
        ok = v2 >= lim
    if ok:
        v3 = r[16] + r[17] * xl + r[18] * yl + r[19] * zl
        ok = v3 >= lim
    if ok:
        v4 = r[20] + r[21] * xl + r[22] * yl + r[23] * zl
        ok = v4 >= lim
    if ok:
        v5 = r[24] + r[25] * xl + r[26] * yl + r[27] * zl
        ok = v5 >= lim
    return ok, v0, v1, v2, v3, v4, v5


@njit(cache=True, inline="always")
def _quadric_test(rec, qrec, c, x, y, z):
    """The face values of a Theorem 3 cell (``hexmap.cell.maps``): the four planar faces
    from ``rec[c]``, the quadric pair ``f D_0, -f D_1`` from ``qrec[rec[c, 31]]``; ``ok``
    when every planar value is ``>= -eps`` and every quadric value ``>= -tol |grad|`` (its
    first-order distance, in the frame scaled by the cell size)."""
    r = rec[c]
    q = qrec[np.int64(r[31])]
    a = np.int64(q[27])
    xl = x - r[0]
    yl = y - r[1]
    zl = z - r[2]
    lim = -r[3]
    v0 = r[4] + r[5] * xl + r[6] * yl + r[7] * zl
    v1 = r[8] + r[9] * xl + r[10] * yl + r[11] * zl
    v2 = r[12] + r[13] * xl + r[14] * yl + r[15] * zl
    v3 = r[16] + r[17] * xl + r[18] * yl + r[19] * zl
    v4 = r[20] + r[21] * xl + r[22] * yl + r[23] * zl
    v5 = r[24] + r[25] * xl + r[26] * yl + r[27] * zl
    if a == 0:
        ok = min(min(v2, v3), min(v4, v5)) >= lim
    elif a == 1:
        ok = min(min(v0, v1), min(v4, v5)) >= lim
    else:
        ok = min(min(v0, v1), min(v2, v3)) >= lim
    if not ok:
        return False, v0, v1, v2, v3, v4, v5
    inv = q[26]
    X = xl * inv
    Y = yl * inv
    Z = zl * inv
    s0 = q[0] + q[1] * X + q[2] * Y + q[3] * Z
    s1 = q[4] + q[5] * X + q[6] * Y + q[7] * Z
    e = q[24]
    f = q[25]
    tol = r[3] * inv
    d0, g0 = _quadric_value(q, 8, 16, X, Y, Z, s0, s1, e, f)
    d1, g1 = _quadric_value(q, 12, 20, X, Y, Z, s0, s1, e, -f)
    ok = d0 >= -tol * g0 and d1 >= -tol * g1
    if a == 0:
        v0, v1 = d0, d1
    elif a == 1:
        v2, v3 = d0, d1
    else:
        v4, v5 = d0, d1
    return ok, v0, v1, v2, v3, v4, v5


@njit(cache=True, inline="always")
def _quadric_value(q, o, p, X, Y, Z, s0, s1, e, f):
    """``f D_k`` and ``|grad D_k|`` at local ``(X, Y, Z)``, ``D_k = s1 a - e s0 b`` with the
    planes ``a = q[o:o+4]`` (``v[0,k] / delta[0,k]``) and ``b = q[p:p+4]``."""
    av = q[o] + q[o + 1] * X + q[o + 2] * Y + q[o + 3] * Z
    bv = q[p] + q[p + 1] * X + q[p + 2] * Y + q[p + 3] * Z
    g2 = 0.0
    for i in range(1, 4):
        g = s1 * q[o + i] + av * q[4 + i] - e * (s0 * q[p + i] + bv * q[i])
        g2 += g * g
    return f * (s1 * av - e * s0 * bv), np.sqrt(g2)


#: Newton limits of a trilinear-fallback cell's inside test (:func:`_trilinear_test`),
#: those of :func:`hexmap.cell.mapping.trilinear_inverse`.
TRI_MAX_ITER = 30
TRI_RESIDUAL = 1e-13
TRI_STEP = 1e-14


@njit(cache=True, inline="always")
def _newton_step(q, X, Y, Z, s, t, u):
    """One Newton step of the trilinear map of corners ``q (8, 3)`` at ``(X, Y, Z)`` from
    ``(s, t, u)``: ``(|residual|_inf, det J, step (3))``, the step by Cramer's rule
    (meaningless where ``det J`` is 0 or not finite)."""
    a0 = 1.0 - s
    b0 = 1.0 - t
    c0 = 1.0 - u
    bw = _trilinear_basis(s, t, u)
    ds = (-b0 * c0, b0 * c0, t * c0, -t * c0, -b0 * u, b0 * u, t * u, -t * u)
    dt = (-a0 * c0, -s * c0, s * c0, a0 * c0, -a0 * u, -s * u, s * u, a0 * u)
    du = (-a0 * b0, -s * b0, -s * t, -a0 * t, a0 * b0, s * b0, s * t, a0 * t)
    r0 = X
    r1 = Y
    r2 = Z
    j00 = j01 = j02 = j10 = j11 = j12 = j20 = j21 = j22 = 0.0
    for v in range(8):
        r0 -= bw[v] * q[v, 0]
        r1 -= bw[v] * q[v, 1]
        r2 -= bw[v] * q[v, 2]
        j00 += ds[v] * q[v, 0]
        j01 += dt[v] * q[v, 0]
        j02 += du[v] * q[v, 0]
        j10 += ds[v] * q[v, 1]
        j11 += dt[v] * q[v, 1]
        j12 += du[v] * q[v, 1]
        j20 += ds[v] * q[v, 2]
        j21 += dt[v] * q[v, 2]
        j22 += du[v] * q[v, 2]
    rn = max(abs(r0), abs(r1), abs(r2))
    det = _det3(j00, j01, j02, j10, j11, j12, j20, j21, j22)
    if det == 0.0 or not np.isfinite(det):
        return rn, det, 0.0, 0.0, 0.0
    return (rn, det, _det3(r0, j01, j02, r1, j11, j12, r2, j21, j22) / det,
            _det3(j00, r0, j02, j10, r1, j12, j20, r2, j22) / det,
            _det3(j00, j01, r0, j10, j11, r1, j20, j21, r2) / det)


@njit(cache=True)
def _trilinear_solve(q, X, Y, Z, s, t, u):
    """Newton for the trilinear map of corners ``q (8, 3)`` (frame scaled by the cell size)
    at ``(X, Y, Z)`` from ``(s, t, u)``; ``(converged, s, t, u)`` as
    :func:`hexmap.cell.mapping.trilinear_inverse` (a positive Jacobian at the solution)."""
    prev = np.inf
    for _ in range(TRI_MAX_ITER):
        rn, det, d0, d1, d2 = _newton_step(q, X, Y, Z, s, t, u)
        passed = rn <= TRI_RESIDUAL
        if det == 0.0 or not np.isfinite(det):
            return passed and det > 0.0, s, t, u
        step = max(abs(d0), abs(d1), abs(d2))
        if not np.isfinite(step):
            return False, s, t, u
        if passed and step > TRI_STEP and step >= 0.5 * prev:
            return det > 0.0, s, t, u           # round-off floor: the iterate that passed
        s += d0
        t += d1
        u += d2
        if passed and step <= TRI_STEP:
            return det > 0.0, s, t, u
        prev = step
    return False, s, t, u


@njit(cache=True)
def _trilinear_test(rec, qrec, c, x, y, z):
    """Inside test of a trilinear-fallback cell: its bounding planes first (they hold the
    cell and the reach of the tolerance), then Newton from the centre and, failing that,
    from the 8 octant centres; inside when ``stu`` is within ``[-tol, 1 + tol]``.  The values
    returned are ``s, 1 - s, t, 1 - t, u, 1 - u`` (with ``rec``'s constants ``-1`` the closed
    form gives back ``stu``)."""
    ok, v0, v1, v2, v3, v4, v5 = _plane_test(rec, c, x, y, z)
    if not ok:
        return False, v0, v1, v2, v3, v4, v5
    r = rec[c]
    row = qrec[np.int64(r[31])]
    q = row[:24].reshape((8, 3))
    inv = row[26]
    X = (x - r[0]) * inv
    Y = (y - r[1]) * inv
    Z = (z - r[2]) * inv
    tol = r[3] * inv
    for seed in range(9):
        if seed == 0:
            s = t = u = 0.5
        else:
            s = 0.25 + 0.5 * ((seed - 1) & 1)
            t = 0.25 + 0.5 * (((seed - 1) >> 1) & 1)
            u = 0.25 + 0.5 * (((seed - 1) >> 2) & 1)
        conv, s, t, u = _trilinear_solve(q, X, Y, Z, s, t, u)
        if conv:
            inside = (s >= -tol and s <= 1.0 + tol and t >= -tol and t <= 1.0 + tol
                      and u >= -tol and u <= 1.0 + tol)
            return inside, s, 1.0 - s, t, 1.0 - t, u, 1.0 - u
    return False, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan


@njit(cache=True, inline="always")
def _cell_test(rec, qrec, c, x, y, z):
    """``(ok, deep_ok, six face values)`` of point ``(x, y, z)`` in cell ``c``: the plane test
    of a Theorem 2 cell, :func:`_quadric_test` when ``rec[c, 31] >= 0`` (its ``qrec`` row
    holds the axis), or :func:`_trilinear_test` for a fallback cell (``qrec`` row marked
    ``3``).  ``deep_ok``: the values are distances, so a point deep inside may end the
    search (Theorem 2 only)."""
    if rec[c, 31] < 0:
        ok, v0, v1, v2, v3, v4, v5 = _plane_test(rec, c, x, y, z)
        return ok, True, v0, v1, v2, v3, v4, v5
    if qrec[np.int64(rec[c, 31]), 27] == 3.0:
        ok, v0, v1, v2, v3, v4, v5 = _trilinear_test(rec, qrec, c, x, y, z)
        return ok, False, v0, v1, v2, v3, v4, v5
    ok, v0, v1, v2, v3, v4, v5 = _quadric_test(rec, qrec, c, x, y, z)
    return ok, False, v0, v1, v2, v3, v4, v5


#: Points per block of :func:`locate_points` (a block remembers its last cell).
BLOCK = 256


@njit(cache=True, parallel=True)
def locate_points(points, grid_origin, bin_size, lo, dims, hashed, key_off, keys, bin_off,
                  start, entries, rec, qrec, strict, cell_out, stu_out, ncand_out):
    """Exact inside test + closed-form inverse for every point (parallel over blocks).

    For point ``x`` and candidate cell ``c`` the six distances are
    ``S_f = planes[c, f, 0] + planes[c, f, 1:] . (x - origin[c])``; ``x`` is inside ``c``
    iff ``S_f >= -eps[c]`` for all f (``rec`` packs origin, eps, planes, alpha, beta,
    gamma per cell, :func:`_plane_test`); a Theorem 3 cell (``rec[c, 31] >= 0``) replaces its
    quadric pair by the values of :func:`_quadric_test` (``qrec``).
    Among all cells containing ``x`` the lowest id wins, except that a hit with every
    ``S_f > strict`` ends the search at once: ``strict`` bounds how far any cell's
    tolerance zone reaches outside it, so no other cell of a non-overlapping mesh can
    contain the point (the result is that of the full scan).  Bins list the likeliest
    cell first (:func:`fill_bins`), and a cell whose box (rounded outward within the bin,
    :func:`entry_codes`) does not hold the point is skipped unread: its tolerance zone lies
    in its box, so it cannot contain the point.  Each block of points first tries the cell
    of its previous point (accepted only as a strict hit).  Callers pass points grouped in space
    (:func:`spatial_order`) so that neighbours share cached cell data.  Then
    ``s = S0 / (S0 - alpha S1)``, ``t = S2 / (S2 - beta S3)``, ``u = S4 / (S4 - gamma S5)``.
    Points with a non-finite coordinate get ``-1``.  ``ncand_out`` counts cells tested.
    """
    k = points.shape[0]
    n_levels = bin_size.shape[0]
    n_blocks = (k + BLOCK - 1) // BLOCK
    for blk in prange(n_blocks):
        last = -1
        streak = True       # try the previous cell only while it keeps being the answer
        for q in range(blk * BLOCK, min(k, (blk + 1) * BLOCK)):
            p = q
            x = points[p, 0]
            y = points[p, 1]
            z = points[p, 2]
            best = -1
            tested = 0
            s0 = s1 = s2 = s3 = s4 = s5 = 0.0
            done = not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z))
            if not done and last >= 0 and streak:
                tested += 1
                ok, deep, v0, v1, v2, v3, v4, v5 = _cell_test(rec, qrec, last, x, y, z)
                if ok and deep and min(min(v0, v1), min(min(v2, v3), min(v4, v5))) > strict:
                    best = last
                    s0, s1, s2, s3, s4, s5 = v0, v1, v2, v3, v4, v5
                    done = True
            if not done:
                for L in range(n_levels):
                    if done:
                        break
                    b, pq = _find_bin(x, y, z, L, grid_origin, bin_size, lo, dims, hashed,
                                      key_off, keys)
                    if b < 0:
                        continue
                    g = bin_off[L] + b
                    for e in range(start[g], start[g + 1]):
                        v = entries[e]
                        if not _entry_holds(v, pq):       # outside the cell's box
                            continue
                        c = v & ENTRY_CELL
                        if best >= 0 and c >= best:
                            continue
                        tested += 1
                        ok, deep, v0, v1, v2, v3, v4, v5 = _cell_test(rec, qrec, c, x, y, z)
                        if ok:
                            best = c
                            s0, s1, s2, s3, s4, s5 = v0, v1, v2, v3, v4, v5
                            if deep and min(min(v0, v1), min(min(v2, v3), min(v4, v5))) > strict:
                                done = True
                                break
            cell_out[p] = best
            ncand_out[p] = tested
            if best >= 0:
                streak = best == last
                last = best
                stu_out[p, 0] = s0 / (s0 - rec[best, 28] * s1)
                stu_out[p, 1] = s2 / (s2 - rec[best, 29] * s3)
                stu_out[p, 2] = s4 / (s4 - rec[best, 30] * s5)
            else:
                stu_out[p, 0] = np.nan
                stu_out[p, 1] = np.nan
                stu_out[p, 2] = np.nan


@njit(cache=True, parallel=True)
def locate_points_public(points, grid_origin, bin_size, lo, dims, hashed, key_off, keys,
                         bin_off, start, entries, rec, qrec, strict, public, cell_out, stu_out,
                         ncand_out):
    """:func:`locate_points` on rows in an internal order (the Locator's cells renumbered
    along a Z-order curve): ``cells`` and the rows of ``rec`` are numbered internally and
    ``public (n,)`` gives each row's id in the caller's numbering.  The lowest-id rule
    compares those ids (read only once a cell has been found) and ``cell_out`` gets them;
    the rest is :func:`locate_points`' (a kernel of its own, so that locate_points stays
    the code it was: one kernel with a branch for the identity ran ~20% slower there).
    """
    k = points.shape[0]
    n_levels = bin_size.shape[0]
    n_blocks = (k + BLOCK - 1) // BLOCK
    for blk in prange(n_blocks):
        last = -1
        streak = True       # try the previous cell only while it keeps being the answer
        for q in range(blk * BLOCK, min(k, (blk + 1) * BLOCK)):
            p = q
            x = points[p, 0]
            y = points[p, 1]
            z = points[p, 2]
            best = -1
            best_id = np.int64(-1)      # best's public id
            tested = 0
            s0 = s1 = s2 = s3 = s4 = s5 = 0.0
            done = not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z))
            if not done and last >= 0 and streak:
                tested += 1
                ok, deep, v0, v1, v2, v3, v4, v5 = _cell_test(rec, qrec, last, x, y, z)
                if ok and deep and min(min(v0, v1), min(min(v2, v3), min(v4, v5))) > strict:
                    best = last
                    best_id = np.int64(public[last])
                    s0, s1, s2, s3, s4, s5 = v0, v1, v2, v3, v4, v5
                    done = True
            if not done:
                for L in range(n_levels):
                    if done:
                        break
                    b, pq = _find_bin(x, y, z, L, grid_origin, bin_size, lo, dims, hashed,
                                      key_off, keys)
                    if b < 0:
                        continue
                    g = bin_off[L] + b
                    for e in range(start[g], start[g + 1]):
                        v = entries[e]
                        if not _entry_holds(v, pq):       # outside the cell's box
                            continue
                        c = v & ENTRY_CELL
                        if best >= 0:
                            cid = np.int64(public[c])
                            if cid >= best_id:
                                continue
                        tested += 1
                        ok, deep, v0, v1, v2, v3, v4, v5 = _cell_test(rec, qrec, c, x, y, z)
                        if ok:
                            best = c
                            best_id = np.int64(public[c])
                            s0, s1, s2, s3, s4, s5 = v0, v1, v2, v3, v4, v5
                            if deep and min(min(v0, v1), min(min(v2, v3), min(v4, v5))) > strict:
                                done = True
                                break
            cell_out[p] = best_id
            ncand_out[p] = tested
            if best >= 0:
                streak = best == last
                last = best
                stu_out[p, 0] = s0 / (s0 - rec[best, 28] * s1)
                stu_out[p, 1] = s2 / (s2 - rec[best, 29] * s3)
                stu_out[p, 2] = s4 / (s4 - rec[best, 30] * s5)
            else:
                stu_out[p, 0] = np.nan
                stu_out[p, 1] = np.nan
                stu_out[p, 2] = np.nan


@njit(cache=True, inline="always")
def _trilinear_basis(s, t, u):
    """The 8 trilinear Bernstein polynomials at ``(s, t, u)`` in VTK corner order
    (``reference.IJK``: 000, 100, 110, 010, 001, 101, 111, 011), as
    ``hexmap.cell.mapping.bernstein``."""
    a0 = 1.0 - s
    b0 = 1.0 - t
    c0 = 1.0 - u
    return (a0 * b0 * c0, s * b0 * c0, s * t * c0, a0 * t * c0,
            a0 * b0 * u, s * b0 * u, s * t * u, a0 * t * u)


@njit(cache=True, inline="always")
def _det3(a, b, c, d, e, f, g, h, i):
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


@njit(cache=True, parallel=True)
def trilinear_newton(points, cell_ids, stu0, corners, origin, size, max_iter, step_tol,
                     stu_out, iters_out, conv_out):
    """Newton for the trilinear map ``X(s,t,u) = sum_v B_v(s,t,u) p_v`` (all weights 1).

    Solves ``X(stu) = x`` in cell ``cell_ids[p]`` from ``stu0[p]``, in coordinates
    relative to ``origin[c]``: ``stu <- stu + J^{-1} (x - X(stu))`` with ``J = dX/dstu``
    (analytic), until the residual is below ``1e-13 size[c]`` and the step's max norm is
    ``<= step_tol`` or no longer shrinks (convergence), or ``max_iter`` steps (not converged).
    A step that stops shrinking at a residual already below tolerance is round-off: with an
    ill-conditioned ``J`` (thin cells, points on a face where ``det J`` is small) the step's
    noise ``|J^-1| eps size`` can exceed ``step_tol``, so Newton would otherwise wander at
    ``~1e-14`` for ``max_iter`` steps and report a solved point as unconverged; the iterate
    whose residual passed is kept.  A singular ``J`` at a point whose residual passes is
    converged too.
    """
    k = points.shape[0]
    for p in prange(k):
        c = cell_ids[p]
        if c < 0:
            stu_out[p, 0] = np.nan
            stu_out[p, 1] = np.nan
            stu_out[p, 2] = np.nan
            iters_out[p] = 0
            conv_out[p] = False
            continue
        q = np.empty((8, 3))
        for v in range(8):
            for a in range(3):
                q[v, a] = corners[c, v, a] - origin[c, a]
        xl = np.empty(3)
        for a in range(3):
            xl[a] = points[p, a] - origin[c, a]
        s = stu0[p, 0]
        t = stu0[p, 1]
        u = stu0[p, 2]
        done = False
        it = 0
        res_tol = 1e-13 * size[c]
        prev_step = np.inf
        while it < max_iter:
            rn, det, d0, d1, d2 = _newton_step(q, xl[0], xl[1], xl[2], s, t, u)
            if det == 0.0 or not np.isfinite(det):
                done = rn <= res_tol
                break
            step = max(abs(d0), abs(d1), abs(d2))
            it += 1
            if rn <= res_tol and step > step_tol and step >= 0.5 * prev_step:
                done = True             # round-off floor: keep the iterate that passed
                break
            s += d0
            t += d1
            u += d2
            if step <= step_tol and rn <= res_tol:
                done = True
                break
            prev_step = step
        stu_out[p, 0] = s
        stu_out[p, 1] = t
        stu_out[p, 2] = u
        iters_out[p] = it
        conv_out[p] = done


@njit(cache=True, parallel=True)
def interpolate(cell_ids, stu, weights, rational, cells, values, fill, out):
    """``out[p] = sum_v R_v(stu[p]) values[cells[c, v]]`` with ``c = cell_ids[p]``.

    ``R_v = B_v`` (trilinear Bernstein basis at VTK corner v's (i, j, k)) or, when
    ``rational``, ``w_v B_v / sum_u w_u B_u`` with ``w = weights[c]``.  ``values (p_src, m)``;
    rows with ``c < 0`` get ``fill``.
    """
    k = cell_ids.shape[0]
    m = values.shape[1]
    for p in prange(k):
        c = cell_ids[p]
        if c < 0:
            for j in range(m):
                out[p, j] = fill
            continue
        bw = _trilinear_basis(stu[p, 0], stu[p, 1], stu[p, 2])
        scale = 1.0
        if rational:
            tot = 0.0
            for v in range(8):
                tot += bw[v] * weights[c, v]
            scale = 1.0 / tot
        for j in range(m):
            acc = 0.0
            for v in range(8):
                wv = weights[c, v] if rational else 1.0
                acc += bw[v] * wv * values[cells[c, v], j]
            out[p, j] = acc * scale


@njit(cache=True, parallel=True)
def gather_cells(cell_ids, values, fill, out):
    """``out[p] = values[cell_ids[p]]`` (``fill`` where ``cell_ids[p] < 0``); 2-D values."""
    m = values.shape[1]
    for p in prange(cell_ids.shape[0]):
        c = cell_ids[p]
        for j in range(m):
            out[p, j] = values[c, j] if c >= 0 else fill


@njit(cache=True, parallel=True)
def map_sorted(order, pts, cell, stu, corners, origin, weights, out, cell_out):
    """``out[order[q]] = phi_c(stu[q])`` with the rational map of cell ``c = cell[q]``
    (``corners[c]``, ``weights[c]``, evaluated relative to ``origin[c]``), as
    ``hexmap.forward``; points in no cell (``c < 0``) are copied.  ``cell_out[order[q]] = c``."""
    for q in prange(order.shape[0]):
        p = order[q]
        c = cell[q]
        cell_out[p] = c
        if c < 0:
            for a in range(3):
                out[p, a] = pts[q, a]
            continue
        bw = _trilinear_basis(stu[q, 0], stu[q, 1], stu[q, 2])
        den = 0.0
        x = 0.0
        y = 0.0
        z = 0.0
        for v in range(8):
            wb = weights[c, v] * bw[v]
            den += wb
            x += wb * (corners[c, v, 0] - origin[c, 0])
            y += wb * (corners[c, v, 1] - origin[c, 1])
            z += wb * (corners[c, v, 2] - origin[c, 2])
        out[p, 0] = x / den + origin[c, 0]
        out[p, 1] = y / den + origin[c, 1]
        out[p, 2] = z / den + origin[c, 2]


@njit(cache=True)
def _polytope_distance(x, y, z, c, corners, origin, planes, eps, edges):
    """Distance from ``(x, y, z)`` to cell ``c``'s convex polytope, and its foot: the loop
    form of :func:`hexmap.cell.geometry.polytope_distances` (vertices, clamped edges, face
    projections that satisfy the other five planes within ``eps``; 0 inside).  The first
    candidate at the smallest distance gives the foot; a candidate's square root (and a face
    projection's test of the other planes) is taken only where its squared distance is
    below the best one's, which changes no value."""
    ox = origin[c, 0]
    oy = origin[c, 1]
    oz = origin[c, 2]
    px = x - ox
    py = y - oy
    pz = z - oz
    e = eps[c]
    inside = True
    for f in range(6):
        if planes[c, f, 0] + planes[c, f, 1] * px + planes[c, f, 2] * py \
                + planes[c, f, 3] * pz < -e:
            inside = False
            break
    if inside:
        return 0.0, x, y, z
    best = np.inf
    best2 = np.inf
    fx = fy = fz = 0.0
    for v in range(8):
        ax = corners[c, v, 0] - ox
        ay = corners[c, v, 1] - oy
        az = corners[c, v, 2] - oz
        d2 = (ax - px) ** 2 + (ay - py) ** 2 + (az - pz) ** 2
        if d2 < best2:                  # sqrt is monotone: no nearer candidate is skipped
            d = np.sqrt(d2)
            if d < best:
                best, best2, fx, fy, fz = d, d2, ax, ay, az
    for k in range(edges.shape[0]):
        a = edges[k, 0]
        b = edges[k, 1]
        ax = corners[c, a, 0] - ox
        ay = corners[c, a, 1] - oy
        az = corners[c, a, 2] - oz
        ux = corners[c, b, 0] - ox - ax
        uy = corners[c, b, 1] - oy - ay
        uz = corners[c, b, 2] - oz - az
        uu = ux * ux + uy * uy + uz * uz
        t = ((px - ax) * ux + (py - ay) * uy + (pz - az) * uz) / uu if uu > 0 else 0.0
        t = min(max(t, 0.0), 1.0)
        qx = ax + t * ux
        qy = ay + t * uy
        qz = az + t * uz
        d2 = (qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2
        if d2 < best2:
            d = np.sqrt(d2)
            if d < best:
                best, best2, fx, fy, fz = d, d2, qx, qy, qz
    for f in range(6):
        s = planes[c, f, 0] + planes[c, f, 1] * px + planes[c, f, 2] * py + planes[c, f, 3] * pz
        qx = px - s * planes[c, f, 1]
        qy = py - s * planes[c, f, 2]
        qz = pz - s * planes[c, f, 3]
        d2 = (qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2
        if not d2 < best2:
            continue
        ok = True
        for g in range(6):
            if g != f and planes[c, g, 0] + planes[c, g, 1] * qx + planes[c, g, 2] * qy \
                    + planes[c, g, 3] * qz < -e:
                ok = False
                break
        if ok:
            d = np.sqrt(d2)
            if d < best:
                best, best2, fx, fy, fz = d, d2, qx, qy, qz
    return best, fx + ox, fy + oy, fz + oz


def _serial_twin(kernel, name):
    """The same source as ``kernel`` compiled without ``parallel`` (``prange`` runs as
    ``range``) under its own name, so that its on-disk cache entries are its own: small
    inputs then pay no parallel-region launch (0.3 ms with workqueue, ~10 ms with omp on a
    busy machine, per region)."""
    import types

    f = kernel.py_func
    code = f.__code__.replace(co_name=name, co_qualname=name)
    g = types.FunctionType(code, f.__globals__, name, f.__defaults__, f.__closure__)
    g.__qualname__, g.__module__, g.__doc__ = name, f.__module__, f.__doc__
    return njit(cache=True)(g)


#: :func:`locate_points` run serially, for a few points (``Locator.SERIAL_POINTS``).
locate_points_serial = _serial_twin(locate_points, "locate_points_serial")
#: :func:`locate_points_public` run serially.
locate_points_public_serial = _serial_twin(locate_points_public, "locate_points_public_serial")


@njit(cache=True, inline="always")
def _gap2(x, y, z, box, i):
    """Squared distance from ``(x, y, z)`` to the box ``box[i] = (lx, ly, lz, hx, hy, hz)``:
    an empty box (lo > hi) is infinitely far."""
    gx = max(max(box[i, 0] - x, x - box[i, 3]), 0.0)
    gy = max(max(box[i, 1] - y, y - box[i, 4]), 0.0)
    gz = max(max(box[i, 2] - z, z - box[i, 5]), 0.0)
    return gx * gx + gy * gy + gz * gz


@njit(cache=True, inline="always")
def _wedge2(sa, sg, a, g, c, planes):
    """Squared distance from the point to the wedge ``S_a >= 0, S_g >= 0`` of cell ``c``'s
    planes ``a`` (violated: ``sa < 0``) and ``g`` at values ``sa, sg``: the distance to the
    edge line, or to either plane where the projection onto it satisfies the other; -1 for
    near parallel planes (no bound)."""
    cs = planes[c, a, 1] * planes[c, g, 1] + planes[c, a, 2] * planes[c, g, 2] \
        + planes[c, a, 3] * planes[c, g, 3]
    sn = 1.0 - cs * cs
    if sn < 1e-6:
        return -1.0
    d2 = (sa * sa + sg * sg - 2.0 * sa * sg * cs) / sn        # the edge line
    if sg - sa * cs >= 0.0:                 # the projection onto a is in g
        d2 = min(d2, sa * sa)
    if sg < 0.0 and sa - sg * cs >= 0.0:    # the projection onto g is in a
        d2 = min(d2, sg * sg)
    return d2


@njit(cache=True, inline="always")
def _plane_beyond(x, y, z, c, origin, planes, slack, thr, v, vi):
    """Whether the plane bound of cell ``c`` exceeds ``thr``: a lower bound of the distance
    from ``(x, y, z)`` to every point that :func:`_polytope_distance` may return for ``c``.
    Those satisfy ``S_f >= -slack`` for all six faces, so each lies in the wedge of any two
    of these half-spaces; the bound is the largest distance to such a wedge over the pairs
    ``(a, g)`` with ``a`` violated (:func:`_wedge2`; at least the most violated plane's
    value; 0 inside).  The pairs of violated planes are tried first and the test stops at
    the first that exceeds ``thr``: the decision is that of the whole maximum.  ``v (6,)``,
    ``vi (6,)``: scratch."""
    px = x - origin[c, 0]
    py = y - origin[c, 1]
    pz = z - origin[c, 2]
    nv = 0
    lo = 0.0
    for f in range(6):
        s = planes[c, f, 0] + planes[c, f, 1] * px + planes[c, f, 2] * py \
            + planes[c, f, 3] * pz + slack
        v[f] = s
        if s < 0.0:
            vi[nv] = f
            nv += 1
            lo = min(lo, s)
    best = lo * lo
    if best == 0.0:
        return False
    if np.sqrt(best) > thr:
        return True
    for i in range(nv):                     # violated pairs (each once)
        a = vi[i]
        for j in range(i + 1, nv):
            d2 = _wedge2(v[a], v[vi[j]], a, vi[j], c, planes)
            if d2 > best:
                best = d2
                if np.sqrt(best) > thr:
                    return True
    for i in range(nv):                     # a violated plane and a satisfied one
        a = vi[i]
        for g in range(6):
            if v[g] < 0.0:
                continue
            d2 = _wedge2(v[a], v[g], a, g, c, planes)
            if d2 > best:
                best = d2
                if np.sqrt(best) > thr:
                    return True
    return False


@njit(cache=True, inline="always")
def _try_cell(x, y, z, q, best, best_c, bx, by, bz, tree_cells, cell_box, slack, corners,
              origin, planes, eps, edges, v, vi):
    """Measure the cell at tree position ``q`` unless a bound puts it beyond ``best``
    (box, then :func:`_plane_beyond` by more than round-off, ``1e-8`` relative); returns the
    updated ``(best, best_c, foot)``, ties to the lower cell id.  ``v``, ``vi``: scratch."""
    if _gap2(x, y, z, cell_box, q) > best * best:
        return best, best_c, bx, by, bz
    c = tree_cells[q]
    if c == best_c or _plane_beyond(x, y, z, c, origin, planes, slack[c], best * (1.0 + 1e-8),
                                    v, vi):
        return best, best_c, bx, by, bz
    d, fx, fy, fz = _polytope_distance(x, y, z, c, corners, origin, planes, eps, edges)
    if d < best or (d == best and c < best_c):
        return d, c, fx, fy, fz
    return best, best_c, bx, by, bz


@njit(cache=True, inline="always")
def _tree_search(x, y, z, best, best_c, bx, by, bz, stack, stack_gap, node_box, leaf_size,
                 tree_cells, cell_box, slack, corners, origin, planes, eps, edges, v, vi):
    """Depth-first search of the box tree from the bound ``best`` (nearer child first)."""
    n_cells = tree_cells.shape[0]
    n_leaf = (node_box.shape[0] + 1) // 2
    top = 0
    stack[0] = 0
    stack_gap[0] = 0.0
    while top >= 0:
        node = stack[top]
        g = stack_gap[top]
        top -= 1
        if g > best * best:
            continue
        if node >= n_leaf - 1:
            j = node - (n_leaf - 1)
            for q in range(j * leaf_size, min((j + 1) * leaf_size, n_cells)):
                best, best_c, bx, by, bz = _try_cell(x, y, z, q, best, best_c, bx, by, bz,
                                                     tree_cells, cell_box, slack, corners,
                                                     origin, planes, eps, edges, v, vi)
        else:
            a = 2 * node + 1
            ga = _gap2(x, y, z, node_box, a)
            gb = _gap2(x, y, z, node_box, a + 1)
            if ga <= gb:                # the nearer child on top of the stack
                near, g_near, far, g_far = a, ga, a + 1, gb
            else:
                near, g_near, far, g_far = a + 1, gb, a, ga
            if g_far <= best * best:
                top += 1
                stack[top] = far
                stack_gap[top] = g_far
            if g_near <= best * best:
                top += 1
                stack[top] = near
                stack_gap[top] = g_near
    return best, best_c, bx, by, bz


@njit(cache=True, inline="always")
def _box_box_gap2(box, i, lx, ly, lz, hx, hy, hz):
    """Squared distance between the box ``box[i]`` and the box ``(lx, ly, lz)-(hx, hy, hz)``."""
    gx = max(max(box[i, 0] - hx, lx - box[i, 3]), 0.0)
    gy = max(max(box[i, 1] - hy, ly - box[i, 4]), 0.0)
    gz = max(max(box[i, 2] - hz, lz - box[i, 5]), 0.0)
    return gx * gx + gy * gy + gz * gz


@njit(cache=True)
def _tree_collect(lx, ly, lz, hx, hy, hz, reach2, stack, node_box, leaf_size, cell_box, out,
                  out_gap):
    """Tree positions of the cells whose box lies within ``sqrt(reach2)`` of the box
    ``(lx, ly, lz)-(hx, hy, hz)``, in ``out``, and their squared gaps in ``out_gap``, nearest
    first; returns their count, or -1 where they would not fit."""
    n_cells = cell_box.shape[0]
    n_leaf = (node_box.shape[0] + 1) // 2
    n = 0
    top = 0
    stack[0] = 0
    while top >= 0:
        node = stack[top]
        top -= 1
        if _box_box_gap2(node_box, node, lx, ly, lz, hx, hy, hz) > reach2:
            continue
        if node >= n_leaf - 1:
            j = node - (n_leaf - 1)
            for q in range(j * leaf_size, min((j + 1) * leaf_size, n_cells)):
                g = _box_box_gap2(cell_box, q, lx, ly, lz, hx, hy, hz)
                if g <= reach2:
                    if n == out.shape[0]:
                        return -1
                    out[n] = q
                    out_gap[n] = g
                    n += 1
        else:
            top += 1
            stack[top] = 2 * node + 2
            top += 1
            stack[top] = 2 * node + 1
    if n > 1:
        o = np.argsort(out_gap[:n])
        q_sorted = out[:n][o]
        g_sorted = out_gap[:n][o]
        out[:n] = q_sorted
        out_gap[:n] = g_sorted
    return n


@njit(cache=True, parallel=True)
def near_cell_bounds(corners, origin, planes, lo, hi, lowest, norm2):
    """Per cell, in one pass (:class:`hexmap.query.locator.NearTree`'s cell rows): ``lo, hi
    (n, 3)`` the box of its 8 corners; ``lowest (n,)`` the smallest face value
    ``S_f = a0 + a1 x + a2 y + a3 z`` (in the frame of ``origin``) of its corners, how far
    they lie beyond its own face planes; ``norm2 (n,)`` the largest squared length of its
    face normals.  A NaN corner, or a plane coefficient that is not finite, gives NaN."""
    n = corners.shape[0]
    for c in prange(n):
        bad = False
        for a in range(3):
            l = corners[c, 0, a]
            h = l
            for v in range(1, 8):
                x = corners[c, v, a]
                l = min(l, x)
                h = max(h, x)
                bad |= x != x
            lo[c, a] = l
            hi[c, a] = h
        if bad:
            lo[c, :] = np.nan
            hi[c, :] = np.nan
        low = np.inf
        nn = 0.0
        for f in range(6):
            p0 = planes[c, f, 0]
            p1 = planes[c, f, 1]
            p2 = planes[c, f, 2]
            p3 = planes[c, f, 3]
            if not (np.isfinite(p0) and np.isfinite(p1) and np.isfinite(p2)
                    and np.isfinite(p3)):
                bad = True
            nn = max(nn, p1 * p1 + p2 * p2 + p3 * p3)
            for v in range(8):
                s = p0 + p1 * (corners[c, v, 0] - origin[c, 0]) \
                    + p2 * (corners[c, v, 1] - origin[c, 1]) \
                    + p3 * (corners[c, v, 2] - origin[c, 2])
                low = min(low, s)
                bad |= s != s
        lowest[c] = np.nan if bad else low
        norm2[c] = np.nan if bad else nn


#: nearest_tree: most points that share one candidate list, and its longest length.
NEAR_GROUP = 64
NEAR_CANDIDATES = 512


@njit(cache=True, parallel=True)
def nearest_tree(points, node_box, leaf_size, tree_cells, cell_box, slack, cell_extent,
                 corners, origin, planes, eps, edges, n_runs, cell_out, dist_out, foot_out):
    """The cell nearest to each point, by a search of a box tree.

    The tree (:class:`hexmap.query.locator.NearTree`) is complete and in heap order: node
    ``k`` has children ``2k+1`` and ``2k+2``; its ``P`` leaves (``P`` a power of two) are
    nodes ``P-1 .. 2P-2``, leaf ``j`` holding the cells
    ``tree_cells[j*leaf_size : (j+1)*leaf_size]`` (clipped to the cell count; padding leaves
    are empty boxes).  ``node_box (2P-1, 6)`` bounds the corners of its cells,
    ``cell_box (n, 6)`` is each cell's corners' box in tree order.

    A cell is measured exactly (:func:`_polytope_distance`) unless a lower bound of its
    distance exceeds the best distance so far: its box (squared, strictly: ties are
    measured), or its face-plane bound (:func:`_plane_beyond`) by more than round-off
    (``1e-8`` relative).  Ties go to the lowest cell id, so the answer does not depend on
    the order cells are measured in.
    The first point ``x0`` of a group is searched depth first (nearer child first) from the
    bound of the previous point's cell (callers sort the points in space), finding ``d0``;
    the points that follow it within ``rho = max(cell_extent, d0 / 4)`` (at most
    NEAR_GROUP) are each nearer than ``d0 + rho`` to that cell, so they measure only the
    cells whose box is within ``d0 + rho`` of the group's box, collected once, nearest
    first, so that a point stops at the first beyond its best distance (at most
    NEAR_CANDIDATES, else each point searches the tree); a point whose best distance ends
    beyond ``d0 + rho`` searches the tree too, so the list is only a shortcut.  Where every distance overflows (a
    point beyond ~1e154), cell 0 at an infinite distance, as the numpy reference keeps.
    Points are split in ``n_runs`` runs (one per thread).  The numpy reference is
    ``Locator(engine="numpy")._nearest`` (ball queries on a k-d tree of centroids).
    """
    k = points.shape[0]
    n_runs = max(min(k, n_runs), 1)
    for run in prange(n_runs):
        stack = np.empty(128, dtype=np.int64)
        stack_gap = np.empty(128)
        cand = np.empty(NEAR_CANDIDATES, dtype=np.int64)
        cand_gap = np.empty(NEAR_CANDIDATES)
        pv = np.empty(6)                # plane values, scratch of _plane_beyond
        pvi = np.empty(6, dtype=np.int64)
        end = (run + 1) * k // n_runs
        p = run * k // n_runs
        first = p
        while p < end:
            x = points[p, 0]
            y = points[p, 1]
            z = points[p, 2]
            best = np.inf
            best_c = -1
            bx = by = bz = np.nan
            if p > first and cell_out[p - 1] >= 0:
                best_c = cell_out[p - 1]
                best, bx, by, bz = _polytope_distance(x, y, z, best_c, corners, origin,
                                                      planes, eps, edges)
                if not best < np.inf:
                    best_c = -1
                    best = np.inf
            best, best_c, bx, by, bz = _tree_search(x, y, z, best, best_c, bx, by, bz, stack,
                                                    stack_gap, node_box, leaf_size, tree_cells,
                                                    cell_box, slack, corners, origin, planes,
                                                    eps, edges, pv, pvi)
            if best_c < 0:          # every distance overflowed
                best_c = 0
                best, bx, by, bz = _polytope_distance(x, y, z, 0, corners, origin, planes,
                                                      eps, edges)
            cell_out[p] = best_c
            dist_out[p] = best
            foot_out[p, 0] = bx
            foot_out[p, 1] = by
            foot_out[p, 2] = bz
            # the group of the points that follow within rho of this one
            rho = max(cell_extent, 0.25 * best)
            e = p + 1
            lx = hx = x
            ly = hy = y
            lz = hz = z
            while e < end and e - p < NEAR_GROUP and best < np.inf:
                u = points[e, 0]
                v = points[e, 1]
                w = points[e, 2]
                if not (u - x) ** 2 + (v - y) ** 2 + (w - z) ** 2 <= rho * rho:
                    break
                lx = min(lx, u)
                hx = max(hx, u)
                ly = min(ly, v)
                hy = max(hy, v)
                lz = min(lz, w)
                hz = max(hz, w)
                e += 1
            n_cand = -1
            if e > p + 1:
                reach = (best + rho) * (1.0 + 1e-8)
                n_cand = _tree_collect(lx, ly, lz, hx, hy, hz, reach * reach, stack, node_box,
                                       leaf_size, cell_box, cand, cand_gap)
            for i in range(p + 1, e):
                x = points[i, 0]
                y = points[i, 1]
                z = points[i, 2]
                best_c = cell_out[i - 1]
                best, bx, by, bz = _polytope_distance(x, y, z, best_c, corners, origin,
                                                      planes, eps, edges)
                for m in range(n_cand):     # n_cand < 0 (too many): no list, the tree
                    if cand_gap[m] > best * best:       # and so are the rest
                        break
                    best, best_c, bx, by, bz = _try_cell(x, y, z, cand[m], best, best_c, bx,
                                                         by, bz, tree_cells, cell_box, slack,
                                                         corners, origin, planes, eps, edges,
                                                         pv, pvi)
                if n_cand < 0 or not best * best <= reach * reach:
                    # no list, or farther than it reaches (a cell's measured distance need
                    # not be 1-Lipschitz where its faces are warped): search the whole tree
                    best, best_c, bx, by, bz = _tree_search(
                        x, y, z, best, best_c, bx, by, bz, stack, stack_gap, node_box,
                        leaf_size, tree_cells, cell_box, slack, corners, origin, planes, eps,
                        edges, pv, pvi)
                cell_out[i] = best_c
                dist_out[i] = best
                foot_out[i, 0] = bx
                foot_out[i, 1] = by
                foot_out[i, 2] = bz
            p = e

"""The multi-level bin index of :class:`hexmap.Locator`: which cells to test for a point.

Every cell's bounding box (grown by the largest displacement of its corners when its faces
move out by the tolerance) goes into *one* level of a hierarchy of uniform bin grids: level
``L`` has bins of size ``b_L = b_top / 2^L`` (counted down from the largest cell) and holds
the cells with ``b_L / 2 < bin_scale * extent <= b_L`` (``extent`` the box's longest side),
so a cell touches at most ``(1 + ceil(1 / bin_scale))^3`` bins of its level and a bin holds a
bounded number of cells however the cell sizes vary across the mesh; a thin cell (slab or
needle) takes a finer level instead (:data:`ANISO_ENTRIES`).  Entries whose bin lies
entirely beyond one of the cell's face planes are dropped, and each bin lists its likeliest
cell first.  A query visits one bin per non-empty level.  Dense levels are arrays over the
level's bounding box; a level whose cells are sparse in that box is hashed (sorted keys,
binary search).  See ``docs/locate.md`` for measurements.
"""

import numpy as np

from hexmap.cell import reference as ref

from ._layout import ENTRY_CELL, ENTRY_WHOLE, KEY_WRAP


def tolerance_margins(planes, eps):
    """How far the corners of each cell move when its faces move out by ``eps``.

    Parameters
    ----------
    planes : (n, 6, 4) float, unit normals
    eps : (n,) float

    Returns
    -------
    (n,) float
        ``eps * max_v |N_v^{-1} (1, 1, 1)|_inf`` with ``N_v`` the 3x3 matrix of the normals
        of the three faces at corner ``v`` (:func:`hexmap.query._kernels.corner_growth`).
    """
    from hexmap import _kernel_cache
    from hexmap.cell.geometry import COMPILED_MIN_CELLS
    planes = np.ascontiguousarray(planes, dtype=np.float64)
    if len(planes) < COMPILED_MIN_CELLS or not _kernel_cache.ready(["margins"]):
        from ._numpy_build import corner_growth as numpy_growth  # no compile for it
        return eps * numpy_growth(planes)
    from ._kernels import corner_growth
    return eps * corner_growth(planes, np.ascontiguousarray(ref.FACES_CONTAINING))


#: Memory cap (entries per cell) of the single-level grid used for comparison.
SINGLE_LEVEL_ENTRIES = 32

#: Default bins (``bin_scale=None``): a level whose cells fill their boxes (a box grid's
#: cells touch ~8 bins each at bins of their size: more than FULL_BINS bins per cell, on
#: average over a sample of FULL_SAMPLE of its cells) takes bins FULL_GROWTH times larger.
#: The entries' boxes keep the cells tested per point about the same there (1e6-cell box
#: grid: 1.02 -> 1.10) while the index shrinks from 7.8 to 4.6 entries per cell (324 -> 295
#: bytes per cell in all); other levels (projective grids: ~5 bins per cell, tet splits and
#: graded meshes ~2-4) keep bins of their cells' size, where larger ones test more cells.
FULL_BINS = 6.5
FULL_GROWTH = 1.5
FULL_SAMPLE = 4096


#: A cell whose box is thin (its shortest side under ANISO_RATIO of its longest) goes to
#: the finest level at which its box would span at most ANISO_ENTRIES bins on average
#: (``prod(side / h + 1)``), not to the level of its longest side: a needle or a slab in
#: bins of its length shares them with every thin cell beside it (a graded box grid's
#: coarse bins held ~300 entries a point), while in finer bins it takes a few entries more.
ANISO_ENTRIES = 6.0
ANISO_RATIO = 0.25


def _finer_for_thin_cells(level, lo_box, hi_box, extent, base, bin_scale):
    """Move the thin cells of ``level (n,)`` to finer levels, in place (see
    :data:`ANISO_ENTRIES`), and return the level grid's base (moved down where a thin cell
    goes finer than any cell's own level).  At its own level a box's longest side is over
    half a bin, so ``2^j`` times finer bins give it more than ``2^(j-1) + 1`` bins along
    that side alone: ``j < log2(2 * ANISO_ENTRIES)`` levels finer at most, each tried on
    columns."""
    # column by column: numpy's axis-1 reductions of (n, 3) arrays are ~10x slower
    with np.errstate(invalid="ignore"):
        side = hi_box - lo_box
        shortest = np.minimum(np.minimum(side[:, 0], side[:, 1]), side[:, 2])
        thin = np.flatnonzero(shortest < ANISO_RATIO * extent)
    if not len(thin):
        return base
    lv = level[thin]
    h = np.ldexp(base / bin_scale, lv)          # each thin cell's bin at its own level
    r = side[thin].T / h
    steps = np.zeros(len(thin), dtype=np.int64)
    for j in range(1, int(np.ceil(np.log2(2 * ANISO_ENTRIES)))):
        m = 2.0 ** j
        with np.errstate(invalid="ignore"):
            ok = (r[0] * m + 1.0) * (r[1] * m + 1.0) * (r[2] * m + 1.0) <= ANISO_ENTRIES
        steps += ok                     # the spans grow with j: the ok ones are the first
    level[thin] = lv - steps
    finest = int(level.min())
    if finest < 0:                      # finer than the finest cell's level
        level -= finest
        base *= 2.0 ** finest
    return base


def _fills_bins(ids, lo_box, hi_box, origin, h):
    """Whether the cells ``ids`` touch more than :data:`FULL_BINS` bins of side ``h`` each,
    on average over a sample of them (their boxes' bin ranges, before any face test)."""
    s = ids[::max(1, len(ids) // FULL_SAMPLE)]
    if not len(s):
        return False
    with np.errstate(invalid="ignore"):
        span = np.floor((hi_box[s] - origin) / h) - np.floor((lo_box[s] - origin) / h) + 1
    span = span[np.isfinite(span).all(axis=1)]
    return bool(len(span)) and float(span.prod(axis=1).mean()) > FULL_BINS


class CellIndex:
    """The multi-level bin index (see module docstring); arrays consumed by the kernels.

    ``lo_box, hi_box (n, 3)``: the cells' grown bounding boxes (``extent (n,)``, their
    longest sides, and ``bounds (6,)``, lo's minimum and hi's maximum, when the caller has
    them: :func:`hexmap.query._kernels.grow_boxes`); ``rec``: the locator's row
    per cell (origin, eps and face planes, :func:`hexmap.query._kernels.cell_records`), which
    prunes bins beyond a face.  ``start`` (the first entry of each bin) is int32 when the
    entries fit, so a bin costs 4 bytes; an entry costs 8 (``entries``, int64: the cell id
    and the cell's box within the bin, :func:`hexmap.query._kernels.entry_codes`, which
    lets the kernel skip a cell whose box misses the point without reading its row).
    ``compiled``
    False builds the same arrays with the numpy twins of the kernels
    (:mod:`hexmap.query._numpy_build`), for small meshes.
    """

    def __init__(self, lo_box, hi_box, rec, bin_scale=None, single_level=False, extent=None,
                 bounds=None, compiled=True):
        n = len(lo_box)
        auto = bin_scale is None
        if auto:
            bin_scale = 1.0
        if extent is None:          # the longest side of each box, and the boxes' bounds
            extent = (hi_box - lo_box).max(axis=1)
        if bounds is None:
            bounds = np.concatenate([lo_box.min(axis=0), hi_box.max(axis=0)])
        extent = np.maximum(extent, np.finfo(float).tiny, out=extent)
        self.grid_origin = bounds[:3].copy()
        if single_level:                # the plain uniform grid, for benchmarks only
            # Bins of the median cell's size, grown until the grid holds at most
            # SINGLE_LEVEL_ENTRIES entries per cell (big cells would fill memory otherwise).
            level = np.zeros(n, dtype=np.int64)
            base = float(np.median(extent)) * bin_scale
            span = hi_box - lo_box
            while (np.prod(np.floor(span / base) + 2, axis=1).sum()
                   > SINGLE_LEVEL_ENTRIES * n):
                base *= 1.25
        else:
            # Levels are counted down from the largest cell, so that a mesh whose cell
            # extents vary by less than 2x has one level.
            top = float(extent.max()) * bin_scale
            n_lev = int(np.ceil(np.log2(extent.max() / extent.min()))) if n else 0
            base = top / 2.0 ** n_lev
            level = np.ceil(np.log2(extent * bin_scale / base) - 1e-9).astype(np.int64)
            level = np.clip(level, 0, n_lev)
            if ANISO_ENTRIES:
                base = _finer_for_thin_cells(level, lo_box, hi_box, extent, base, bin_scale)
        populations = np.bincount(level)
        used = np.flatnonzero(populations)
        used = used[np.argsort(-populations[used], kind="stable")]  # most populous first
        sizes, los, dims, hashed, key_off, keys, bin_off = [], [], [], [], [0], [], [0]
        starts, cell_lists = [], []
        if compiled:
            from numba import get_num_threads

            from ._kernels import entry_codes, fill_bins, level_bins, level_entries, sort_bins
            max_parts = 2 * get_num_threads()     # runs of cells per counting pass
            if lo_box.flags.c_contiguous or hi_box.flags.c_contiguous:
                # one cell: its (1, 3) views are contiguous, which numba types as another
                # signature than the strided views of every other mesh (a second compile of
                # level_bins and level_entries, ~35 s).  Rows past the ids are never read.
                two = np.zeros((max(n, 2), 6))
                two[:n, :3], two[:n, 3:] = lo_box, hi_box
                lo_box, hi_box = two[:, :3], two[:, 3:]
        else:                            # a small mesh: numba's import would cost more
            from . import _numpy_build
        for L in used:
            h = base * 2.0 ** L
            # The level's bin range from its boxes' extremes (floor is monotonic): the
            # kernel computes each cell's range itself, no (m, 3) copies.
            if len(used) == 1:
                ids = np.arange(n, dtype=np.int64)
                lo_min, hi_max = self.grid_origin, bounds[3:]
            else:
                ids = np.flatnonzero(level == L)
                lo_min, hi_max = lo_box[ids].min(axis=0), hi_box[ids].max(axis=0)
            if auto and not single_level and _fills_bins(ids, lo_box, hi_box,
                                                          self.grid_origin, h):
                h *= FULL_GROWTH
            lvl_lo = np.floor((lo_min - self.grid_origin) / h).astype(np.int64)
            dim = np.floor((hi_max - self.grid_origin) / h).astype(np.int64) - lvl_lo + 1
            # keys ix + dims0 * (iy + dims1 * iz) wrap around int64 past KEY_WRAP bins: still
            # the same hash for the build and the kernel, but not decodable into a bin (nor
            # is a bin coordinate past 2^52, beyond which coordinates in bins are not exact)
            # Past KEY_WRAP bins the level is hashed whatever its entries; the kernels'
            # own bin count (an int64 product) would overflow there, to a negative count
            # read as dense ("negative dimensions": two blocks 1e9 apart with
            # --inside-tol 1e-6), so such a level goes straight to the hashed build.
            too_many = float(np.prod(dim.astype(np.float64))) >= KEY_WRAP
            wraps = too_many or float(np.abs(lvl_lo).max() + dim.max()) >= 2.0 ** 52
            if not compiled:
                start, cl, ukeys = _numpy_build.level_bins(ids, lo_box, hi_box, dim,
                                                           self.grid_origin, h, lvl_lo, rec)
                n_bins, is_hashed = len(start) - 1, int(ukeys is not None)
                if is_hashed:
                    keys.append(ukeys)
            else:
                ukeys = None
                if too_many:
                    start = np.zeros(0, dtype=np.int64)
                else:
                    start, cl, prio = level_bins(ids, lo_box, hi_box, dim, self.grid_origin,
                                                 h, lvl_lo, rec, max_parts)
                if len(start):               # dense: counted and filled in one kernel
                    n_bins, is_hashed = int(dim.prod()), 0
                else:                        # sparse: the entries, then a counting sort
                    key, cell, depth = level_entries(ids, lo_box, hi_box, dim,
                                                     self.grid_origin, h, lvl_lo, rec)
                    ukeys, bins = np.unique(key, return_inverse=True)
                    n_bins, is_hashed = len(ukeys), 1
                    keys.append(ukeys)
                    del key
                    start = np.zeros(n_bins + 1, dtype=np.int64)
                    np.cumsum(np.bincount(bins, minlength=n_bins), out=start[1:])
                    cl = np.empty(len(cell), dtype=np.int32)
                    prio = np.empty(len(cell), dtype=np.float32)
                    fill_bins(bins, cell, depth, start, cl, prio)
                    del bins, cell, depth
                sort_bins(start, cl, prio)
                del prio
            # each entry: its cell and the cell's box within the bin (entry_codes)
            bin_keys = ukeys if ukeys is not None else np.zeros(0, dtype=np.int64)
            if wraps:
                cl = cl.astype(np.int64) | (ENTRY_WHOLE << 32)
            elif compiled:
                packed = np.empty(len(cl), dtype=np.int64)
                entry_codes(start, cl, lo_box, hi_box, dim, bin_keys, self.grid_origin, h,
                            lvl_lo, packed)
                cl = packed
            else:
                cl = _numpy_build.entry_codes(start, cl, lo_box, hi_box, dim, bin_keys,
                                              self.grid_origin, h, lvl_lo)
            start += sum(len(c) for c in cell_lists)
            starts.append(start[:-1])
            cell_lists.append(cl)
            sizes.append(h)
            los.append(lvl_lo)
            dims.append(dim)
            hashed.append(is_hashed)
            key_off.append(key_off[-1] + (n_bins if is_hashed else 0))
            bin_off.append(bin_off[-1] + n_bins)
        total = sum(len(c) for c in cell_lists)
        small = total < np.iinfo(np.int32).max      # int32 bins: 4 bytes each
        self.start = np.empty(sum(len(st) for st in starts) + 1,
                              dtype=np.int32 if small else np.int64)
        a = 0
        for st in starts:                   # each level's starts, in place: no int64 copy
            self.start[a:a + len(st)] = st
            a += len(st)
        self.start[a] = total
        self.entries = cell_lists[0] if len(cell_lists) == 1 else np.concatenate(
            cell_lists or [np.zeros(0, dtype=np.int64)])
        self.bin_size = np.array(sizes, dtype=np.float64)
        self.lo = np.array(los, dtype=np.int64).reshape(-1, 3)
        self.dims = np.array(dims, dtype=np.int64).reshape(-1, 3)
        self.hashed = np.array(hashed, dtype=np.int64)
        self.key_off = np.array(key_off, dtype=np.int64)
        self.keys = np.concatenate(keys) if keys else np.zeros(1, dtype=np.int64)
        self.bin_off = np.array(bin_off[:-1], dtype=np.int64)
        self.levels = used

    def kernel_args(self):
        return (self.grid_origin, self.bin_size, self.lo, self.dims, self.hashed, self.key_off,
                self.keys, self.bin_off, self.start, self.entries)

    def cells_of(self, e):
        """The cell ids of entries ``e`` (int64), without their box codes."""
        return self.entries[e] & ENTRY_CELL

    @property
    def nbytes(self):
        return sum(a.nbytes for a in self.kernel_args())

    def stats(self, n_cells):
        return {"levels": int(len(self.bin_size)), "entries": int(len(self.entries)),
                "bins": int(len(self.start) - 1),
                "entries_per_cell": len(self.entries) / n_cells,
                "index_bytes_per_cell": self.nbytes / n_cells}

"""Point location and field transfer on Dask arrays of points (the optional ``hexmap[dask]``).

``hexmap.dask.locate(mesh, points)`` and ``hexmap.dask.sample(mesh, points)`` take a
``dask.array`` of points ``(k, 3)`` (chunked along rows) and return lazy Dask arrays, one
row per point, equal bit for bit to :meth:`hexmap.Locator.locate` / :func:`hexmap.sample`
on the whole array: each chunk is located independently and a point's answer does not
depend on its chunk (the locator's tie-break rule).

The mesh enters the task graph once, as one key; each worker process builds the
:class:`~hexmap.Locator` the first time one of its tasks needs it and keeps it for the
graph's later chunks (a per-process cache keyed by the mesh's token), so a worker holds
one locator plus the chunks it is working on.  Works with any scheduler (threads,
processes, ``dask.distributed``).

Any scheduler: threads of one process take turns in the compiled kernels (numba's parallel
regions must not be entered from two threads at once; each uses every core), processes and
``dask.distributed`` workers run side by side.

Meshes too large for one worker: ``locate(..., blocks=K)`` partitions the mesh spatially
(:mod:`hexmap.query.partition`) and routes each chunk's points to their blocks.

Dask is imported only here; ``import hexmap`` never loads it.
"""

import threading

import numpy as np

from hexmap.errors import InvalidArgumentError, MissingDependencyError
from hexmap.tolerances import TOL

_LOCATORS = {}                       # token -> Locator, per process
_LOCK = threading.Lock()
#: Held while a task runs hexmap's compiled kernels: numba's parallel regions (the
#: ``workqueue`` layer in particular) must not be entered from two threads at once, which a
#: threaded scheduler or a multi-threaded worker would do; each region uses every core.
_KERNEL_LOCK = threading.Lock()


def _dask():
    try:
        import dask
        import dask.array as da
    except ImportError:
        raise MissingDependencyError("hexmap.dask needs Dask: pip install 'hexmap[dask]' (or "
                                     "pip install dask distributed).") from None
    return dask, da


class _Source:
    """What a worker needs to build the locator: corners (or the mesh) and weights; pickled
    into the graph once."""

    def __init__(self, mesh, weights, tol, token, strict=False):
        self.mesh, self.weights, self.tol, self.token = mesh, weights, tol, token
        self.strict = strict

    def locator(self):
        from .locator import Locator
        with _LOCK:
            loc = _LOCATORS.get(self.token)
            if loc is None:
                loc = _LOCATORS[self.token] = Locator(self.mesh, weights=self.weights,
                                                      tol=self.tol, strict=self.strict)
            return loc


def _mesh_or_corners(mesh):
    """``mesh`` (a Mesh) or its validated ``(n, 8, 3)`` corners, now rather than in a
    worker at compute time (a pyvista dataset or a path failed only there)."""
    from hexmap._validation import corners_of
    from hexmap.mesh.mesh import Mesh
    return mesh if isinstance(mesh, Mesh) else corners_of(mesh)


def _check_points(points):
    dask, da = _dask()
    if not isinstance(points, da.Array):
        from hexmap._validation import unmasked
        points = np.asarray(unmasked(points, "points"))     # as in memory: no hidden values
    if points.ndim != 2 or points.shape[1] != 3:
        raise InvalidArgumentError(f"`points` must be a dask array of shape (k, 3); got shape "
                                   f"{points.shape}.")
    if not (np.issubdtype(points.dtype, np.floating) or np.issubdtype(points.dtype, np.integer)):
        # as hexmap.sample / Locator.locate refuse them: astype(float64) in the chunks
        # dropped the imaginary part of complex points and made object points floats
        raise InvalidArgumentError(f"`points` must be numeric; got dtype {points.dtype}.")
    if not isinstance(points, da.Array):
        points = da.asarray(points.astype(np.float64))
    if points.numblocks[1] != 1:
        points = points.rechunk({1: 3})
    return points.astype(np.float64)


def _source(mesh, weights, tol, strict=False):
    dask, _ = _dask()
    from dask.base import tokenize
    token = tokenize(np.asarray(getattr(mesh, "points", mesh)),
                     np.asarray(getattr(mesh, "cells", 0)), weights, repr(tol), strict)
    return dask.delayed(_Source(mesh, weights, tol, token, strict), pure=True,
                        traverse=False)


#: The per-point answers of :func:`locate`, as :class:`hexmap.query.locator.LocateResult`
#: names them (``cell_id`` for its ``cell_ids``).
_LOCATE_FIELDS = ("cell_id", "stu", "inside", "distance", "exact", "iterations", "converged")


def _result_values(res, cell_ids=None):
    """The :data:`_LOCATE_FIELDS` of a :class:`LocateResult` (``cell_ids`` given: those)."""
    return (res.cell_ids if cell_ids is None else cell_ids, res.stu, res.inside,
            res.distance, res.exact, res.iterations, res.converged)


def _locate_block(points, source, coords, outside, dtype):
    with _KERNEL_LOCK:
        res = source.locator().locate(points, coords=coords, outside=outside)
    out = np.empty(len(points), dtype=dtype)
    for name, v in zip(_LOCATE_FIELDS, _result_values(res)):
        out[name] = v
    return out


def _locator_info(source):
    """``(ids of the cells without a closed-form inverse, index stats)`` of the locator a
    worker holds for ``source`` (built there if it has none yet)."""
    with _KERNEL_LOCK:
        loc = source.locator()
    fallback = np.flatnonzero(~loc.exact)
    ids = getattr(source, "ids", None)
    return (fallback if ids is None else ids[fallback]), loc.stats()


def _merge_info(blocks, *parts):
    """``{"fallback_cells": int, "index": stats}`` of the whole mesh from its blocks' (or its
    one locator's) :func:`_locator_info`: a halo cell counts once; with ``blocks``, ``index``
    is ``{"blocks": [stats of each block]}``."""
    if not blocks:
        return {"fallback_cells": int(len(parts[0][0])), "index": parts[0][1]}
    ids = np.unique(np.concatenate([p[0] for p in parts])) if parts else np.zeros(0)
    return {"fallback_cells": int(len(ids)), "index": {"blocks": [p[1] for p in parts]}}


def _info_of(source):
    """The delayed :func:`_merge_info` of one (whole-mesh) locator's source."""
    dask, _ = _dask()
    return dask.delayed(_merge_info, pure=True)(
        False, dask.delayed(_locator_info, pure=True)(source))


class _BlockSource:
    """One block of a :class:`~hexmap.query.partition.MeshPartition`: its cells' corners,
    weights and global ids; pickled into the graph once per block."""

    def __init__(self, corners, weights, ids, tol, strict, token, compiled):
        self.corners, self.weights, self.ids = corners, weights, ids
        self.tol, self.strict, self.token = tol, strict, token
        self.compiled = compiled        # the whole mesh's determinant path: the same bits

    def locator(self):
        from .locator import Locator
        with _LOCK:
            entry = _BLOCK_LOCATORS.pop(self.token, None)
            if entry is None:
                loc = Locator(self.corners, weights=self.weights, tol=self.tol,
                              strict=self.strict, _compiled=self.compiled)
                entry = (loc, int(loc.stats()["total_bytes_per_cell"] * loc.n_cells))
            _BLOCK_LOCATORS[self.token] = entry        # most recently used last
            budget = block_cache_bytes()
            while len(_BLOCK_LOCATORS) > 1 and \
                    sum(size for _, size in _BLOCK_LOCATORS.values()) > budget:
                _BLOCK_LOCATORS.pop(next(iter(_BLOCK_LOCATORS)))
            return entry[0]


#: Memory a worker process gives to block locators of a partitioned mesh (least recently
#: used dropped first; one block is always kept): ``HEXMAP_DASK_BLOCK_CACHE_MB``, default
#: 2048.  A mesh whose blocks fit is built once per block and worker; a larger one never
#: takes more than this (plus the block in use), at the price of rebuilding blocks.
BLOCK_CACHE_MB = 2048

_BLOCK_LOCATORS = {}                 # token -> (Locator of one block, bytes), per process


def block_cache_bytes():
    """The block-locator budget of this process in bytes (:data:`BLOCK_CACHE_MB`)."""
    import os
    value = os.environ.get("HEXMAP_DASK_BLOCK_CACHE_MB", BLOCK_CACHE_MB)
    try:
        mb = float(value)
    except ValueError:
        raise InvalidArgumentError(f"HEXMAP_DASK_BLOCK_CACHE_MB must be a number of MB; got "
                                   f"{value!r}.") from None
    return mb * 2 ** 20


def _route(points, partition):
    """``(order, bounds)``: the rows of chunk ``points`` grouped by block, block ``b``'s rows
    ``order[bounds[b]:bounds[b + 1]]`` (points in no block: none)."""
    blk = partition.block_of(points)
    order = np.argsort(blk, kind="stable")
    bounds = np.searchsorted(blk[order], np.arange(partition.n_blocks + 1))
    return order, bounds


def _block_part(points, route, source, block, coords):
    """The rows of chunk ``points`` that fall in ``block`` and their answers there."""
    order, bounds = route
    rows = order[bounds[block]:bounds[block + 1]]
    if not rows.size or not len(source.ids):
        return rows, None
    with _KERNEL_LOCK:
        res = source.locator().locate(points[rows], coords=coords, outside="none")
    cid = np.where(res.cell_ids >= 0, source.ids[np.maximum(res.cell_ids, 0)], -1)
    return rows, _result_values(res, cid)


def _merge_parts(points, dtype, *parts):
    out = np.empty(len(points), dtype=dtype)
    # a point in no block: what Locator.locate gives a point inside no cell
    out["cell_id"], out["stu"], out["inside"] = -1, np.nan, False
    out["distance"], out["exact"] = np.nan, False
    out["iterations"], out["converged"] = 0, False
    for rows, vals in parts:
        if vals is not None:
            for name, v in zip(_LOCATE_FIELDS, vals):
                out[name][rows] = v
    return out


def _locate_partitioned(mesh, points, weights, coords, outside, tol, strict, blocks, dtype):
    dask, da = _dask()
    from dask.base import tokenize

    from hexmap._validation import check_weights, corners_of
    from hexmap.cell.geometry import compiled_for
    from hexmap.cell.weights import COMPILED_MIN_CELLS

    from .partition import MeshPartition
    if outside != "none":
        raise InvalidArgumentError("`blocks`: only outside='none' is supported on a "
                                   "partitioned mesh (a point's nearest cell may lie in "
                                   "another block); test `inside`, or drop `blocks`.")
    corners = corners_of(mesh)
    if weights is not None:
        weights = check_weights(weights, len(corners))
    part = MeshPartition(corners, blocks, tol=tol, weights=weights)
    base = tokenize(corners, weights, repr(tol), strict, part.shape)
    sources = [dask.delayed(_BlockSource(corners[ids], None if weights is None else weights[ids],
                                         ids, tol, strict, f"{base}-{b}",
                                         compiled_for(len(corners), COMPILED_MIN_CELLS)),
                            pure=True, traverse=False)
               for b, ids in enumerate(part.cells)]
    part_d = dask.delayed(part, pure=True, traverse=False)
    chunks = points.to_delayed().ravel()
    pieces = []
    for i, (chunk, n) in enumerate(zip(chunks, points.chunks[0])):
        # snake order: consecutive chunks meet at the same block, the most recently cached
        order = range(len(sources)) if i % 2 == 0 else range(len(sources) - 1, -1, -1)
        route = dask.delayed(_route, pure=True)(chunk, part_d)
        parts = [dask.delayed(_block_part, pure=True)(chunk, route, sources[b], b, coords)
                 for b in order]
        merged = dask.delayed(_merge_parts, pure=True)(chunk, dtype, *parts)
        pieces.append(da.from_delayed(merged, shape=(n,), dtype=dtype))
    info = dask.delayed(_merge_info, pure=True)(
        True, *[dask.delayed(_locator_info, pure=True)(s) for s in sources])
    rec = da.concatenate(pieces) if pieces else da.empty((0,), dtype=dtype)
    return rec, info


def locate(mesh, points, weights=None, coords="birational", outside="none", tol=TOL,
           strict=False, blocks=None, report=None):
    """Locate a Dask array of points: ``cell_ids, stu = hexmap.dask.locate(mesh, points)``.

    Parameters
    ----------
    mesh : Mesh or (n, 8, 3) float corners
    points : (k, 3) dask.array (or anything ``dask.array.asarray`` takes), chunked by rows
    blocks : int or (3,) int, optional
        Partition the mesh into this many spatial blocks (or ``(bx, by, bz)``) with halos
        (:class:`hexmap.query.partition.MeshPartition`): each task locates one chunk's points
        of one block with that block's locator, and a worker keeps block locators up to
        :data:`BLOCK_CACHE_MB` (so a mesh too large for one worker never is held whole).
        Same answers as without (tested); ``outside="none"`` only.
    weights, coords, outside, tol, strict
        As in :class:`hexmap.Locator` / :meth:`~hexmap.Locator.locate`; ``outside="error"``
        is refused (a lazy result cannot raise for a point; use ``"none"`` and test
        ``inside``).
    report : dict, optional
        Filled with ``"locator_info"``: a ``dask.delayed`` of ``{"fallback_cells": int,
        "index": dict}``, the mesh's cells without a closed-form inverse (the trilinear
        fallback) and :meth:`hexmap.Locator.stats` of the workers' locator (with
        ``blocks``: ``{"blocks": [stats of each block]}``), computed by the workers from
        the locators they hold (compute it with the arrays, so that they share them).

    Returns
    -------
    dict of lazy dask arrays
        ``cell_id (k,) int64``, ``stu (k, 3) float``, ``inside (k,) bool``,
        ``distance (k,) float``, ``exact (k,) bool``, ``iterations (k,) int64`` and
        ``converged (k,) bool`` as in :class:`hexmap.query.locator.LocateResult`; unpacks
        as ``cell_ids, stu`` when iterated (``locate(...)["cell_id"]`` reads better).
    """
    from hexmap._validation import check_tol
    tol = check_tol(tol)
    if outside not in ("none", "nearest"):
        raise InvalidArgumentError(f"`outside` must be 'none' or 'nearest' for Dask arrays; "
                                   f"got {outside!r} (test `inside` instead of 'error').")
    dask, _ = _dask()
    mesh = _mesh_or_corners(mesh)
    points = _check_points(points)
    dtype = np.dtype([("cell_id", np.int64), ("stu", np.float64, (3,)), ("inside", np.bool_),
                      ("distance", np.float64), ("exact", np.bool_),
                      ("iterations", np.int64), ("converged", np.bool_)])
    if blocks is not None:
        rec, info = _locate_partitioned(mesh, points, weights, coords, outside, tol, strict,
                                        blocks, dtype)
    else:
        source = _source(mesh, weights, tol, strict)
        rec = points.map_blocks(_locate_block, source, coords, outside, dtype, dtype=dtype,
                                drop_axis=1, meta=np.empty(0, dtype=dtype))
        info = _info_of(source)
    if report is not None:
        report["locator_info"] = info
    return _Fields({name: rec[name] for name in dtype.names})


class _Fields(dict):
    """A dict of dask arrays that unpacks as ``cell_id, stu`` (as ``hexmap.locate``'s
    result does) and is itself a dask collection: ``dask.compute(result)`` and
    ``result.compute()`` give a plain dict of its fields computed (Dask traverses plain
    dicts only, so a dict subclass came back uncomputed); ``dask.persist`` gives a
    ``Delayed`` of that dict."""

    def __iter__(self):
        return iter((self["cell_id"], self["stu"]))

    def _lazy(self):
        """One ``dask.delayed`` of the plain dict of the fields as they are now (made once
        per contents, so its graph and keys agree between the calls of one compute; a field
        replaced, added or deleted since, or in a copy, makes a new one)."""
        items = tuple(self.items())
        cached = self.__dict__.get("_delayed")
        if cached is None or len(cached[0]) != len(items) or any(
                k != j or v is not w for (k, v), (j, w) in zip(items, cached[0])):
            from dask import delayed
            cached = self.__dict__["_delayed"] = (
                items, delayed(dict, pure=True)([(k, v) for k, v in items]))
        return cached[1]

    def __dask_graph__(self):
        return self._lazy().__dask_graph__()

    def __dask_keys__(self):
        return self._lazy().__dask_keys__()

    def __dask_layers__(self):
        return self._lazy().__dask_layers__()

    def __dask_tokenize__(self):
        return self._lazy().key

    def __dask_postcompute__(self):
        return self._lazy().__dask_postcompute__()

    def __dask_postpersist__(self):
        return self._lazy().__dask_postpersist__()

    @property
    def __dask_scheduler__(self):
        return self._lazy().__dask_scheduler__

    @property
    def __dask_optimize__(self):
        return self._lazy().__dask_optimize__

    def compute(self, **kwargs):
        """The fields computed, a plain dict of numpy arrays (``dask.compute``)."""
        import dask
        return dask.compute(self, **kwargs)[0]


#: The last field of the sample record is not a result: the chunk's count of points whose
#: Newton iteration did not converge, in its first row (0 in the others); this name, with
#: more leading underscores where a field already has it.
_UNCONVERGED = "_unconverged"


def _sample_block(points, source, point_data, cell_data, coords, outside, reserved, dtype):
    from .transfer import sample as sample_points
    newton = {}
    with _KERNEL_LOCK:
        loc = source.locator()
        res = sample_points(source.mesh, points, point_data=point_data, cell_data=cell_data,
                            coords=coords, outside=outside, locator=loc, report=newton,
                            reserved=reserved)
    out = np.empty(len(points), dtype=dtype)
    *names, hidden = dtype.names
    for name in names:
        out[name] = res[name]
    out[hidden] = 0
    if len(out):
        out[hidden][0] = newton["unconverged"]
    return out


def sample(mesh, points, point_data=None, cell_data=None, coords="source", outside="none",
           weights=None, tol=TOL, strict=False, reserved=(), report=None):
    """:func:`hexmap.sample` on a Dask array of points: ``{name: lazy dask array}`` with the
    mesh's point fields (interpolated) and cell fields (of the containing cell), ``valid (k,)
    uint8``, ``cell_id (k,) int64`` and ``exact (k,) uint8`` (and ``distance`` for
    ``outside="nearest"``), under the names :func:`hexmap.sample` gives them; the arguments
    mean what they mean there (``reserved``: more names a field must not take, such as the
    ``x, y, z`` of a points file).  A plain dict, so ``dask.compute(sample(...))`` computes
    it.  ``report`` (a dict) is filled with ``"locator_info"`` (as :func:`locate`'s),
    ``"unconverged"`` (a lazy count of the points whose Newton iteration did not converge)
    and ``"renamed"`` (``{field: name given}`` where they differ)."""
    from .transfer import (
        CELL_ID_NAME,
        DISTANCE_NAME,
        EXACT_NAME,
        OUTPUT_NAMES,
        SOURCE_PREFIX,
        VALID_NAME,
        check_field_dtypes,
        free_names,
        resolve_coords,
    )
    if outside not in ("none", "nearest"):
        raise InvalidArgumentError(f"`outside` must be 'none' or 'nearest' for Dask arrays; "
                                   f"got {outside!r}.")
    from hexmap.mesh.mesh import Mesh
    if not isinstance(mesh, Mesh):      # was an AttributeError ('cell_kind')
        from hexmap._validation import not_a_mesh
        raise not_a_mesh(mesh)
    coords = resolve_coords(mesh, coords)
    if weights is None:
        weights = mesh.rational_weights
    points = _check_points(points)
    # one name is one array, as hexmap.sample takes it (list("temperature") was its letters)
    pnames = list(mesh.point_data) if point_data is None else \
        [point_data] if isinstance(point_data, str) else list(point_data)
    cnames = list(mesh.cell_data) if cell_data is None else \
        [cell_data] if isinstance(cell_data, str) else list(cell_data)
    for names, data, what in ((pnames, mesh.point_data, "point_data"),
                              (cnames, mesh.cell_data, "cell_data")):
        missing = [n for n in names if n not in data]
        if missing:
            raise InvalidArgumentError(f"`{what}`: the mesh has no arrays {missing}; it has "
                                       f"{sorted(data)}.")
    check_field_dtypes(mesh, pnames, cnames)     # now, not in a worker at compute time
    out = free_names(pnames + cnames, set(OUTPUT_NAMES) | set(reserved), SOURCE_PREFIX)
    fields = [(out[n], np.float64, np.asarray(mesh.point_data[n]).shape[1:]) for n in pnames]
    for n in cnames:
        arr = np.asarray(mesh.cell_data[n])
        kind = arr.dtype if arr.dtype.kind in "biu" else np.float64   # as hexmap.sample
        fields.append((out[n], kind, arr.shape[1:]))
    fields += [(VALID_NAME, np.uint8), (CELL_ID_NAME, np.int64), (EXACT_NAME, np.uint8)]
    if outside == "nearest":
        fields.append((DISTANCE_NAME, np.float64))
    hidden = _UNCONVERGED
    while hidden in {f[0] for f in fields}:
        hidden = "_" + hidden
    fields.append((hidden, np.int64))
    dtype = np.dtype(fields)
    source = _source(mesh, weights, tol, strict)
    rec = points.map_blocks(_sample_block, source, pnames, cnames, coords, outside,
                            tuple(reserved), dtype,
                            dtype=dtype, drop_axis=1, meta=np.empty(0, dtype=dtype))
    if report is not None:
        report["locator_info"] = _info_of(source)
        report["unconverged"] = rec[hidden].sum()
        report["renamed"] = {a: b for a, b in out.items() if a != b}
    return {name: rec[name] for name in dtype.names[:-1]}

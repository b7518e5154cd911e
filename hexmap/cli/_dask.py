"""``hexmap locate/transfer --dask [SCHEDULER]``: chunked .npy / Zarr points through Dask.

POINTS is a ``(k, 3)`` .npy (memory-mapped, read chunk by chunk) or a Zarr array
(``.zarr``); OUT is a .npy (the structured array ``hexmap locate`` writes, filled chunk by
chunk through a memory map) or a ``.zarr`` group with one array per column.  SCHEDULER:
``local`` (default: a ``distributed.LocalCluster`` on this machine), ``threads``,
``processes`` or ``synchronous`` (Dask's own schedulers), or the address of a running
``distributed`` scheduler (``tcp://host:8786``).
"""

import contextlib
from pathlib import Path

import numpy as np

from hexmap.errors import InvalidArgumentError, MissingDependencyError

FORMATS = (".npy", ".zarr")
LOCAL_SCHEDULERS = ("threads", "processes", "synchronous")


def check_paths(points, output):
    for what, path in (("POINTS", points), ("-o", output)):
        if Path(path).suffix.lower() not in FORMATS:
            raise InvalidArgumentError(f"--dask: {what} {path} must be a .npy or .zarr file "
                                       "(chunked formats); convert it or drop --dask.")
    out = Path(output)
    if out.suffix.lower() == ".zarr" and out.is_symlink():
        raise InvalidArgumentError(f"-o {output}: is a symbolic link; a .zarr OUT is replaced "
                                   "whole, so give the store's own path.")
    if out.suffix.lower() == ".zarr" and out.exists() and not out.is_dir():
        raise InvalidArgumentError(f"-o {output}: is a file, not a Zarr store; a .zarr OUT is "
                                   "written as a folder: move the file or give another name.")


def read_points(path, chunk_size):
    """A dask array ``(k, 3)`` of the points in ``path``, ``chunk_size`` rows a chunk."""
    import dask.array as da
    rows = _NpyRows(path) if Path(path).suffix.lower() == ".npy" else _ZarrRows(path)
    arr = da.from_array(rows, chunks=(min(chunk_size, max(rows.shape[0], 1)),)
                        + tuple(rows.shape[1:]), asarray=False)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidArgumentError(f"{path}: points must be a (k, 3) array; got shape "
                                   f"{arr.shape}.")
    # as the in-memory readers: a NaN or infinite point is refused (naming the file and
    # its rows) when its chunk is read, not silently reported as outside
    return arr.astype(np.float64).map_blocks(_finite_chunk, str(path), dtype=np.float64)


class _Rows:
    """A points file read by rows, for ``da.from_array``, picklable: it keeps the path and
    opens the file (:meth:`_load`) once per process where a chunk is read, so the graph
    carries no points."""

    #: What a reader that cannot open the file says it is not, and what to give instead.
    _WHAT = _GIVE = ""

    def __init__(self, path):
        from hexmap.errors import MeshFormatError
        self.path, self._handle = str(path), None
        try:
            self._open()
        except Exception as exc:            # noqa: BLE001 - any reader failure: one message
            raise MeshFormatError(f"{self.path}: not a readable {self._WHAT} ({exc}); give "
                                  f"{self._GIVE}.") from exc

    def _open(self):
        if self._handle is None:
            self._handle = self._load()
        return self._handle

    def __getstate__(self):
        return dict(vars(self), _handle=None)


class _NpyRows(_Rows):
    """The points of a .npy: a plain ``(k, 3)`` array or a structured one with fields x, y,
    z (as ``hexmap locate`` writes), memory-mapped (a memory map in the graph was pickled
    whole: 48 MB for 2e6 points, sent by the client to the scheduler)."""

    _WHAT, _GIVE = ".npy array", "a (k, 3) float array or one with fields x, y, z"

    def __init__(self, path):
        super().__init__(path)
        mm = self._open()
        names = mm.dtype.names
        if mm.ndim == 0:
            raise InvalidArgumentError(f"{self.path}: holds a single value, not points; give "
                                       "a (k, 3) array.")
        if names and (not {"x", "y", "z"} <= set(names) or mm.ndim != 1):
            raise InvalidArgumentError(f"{self.path}: a structured .npy of points must be 1-d "
                                       f"with fields x, y, z; it has shape {mm.shape} and "
                                       f"fields {list(names)}.")
        self.shape = (mm.shape[0], 3) if names else tuple(mm.shape)
        self.dtype = np.dtype(np.float64) if names else mm.dtype
        self.ndim = len(self.shape)

    def _load(self):
        return np.load(self.path, mmap_mode="r")

    def __getitem__(self, key):
        mm = self._open()
        if not mm.dtype.names:
            return np.asarray(mm[key])
        key = key if isinstance(key, tuple) else (key,)
        block = mm[key[0]]
        xyz = np.stack([np.asarray(block[c], dtype=np.float64) for c in "xyz"], axis=-1)
        return xyz[..., key[1]] if len(key) > 1 else xyz


class _ZarrRows(_Rows):
    """The Zarr array at ``path``: a chunk that cannot be read (corrupt, truncated) is
    reported naming the file and its rows, not as zarr's bare decompression error."""

    _WHAT, _GIVE = "Zarr array", "a Zarr array of (k, 3) points or a .npy"

    def __init__(self, path):
        super().__init__(path)
        z = self._open()
        self.shape, self.dtype, self.ndim = tuple(z.shape), z.dtype, z.ndim

    def _load(self):
        import zarr
        return zarr.open_array(self.path, mode="r")

    def __getitem__(self, key):
        from hexmap.errors import MeshFormatError
        try:
            return np.asarray(self._open()[key])
        except Exception as exc:            # noqa: BLE001 - a chunk zarr cannot decode
            rows = key[0] if isinstance(key, tuple) and key else key
            where = (f"rows {rows.start}-{rows.stop - 1}" if isinstance(rows, slice)
                     and rows.start is not None and rows.stop is not None else "a chunk")
            raise MeshFormatError(f"{self.path}: {where} cannot be read ({exc}); the file is "
                                  "corrupt or truncated: write it again.") from exc


def _finite_chunk(block, path, block_info=None):
    from hexmap.io._points import _check_finite
    first = block_info[0]["array-location"][0][0] if block_info else 0
    _check_finite(path, block, first_row=first)
    return block


@contextlib.contextmanager
def scheduler(spec):
    """Dask configured for ``spec`` while the block runs (see module docstring)."""
    try:
        import dask
    except ImportError:
        raise MissingDependencyError("--dask needs Dask: pip install 'hexmap[dask]'.") from None
    if spec in LOCAL_SCHEDULERS:
        with dask.config.set(scheduler=spec):
            yield spec
        return
    try:
        import distributed
    except ImportError:
        raise MissingDependencyError(f"--dask {spec}: needs dask.distributed: pip install "
                                     "'hexmap[dask]' (or use --dask threads).") from None
    if spec == "local":
        with distributed.LocalCluster(dashboard_address=None) as cluster, \
                distributed.Client(cluster) as client:
            yield client
    else:
        with distributed.Client(spec) as client:
            yield client


def columns(points, arrays):
    """``[(name, dask array (k,))]``: x, y, z and the arrays' columns (``name_i`` for a
    multi-component array), as :class:`hexmap.io.PointsWriter` names them."""
    cols = [("x", points[:, 0]), ("y", points[:, 1]), ("z", points[:, 2])]
    for name, arr in arrays.items():
        if arr.ndim == 1:
            cols.append((name, arr))
        else:
            cols += [(f"{name}_{c}", arr[:, c]) for c in range(arr.shape[1])]
    return cols


def located_reductions(inside, cell_id, exact, **more):
    """Lazy counts for a ``--json`` report, reduced in :func:`write`'s pass: ``found``,
    ``assigned``, ``exact`` and ``more``."""
    return dict(found=inside.astype(bool).sum(), assigned=(cell_id >= 0).sum(),
                exact=exact.astype(bool).sum(), **more)


def located_report(got, k):
    """The report's counts of ``k`` points from :func:`located_reductions` computed."""
    found, assigned, exact = (int(got[key]) for key in ("found", "assigned", "exact"))
    return {"points": k, "found": found, "nearest": assigned - found, "exact": exact,
            "approximate": assigned - exact, "outside": k - assigned}


def max_or_zero(arr):
    """The lazy largest value of a non-negative 1-d dask array, 0 when it is empty (dask's
    ``max`` takes no ``initial``)."""
    import dask.array as da
    return da.concatenate([arr, da.zeros(1, dtype=arr.dtype)]).max()


def write(path, cols, protect=(), reductions=None):
    """Compute and write the columns: .npy as one structured array (through a memory map of
    a temporary file, renamed when the command's outputs commit), .zarr as a group of
    arrays.  ``reductions`` (``{name: lazy value}``: counts over the columns, a delayed
    locator report) are computed in the same pass, so each chunk is computed once and no
    column is read back whole; returns them computed."""
    import dask
    import dask.array as da

    from hexmap.io import check_output_path
    from hexmap.io._atomic import atomic_output
    check_output_path(path, protect)
    reductions = dict(reductions or {})
    if Path(path).suffix.lower() == ".zarr":
        return _write_zarr(Path(path), cols, reductions)
    k = len(cols[0][1])
    dtype = np.dtype([(name, arr.dtype) for name, arr in cols])
    with atomic_output(path, protect=protect) as tmp:
        mm = np.lib.format.open_memmap(tmp, mode="w+", dtype=dtype, shape=(k,))
        del mm                          # header and size on disk; each chunk opens its own map
        # Each chunk's columns packed into records, written as one slice of the file by a
        # target that maps the file where the chunk is stored (a memory map handed to
        # another process is pickled as a copy: OUT stayed all zeros; a store per column
        # mapped and flushed the whole file 12 times a chunk: 8 s against 3 in memory).
        records = da.map_blocks(_pack, *[arr for _, arr in cols], names=dtype.names,
                                dtype=dtype, meta=np.empty(0, dtype=dtype))
        store = da.store(records, _NpyRecords(str(tmp)), lock=False, compute=False)
        _, values = dask.compute(store, reductions)
    return values


def _pack(*blocks, names):
    out = np.empty(len(blocks[0]), dtype=[(n, b.dtype) for n, b in zip(names, blocks)])
    for name, block in zip(names, blocks):
        out[name] = block
    return out


class _NpyRecords:
    """A structured .npy as a Dask store target: ``target[rows] = records`` writes into the
    file through a memory map opened there (any process of this machine: the page cache is
    shared, and the file is renamed into place only after the compute)."""

    def __init__(self, path):
        self.path = path

    def __setitem__(self, key, value):
        mm = np.load(self.path, mmap_mode="r+")
        mm[key] = value
        del mm


def _write_zarr(path, cols, reductions):
    """The .zarr group written into a temporary folder beside ``path`` and renamed to it
    only once every column is in: an error part way (an unreadable input chunk, Ctrl-C)
    leaves no partial group at ``path`` (it used to), and a Zarr store already at ``path``
    (:func:`hexmap.io.check_output_path` lets only a store through) is replaced only then."""
    import os
    import shutil
    import tempfile

    import dask
    import dask.array as da

    from hexmap.errors import OutputWriteError
    from hexmap.io._atomic import _temp_affixes, _umask
    folder = path.parent if str(path.parent) else Path(".")
    prefix, suffix = _temp_affixes(path)        # the files' temporary names, NAME_MAX cut
    try:
        tmp = tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=folder)
        # mkdtemp makes 0700, which the renamed store kept (other users, and Dask workers
        # running as another user, could not read the results): give a folder's usual mode
        os.chmod(tmp, 0o777 & ~_umask())
    except OSError as exc:
        raise OutputWriteError(f"{path}: cannot create a folder in {folder} "
                               f"({exc.strerror or exc}); choose a writable folder.") from exc
    old = None
    try:
        *_, values = dask.compute(*[da.to_zarr(arr, tmp, component=name, overwrite=True,
                                               compute=False) for name, arr in cols],
                                  reductions)
        try:
            if path.exists():           # a Zarr store: moved aside, removed once replaced
                old = tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=folder)
                os.rename(path, os.path.join(old, "replaced"))
            os.rename(tmp, path)
        except OSError as exc:
            raise OutputWriteError(f"{path}: cannot put the new store in place "
                                   f"({exc.strerror or exc}); the old one is kept. Check the "
                                   "folder's permissions, or give another name.") from exc
    except BaseException:
        if old is not None and not path.exists():
            os.rename(os.path.join(old, "replaced"), path)
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return values

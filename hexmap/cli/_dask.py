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


def read_points(path, chunk_size):
    """A dask array ``(k, 3)`` of the points in ``path``, ``chunk_size`` rows a chunk."""
    import dask.array as da
    if Path(path).suffix.lower() == ".npy":
        pts = np.load(path, mmap_mode="r")
        if pts.dtype.names:                 # a structured array with x, y, z fields
            pts = np.stack([pts[c] for c in "xyz"], axis=1)
        arr = da.from_array(pts, chunks=(chunk_size, 3))
    else:
        rows = _ZarrRows(path)
        arr = da.from_array(rows, chunks=(min(chunk_size, max(rows.shape[0], 1)),)
                            + tuple(rows.shape[1:]), asarray=False)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidArgumentError(f"{path}: points must be a (k, 3) array; got shape "
                                   f"{arr.shape}.")
    # as the in-memory readers: a NaN or infinite point is refused (naming the file and
    # its rows) when its chunk is read, not silently reported as outside
    return arr.astype(np.float64).map_blocks(_finite_chunk, str(path), dtype=np.float64)


class _ZarrRows:
    """The Zarr array at ``path`` read by rows, for ``da.from_array``: a chunk that cannot
    be read (corrupt, truncated) is reported naming the file and its rows, not as zarr's
    bare decompression error.  Picklable (it keeps the path; the array opens where read)."""

    def __init__(self, path):
        from hexmap.errors import MeshFormatError
        self.path, self._z = str(path), None
        try:
            z = self._open()
        except Exception as exc:            # noqa: BLE001 - any reader failure: one message
            raise MeshFormatError(f"{self.path}: not a readable Zarr array ({exc}); give "
                                  "a Zarr array of (k, 3) points or a .npy.") from exc
        self.shape, self.dtype, self.ndim = tuple(z.shape), z.dtype, z.ndim

    def _open(self):
        """The array, opened once per process (a pickled reader opens it again)."""
        if self._z is None:
            import zarr
            self._z = zarr.open_array(self.path, mode="r")
        return self._z

    def __getstate__(self):
        return dict(vars(self), _z=None)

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


def write(path, cols, protect=()):
    """Compute and write the columns: .npy as one structured array (through a memory map of
    a temporary file, renamed when the command's outputs commit), .zarr as a group of
    arrays.  Returns ``{name: column}`` of ``summary`` columns (``inside``, ``cell_id``) as
    written, for the report (the .npy is not in place until the command ends)."""
    import dask.array as da

    from hexmap.io import check_output_path
    from hexmap.io._atomic import atomic_output
    check_output_path(path, protect)
    if Path(path).suffix.lower() == ".zarr":
        return _write_zarr(Path(path), cols)
    k = len(cols[0][1])
    dtype = np.dtype([(name, arr.dtype) for name, arr in cols])
    with atomic_output(path, protect=protect) as tmp:
        mm = np.lib.format.open_memmap(tmp, mode="w+", dtype=dtype, shape=(k,))
        del mm                          # header and size on disk; each chunk opens its own map
        # a target that opens the file where the chunk is stored: a memory map handed to
        # another process (--dask processes / local, the default) is pickled as a copy, so
        # the chunks were written into the copies and OUT stayed all zeros
        da.store([arr for _, arr in cols], [_NpyField(str(tmp), name) for name, _ in cols],
                 lock=False)
        mm = np.load(tmp, mmap_mode="r")
        summary = {name: np.array(mm[name]) for name in ("inside", "cell_id", "valid")
                   if name in dtype.names}
        del mm
    return summary


class _NpyField:
    """One field of a structured .npy as a Dask store target: ``target[rows] = chunk``
    writes into the file through a memory map opened there (any process, same machine)."""

    def __init__(self, path, name):
        self.path, self.name = path, name

    def __setitem__(self, key, value):
        mm = np.load(self.path, mmap_mode="r+")
        mm[self.name][key] = value
        mm.flush()
        del mm


def _write_zarr(path, cols):
    """The .zarr group written into a temporary folder beside ``path`` and renamed to it
    only once every column is in: an error part way (an unreadable input chunk, Ctrl-C)
    leaves no partial group at ``path`` (it used to)."""
    import os
    import shutil
    import tempfile

    import dask.array as da
    import zarr

    from hexmap.errors import OutputWriteError
    from hexmap.io._atomic import _temp_affixes
    folder = path.parent if str(path.parent) else Path(".")
    prefix, suffix = _temp_affixes(path)        # the files' temporary names, NAME_MAX cut
    try:
        tmp = tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=folder)
    except OSError as exc:
        raise OutputWriteError(f"{path}: cannot create a folder in {folder} "
                               f"({exc.strerror or exc}); choose a writable folder.") from exc
    try:
        da.compute(*[da.to_zarr(arr, tmp, component=name, overwrite=True, compute=False)
                     for name, arr in cols])
        group = zarr.open(tmp, mode="r")
        summary = {name: np.asarray(group[name]) for name in ("inside", "cell_id", "valid")
                   if name in dict(cols)}
        os.rename(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary

"""Paths in and out: an input must exist and be a file; an output must be writable and
never one of the inputs."""

import os
from pathlib import Path

from hexmap.errors import (
    HexmapError,
    InvalidArgumentError,
    MeshFileNotFoundError,
    MeshFormatError,
    OutputExistsError,
)


def existing_file(path, what="mesh"):
    """``path`` as a Path, or a :class:`MeshFileNotFoundError` / :class:`MeshFormatError`
    naming it when it does not exist or is a folder (``what``: the kind of file expected)."""
    path = Path(path)
    if not path.exists():
        raise MeshFileNotFoundError(f"{path}: {what} file not found; check the path and the "
                                    "current folder.")
    if path.is_dir():
        raise MeshFormatError(f"{path}: is a folder, not a {what} file.")
    return path


def _same_file(a, b):
    try:
        return os.path.realpath(a) == os.path.realpath(b) or (
            os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b))
    except OSError:
        return False


def zarr_store(path):
    """True where ``path`` is a ``.zarr`` folder holding a Zarr group or array (format 2
    or 3): an output hexmap may replace whole."""
    path = Path(path)
    return path.suffix.lower() == ".zarr" and path.is_dir() and any(
        (path / marker).is_file() for marker in (".zgroup", ".zarray", "zarr.json"))


def check_output_path(path, protect=(), what=None):
    """Raise unless ``path`` can be written: its folder exists, it is not a folder (but a
    Zarr store at a ``.zarr`` path, :func:`zarr_store`, which is replaced whole) nor a
    device, pipe or socket (the rename would replace ``/dev/null`` itself), and it is
    none of the ``protect`` paths (the inputs) and holds none of them.  ``what`` (e.g. the
    CLI flag ``"-o"``) starts the message."""
    path = Path(path)
    name = f"{what} {path}" if what else str(path)
    try:
        _check_output_path(path, protect, name)
    except HexmapError:                 # (OutputExistsError is an OSError too)
        raise
    except OSError as exc:              # a name too long for the file system, ...
        import errno
        why = ("a file name has at most 255 bytes" if exc.errno == errno.ENAMETOOLONG
               else "check the path and the folder's permissions")
        raise InvalidArgumentError(f"{name}: cannot be a file ({exc.strerror or exc}); "
                                   f"give another path ({why}).") from None


def _check_output_path(path, protect, name):
    for p in protect:
        if p is not None and _same_file(path, p):
            raise OutputExistsError(f"{name}: this is an input file; choose another output "
                                    "path (hexmap never overwrites its input).")
        if p is not None and path.is_dir() and os.path.realpath(p).startswith(
                os.path.join(os.path.realpath(path), "")):
            raise OutputExistsError(f"{name}: this folder holds the input {p}; choose another "
                                    "output path (hexmap never overwrites its input).")
        if p is not None and os.path.isdir(p) and os.path.realpath(path).startswith(
                os.path.join(os.path.realpath(p), "")):
            # an input store's folder (points read from in.zarr, OUT = in.zarr/out.zarr):
            # writing there changes the input
            raise OutputExistsError(f"{name}: lies inside the input {p}; choose an output "
                                    "path outside it (hexmap never changes its input).")
    if path.exists() and not path.is_dir() and not path.is_file():
        raise InvalidArgumentError(
            f"{name}: is not a regular file (a device, pipe or socket: /dev/null, a FIFO); "
            "hexmap writes an output by renaming a new file over its path, which would "
            "replace it: give a file path.")
    if path.is_dir() and not zarr_store(path):
        if path.suffix.lower() == ".zarr":
            raise InvalidArgumentError(f"{name}: is a folder but not a Zarr store; hexmap "
                                       "replaces only a Zarr store there: move the folder or "
                                       "give another name.")
        raise InvalidArgumentError(f"{name}: is a folder; give a file name to write.")
    parent = path.parent if str(path.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise InvalidArgumentError(f"{name}: {parent} is a file, not a folder; give a path in "
                                   "a folder.")
    if not parent.is_dir():
        raise InvalidArgumentError(f"{name}: folder {parent} does not exist; create it first.")

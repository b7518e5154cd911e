"""Atomic output files that never overwrite an input."""

import contextlib
import os
import tempfile
from pathlib import Path

from hexmap.errors import InvalidArgumentError, OutputExistsError, OutputWriteError


def _same_file(a, b):
    try:
        return os.path.realpath(a) == os.path.realpath(b) or (
            os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b))
    except OSError:
        return False


def check_output_path(path, protect=(), what=None):
    """Raise unless ``path`` can be written: its folder exists, it is not a folder, and it is
    none of the ``protect`` paths (the inputs).  ``what`` (e.g. the CLI flag ``"-o"``)
    starts the message."""
    path = Path(path)
    name = f"{what} {path}" if what else str(path)
    for p in protect:
        if p is not None and _same_file(path, p):
            raise OutputExistsError(f"{name}: this is an input file; choose another output "
                                    "path (hexmap never overwrites its input).")
    if path.is_dir():
        raise InvalidArgumentError(f"{name}: is a folder; give a file name to write.")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InvalidArgumentError(f"{name}: folder {parent} does not exist; create it first.")


@contextlib.contextmanager
def atomic_output(path, protect=()):
    """Write a file atomically: ``with atomic_output("out.csv") as tmp: write(tmp)``.

    Yields a temporary path in the same folder with the same suffix (so writers that pick
    a format from the extension still work).  When the block ends normally the temporary
    file replaces ``path`` in one ``os.replace``; on an exception it is removed and
    ``path`` is untouched.

    Parameters
    ----------
    path : str or Path
        The final output file.
    protect : iterable of paths
        Input files ``path`` must not be (raises :class:`~hexmap.errors.OutputExistsError`).
    """
    path = Path(path)
    check_output_path(path, protect)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}",
                                   dir=folder)
    except OSError as exc:
        raise OutputWriteError(f"{path}: cannot create a file in folder {folder} "
                               f"({exc.strerror or exc}); choose a writable folder.") from exc
    os.close(fd)
    try:
        yield Path(tmp)
        try:
            os.chmod(tmp, 0o666 & ~_umask())   # mkstemp makes 0600; give the usual mode
            os.replace(tmp, path)
        except OSError as exc:
            raise OutputWriteError(f"{path}: cannot replace it ({exc.strerror or exc}); check "
                                   "its permissions or choose another output path.") from exc
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask

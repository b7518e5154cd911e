"""Atomic output files that never overwrite an input."""

import contextlib
import os
import tempfile
from pathlib import Path

from hexmap.errors import OutputWriteError

from ._paths import check_output_path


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

"""Atomic output files that never overwrite an input.

Each output is written to a temporary file in its own folder, flushed to disk (``fsync``)
and renamed over the final path; a failure (an exception, a full disk, SIGTERM through the
CLI) removes the temporary file and leaves any previous file intact.  Inside
:func:`output_group` the renames wait until the group ends: every output of a command
appears together, or none does.
"""

import contextlib
import os
import tempfile
from pathlib import Path

from hexmap.errors import OutputWriteError

from ._paths import check_output_path

#: Longest file name most file systems take (ext4, xfs, btrfs, APFS, NTFS).
NAME_MAX = 255
_groups = []


def _temp_affixes(path):
    """``(prefix, suffix)`` for mkstemp: ``.NAME.XXXXXXXX.tmpSUFFIX`` cut to fit NAME_MAX
    (the suffix is kept: writers pick the format from it)."""
    suffix = f".tmp{path.suffix}"
    room = NAME_MAX - len(suffix.encode()) - 8 - 2       # 8 random characters, 2 dots
    stem = path.name.encode()[:max(room, 1)].decode("utf-8", "ignore")
    return f".{stem}.", suffix


def _fsync(path, directory=False):
    fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _commit(tmp, path):
    try:
        _fsync(tmp)                  # a full disk shows here, before the old file is gone
        os.chmod(tmp, 0o666 & ~_umask())   # mkstemp makes 0600; give the usual mode
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputWriteError(f"{path}: cannot replace it ({exc.strerror or exc}); check the "
                               "folder's permissions and free space (the previous file, if "
                               "any, is unchanged).") from exc
    with contextlib.suppress(OSError):
        _fsync(path.parent if str(path.parent) else Path("."), directory=True)


@contextlib.contextmanager
def output_group():
    """Outputs written by :func:`atomic_output` inside the block are renamed into place
    only when the whole block succeeds; on an exception none of them is."""
    pending = []
    _groups.append(pending)
    try:
        yield
    except BaseException:
        _groups.pop()
        for tmp, _ in pending:
            with contextlib.suppress(OSError):
                os.remove(tmp)
        raise
    _groups.pop()
    try:
        for tmp, _ in pending:
            try:
                _fsync(tmp)
            except OSError as exc:
                raise OutputWriteError(f"{tmp}: cannot flush it to disk ({exc.strerror or exc})"
                                       "; check the free space (no output was replaced).") \
                    from exc
        while pending:
            tmp, path = pending.pop(0)
            _commit(tmp, path)
    finally:
        for tmp, _ in pending:
            with contextlib.suppress(OSError):
                os.remove(tmp)


@contextlib.contextmanager
def atomic_output(path, protect=()):
    """Write a file atomically: ``with atomic_output("out.csv") as tmp: write(tmp)``.

    Yields a temporary path in the same folder with the same suffix (so writers that pick
    a format from the extension still work).  When the block ends normally the temporary
    file is flushed to disk and replaces ``path`` in one ``os.replace`` (inside
    :func:`output_group`: when the group ends); on an exception it is removed and ``path``
    is untouched.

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
    prefix, suffix = _temp_affixes(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=folder)
    except OSError as exc:
        raise OutputWriteError(f"{path}: cannot create a file in folder {folder} "
                               f"({exc.strerror or exc}); choose a writable folder.") from exc
    os.close(fd)
    handed_over = False
    try:
        yield Path(tmp)
        if _groups:
            _groups[-1].append((tmp, path))
            handed_over = True
        else:
            _commit(tmp, path)
    finally:
        if not handed_over and os.path.exists(tmp):
            os.remove(tmp)


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask

"""Atomic output files that never overwrite an input.

Each output is written to a temporary file in its own folder, flushed to disk (``fsync``;
already while it is written, :class:`_Flusher`) and renamed over the final path; a
failure (an exception, a full disk, SIGTERM through the CLI) removes the temporary file
and leaves any previous file intact.  Inside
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


#: Seconds between two flushes of a temporary output while it is written (:class:`_Flusher`).
FLUSH_PERIOD = 0.1


class _Flusher:
    """While a temporary output is written, a daemon thread flushes what is already in it
    to disk every :data:`FLUSH_PERIOD` seconds (``fdatasync``, which releases the GIL), so
    the disk writes overlap with the writer's work (VTK's compression) instead of all
    waiting in the final ``fsync``: 0.2 s of 1.2 s for a 144 MB .vtu.  Its errors are
    ignored: the final ``fsync`` of :func:`_commit` reports a full disk as before."""

    def __init__(self, tmp):
        import threading
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, args=(tmp,), daemon=True)
        self._thread.start()

    def _loop(self, tmp):
        sync = getattr(os, "fdatasync", os.fsync)
        fd = None
        try:
            while not self._stop.wait(FLUSH_PERIOD):
                if fd is None:
                    fd = os.open(tmp, os.O_RDONLY)
                sync(fd)
        except OSError:
            pass
        finally:
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)

    def stop(self):
        self._stop.set()
        self._thread.join()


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
            tmp, path = pending[0]      # still listed while it is renamed: an exception
            _commit(tmp, path)          # there (Ctrl-C) leaves it for the cleanup below
            pending.pop(0)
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
    tmp, handed_over = None, False
    try:
        try:
            fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=folder)
        except OSError as exc:
            raise OutputWriteError(f"{path}: cannot create a file in folder {folder} "
                                   f"({exc.strerror or exc}); choose a writable folder.") \
                from exc
        os.close(fd)
        flusher = _Flusher(tmp)
        try:
            yield Path(tmp)
        finally:
            flusher.stop()
        if _groups:
            _groups[-1].append((tmp, path))
            handed_over = True
        else:
            _commit(tmp, path)
    finally:
        if tmp is not None and not handed_over and os.path.exists(tmp):
            os.remove(tmp)


def _umask():
    """The process's umask, read without changing it where Linux says it (setting it to 0
    and back, the portable way, races with other threads creating files meanwhile)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0)
    os.umask(mask)
    return mask

"""Untrusted files never take the process down.

VTK's C++ readers trust what a file declares: a corrupt legacy cell count is a SIGSEGV, a
huge ``NumberOfPoints`` or zlib block header a ``std::bad_alloc`` abort, a wrong
``header_type`` a SIGFPE, deep XML nesting a stack overflow.  Two layers stop that:

1. :func:`precheck_xml` — cheap checks in this process before any C++ reader sees the file:
   the XML prologue's nesting depth, ``header_type`` and ``compressor`` values, and the
   declared ``NumberOfPoints`` / ``NumberOfCells`` against what the file's size can hold.
2. :func:`isolated` — the read itself runs in a forked child under an address-space cap.
   The child sends its result back through an anonymous in-memory file (``memfd``),
   mapped, not copied, in the parent: the arrays come back as views of one mapping, which
   lives as long as any of them.  Its death by a signal, or its exhausting the cap, becomes
   one :class:`~hexmap.errors.MeshFormatError` naming the file, and whatever it printed on
   stderr is kept out of the user's terminal (its last line goes into the message).

A child that runs longer than :func:`read_timeout` (5 minutes plus a second per MiB of the
file, or ``HEXMAP_READ_TIMEOUT``) is killed and that is the error.

The child is forked (no re-import), so the cost is one copy of the arrays read; measured
in ``bench/bench_guard.py``.  A process's first read forks the caller itself; later VTK
reads (:data:`hexmap.io._zygote.SERVED`) are forked from a small reader process started
after that first read (:mod:`hexmap.io._zygote`: the same fresh child per read, without the
cost of forking a big caller); the CLI, which reads each file once, never starts one.
``HEXMAP_ISOLATE=fork`` forks the caller for every read; ``HEXMAP_ISOLATE=0`` reads
in-process (for benchmarks and debugging only: a hostile file can then crash the process).
"""

import contextlib
import mmap
import os
import pickle
import re
import resource
import signal
import struct
import sys
import tempfile
import time

from hexmap.errors import HexmapError, MeshFormatError

from . import _zygote

#: Deepest XML element nesting accepted (VTK files use 5; XDMF about 8).
MAX_XML_DEPTH = 64
#: zlib cannot compress by more than about 1032:1; with slack for headers and base64.
MAX_COMPRESSION = 1100
#: Most components per tuple accepted in an array (hexmap writes at most 24, weights 8).
MAX_COMPONENTS = 4096
#: Fraction of physical memory the child may map (its address-space cap).
CHILD_MEMORY_FRACTION = 0.8
#: The isolated reader is killed after READ_TIMEOUT_FLOOR seconds plus one second per
#: READ_TIMEOUT_RATE bytes of the file (VTK reads ~30 MB/s, meshio's ASCII readers a few
#: MB/s, so a valid file finishes far inside it); ``HEXMAP_READ_TIMEOUT`` (seconds, 0 for
#: none) overrides it.
READ_TIMEOUT_FLOOR = 300.0
READ_TIMEOUT_RATE = 1 << 20
_ALIGN = 64


def enabled():
    """Whether :func:`isolated` reads in a child (``HEXMAP_ISOLATE`` is not ``0`` and the
    platform has ``fork``)."""
    return os.environ.get("HEXMAP_ISOLATE", "1") != "0" and hasattr(os, "fork")


def _fork():
    """``os.fork()`` with SIGTERM ignored across it: numba's GNU OpenMP pool, once used,
    sends every forked child SIGTERM from its at-fork handler.  The child never runs numba,
    so it restores the default disposition and goes on."""
    previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    pid = os.fork()
    if pid == 0:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    else:
        signal.signal(signal.SIGTERM, previous)
    return pid


def _physical_memory():
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 36


def _scratch_file(name):
    """An anonymous file in memory (``memfd``): no name, nothing to clean up."""
    if hasattr(os, "memfd_create"):
        return os.memfd_create(f"hexmap-{name}", 0)
    fh = tempfile.TemporaryFile()
    return os.dup(fh.fileno())


def _signal_name(num):
    try:
        return signal.Signals(num).name
    except ValueError:
        return f"signal {num}"


def _child(fn, args, out_fd, err_fd, sock=None):
    """Run ``fn(*args)`` and write ``(ok, value)`` pickled to ``out_fd`` (large arrays in
    files of their own, passed on ``sock``: :func:`_write_frames`); never returns."""
    code = 0
    try:
        os.dup2(err_fd, 2)                     # C++ abort messages go to the scratch file
        import faulthandler
        faulthandler.disable()                 # its dump would go to the parent's stderr
        limit = int(_physical_memory() * CHILD_MEMORY_FRACTION)
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        if soft == resource.RLIM_INFINITY or soft > limit:
            cap = limit if hard == resource.RLIM_INFINITY else min(limit, hard)
            resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
        try:
            result = (True, fn(*args))
        except HexmapError as exc:
            result = (False, exc)
        except MemoryError:
            result = (False, MemoryError())
        except Exception as exc:            # an unexpected error: report it by type and text
            result = (False, MeshFormatError(f"{type(exc).__name__}: {exc}"))
        buffers = []
        meta = pickle.dumps(result, protocol=5, buffer_callback=buffers.append)
        _write_frames(out_fd, meta, buffers, sock)
    except BaseException as exc:               # noqa: BLE001 - the child must never return
        code = 3
        try:
            os.write(2, f"{type(exc).__name__}: {exc}\n".encode())
        except BaseException:                  # noqa: BLE001
            pass
    finally:
        os._exit(code)


#: Arrays of at least this many bytes come back in an anonymous file of their own, mapped
#: by the parent: its arrays are then views that need no copy and keep no other array
#: alive.  At most _MAX_OWN_FILES of them (one message of passed descriptors).
_OWN_FILE_BYTES = 1 << 20
_MAX_OWN_FILES = 200


def own_files():
    """Whether large arrays come back from the child in files of their own (Linux: memfd
    and descriptor passing), so the caller can keep them without copying."""
    import socket
    return hasattr(os, "memfd_create") and hasattr(socket, "send_fds") and enabled()


def shared_reply():
    """Whether an isolated call's large arrays come back as views of one shared reply, which
    stays in memory as long as any of them (so a caller copies what it keeps, and the child
    narrows ids to halve that copy): isolation on, arrays not in files of their own."""
    return enabled() and not own_files()


def _write_frames(fd, meta, buffers, sock=None):
    """Header ``(len(meta), n)``, then per buffer ``(nbytes, slot)``, the pickle's meta and
    the buffers with ``slot`` -1 (aligned); a buffer with ``slot`` k >= 0 is in the k-th
    file descriptor sent on ``sock`` (one message, always sent when ``sock`` is given)."""
    raws = [b.raw() for b in buffers]
    slots, files = [], []
    for r in raws:
        if sock is not None and r.nbytes >= _OWN_FILE_BYTES and len(files) < _MAX_OWN_FILES:
            own = os.memfd_create("hexmap-array", 0)
            _write_all(own, r)
            slots.append(len(files))
            files.append(own)
        else:
            slots.append(-1)
    head = struct.pack("<QQ", len(meta), len(raws)) + b"".join(
        struct.pack("<Qq", r.nbytes, k) for r, k in zip(raws, slots))
    _write_all(fd, head + meta)
    pos = len(head) + len(meta)
    for r, k in zip(raws, slots):
        if k >= 0:
            continue
        pad = -pos % _ALIGN
        _write_all(fd, b"\0" * pad)
        _write_all(fd, r)
        pos += pad + r.nbytes
    if sock is not None:
        import socket
        socket.send_fds(sock, [b"F"], files)


def _write_all(fd, data):
    view = memoryview(data).cast("B")
    while view.nbytes:
        view = view[os.write(fd, view):]


def _read_frames(fd, files=()):
    """The ``(ok, value)`` of :func:`_write_frames`: buffers are views of the mapped reply
    (private mappings: writable) or, with ``slot`` >= 0, each the mapping of its own file."""
    size = os.fstat(fd).st_size
    if size < 16:
        raise EOFError
    mm = mmap.mmap(fd, size, access=mmap.ACCESS_COPY)   # private: arrays come back writable
    n_meta, n_buf = struct.unpack_from("<QQ", mm, 0)
    entries = struct.unpack_from(f"<{2 * n_buf}q", mm, 16)
    pos = 16 + 16 * n_buf
    meta = bytes(mm[pos:pos + n_meta])
    pos += n_meta
    view, buffers = memoryview(mm), []
    for n, slot in zip(entries[0::2], entries[1::2]):
        if slot >= 0:
            if slot >= len(files) or n <= 0 or os.fstat(files[slot]).st_size < n:
                raise EOFError
            buffers.append(mmap.mmap(files[slot], n, access=mmap.ACCESS_COPY))
            continue
        pos += -pos % _ALIGN
        if n < 0 or pos + n > size:
            raise EOFError
        buffers.append(view[pos:pos + n])
        pos += n
    return pickle.loads(meta, buffers=buffers)


def isolated(fn, *args, path, action="read"):
    """``fn(*args)`` run in a forked child; its result (picklable) is returned here.

    A :class:`HexmapError` raised in the child is raised again here; the child's death (a
    signal, the memory cap) becomes a :class:`MeshFormatError` naming ``path``.
    ``HEXMAP_ISOLATE=0``: ``fn(*args)`` in this process.
    """
    return start(fn, *args, path=path, action=action).result()


def start(fn, *args, path, action="read"):
    """:func:`isolated` started now and collected later: the child runs while this process
    does other work; :meth:`Pending.result` waits for it (its time limit counts from now)."""
    return Pending(fn, args, path, action)


class Pending:
    """An isolated call in flight (:func:`start`).  :meth:`result` returns its value or
    raises what :func:`isolated` would; :meth:`cancel` stops it.  In-process
    (``HEXMAP_ISOLATE=0``) the call runs in :meth:`result`."""

    def __init__(self, fn, args, path, action):
        self.path, self.action = path, action
        self._call, self._pid = (fn, args), None
        if not enabled():
            return
        self._out, self._err = _scratch_file("out"), _scratch_file("err")
        self._sock = child_sock = self._pidfd = None
        if own_files() and _zygote.served(fn):
            client = _zygote.client()
            started = client and client.submit(_child, fn, args, self._out, self._err)
            if started:
                self._sock, self._pid, self._pidfd = started
                self._limit, self._t0 = read_timeout(path), time.monotonic()
                return
        try:
            if own_files():
                import socket
                self._sock, child_sock = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
            sys.stdout.flush()
            sys.stderr.flush()
            pid = _fork()
        except BaseException:
            self._close()
            if child_sock is not None:
                child_sock.close()
            raise
        if pid == 0:
            if self._sock is not None:
                self._sock.close()
            _child(fn, args, self._out, self._err, child_sock)
        if child_sock is not None:
            child_sock.close()
        self._pid, self._limit, self._t0 = pid, read_timeout(path), time.monotonic()

    def result(self):
        if self._call is None:
            raise RuntimeError("the result of an isolated call is taken once")
        fn, args = self._call
        self._call = None
        if self._pid is None:
            return fn(*args)
        if self._pidfd is not None:
            return self._served_result()
        path, pid = self.path, self._pid
        try:
            limit = self._limit
            left = None if limit is None else max(limit - (time.monotonic() - self._t0), 0.0)
            try:
                status = _wait(pid, left)
            except BaseException:
                self._kill()
                raise
            if status is None:
                self._kill()
                raise _timeout(path, limit)
            self._pid = None
            if os.WIFSIGNALED(status) or os.WEXITSTATUS(status) != 0:
                raise _death(path, self.action, status, self._err)
            try:
                ok, value = _read_frames(self._out, self._files())
            except (EOFError, pickle.UnpicklingError, struct.error, ValueError, OSError) as exc:
                raise MeshFormatError(f"{path}: the isolated reader returned no result "
                                      f"({exc}); the file is corrupt.") from None
        finally:
            self._close()
        return self._value(ok, value)

    def _served_result(self):
        """:meth:`result` of a read forked by the reader process (:mod:`._zygote`): done
        when the child's ``F`` message arrives (its reply is complete: no wait for its exit),
        failed on the server's ``S`` (the child's wait status) or on end of file (the
        server died with the child)."""
        import socket
        path, sock = self.path, self._sock
        try:
            while True:
                left = None if self._limit is None else \
                    max(self._limit - (time.monotonic() - self._t0), 0.0)
                try:
                    msg, fds, _, _ = _recv(sock, left)
                except BaseException:
                    self._kill()
                    raise
                if msg is None:
                    self._kill()
                    raise _timeout(path, self._limit)
                if msg == b"F":
                    self._pid = None
                    self._received = fds
                    try:
                        ok, value = _read_frames(self._out, fds)
                    except (EOFError, pickle.UnpicklingError, struct.error, ValueError,
                            OSError) as exc:
                        raise MeshFormatError(f"{path}: the isolated reader returned no result "
                                              f"({exc}); the file is corrupt.") from None
                    break
                for fd in fds:
                    os.close(fd)
                if msg[:1] == b"S" and len(msg) == 9:
                    self._pid = None
                    status = struct.unpack("<q", msg[1:])[0]
                    if os.WIFSIGNALED(status) or os.WEXITSTATUS(status) != 0:
                        raise _death(path, self.action, status, self._err)
                    raise MeshFormatError(f"{path}: the isolated reader returned no result; "
                                          "the file is corrupt.")
                if not msg:                        # the server died, and then the child
                    self._pid = None
                    raise MeshFormatError(f"{path}: the isolated reader was stopped from "
                                          f"outside while trying to {self.action} it; read "
                                          "it again.")
        except socket.error as exc:
            raise MeshFormatError(f"{path}: the isolated reader returned no result ({exc}); "
                                  "read it again.") from None
        finally:
            self._close()
        return self._value(ok, value)

    def _value(self, ok, value):
        path = self.path
        if ok:
            return value
        if isinstance(value, MemoryError):
            raise MeshFormatError(
                f"{path}: reading it needs more memory than the reader's cap "
                f"({_physical_memory() * CHILD_MEMORY_FRACTION / 2**30:.1f} GiB, "
                f"{CHILD_MEMORY_FRACTION:.0%} of RAM) for a file of {_size(path)}; its "
                "declared sizes are corrupt, or it needs a bigger machine.")
        raise value

    def cancel(self):
        """Stop the child (if running) and free what it holds; the result is dropped."""
        self._call = None
        self._kill()
        self._close()

    def _kill(self):
        if self._pid is not None and getattr(self, "_pidfd", None) is not None:
            _zygote.kill(self._pidfd)              # the server reaps it
            self._pid = None
        if self._pid is not None:
            try:
                os.kill(self._pid, signal.SIGKILL)
                os.waitpid(self._pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
            self._pid = None

    def _files(self):
        """The descriptors of the child's own-file arrays (its one message on the socket;
        sent before it exited, so it is waiting there)."""
        if self._sock is None:
            return []
        import socket
        self._sock.settimeout(10.0)
        try:
            _, fds, _, _ = socket.recv_fds(self._sock, 1, _MAX_OWN_FILES)
        except (OSError, socket.timeout) as exc:
            raise EOFError(f"no array files ({exc})") from None
        self._received = fds
        return fds

    def _close(self):
        for name in ("_out", "_err"):
            fd = getattr(self, name, None)
            if fd is not None:
                os.close(fd)
                setattr(self, name, None)
        for fd in getattr(self, "_received", ()):
            os.close(fd)                        # their mappings keep what they need
        self._received = ()
        if getattr(self, "_pidfd", None) is not None:
            os.close(self._pidfd)
            self._pidfd = None
        sock = getattr(self, "_sock", None)
        if sock is not None:
            sock.close()
            self._sock = None

    def __del__(self):
        try:
            self.cancel()
        except Exception:       # noqa: BLE001 - at interpreter exit os may be half gone
            pass


def _recv(sock, timeout):
    """One message on the reply socket and its descriptors; ``(None, [], 0, None)`` after
    ``timeout`` seconds (None: wait)."""
    import select
    import socket
    if timeout is not None and not select.select([sock], [], [], timeout)[0]:
        return None, [], 0, None
    return socket.recv_fds(sock, 64, _MAX_OWN_FILES)


def _timeout(path, limit):
    return MeshFormatError(
        f"{path}: the file reader did not finish within {limit:g} s "
        f"({_size(path)}; it was stopped); the file is hostile or corrupt — or, if "
        "it is valid and huge, allow more with HEXMAP_READ_TIMEOUT=SECONDS (0: no "
        "limit).")


def read_timeout(path):
    """Seconds the isolated reader of ``path`` may run (None: no limit): the floor plus a
    second per :data:`READ_TIMEOUT_RATE` bytes, or ``HEXMAP_READ_TIMEOUT``."""
    given = os.environ.get("HEXMAP_READ_TIMEOUT")
    if given is not None:
        try:
            value = float(given)
        except ValueError:
            value = float("nan")
        if not (value >= 0 and value != float("inf")):
            raise MeshFormatError(f"HEXMAP_READ_TIMEOUT={given!r} is not a number of seconds "
                                  "(>= 0; 0 for no limit); fix or unset it.")
        return value or None
    try:
        size = os.path.getsize(path)
    except OSError:
        size = 0
    return READ_TIMEOUT_FLOOR + size / READ_TIMEOUT_RATE


def _wait(pid, limit):
    """``waitpid`` status of ``pid``, or None when it runs longer than ``limit`` seconds."""
    if limit is None:
        return os.waitpid(pid, 0)[1]
    import select
    deadline = time.monotonic() + limit
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):
        fd = None
    try:
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return status
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            if fd is not None:
                select.select([fd], [], [], left)       # readable when the child exits
            else:
                time.sleep(min(left, 0.005))
    finally:
        if fd is not None:
            os.close(fd)


def _size(path):
    try:
        return f"{os.path.getsize(path):,} bytes"
    except OSError:
        return "unknown size"


def _death(path, action, status, err_fd):
    try:
        os.lseek(err_fd, 0, os.SEEK_SET)
        text = os.read(err_fd, 1 << 16).decode("utf-8", "replace")
    except OSError:
        text = ""
    last = next((ln.strip() for ln in reversed(text.splitlines()) if ln.strip()), "")
    last = f"; it said: {last[:200]}" if last else ""
    how = (f"was killed by {_signal_name(os.WTERMSIG(status))}" if os.WIFSIGNALED(status)
           else f"exited with status {os.WEXITSTATUS(status)}")
    return MeshFormatError(f"{path}: the file reader crashed while trying to {action} it "
                           f"(the isolated reader {how}{last}); the file ({_size(path)}) is "
                           "corrupt or hostile — regenerate it from its source.")


# --------------------------------------------------------------------------- XML pre-check

@contextlib.contextmanager
def _markup(path):
    """``(buffer, end)``: the file mapped, and where its markup ends (``<AppendedData``, or
    the end of the file).  Searched in place, never copied: ~0.16 s for 35 MB of inline
    base64, where reading and joining the bytes took 0.8 s."""
    with open(path, "rb") as fh:
        if os.fstat(fh.fileno()).st_size == 0:
            yield b"", 0
            return
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            at = mm.find(b"<AppendedData")
            yield mm, (at if at >= 0 else len(mm))


_TAG = re.compile(rb"<(/?)([A-Za-z_][\w.:-]*)([^<>]*?)(/?)>")
_ATTR = re.compile(rb'([A-Za-z_][\w.:-]*)\s*=\s*"([^"]*)"')
_SIZES = {b"NumberOfPoints": 3, b"NumberOfCells": 1, b"NumberOfVerts": 1,
          b"NumberOfLines": 1, b"NumberOfStrips": 1, b"NumberOfPolys": 1}
_GEOMETRY = {b"Spacing", b"Origin", b"Direction"}
_HEADER_TYPES = {b"UInt32", b"UInt64"}
_COMPRESSORS = {b"vtkZLibDataCompressor", b"vtkLZ4DataCompressor", b"vtkLZMADataCompressor"}


def _check_numbers(path, key, value):
    """``Spacing="0.5 0.5 0.5"``: VTK reads a token that is not a number as 1 (or 0)."""
    tokens = value.split()
    try:
        numbers = [float(t) for t in tokens]
    except ValueError:
        numbers = [float("nan")]
    if not tokens or not all(map(_finite, numbers)):
        raise MeshFormatError(f"{path}: {key.decode()}=\"{value.decode(errors='replace')}\" is "
                              "not a list of finite numbers (VTK would read garbage there); "
                              "the file is corrupt.")


def _finite(x):
    return x == x and abs(x) != float("inf")


def _check_tags(path, markup, end, max_depth):
    """:func:`precheck_xml`'s checks of the tags in ``markup[:end]``; returns the number of
    values the size attributes declare."""
    depth, total = 0, 0
    for m in _TAG.finditer(markup, 0, end):
        closing, name, attrs, empty = m.groups()
        if name.startswith(b"?") or name.startswith(b"!"):
            continue
        if closing:
            depth -= 1
            continue
        if not empty:
            depth += 1
            if depth > max_depth:
                raise MeshFormatError(f"{path}: XML elements are nested more than {max_depth} "
                                      "deep; a VTK file uses 5 levels, so this one is corrupt "
                                      "or hostile.")
        for key, value in _ATTR.findall(attrs):
            if key == b"header_type" and value not in _HEADER_TYPES:
                raise MeshFormatError(f"{path}: header_type={value.decode(errors='replace')!r}"
                                      " is not UInt32 or UInt64; the file is corrupt.")
            if key == b"compressor" and value not in _COMPRESSORS:
                raise MeshFormatError(f"{path}: compressor={value.decode(errors='replace')!r} "
                                      "is not a VTK compressor; the file is corrupt.")
            if key in _GEOMETRY:
                _check_numbers(path, key, value)
            if key == b"NumberOfComponents" and (not value.strip().isdigit()
                                                 or int(value) > MAX_COMPONENTS):
                raise MeshFormatError(f"{path}: NumberOfComponents="
                                      f"{value.decode(errors='replace')!r} is not a count up to "
                                      f"{MAX_COMPONENTS} (VTK allocates that many values per "
                                      "point or cell); the file is corrupt.")
            if key in _SIZES:
                if not value.strip().isdigit():
                    raise MeshFormatError(f"{path}: {key.decode()}="
                                          f"{value.decode(errors='replace')!r} is not a count "
                                          "(a non-negative integer); the file is corrupt.")
                total += int(value) * _SIZES[key]
    return total


def precheck_xml(path, max_depth=MAX_XML_DEPTH):
    """Refuse a VTK XML file whose markup a C++ reader would trust to its death.

    Reads the markup before ``<AppendedData>`` (the arrays are not parsed): element nesting
    deeper than ``max_depth``, an unknown ``header_type`` or ``compressor``, a non-integer
    or negative ``NumberOf*`` attribute, or declared sizes the file is too small to hold
    (at most :data:`MAX_COMPRESSION` values per byte) raise :class:`MeshFormatError`.
    """
    size = os.path.getsize(path)
    with _markup(path) as (markup, end):
        total = _check_tags(path, markup, end, max_depth)
    if total > MAX_COMPRESSION * max(size, 1):
        raise MeshFormatError(f"{path}: it declares {total:,} values but holds {size:,} bytes, "
                              f"more than even zlib's best ratio ({MAX_COMPRESSION}:1) allows; "
                              "its size fields are corrupt.")

"""The reader process: a small process, started once, that forks each isolated read.

Forking the caller for every read (:mod:`hexmap.io._guard`'s first design) costs what the
caller has grown to: ~10 ms of page tables for a process holding a few meshes, copy-on-write
faults on every heap page the child touches, and a wait for a big child's exit.  After the
first isolated read of a process, :func:`client` starts this module as a fresh interpreter
(``python -c "...serve(fd)"``, numpy and VTK's readers imported, nothing else) and later
reads are forked from it instead: the same fresh child per read, under the same memory cap,
sending its arrays straight to the caller (:func:`hexmap.io._guard._child`), so a hostile
file still meets a process of its own and nothing it does outlives its read.

Protocol, on a ``SOCK_SEQPACKET`` pair per read (the caller's end ``P``, the child's
``C``): the caller sends ``(run, fn, args, cwd, environ)`` pickled, with the descriptors
``C``, the reply file and the stderr file, on the control socket; the server forks the
child, answers ``b"P"`` + pid with a pidfd on ``C``, and the child runs ``run`` (the
caller's :func:`~hexmap.io._guard._child`) in ``cwd`` with ``environ``: it sends ``b"F"``
with its array files when its reply is complete (:func:`~hexmap.io._guard._write_frames`).
When the child has exited the server sends ``b"S"`` + its wait status and closes ``C``.
``b"E"``: the request could not be unpickled here (the caller forks itself instead).

The server exits when the control socket closes (its caller exited or died, however), and
kills its children in flight first; SIGINT is ignored (Ctrl-C reaches the caller, which
stops its read).  Only :data:`SERVED` functions are sent here: their module is imported
here and they read nothing but their arguments (a test's monkeypatch in the caller would
not reach them).
"""

import contextlib
import os
import pickle
import select
import signal
import socket
import struct
import sys
import threading

#: The functions the reader process runs ("module:qualname"): the VTK reads.
SERVED = frozenset({"hexmap.io._vtk:_read_parts"})
#: Modules the server imports before it says it is ready (so no read pays for them).
_PRELOAD = ("numpy", "hexmap.io._vtk", "hexmap.io._guard", "vtkmodules.vtkIOXML",
            "vtkmodules.vtkIOLegacy", "vtkmodules.util.numpy_support")
#: Largest request (pickled function, arguments, folder and environment) sent here.
_MAX_REQUEST = 1 << 17
#: Seconds the caller waits for the server to answer a request with the child's pid.
_ANSWER_TIMEOUT = 10.0


def served(fn):
    """Whether ``fn`` may run in the reader process (:data:`SERVED`)."""
    return f"{getattr(fn, '__module__', '')}:{getattr(fn, '__qualname__', '')}" in SERVED


# ------------------------------------------------------------------------- in the caller

class Client:
    """The caller's handle on its reader process (:func:`client`)."""

    def __init__(self):
        import subprocess
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        env = dict(os.environ)
        env["HEXMAP_READER_PATH"] = os.pathsep.join(p for p in sys.path if p)
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", "import os, sys; sys.path[:0] = "
                 "os.environ.pop('HEXMAP_READER_PATH').split(os.pathsep); "
                 f"from hexmap.io._zygote import serve; serve({theirs.fileno()})"],
                pass_fds=[theirs.fileno()], env=env, stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, close_fds=True)
        finally:
            theirs.close()
        self.sock, self.ready, self.pid = ours, False, os.getpid()

    def state(self):
        """``"ready"``, ``"starting"`` or ``"dead"`` (checked without waiting)."""
        if self.sock.fileno() < 0 or self.proc.poll() is not None:
            return "dead"
        if not self.ready:
            if not select.select([self.sock], [], [], 0)[0]:
                return "starting"
            self.ready = self.sock.recv(16) == b"R"
            if not self.ready:                     # it failed to start: closed unready
                return "dead"
        return "ready"

    def submit(self, run, fn, args, out_fd, err_fd):
        """Start ``run(fn, args, out_fd, err_fd, C)`` (:func:`hexmap.io._guard._child`) in a
        child of the server: ``(socket P, pid, pidfd)``, or None when this server cannot
        take it (the caller forks instead)."""
        request = pickle.dumps((run, fn, args, os.getcwd(), dict(os.environ)))
        if len(request) > _MAX_REQUEST:
            return None
        mine, childs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            with _LOCK:
                socket.send_fds(self.sock, [request], [childs.fileno(), out_fd, err_fd])
            childs.close()
            mine.settimeout(_ANSWER_TIMEOUT)
            msg, fds, _, _ = socket.recv_fds(mine, 64, 1)
            mine.settimeout(None)
        except OSError:
            mine.close()
            childs.close()
            self.close()                           # broken or stuck: start a new one later
            return None
        if msg[:1] != b"P" or len(msg) != 9 or len(fds) != 1:
            for fd in fds:
                os.close(fd)
            mine.close()
            if msg != b"E":                        # E: not importable there; the server is fine
                self.close()
            return None
        return mine, struct.unpack("<q", msg[1:])[0], fds[0]

    def close(self):
        """Stop using the server: its control socket closed, it exits (and is reaped)."""
        try:
            self.sock.close()
        except OSError:
            pass
        if os.getpid() == self.pid:
            try:
                self.proc.wait(timeout=5)
            except Exception:                      # noqa: BLE001 - it is being killed anyway
                self.proc.kill()
                self.proc.wait()


_LOCK = threading.Lock()
_CLIENT = None
_STATE = {"reads": 0, "failures": 0, "enabled": True, "held": 0}
#: Starts of the reader process that may fail before this process stops trying.
_MAX_FAILURES = 3


def client():
    """The ready reader process, or None: none is started before this process's second
    isolated read (a process that reads once, as the CLI does, never pays to start one),
    one that is still starting is not waited for, and one that died is replaced."""
    global _CLIENT
    with _LOCK:
        _STATE["reads"] += 1
        if not _STATE["enabled"] or _STATE["reads"] < 2 or not _possible() or \
                os.environ.get("HEXMAP_ISOLATE") == "fork":
            return None
        c = _CLIENT
        if c is not None and c.pid != os.getpid():     # a fork of the caller: not its server
            c = _CLIENT = None
        state = None if c is None else c.state()
        if state == "starting":
            return None
        if state == "dead":
            _STATE["failures"] += not c.ready
            _forget(c)
            c = None
        if c is None:
            if _STATE["failures"] >= _MAX_FAILURES or _STATE["held"]:
                return None
            try:
                _CLIENT = Client()
            except OSError:
                _STATE["failures"] += 1
            if _CLIENT is not None and len(_STARTED) == 0:
                import atexit
                atexit.register(shutdown)
                _STARTED.append(True)
            return None
        return c


_STARTED = []


def _possible():
    """Linux's memfd, descriptor passing and pidfds, and an interpreter to start: inside
    ParaView (``sys.executable`` is ``paraview`` or ``pvpython``) or an embedded Python,
    every read forks the caller."""
    import re
    return (hasattr(os, "memfd_create") and hasattr(socket, "send_fds")
            and hasattr(os, "pidfd_open") and hasattr(socket, "SOCK_SEQPACKET")
            and bool(re.fullmatch(r"python[\d.]*", os.path.basename(sys.executable or ""))))


def _forget(c):
    global _CLIENT
    if _CLIENT is c:
        _CLIENT = None
    threading.Thread(target=c.close, daemon=True).start()   # reaping may wait; not here


@contextlib.contextmanager
def held():
    """No reader process is started while the block runs (one that runs is used): the CLI
    reads each file once, and a server started for its second file would only compete
    with its work for the CPU."""
    _STATE["held"] += 1
    try:
        yield
    finally:
        _STATE["held"] -= 1


def disable():
    """Never use a reader process in this process (the CLI reads each file once) and stop
    one that runs."""
    _STATE["enabled"] = False
    shutdown()


def shutdown():
    """Stop the reader process now (it is also stopped when this process exits)."""
    global _CLIENT
    with _LOCK:
        c, _CLIENT = _CLIENT, None
    if c is not None:
        c.close()


def _after_fork_in_child():
    """A fork of the caller (a reader child, multiprocessing) does not share its server."""
    global _CLIENT, _LOCK
    _LOCK = threading.Lock()
    c, _CLIENT = _CLIENT, None
    if c is not None:
        try:
            c.sock.close()
        except OSError:
            pass
        c.proc.returncode = 0                      # not ours to wait for


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def kill(pidfd):
    """SIGKILL the child behind ``pidfd`` (no pid reuse can misdirect it)."""
    try:
        signal.pidfd_send_signal(pidfd, signal.SIGKILL)
    except (OSError, AttributeError):
        pass


# ------------------------------------------------------------------------- in the server

def serve(fd):
    """The server's loop (:mod:`this module <hexmap.io._zygote>`); never returns."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    ctl = socket.socket(fileno=fd)
    import importlib
    try:
        for name in _PRELOAD:
            importlib.import_module(name)
        ctl.send(b"R")
    except BaseException:                          # noqa: BLE001 - unready: the caller sees EOF
        os._exit(1)
    children = {}                                  # pidfd -> (pid, C)
    while True:
        try:
            ready, _, _ = select.select([ctl, *children], [], [])
        except InterruptedError:
            continue
        for fd in ready:
            if fd is ctl:
                if not _take(ctl, children):
                    for pidfd, (pid, c) in children.items():
                        kill(pidfd)
                    os._exit(0)
            else:
                pid, c = children.pop(fd)
                _, status = os.waitpid(pid, 0)
                try:
                    c.send(b"S" + struct.pack("<q", status), socket.MSG_NOSIGNAL)
                except OSError:                    # the caller has what it needed, or gave up
                    pass
                c.close()
                os.close(fd)


def _take(ctl, children):
    """One request from ``ctl``: fork its child (False: the caller has gone)."""
    try:
        msg, fds, _, _ = socket.recv_fds(ctl, _MAX_REQUEST, 3)
    except OSError:
        return False
    if not msg:
        return False
    if len(fds) != 3:
        for x in fds:
            os.close(x)
        return True
    c = socket.socket(fileno=fds[0])
    try:
        run, fn, args, cwd, environ = pickle.loads(msg)
    except Exception:                              # noqa: BLE001 - not importable here
        c.send(b"E", socket.MSG_NOSIGNAL)
        c.close()
        os.close(fds[1])
        os.close(fds[2])
        return True
    go_r, go_w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(go_w)
        os.read(go_r, 1)                           # the caller has our pid before our reply
        os.close(go_r)
        ctl.close()
        for pidfd, (_, other) in children.items():
            os.close(pidfd)
            other.close()
        try:
            os.chdir(cwd)
            os.environ.clear()
            os.environ.update(environ)
        except OSError:
            pass
        run(fn, args, fds[1], fds[2], c)           # never returns
    os.close(go_r)
    os.close(fds[1])
    os.close(fds[2])
    pidfd = os.pidfd_open(pid)
    try:
        socket.send_fds(c, [b"P" + struct.pack("<q", pid)], [pidfd])
    except OSError:
        pass
    try:
        os.write(go_w, b"g")
    except OSError:         # the child is gone already (killed as soon as the caller had its
        pass                # pid): its exit status still comes from its pidfd, below
    os.close(go_w)
    children[pidfd] = (pid, c)
    return True

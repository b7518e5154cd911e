"""The reader process (hexmap.io._zygote): reads after a process's first are forked from it,
give what an in-process read gives, fail as a forked read fails, survive its death, and
leave nothing running after the caller exits."""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import hexmap
from hexmap.errors import MeshFormatError
from hexmap.io import _guard, _vtk, _zygote
from hexmap.meshing.samples import box_grid

pytestmark = pytest.mark.skipif(not (_guard.own_files() and _zygote._possible()),
                                reason="no memfd / descriptor passing / pidfd here")


def _mesh_file(tmp_path, name="m.vtu", shape=(4, 3, 2)):
    path = tmp_path / name
    mesh = box_grid(shape)
    mesh.structured_shape = None
    hexmap.write(path, mesh.copy(point_data={"f": mesh.points[:, 0].copy()}))
    return path, mesh


def _server(path, timeout=120.0):
    """Read ``path`` until the reader process is up; its client."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        hexmap.read(path)
        c = _zygote._CLIENT
        if c is not None and c.state() == "ready":
            return c
        time.sleep(0.05)
    pytest.fail("the reader process did not start")


def _served_start(path):
    """``_read_parts`` of ``path`` started through the reader process (no pre-check)."""
    pending = _guard.start(_vtk._read_parts, path, False, False, path=path)
    assert pending._pidfd is not None, "not served by the reader process"
    return pending


def _gone(pid, timeout=10.0):
    """Whether ``pid`` has exited (and is not a zombie) within ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().rsplit(")", 1)[1].split()[0] in ("Z", "X"):
                    return True
        except OSError:
            return True
        time.sleep(0.02)
    return False


def test_served_read_equals_in_process_read(tmp_path, monkeypatch):
    path, mesh = _mesh_file(tmp_path)
    server = _server(path)
    pending = _served_start(path)
    assert pending.result()["uniform"] == (12, 8, mesh.n_cells)
    served = hexmap.read(path)
    assert _zygote._CLIENT is server                 # the same process served them all
    monkeypatch.setenv("HEXMAP_ISOLATE", "0")
    here = hexmap.read(path)
    for a, b in ((served.points, here.points), (served.cells, here.cells),
                 (served.point_data["f"], here.point_data["f"]), (served.cells, mesh.cells)):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    served.cells[0, 0] = 7                          # ours to change: a private mapping
    assert served.cells.flags.writeable


def _fifo(tmp_path):
    """A .vtu that is a named pipe: a reader opening it waits for a writer (forever)."""
    path = tmp_path / "slow.vtu"
    os.mkfifo(path)
    return path


def test_served_child_killed_is_one_error_and_the_server_goes_on(tmp_path):
    path, _ = _mesh_file(tmp_path)
    server = _server(path)
    pending = _served_start(_fifo(tmp_path))
    os.kill(pending._pid, signal.SIGKILL)
    with pytest.raises(MeshFormatError, match=r"slow\.vtu: the file reader crashed while "
                                              r"trying to read it \(the isolated reader was "
                                              r"killed by SIGKILL"):
        pending.result()
    assert hexmap.read(path).n_cells == 24
    assert _zygote._CLIENT is server and server.state() == "ready"


def test_child_killed_at_once_leaves_the_server_up(tmp_path):
    """A child killed as soon as its pid is known, before the server has released it to run
    (the server's write to its start pipe then fails with EPIPE): the server took that
    error for its own and exited, so the read failed as "stopped from outside" (4 in 200
    here) and the next one waited for a new server."""
    path, _ = _mesh_file(tmp_path)
    server = _server(path)
    for i in range(40):
        fifo = tmp_path / f"slow{i}.vtu"
        os.mkfifo(fifo)
        pending = _served_start(fifo)
        os.kill(pending._pid, signal.SIGKILL)
        with pytest.raises(MeshFormatError, match=r"killed by SIGKILL"):
            pending.result()
    assert _zygote._CLIENT is server and server.state() == "ready"
    assert hexmap.read(path).n_cells == 24


def test_served_child_that_hangs_is_stopped(tmp_path, monkeypatch):
    path, _ = _mesh_file(tmp_path)
    _server(path)
    monkeypatch.setenv("HEXMAP_READ_TIMEOUT", "0.5")
    pending = _served_start(_fifo(tmp_path))
    pid = pending._pid
    with pytest.raises(MeshFormatError, match=r"slow\.vtu: the file reader did not finish "
                                              r"within 0\.5 s"):
        pending.result()
    assert _gone(pid)                                # killed, and reaped by the server


def test_killed_server_is_replaced(tmp_path):
    path, mesh = _mesh_file(tmp_path)
    old = _server(path)
    os.kill(old.proc.pid, signal.SIGKILL)
    old.proc.wait()
    for _ in range(3):                               # forked reads until a new one is up
        assert np.array_equal(hexmap.read(path).cells, mesh.cells)
    new = _server(path)
    assert new is not old and new.proc.pid != old.proc.pid
    assert np.array_equal(hexmap.read(path).cells, mesh.cells)


def test_a_server_killed_during_a_read(tmp_path):
    """The child still answers (its socket is its own); if both die, one error line."""
    path, _ = _mesh_file(tmp_path)
    server = _server(path)
    pending = _served_start(_fifo(tmp_path))
    os.kill(server.proc.pid, signal.SIGKILL)
    server.proc.wait()
    os.kill(pending._pid, signal.SIGKILL)
    with pytest.raises(MeshFormatError, match=r"slow\.vtu: the isolated reader was stopped "
                                              r"from outside"):
        pending.result()


def test_threads_share_the_server(tmp_path):
    path, mesh = _mesh_file(tmp_path)
    _server(path)
    results, errors = [], []

    def read():
        try:
            results.append(hexmap.read(path).cells)
        except Exception as exc:                     # noqa: BLE001 - reported below
            errors.append(exc)
    threads = [threading.Thread(target=read) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(results) == 6 and all(np.array_equal(c, mesh.cells) for c in results)


def test_a_fork_of_the_caller_does_not_use_its_server(tmp_path):
    path, mesh = _mesh_file(tmp_path)
    server = _server(path)
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:                                     # pragma: no cover - the child
        code = 1
        try:
            ok = _zygote._CLIENT is None and np.array_equal(hexmap.read(path).cells,
                                                            mesh.cells)
            code = 0 if ok else 1
        finally:
            os.write(w, b"%d" % code)
            os._exit(code)
    os.close(w)
    _, status = os.waitpid(pid, 0)
    assert os.read(r, 8) == b"0" and status == 0
    os.close(r)
    assert server.state() == "ready"
    assert np.array_equal(hexmap.read(path).cells, mesh.cells)


def test_nothing_left_after_the_caller_exits(tmp_path):
    path, _ = _mesh_file(tmp_path)
    script = ("import sys, time, hexmap\n"
              "from hexmap.io import _zygote\n"
              "for _ in range(2400):\n"
              "    hexmap.read(sys.argv[1])\n"
              "    c = _zygote._CLIENT\n"
              "    if c is not None and c.state() == 'ready':\n"
              "        break\n"
              "    time.sleep(0.05)\n"
              "hexmap.read(sys.argv[1])\n"
              "print(c.proc.pid, flush=True)\n"
              "if sys.argv[2] == 'kill':\n"
              "    import os, signal\n"
              "    os.kill(os.getpid(), signal.SIGKILL)\n")
    for how in ("exit", "kill"):
        out = subprocess.run([sys.executable, "-c", script, str(path), how],
                             capture_output=True, text=True, timeout=300)
        pid = int(out.stdout.split()[-1])
        assert _gone(pid), f"reader process {pid} still runs after its caller's {how}"


def test_no_server_is_started_while_held(tmp_path, monkeypatch):
    path, mesh = _mesh_file(tmp_path)
    _zygote.shutdown()
    assert _zygote._CLIENT is None
    with _zygote.held():
        for _ in range(3):
            assert np.array_equal(hexmap.read(path).cells, mesh.cells)
        assert _zygote._CLIENT is None
    monkeypatch.setenv("HEXMAP_ISOLATE", "fork")
    for _ in range(3):
        hexmap.read(path)
    assert _zygote._CLIENT is None

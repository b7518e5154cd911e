"""Reads started ahead (hexmap.io._vtk.prefetch) give what a plain read gives, never a
stale file, keep pre-check errors for the read that asks, and leave no child behind."""

import os
import time

import numpy as np
import pytest

import hexmap
from hexmap.errors import MeshFormatError
from hexmap.io import _guard, _vtk
from hexmap.io._surface import read_polygons
from hexmap.meshing.samples import box_grid


@pytest.fixture(autouse=True)
def _nothing_left():
    yield
    _vtk.cancel_prefetched()
    assert not _vtk._AHEAD


def _mesh_file(tmp_path, name="m.vtu", shape=(3, 2, 2)):
    path = tmp_path / name
    mesh = box_grid(shape)
    hexmap.write(path, mesh.copy(point_data={"f": mesh.points[:, 0].copy()}))
    return path


def test_prefetched_read_equals_plain_read(tmp_path):
    path = _mesh_file(tmp_path)
    plain = hexmap.read(path)
    _vtk.prefetch(path)
    assert len(_vtk._AHEAD) == 1
    ahead = hexmap.read(path)
    assert not _vtk._AHEAD                       # taken
    assert np.array_equal(ahead.points, plain.points)
    assert np.array_equal(ahead.cells, plain.cells)
    assert np.array_equal(ahead.point_data["f"], plain.point_data["f"])


def test_prefetched_surface_equals_plain_read(tmp_path):
    import pyvista as pv
    path = tmp_path / "s.vtp"
    pv.Sphere(theta_resolution=8, phi_resolution=6).save(path)
    pts, polys = read_polygons(path)
    _vtk.prefetch(path)
    pts2, polys2 = read_polygons(path)
    assert np.array_equal(pts, pts2)
    assert np.array_equal(polys.connectivity, polys2.connectivity)
    assert np.array_equal(polys.offsets, polys2.offsets)


def test_a_file_changed_after_the_prefetch_is_read_again(tmp_path):
    path = _mesh_file(tmp_path)
    _vtk.prefetch(path)
    time.sleep(0.01)
    hexmap.write(tmp_path / "other.vtu", box_grid((2, 2, 2)))
    os.replace(tmp_path / "other.vtu", path)     # a new file under the same name
    assert hexmap.read(path).n_cells == 8


def test_a_precheck_error_is_raised_by_the_read(tmp_path):
    path = tmp_path / "deep.vtu"
    path.write_bytes(b'<?xml version="1.0"?><VTKFile type="UnstructuredGrid">'
                     + b"<a>" * 100 + b"</a>" * 100 + b"</VTKFile>")
    _vtk.prefetch(path)                          # no error here
    with pytest.raises(MeshFormatError, match="nested more than"):
        hexmap.read(path)


def test_formats_without_an_isolated_vtk_read_are_not_prefetched(tmp_path):
    path = tmp_path / "m.msh"
    hexmap.write(path, box_grid((1, 1, 1)))
    _vtk.prefetch(path)
    _vtk.prefetch(tmp_path / "missing.vtu")
    assert not _vtk._AHEAD


def test_cancel_stops_the_children(tmp_path):
    path = _mesh_file(tmp_path)
    _vtk.prefetch(path)
    (pending,) = [p for _, p in _vtk._AHEAD.values()]
    pid = pending._pid
    _vtk.cancel_prefetched()
    with pytest.raises(ChildProcessError):       # reaped: not a zombie of this process
        os.waitpid(pid, os.WNOHANG)


def test_pending_result_once_and_time_limit_from_start(tmp_path, monkeypatch):
    monkeypatch.setenv("HEXMAP_READ_TIMEOUT", "0.5")
    pending = _guard.start(time.sleep, 5, path=tmp_path / "x.vtu")
    time.sleep(0.6)                              # the limit passed while we were busy
    t = time.perf_counter()
    with pytest.raises(MeshFormatError, match="did not finish within 0.5 s"):
        pending.result()
    assert time.perf_counter() - t < 0.3
    with pytest.raises(RuntimeError, match="taken once"):
        pending.result()
    assert _guard.start(sum, [1, 2], path=tmp_path / "y").result() == 3


def test_load_kernels_compiles_nothing_on_a_cold_cache(tmp_path):
    """With an empty numba cache there is nothing to load, and nothing is compiled (the
    first call compiles, after the notice); with the cache warm, the overloads are there."""
    import subprocess
    import sys
    script = ("from hexmap.cli._common import load_kernels\n"
              "from hexmap.query import _kernels as k\n"
              "load_kernels(['locate'])\n"
              "print(len(k.cell_records.overloads))\n")
    cold = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}, timeout=300)
    assert cold.returncode == 0, cold.stderr[-2000:]
    assert cold.stdout.split() == ["0"]
    hexmap.Locator(box_grid((1, 1, 1)), engine="numba")   # fills the normal cache if needed
    warm = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert warm.returncode == 0, warm.stderr[-2000:]
    assert int(warm.stdout) >= 1              # every cached signature (tests may add some)


def _owner(arr):
    """The object that owns an array's memory (through views and memoryviews)."""
    base = arr
    while isinstance(base, np.ndarray) and base.base is not None:
        base = base.base
    return base.obj if isinstance(base, memoryview) else base


def _arrays(n_big, big=(1 << 20) // 8 + 1):
    return [np.arange(big, dtype=np.float64) * (i + 1) for i in range(n_big)] + [np.arange(5)]


def test_large_arrays_come_back_in_files_of_their_own(tmp_path, monkeypatch):
    """Each array of at least 1 MiB is the mapping of its own file (no copy, and keeping
    one keeps no other alive); writable; beyond the descriptor limit they come inline."""
    import mmap
    if not _guard.own_files():
        pytest.skip("no memfd / descriptor passing here")
    out = _guard.isolated(_arrays, 3, path=tmp_path / "x")
    assert [np.array_equal(a, b) for a, b in zip(out, _arrays(3))] == [True] * 4
    bases = [_owner(a) for a in out[:3]]
    assert all(isinstance(b, mmap.mmap) for b in bases)
    assert len({id(b) for b in bases}) == 3
    out[0][0] = 42.0                              # private mapping: writable, ours alone
    monkeypatch.setattr(_guard, "_MAX_OWN_FILES", 1)
    out = _guard.isolated(_arrays, 3, path=tmp_path / "x")
    assert [np.array_equal(a, b) for a, b in zip(out, _arrays(3))] == [True] * 4
    assert len({id(_owner(a)) for a in out[:3]}) == 2     # one own file, then inline

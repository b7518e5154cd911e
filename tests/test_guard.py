"""Hostile and broken input: every file below once crashed the process, read garbage or
lost an output.  Each is built from a valid file here (seeded), and must now give one
HexmapError naming the file, or exit 2 with one line."""

import os
import re
import signal

import numpy as np
import pytest

import hexmap
from hexmap.cli.main import main
from hexmap.errors import InvalidArgumentError, MeshFormatError
from hexmap.io._guard import isolated, precheck_xml
from hexmap.meshing.samples import box_grid


@pytest.fixture
def mesh():
    return box_grid((2, 2, 2))


def _vtu(tmp_path, mesh, name="m.vtu", **kw):
    path = tmp_path / name
    hexmap.write(path, mesh, **kw)
    return path


def _patched(path, old, new, count=1):
    data = path.read_bytes()
    assert old in data
    path.write_bytes(data.replace(old, new, count))
    return path


def _crash_segv():
    os.kill(os.getpid(), signal.SIGSEGV)


def _raise_format_error(path):
    raise MeshFormatError(f"{path}: from the child")


def test_isolated_child_death_is_one_error(tmp_path):
    with pytest.raises(MeshFormatError, match=r"x\.vtu: the file reader crashed .*SIGSEGV"):
        isolated(_crash_segv, path=tmp_path / "x.vtu")
    with pytest.raises(MeshFormatError, match="from the child"):
        isolated(_raise_format_error, "f.vtu", path="f.vtu")
    assert isolated(np.arange, 5, path="none").tolist() == [0, 1, 2, 3, 4]


def _hang():
    import time
    time.sleep(3600)                          # a reader that never returns


def test_isolated_reader_that_hangs_is_stopped(tmp_path, monkeypatch):
    path = tmp_path / "hang.vtu"
    path.write_bytes(b"x" * 1000)
    monkeypatch.setenv("HEXMAP_READ_TIMEOUT", "0.5")
    with pytest.raises(MeshFormatError, match=r"hang\.vtu: the file reader did not finish "
                                              r"within 0\.5 s \(1,000 bytes.*HEXMAP_READ_TIMEOUT"):
        isolated(_hang, path=path)
    assert isolated(np.arange, 3, path=path).tolist() == [0, 1, 2]     # fast reads pass


def test_read_timeout_grows_with_the_file(tmp_path, monkeypatch):
    from hexmap.io import _guard
    monkeypatch.delenv("HEXMAP_READ_TIMEOUT", raising=False)
    small, big = tmp_path / "s.vtu", tmp_path / "b.vtu"
    small.write_bytes(b"x")
    with open(big, "wb") as fh:
        fh.truncate(100 * _guard.READ_TIMEOUT_RATE)                    # sparse: no disk used
    assert _guard.read_timeout(small) >= _guard.READ_TIMEOUT_FLOOR
    assert _guard.read_timeout(big) == pytest.approx(_guard.READ_TIMEOUT_FLOOR + 100)
    monkeypatch.setenv("HEXMAP_READ_TIMEOUT", "0")
    assert _guard.read_timeout(big) is None
    monkeypatch.setenv("HEXMAP_READ_TIMEOUT", "soon")
    with pytest.raises(MeshFormatError, match="HEXMAP_READ_TIMEOUT='soon' is not a number"):
        _guard.read_timeout(big)


def test_legacy_vtk_corrupt_cell_point_count(tmp_path, mesh):
    path = tmp_path / "m.vtk"
    hexmap.write(path, mesh)
    data = bytearray(path.read_bytes())
    at = data.index(b"CELLS 8 72\n") + len(b"CELLS 8 72\n")
    data[at] ^= 0x40                           # one bit: the first cell's point count
    path.write_bytes(bytes(data))
    with pytest.raises(MeshFormatError, match=r"m\.vtk: "):
        hexmap.read(path)


def test_xml_huge_number_of_points(tmp_path, mesh):
    path = _patched(_vtu(tmp_path, mesh), b'NumberOfPoints="27"', b'NumberOfPoints="4000000000"')
    with pytest.raises(MeshFormatError, match=r"m\.vtu: it declares .* values but holds"):
        hexmap.read(path)


def test_zlib_block_header_of_2_to_the_40(tmp_path, mesh):
    path = _vtu(tmp_path, mesh)
    data = path.read_bytes()
    start = data.index(b"_", data.index(b"<AppendedData")) + 1
    huge = (1 << 40).to_bytes(8, "little")     # block size and last block size
    data = data[:start + 8] + huge + huge + data[start + 24:]
    path.write_bytes(data)
    with pytest.raises(MeshFormatError, match=r"m\.vtu: "):
        hexmap.read(path)


@pytest.mark.parametrize("header", [b"UInt32", b"Int8"])
def test_header_type_relabelled(tmp_path, mesh, header):
    path = _patched(_vtu(tmp_path, mesh), b'header_type="UInt64"',
                    b'header_type="' + header + b'"')
    with pytest.raises(MeshFormatError, match=r"m\.vtu: "):
        hexmap.read(path)


def test_deep_xml_nesting(tmp_path, mesh):
    path = _patched(_vtu(tmp_path, mesh), b"<UnstructuredGrid>",
                    b"<UnstructuredGrid>" + b"<a>" * 200_000 + b"</a>" * 200_000)
    with pytest.raises(MeshFormatError, match=r"nested more than 64 deep"):
        hexmap.read(path)
    with pytest.raises(MeshFormatError, match="nested more than 3 deep"):
        precheck_xml(_vtu(tmp_path, mesh, "ok.vtu"), max_depth=3)


def test_truncated_binary_legacy_vtk_is_refused(tmp_path, mesh):
    path = tmp_path / "m.vtk"
    mesh.point_data["f"] = np.arange(mesh.n_points, dtype=np.float64)
    hexmap.write(path, mesh)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) - 40])    # inside the point data
    with pytest.raises(MeshFormatError, match=r"m\.vtk: VTK could not read it"):
        hexmap.read(path)


@pytest.mark.parametrize("first", ["0.5,0.o,0.5", "0x1p-1,0.5,0.5", "1e0x,0.5,0.5"])
def test_csv_first_row_typo_is_not_a_header(tmp_path, first):
    path = tmp_path / "p.csv"
    path.write_text(f"{first}\n0.25,0.25,0.25\n")
    with pytest.raises(MeshFormatError, match=r"p\.csv: line 1 mixes numbers and text"):
        hexmap.io.read_points(path)


def test_csv_not_utf8_and_folder(tmp_path):
    path = tmp_path / "p.csv"
    path.write_bytes(b"x,y,z\n0.5,0.5,\xff0.5\n")
    with pytest.raises(MeshFormatError, match=r"p\.csv: not UTF-8 text \(byte 0xff"):
        hexmap.io.read_points(path)
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(MeshFormatError, match=r"d\.csv: is a folder"):
        hexmap.io.read_points(tmp_path / "d.csv")


def test_vti_nan_spacing(tmp_path):
    import pyvista as pv
    path = tmp_path / "i.vti"
    pv.ImageData(dimensions=(3, 3, 3), spacing=(0.5, 0.5, 0.5)).save(path)
    data = path.read_bytes()
    spacing = re.search(rb'Spacing="[^"]*"', data).group(0)
    path.write_bytes(data.replace(spacing, b'Spacing="nan 0.5 0.5"'))
    with pytest.raises(MeshFormatError, match=r'i\.vti: Spacing="nan 0\.5 0\.5" is not a list of finite'
):
        hexmap.read(path)


def test_vtr_too_few_coordinates(tmp_path):
    import pyvista as pv
    path = tmp_path / "r.vtr"
    pv.RectilinearGrid(np.array([0, .4, 1.]), np.array([0, .5, 1.]),
                       np.array([0, .6, 1.])).save(path, binary=False)
    data = path.read_bytes()
    assert b"0 0.4 1\n" in data
    path.write_bytes(data.replace(b"0 0.4 1\n", b"0 0.4\n"))      # 2 x coordinates for 3
    with pytest.raises(MeshFormatError, match=r"r\.vtr: "):
        hexmap.read(path)


def test_bin_scale_bounds(mesh):
    for bad in (0, -1, float("nan"), 1e-9, 1e9):
        with pytest.raises(InvalidArgumentError, match=r"`bin_scale` must be a number in"):
            hexmap.Locator(mesh, bin_scale=bad)


# ---------------------------------------------------------------------------- the CLI contract

def _one_line(capsys, verb):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"hexmap {verb}: error: ")
    return lines[0]


@pytest.mark.parametrize("exc, pattern", [
    (RuntimeError("boom"), r"unexpected RuntimeError: boom; .*--debug"),
    (MemoryError(), r"out of memory \(MemoryError\) with inputs .*m\.vtu \([\d,]+ bytes\)"),
])
def test_unexpected_errors_exit_2_with_one_line(tmp_path, mesh, monkeypatch, capsys, exc,
                                                pattern):
    import hexmap.cli.check as check
    src = _vtu(tmp_path, mesh)

    def boom(args):
        raise exc
    monkeypatch.setattr(check, "run", boom)
    assert main(["check", str(src)]) == 2
    assert re.search(pattern, _one_line(capsys, "check"))
    assert main(["check", str(src), "--debug"]) == 2
    assert "Traceback (most recent call last)" in capsys.readouterr().err


def test_sigterm_removes_temporaries_and_keeps_previous_output(tmp_path, mesh, monkeypatch,
                                                               capsys):
    import hexmap.cli.check as check
    src = _vtu(tmp_path, mesh)
    out = tmp_path / "out.vtu"
    out.write_bytes(b"previous")

    def write_then_die(args):
        with hexmap.io.atomic_output(out) as tmp:
            tmp.write_bytes(b"partial")
            os.kill(os.getpid(), signal.SIGTERM)
    monkeypatch.setattr(check, "run", write_then_die)
    assert main(["check", str(src), "-o", str(out)]) == 143
    assert out.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == sorted(["m.vtu", "out.vtu"]) or \
        sorted(p.name for p in tmp_path.iterdir()) == ["m.vtu", "out.vtu"]


def test_ctrl_c_while_the_verb_is_loaded_is_one_line(monkeypatch, capsys):
    # Ctrl-C in the first ~0.25 s of a run (numpy and the verb's modules being imported, the
    # arguments parsed) printed a KeyboardInterrupt traceback: only the verb's run had the
    # one-line "interrupted"
    import hexmap.cli.main as cli

    def interrupted(only=None):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert main(["locate", "m.vtu", "p.csv", "-o", "out.csv"]) == 130
    err = capsys.readouterr().err
    assert err == "hexmap locate: interrupted\n", err


@pytest.mark.parametrize("verb", ["check", "locate"])
def test_output_on_a_fifo_or_device_is_refused_and_left_alone(tmp_path, mesh, capsys, verb):
    # the temporary file was renamed over the path: a named pipe became a regular file, and
    # `-o /dev/null` run as root would replace the device itself
    src = _vtu(tmp_path, mesh)
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    link = tmp_path / "null.csv"
    link.symlink_to(os.devnull)
    for out in (fifo, link):
        argv = [str(src), "-o", str(out)] if verb == "check" else \
            [str(src), str(src), "-o", str(out)]
        assert main([verb, *argv]) == 2
        line = _one_line(capsys, verb)
        assert f"-o {out}: is not a regular file" in line, line
    assert fifo.is_fifo() and link.is_symlink() and os.readlink(link) == os.devnull
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo.csv", "m.vtu", "null.csv"]


@pytest.mark.parametrize("package, where", [("vtkmodules", "qa_frame.py"),
                                            ("numba", "core/serialize.py")])
def test_a_signal_inside_vtks_python_code_is_taken_after_it(monkeypatch, package, where):
    # Ctrl-C while a writer imported a VTK extension module (vtkCommonCore's init runs
    # Python code) raised KeyboardInterrupt there: SIGSEGV, the temporary output left
    # behind, about 1 run in 10 of `hexmap locate ... -o OUT.vtp` interrupted at its write;
    # the same in numba's _numba_unpickle, called back by a kernel (hexmap transfer's index)
    import importlib
    import sys
    import time

    from hexmap.cli import main as cli
    folder = os.path.dirname(importlib.import_module(package).__file__)
    sent = []
    monkeypatch.setattr(os, "kill", lambda pid, signum: sent.append((pid, signum)))
    monkeypatch.setattr(cli, "SIGNAL_RETRY", 0.0)
    handler = cli._outside_vtk(cli._on_sigint)
    in_vtk = compile("handler(signal.SIGINT, sys._getframe())",
                     os.path.join(folder, *where.split("/")), "exec")
    exec(in_vtk, {"handler": handler, "signal": signal, "sys": sys})  # noqa: S102 - deferred
    deadline = time.monotonic() + 5
    while not sent and time.monotonic() < deadline:
        time.sleep(0.01)
    assert sent == [(os.getpid(), signal.SIGINT)]               # sent again, a little later
    with pytest.raises(KeyboardInterrupt):
        handler(signal.SIGINT, sys._getframe())                 # outside VTK: at once


def test_closed_stdout_is_one_error_and_writes_nothing(tmp_path, mesh, monkeypatch, capsys):
    # `hexmap weights ... --json | head -1`: the JSON write fails with a broken pipe, the
    # output group drops the outputs, yet stderr said "wrote OUT" and nothing else (exit 2)
    import sys

    class Closed:
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")
    src, out = _vtu(tmp_path, mesh), tmp_path / "w.vtu"
    monkeypatch.setattr(sys, "stdout", Closed())
    assert main(["weights", str(src), "-o", str(out), "--json", "-q"]) == 2
    assert "broken pipe" in _one_line(capsys, "weights") and not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.vtu"]


def test_outputs_of_a_command_appear_together(tmp_path, mesh):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("old a")
    with pytest.raises(OSError):
        with hexmap.io.output_group():
            with hexmap.io.atomic_output(a) as tmp:
                tmp.write_text("new a")
            with hexmap.io.atomic_output(b) as tmp:
                raise OSError("disk full")
    assert a.read_text() == "old a" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]
    with hexmap.io.output_group():
        for p in (a, b):
            with hexmap.io.atomic_output(p) as tmp:
                tmp.write_text("new")
    assert a.read_text() == b.read_text() == "new"


def test_ctrl_c_while_a_group_is_renamed_leaves_no_temporary_file(tmp_path, monkeypatch):
    # the group took each temporary file off its list before renaming it, so Ctrl-C during
    # that rename (its fsync) left .a.csv.*.tmp.csv beside the outputs for good
    from hexmap.io import _atomic
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("old a")
    b.write_text("old b")

    def interrupted(tmp, path):
        raise KeyboardInterrupt
    monkeypatch.setattr(_atomic, "_commit", interrupted)
    with pytest.raises(KeyboardInterrupt), hexmap.io.output_group():
        for p in (a, b):
            with hexmap.io.atomic_output(p) as tmp:
                tmp.write_text("new")
    assert a.read_text() == "old a" and b.read_text() == "old b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.csv"]


def test_disk_full_keeps_previous_file(tmp_path, monkeypatch):
    import hexmap.io._atomic as atomic
    out = tmp_path / "o.vtp"
    out.write_text("previous")

    def full(fd):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(atomic.os, "fsync", full)
    with pytest.raises(hexmap.errors.OutputWriteError, match=r"o\.vtp: .*No space left"):
        with hexmap.io.atomic_output(out) as tmp:
            tmp.write_text("truncated")
    assert out.read_text() == "previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.vtp"]


def test_249_character_output_name(tmp_path, mesh):
    out = tmp_path / ("n" * 245 + ".vtu")
    assert len(out.name) == 249
    hexmap.write(out, mesh)
    assert hexmap.read(out).n_cells == mesh.n_cells


@pytest.mark.parametrize("verb", ["weights", "locate"])
def test_output_name_too_long_for_the_file_system_is_one_line(tmp_path, mesh, capsys, verb):
    # a 260-character name was "unexpected OSError: [Errno 36] File name too long ...; this
    # is a bug in hexmap"
    src = _vtu(tmp_path, mesh)
    out = tmp_path / ("n" * 260 + (".vtu" if verb == "weights" else ".csv"))
    argv = [str(src)] if verb == "weights" else [str(src), str(src)]
    assert main([verb, *argv, "-o", str(out)]) == 2
    line = _one_line(capsys, verb)
    assert f"-o {out}: cannot be a file (File name too long); give another path (a file " \
        "name has at most 255 bytes)" in line
    assert "unexpected" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.vtu"]


@pytest.mark.parametrize("verb", ["check", "locate", "deform"])
def test_input_name_too_long_for_the_file_system_is_one_line(tmp_path, mesh, capsys, verb):
    # "unexpected OSError: [Errno 36] File name too long: ...; this is a bug in hexmap"
    src = _vtu(tmp_path, mesh)
    long = str(tmp_path / ("n" * 260 + ".vtp"))
    argv = {"check": [long], "locate": [str(src), long, "-o", str(tmp_path / "x.csv")],
            "deform": [long, "--lattice", str(src), "--to", str(src), "-o",
                       str(tmp_path / "x.vtp")]}[verb]
    assert main([verb, *argv]) == 2
    line = _one_line(capsys, verb)
    assert f"{long}: File name too long; check the path" in line and "unexpected" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.vtu"]


@pytest.mark.parametrize("argv", [
    ["lattice", "--refit", "{src}", "-o", "{x}.vts", "--bezier", "{x}.vts"],
    ["weights", "{src}", "-o", "{x}.vtu", "--bezier", "{x}.vtu"],
])
def test_two_outputs_on_one_path_refused(tmp_path, mesh, capsys, argv):
    src = _vtu(tmp_path, mesh)
    argv = [a.replace("{src}", str(src)).replace("{x}", str(tmp_path / "x")) for a in argv]
    assert main(argv + ["-q"]) == 2
    assert "name the same file" in _one_line(capsys, argv[0])


def test_free_weight_spread_is_bounded(tmp_path, mesh, capsys):
    src = _vtu(tmp_path, mesh)
    assert main(["weights", str(src), "-o", str(tmp_path / "w.vtu"),
                 "--free", "1e300", "1e-300", "1", "1", "-q"]) == 2
    assert "times the smallest; at most 1e+12" in _one_line(capsys, "weights")
    assert not (tmp_path / "w.vtu").exists()


def test_nearest_far_points_and_bounded_pairs(mesh, monkeypatch):
    import hexmap.query.locator as locator
    rng = np.random.default_rng(11)
    near = rng.uniform(-1, 2, (300, 3))
    far = np.array([[1e17, 0, 0], [1e300, 1e300, 0], [-1e17, 0.5, 0.5]])
    pts = np.r_[near, far]
    full = hexmap.Locator(mesh).locate(pts, outside="nearest")
    assert (full.cell_ids >= 0).all() and np.isfinite(full.stu).all()
    monkeypatch.setattr(locator, "NEAREST_PAIRS", 7)     # every block and slice path
    small = hexmap.Locator(mesh).locate(pts, outside="nearest")
    assert np.array_equal(small.cell_ids, full.cell_ids)
    assert np.array_equal(small.stu, full.stu)
    # against brute force: the distance to a box grid is the distance to its bounding box
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    expected = np.linalg.norm(near - np.clip(near, lo, hi), axis=1)
    assert np.allclose(full.distance[:300], expected, rtol=1e-12, atol=1e-12)


def test_duplicate_points_coincident_group_and_huge_coordinates():
    from hexmap.mesh.mesh import Mesh
    base = box_grid((1, 1, 1))
    n_extra = 200_000                           # one place, many points: no pairs
    points = np.r_[base.points, np.repeat(base.points[:1], n_extra, axis=0)]
    mesh = Mesh(points, base.cells)
    for distance in (0.0, 1e-12):
        groups = mesh.duplicate_points(distance)
        assert len(groups) == 1 and len(groups[0]) == n_extra + 1 and groups[0][0] == 0
    big = Mesh(base.points * 1.7e308, base.cells)
    assert big.duplicate_points(1e290) == []
    near = Mesh(np.r_[base.points, base.points[:1] + 1e-13], base.cells)
    assert [g.tolist() for g in near.duplicate_points(1e-12)] == [[0, 8]]
    assert near.duplicate_points(0.0) == []


def test_duplicate_points_near_equal_group_lists_no_pairs():
    """3,000 points within the distance but not bit-identical (round-off): a k-d tree's pair
    query lists 4.5e6 pairs (72 MB; 10,000 points: 2.8 GB, bench/bench_memory.py)."""
    import tracemalloc

    from hexmap.mesh.mesh import Mesh
    base = box_grid((1, 1, 1))
    rng = np.random.default_rng(5)
    n_extra = 3000
    cloud = base.points[6] + rng.uniform(-1e-14, 1e-14, (n_extra, 3))
    mesh = Mesh(np.r_[base.points, cloud], base.cells)
    mesh.duplicate_points(1e-12)                                    # imports, compiles
    tracemalloc.start()
    try:
        groups = mesh.duplicate_points(1e-12)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert [g.tolist() for g in groups] == [[6, *range(8, 8 + n_extra)]]
    assert peak < 1000 * n_extra                    # linear (measured ~0.3 kB a point)


@pytest.mark.parametrize("seed", range(4))
def test_duplicate_points_match_all_pairs(seed):
    """Transitive groups within the distance, against every pair (clumps a few distances
    wide, loners, a chain of steps 0.1 % under the distance with one link 0.1 % over)."""
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial.distance import cdist

    from hexmap.mesh.duplicates import close_groups
    rng = np.random.default_rng(seed)
    d = 10.0 ** rng.uniform(-9, -1)
    centres = rng.uniform(-1, 1, (30, 3))
    pts = np.concatenate([c + rng.uniform(-1.5, 1.5, (rng.integers(1, 12), 3)) * d
                          for c in centres] + [rng.uniform(-1, 1, (50, 3))])
    step = np.array([0.999, 0.999, 0.999, 1.001, 0.999]) * d / np.sqrt(3)
    chain = 0.3 + np.cumsum(np.repeat(step[:, None], 3, axis=1), axis=0)  # one link broken
    pts = np.unique(np.concatenate([pts, chain]), axis=0)
    labels = close_groups(pts, d)
    _, want = connected_components(cdist(pts, pts) <= d, directed=False)
    same, same_want = labels[:, None] == labels[None, :], want[:, None] == want[None, :]
    assert np.array_equal(same, same_want)


def _npy_3_0(path, array):
    """An NPY 3.0 file, written by hand (numpy writes 3.0 only for non-latin-1 names)."""
    header = repr({"descr": np.lib.format.dtype_to_descr(array.dtype),
                   "fortran_order": False, "shape": array.shape}).encode("utf-8")
    header += b" " * (-(len(header) + 13) % 64) + b"\n"
    path.write_bytes(b"\x93NUMPY\x03\x00" + len(header).to_bytes(4, "little") + header
                     + array.tobytes())


def test_npy_format_3_0(tmp_path):
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 1, (5, 3))
    table = np.zeros(5, dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8")])
    for i, c in enumerate("xyz"):
        table[c] = pts[:, i]
    _npy_3_0(tmp_path / "p.npy", table)
    assert np.array_equal(hexmap.io.read_points(tmp_path / "p.npy"), pts)
    _npy_3_0(tmp_path / "plain.npy", pts)
    assert np.array_equal(hexmap.io.read_points(tmp_path / "plain.npy"), pts)
    bad = tmp_path / "bad.npy"
    bad.write_bytes(b"\x93NUMPY\x03\x00" + (40).to_bytes(4, "little") + b"{'descr': 1}" + b" " * 28)
    with pytest.raises(MeshFormatError, match=r"bad\.npy: not a readable \.npy file"):
        hexmap.io.read_points(bad)


def test_abaqus_include_is_refused(tmp_path, mesh):
    path = tmp_path / "m.inp"
    hexmap.write(path, mesh)
    _patched(path, b"*NODE", b"*INCLUDE, INPUT=/etc/passwd\n*NODE")
    with pytest.raises(MeshFormatError, match=r"m\.inp: has an \*INCLUDE line"):
        hexmap.read(path)


@pytest.mark.parametrize("name, values, pattern", [
    ("a<b", None, r"name 'a<b' holds one of"),
    ("x&y", None, r"name 'x&y' holds one of"),
    ("labels", np.array(["a"] * 8), r"cell data 'labels' has dtype <U1"),
    ("objs", np.array([None] * 8, dtype=object), r"cell data 'objs' has dtype object"),
])
def test_write_refuses_arrays_it_cannot_store(tmp_path, mesh, name, values, pattern):
    mesh.cell_data[name] = np.zeros(mesh.n_cells) if values is None else values
    with pytest.raises(InvalidArgumentError, match=pattern):
        hexmap.write(tmp_path / "m.vtu", mesh)
    assert not (tmp_path / "m.vtu").exists()


def test_huge_number_of_components_is_refused(tmp_path, mesh):
    path = _patched(_vtu(tmp_path, mesh, binary=False), b'NumberOfComponents="3"',
                    b'NumberOfComponents="1099511627776"')
    with pytest.raises(MeshFormatError, match=r"NumberOfComponents='1099511627776' is not a"):
        hexmap.read(path)


def test_atomic_output_flushes_while_written_and_ignores_its_errors(tmp_path, monkeypatch):
    """io._atomic._Flusher: the temporary file is fdatasync'ed while the block writes it
    (the disk writes overlap with the writer), and a failing flush there changes nothing:
    the output is committed by the final fsync as before."""
    import time

    from hexmap.io import _atomic
    monkeypatch.setattr(_atomic, "FLUSH_PERIOD", 0.01)
    real = getattr(os, "fdatasync", os.fsync)
    seen = []

    def record(fd):
        seen.append(os.fstat(fd).st_size)
        return real(fd)
    monkeypatch.setattr(os, "fdatasync", record, raising=False)
    out = tmp_path / "o.bin"
    with hexmap.io.atomic_output(out) as tmp:
        with open(tmp, "wb") as f:
            for _ in range(20):
                f.write(b"x" * 1000)
                f.flush()
                time.sleep(0.01)
    assert out.read_bytes() == b"x" * 20000
    assert seen and max(seen) > 0                        # flushed during the writes
    n = len(seen)
    time.sleep(0.05)
    assert len(seen) == n                                # and stopped with the block

    def fail(fd):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "fdatasync", fail, raising=False)
    with hexmap.io.atomic_output(out) as tmp:
        tmp.write_bytes(b"y")
        time.sleep(0.05)
    assert out.read_bytes() == b"y"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.bin"]


def test_close_groups_equal_brute_force():
    """The groups of ``close_groups`` (projection prefilter, or the k-d tree where many
    points project close) equal the connected components of every pair within the distance
    (brute force): grid points, near-duplicate pairs, a cloud, chains, -0.0 and 0.0 rows."""
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial.distance import cdist

    from hexmap.mesh import duplicates

    def brute(p, d):
        adj = cdist(p, p) <= d
        return connected_components(adj, directed=False)[1]

    def groups(labels):
        return sorted(tuple(np.flatnonzero(labels == v)) for v in np.unique(labels)
                      if (labels == v).sum() > 1)

    rng = np.random.default_rng(4)
    g = np.stack(np.meshgrid(*[np.arange(8.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    g7 = g[(g < 7).all(axis=1)]
    cases = [(g, 1.01), (g, 1e-9),
             (np.vstack([g, g[:60] + rng.normal(scale=3e-10, size=(60, 3))]), 1e-9),
             (np.vstack([g, 2.0 + rng.normal(scale=1e-12, size=(40, 3))]), 1e-9),   # cloud
             (np.cumsum(np.full((300, 3), 0.9e-3), axis=0), 1e-3 * np.sqrt(3)),
             (np.vstack([rng.uniform(size=(400, 3)), [[0.0, 0.5, 0.5], [-0.0, 0.5, 0.5]]]),
              0.02),
             # distances equal to the threshold exactly (<=): a unit grid is one group, also
             # where its coordinates' scale is not a power of two (7: 27 groups before)
             (g7, 1.0), (g7 * 0.1, 0.1), (g7 * 3.0, 3.0)]
    assert len(np.unique(duplicates.close_groups(g7, 1.0))) == 1
    for p, d in cases:
        u, labels = duplicates.equal_rows(p)
        assert np.array_equal(u[labels], p)
        _, inv = np.unique(p, axis=0, return_inverse=True)
        assert groups(labels) == groups(inv.ravel())
        assert groups(duplicates.close_groups(u, d)) == groups(brute(u, d))


def test_umask_is_read_without_changing_it(monkeypatch):
    # setting the umask to 0 and back to read it raced with other threads creating files
    # (a file made meanwhile got mode 0666)
    import os

    from hexmap.io import _atomic
    old = os.umask(0o027)
    try:
        calls = []
        real = os.umask
        monkeypatch.setattr(os, "umask", lambda m: calls.append(m) or real(m))
        assert _atomic._umask() == 0o027
        if os.path.exists("/proc/self/status"):
            assert calls == []
    finally:
        os.umask(old)


def test_output_path_os_errors_other_than_a_long_name_get_their_own_advice(tmp_path,
                                                                          monkeypatch):
    # every OSError was told "a file name has at most 255 bytes" (a permission error too)
    import errno

    from hexmap.errors import InvalidArgumentError
    from hexmap.io import _paths

    def denied(*args):
        raise PermissionError(errno.EACCES, "Permission denied")
    monkeypatch.setattr(_paths, "_check_output_path", denied)
    with pytest.raises(InvalidArgumentError, match=r"Permission denied\); give another path "
                                                   r"\(check the path and the folder's perm"):
        _paths.check_output_path(tmp_path / "o.vtu", what="-o")

"""First use after an install: while numba has not compiled the kernels a job needs,
``engine="auto"`` indexes and locates a moderate mesh in numpy (seconds) instead of
compiling (minutes), with the compiled engine's answers; the CLI says so in one line.

The suite takes every kernel as ready (``_HEXMAP_KERNELS_READY=1``, tests/conftest.py);
these tests set it to "0" (nothing compiled), or remove it to read numba's real cache."""

import ast
import os
import subprocess
import sys

import numpy as np
import pytest

import hexmap
from hexmap import _kernel_cache
from hexmap.cli import _common
from hexmap.cli.main import main
from hexmap.meshing.samples import projective_grid
from hexmap.query import locator as lm


def _mesh_points(k=3000, seed=4):
    mesh, _ = projective_grid((18, 17, 16), seed=seed)          # 4896 > SMALL_CELLS cells
    assert lm.SMALL_CELLS < mesh.n_cells <= _kernel_cache.COLD_CELLS
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = np.random.default_rng(seed).uniform(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo),
                                              (k, 3))
    pts[:min(k, 40)] = mesh.points[:min(k, 40)]       # vertices: shared by cells
    return mesh, pts


def _cli_without_numba(cwd, runs, codes):
    """``hexmap.cli.main.main`` of each argv of ``runs`` in one fresh process where numba
    cannot be imported and readiness is read, not forced (a new user's first runs); checks
    the exit ``codes`` and returns the finished process."""
    code = ("import sys\nsys.modules['numba'] = None\n"
            "from hexmap.cli.main import main\n"
            f"print([main(a) for a in {runs!r}])\n")
    env = {k: v for k, v in os.environ.items() if k != _kernel_cache.FORCE_ENV}
    run = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                         text=True, timeout=300, env=env)
    assert run.returncode == 0, run.stderr[-2000:]
    assert ast.literal_eval(run.stdout.strip().splitlines()[-1]) == codes, run.stderr[-2000:]
    return run


@pytest.fixture
def cold(monkeypatch):
    monkeypatch.setenv(_kernel_cache.FORCE_ENV, "0")
    monkeypatch.setattr(lm, "_numpy_spent", [0.0])


def test_cold_locator_takes_numpy_with_the_kernels_answers(cold):
    mesh, pts = _mesh_points()
    want = hexmap.Locator(mesh, engine="numba")
    loc = hexmap.Locator(mesh)
    assert loc._cold and loc._numpy_build and loc._numpy_for(len(pts))
    for kw in ({}, {"outside": "nearest"}, {"coords": "trilinear"}):
        a, b = loc.locate(pts, **kw), want.locate(pts, **kw)
        np.testing.assert_array_equal(a.cell_ids, b.cell_ids)
        np.testing.assert_array_equal(a.inside, b.inside)
        np.testing.assert_allclose(a.stu, b.stu, rtol=0, atol=1e-12, equal_nan=True)
        if "outside" in kw:
            assert (a.cell_ids >= 0).all()
            np.testing.assert_allclose(a.distance, b.distance, rtol=1e-12, atol=1e-14)
    spent = lm._numpy_spent[0]
    assert spent > 0                                    # the calls above ran in numpy
    field = mesh.points @ np.array([1.0, -2.0, 0.5])
    src = mesh.copy(point_data={"f": field})
    got = hexmap.sample(src, pts, locator=loc)
    ref = hexmap.sample(src, pts, locator=want)
    np.testing.assert_allclose(got["f"], ref["f"], rtol=0, atol=1e-12,
                               equal_nan=True)
    assert lm._numpy_spent[0] > spent
    # the numpy time spent: a longer job compiles the kernels, on the same numpy index
    lm._numpy_spent[0] = lm.COLD_SECONDS
    assert not loc._numpy_for(len(pts)) and not loc._numpy_for(1)
    np.testing.assert_array_equal(loc.locate(pts).cell_ids, want.locate(pts).cell_ids)


def test_cold_rule_bounds(cold, monkeypatch):
    mesh, pts = _mesh_points(k=10)
    monkeypatch.setattr(_kernel_cache, "COLD_CELLS", mesh.n_cells - 1)       # beyond: compile, as before
    assert not hexmap.Locator(mesh)._numpy_build
    monkeypatch.setattr(_kernel_cache, "COLD_CELLS", mesh.n_cells)
    assert hexmap.Locator(mesh)._cold
    assert not hexmap.Locator(mesh, engine="numba")._numpy_build  # an engine asked for
    monkeypatch.setenv(_kernel_cache.FORCE_ENV, "1")               # compiled: the kernels
    loc = hexmap.Locator(mesh)
    assert not loc._cold and not loc._numpy_build and not loc._numpy_for(len(pts))


def test_cli_groups_follow_the_locator(cold, monkeypatch):
    import argparse
    args = argparse.Namespace(outside="none", coords="birational", point_fields=True,
                              cell_fields=True)
    assert _common.kernel_groups(args, "locate", 10**5, 5000) == [] and args.numpy_first_use
    assert "locate" in _common.kernel_groups(args, "locate", 10**5, _kernel_cache.COLD_CELLS + 1)
    assert not args.numpy_first_use
    args.outside = "nearest"              # more pairs than even the first use searches
    groups = _common.kernel_groups(args, "locate", lm.COLD_NEAREST_PAIRS // 5000 + 1, 5000)
    assert "nearest" in groups and "locate" not in groups      # the index still in numpy
    monkeypatch.setenv(_kernel_cache.FORCE_ENV, "1")
    assert "locate" in _common.kernel_groups(args, "locate", 10**5, 5000)


def test_cold_cli_never_imports_numba(tmp_path, monkeypatch):
    """A new user's first `hexmap locate` / `transfer` on a 4896-cell mesh: numba made
    unimportable, the one-line notice, the outputs of a process with the kernels."""
    mesh, pts = _mesh_points(k=6000)
    mesh = mesh.copy(point_data={"f": mesh.points @ np.array([1.0, 2.0, -1.0])})
    hexmap.write(tmp_path / "m.vtu", mesh)
    np.save(tmp_path / "p.npy", pts)
    jobs = {"loc": ["locate", "m.vtu", "p.npy", "-o", "{}.csv", "--outside", "nearest"],
            "tra": ["transfer", "m.vtu", "p.npy", "-o", "{}.npy"]}
    runs = [[a.format(f"{name}_np") for a in argv] for name, argv in jobs.items()]
    run = _cli_without_numba(tmp_path, runs, [0, 1])
    assert run.stderr.count("first use: numba's kernels are not compiled yet") == 2
    assert "compiling" not in run.stderr
    monkeypatch.chdir(tmp_path)
    for name, argv in jobs.items():
        assert main([a.format(f"{name}_nb") for a in argv] + ["-q"]) in (0, 1)
    a, b = (tmp_path / "loc_np.csv").read_text(), (tmp_path / "loc_nb.csv").read_text()
    assert a.count("\n") == len(pts) + 1
    rows_a = np.loadtxt(tmp_path / "loc_np.csv", delimiter=",", skiprows=1)
    rows_b = np.loadtxt(tmp_path / "loc_nb.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows_a, rows_b, rtol=0, atol=1e-12)
    a, b = np.load(tmp_path / "tra_np.npy"), np.load(tmp_path / "tra_nb.npy")
    assert a.dtype.names == b.dtype.names and "f" in a.dtype.names and len(a) == len(pts)
    for name in a.dtype.names:
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-12, equal_nan=True)


def test_ready_reads_numbas_cache(tmp_path):
    """Without the suite's override, readiness is numba's cache: an empty cache holds
    nothing; a kernel compiled in a process is ready there and in the next one."""
    env = {k: v for k, v in os.environ.items() if k != _kernel_cache.FORCE_ENV}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    first = ("import numpy as np\nfrom hexmap._kernel_cache import ready\n"
             "from hexmap.io.bezier import SMALL_VALENCE\n"
             "from hexmap.io._kernels import share_points_kernel as k\n"
             "print(ready(['bezier']), ready(['locate']))\n"
             "ids = np.arange(64) % 20\n"
             "k(ids, np.ones(64), 20, 1e-12, SMALL_VALENCE, np.empty(64, np.int64), "
             "np.empty(64, np.int64), np.empty(64), np.zeros((0, 3)), np.empty((0, 3)))\n"
             "print(ready(['bezier']))\n")
    second = ("from hexmap._kernel_cache import ready, uncached\n"
              "print(ready(['bezier']), ready(['bezier', 'locate']), uncached(['bezier']))\n")
    out = [subprocess.run([sys.executable, "-c", c], capture_output=True, text=True, env=env,
                          timeout=300, cwd=tmp_path) for c in (first, second)]
    assert all(r.returncode == 0 for r in out), [r.stderr[-1500:] for r in out]
    assert out[0].stdout.split() == ["False", "False", "True"]
    assert out[1].stdout.split() == ["True", "False", "[]"]


def test_cold_weights_take_numpy(cold, tmp_path, capsys, monkeypatch):
    """`hexmap weights` on 20,412 cells (above COMPILED_MIN_CELLS) on first use: numpy,
    said in one line, the compiled path's outputs to round-off; warm, the kernels."""
    import pyvista as pv

    from hexmap.cell.geometry import COMPILED_MIN_CELLS, compiled_for
    mesh, _ = projective_grid((28, 27, 27), seed=2)
    assert COMPILED_MIN_CELLS <= mesh.n_cells <= _kernel_cache.COLD_CELLS
    assert not compiled_for(mesh.n_cells)
    hexmap.write(tmp_path / "m.vtu", mesh)
    assert main(["weights", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "np.vtu")]) == 0
    err = capsys.readouterr().err
    assert err.count("first use: numba's kernels are not compiled yet") == 1, err
    monkeypatch.setenv(_kernel_cache.FORCE_ENV, "1")
    assert compiled_for(mesh.n_cells)
    assert main(["weights", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "nb.vtu")]) == 0
    assert "first use" not in capsys.readouterr().err
    a, b = pv.read(tmp_path / "np.vtu"), pv.read(tmp_path / "nb.vtu")
    assert {"weights", "trilinear_distance"} <= set(a.cell_data.keys())
    for key in a.cell_data.keys():     # (a distance: a difference of points, round-off)
        atol = 1e-13 if key == "trilinear_distance" else 0
        np.testing.assert_allclose(a.cell_data[key], b.cell_data[key], rtol=1e-12, atol=atol)


def test_small_meshes_compile_nothing_in_other_verbs(tmp_path):
    """planarize (its classification ran the kernel at any size: 12 s of compiling on first
    use for 125 cells) and a Theorem 3 shell's mesh, check and locate (its candidates' warps,
    its cells' tolerance margins): numba unimportable, every verb still runs."""
    from hexmap.meshing.samples import box_grid
    grid = box_grid((5, 5, 5))
    pts = grid.points.copy()
    inner = ((pts > 1e-9) & (pts < 1 - 1e-9)).all(axis=1)
    pts[inner] += np.random.default_rng(3).normal(scale=0.02, size=pts[inner].shape)
    hexmap.write(tmp_path / "warped.vtu", hexmap.Mesh(pts, grid.cells))
    np.save(tmp_path / "p.npy", np.random.default_rng(1).uniform(-0.9, 0.9, (300, 3)))
    runs = [["planarize", "warped.vtu", "-o", "planar.vtu", "-q"],
            ["mesh", "--shell", "8", "2", "0.55", "1.0", "-o", "shell.vtu", "-q"],
            ["check", "shell.vtu", "-q"],
            ["locate", "shell.vtu", "p.npy", "-o", "o.npy", "-q"]]
    _cli_without_numba(tmp_path, runs, [0, 0, 0, 1])
    before = hexmap.check_mesh(hexmap.read(tmp_path / "warped.vtu")).to_dict()
    after = hexmap.check_mesh(hexmap.read(tmp_path / "planar.vtu")).to_dict()
    assert before["n_nonplanar_faces"] > 0 and after["n_nonplanar_faces"] == 0

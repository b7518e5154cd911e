"""The first-use notice: one stderr line when the kernels a verb needs are not cached."""

import numpy as np

import hexmap
from hexmap.cli import _common
from hexmap.cli.main import main
from hexmap.meshing.samples import box_grid


def _inputs(tmp_path):
    mesh_path, pts_path = tmp_path / "m.vtu", tmp_path / "p.npy"
    hexmap.write(mesh_path, box_grid((2, 2, 2)))
    np.save(pts_path, np.random.default_rng(1).uniform(0.01, 0.99, (20, 3)))
    return str(mesh_path), str(pts_path), str(tmp_path / "o.npy")


def test_notice_when_kernels_are_not_cached(tmp_path, capsys, monkeypatch):
    mesh, pts, out = _inputs(tmp_path)
    asked = []

    def cold(groups):
        asked.extend(groups)
        return ["locate_points_serial"]

    monkeypatch.setattr(_common, "uncached_kernels", cold)
    assert main(["locate", mesh, pts, "-o", out]) == 0
    err = capsys.readouterr().err
    assert err.count("compiling 1 kernel(s) for first use (locate_points_serial)") == 1
    # 20 points: the serial kernel only
    assert "locate_few" in asked and "locate_many" not in asked
    asked.clear()
    assert main(["locate", mesh, pts, "-o", out, "-q"]) == 0    # -q: silent, not even asked
    assert capsys.readouterr().err == "" and asked == []


def test_no_notice_once_cached(tmp_path, capsys):
    mesh, pts, out = _inputs(tmp_path)
    assert main(["locate", mesh, pts, "-o", out, "--outside", "nearest"]) == 0
    capsys.readouterr()
    assert _common.uncached_kernels(["locate", "locate_few", "nearest"]) == []
    assert main(["locate", mesh, pts, "-o", out, "--outside", "nearest"]) == 0
    assert "compiling" not in capsys.readouterr().err


def test_verb_kernels_name_the_kernels_the_calls_run():
    """Every kernel VERB_KERNELS lists exists and is one the calls of its group run (a
    stale name would announce, or load ahead, a kernel the verb never calls)."""
    import importlib

    import numpy as np

    import hexmap
    from hexmap._kernel_cache import KERNEL_GROUPS as VERB_KERNELS
    from hexmap._kernel_cache import kernels as _kernels
    from hexmap.meshing.samples import box_grid
    for group, entries in VERB_KERNELS.items():
        for module, names in entries:
            mod = importlib.import_module(module)
            assert all(hasattr(mod, name) for name in names), (group, names)
    # the kernels' build ("auto" indexes a mesh this small in numpy)
    loc = hexmap.Locator(box_grid((3, 3, 3)), engine="numba")
    pts = np.random.default_rng(0).uniform(-0.5, 1.5, (2000, 3))
    loc.locate(pts, outside="nearest")
    for name, kernel in _kernels(["locate", "locate_many", "locate_flags", "nearest"]):
        assert kernel.overloads, f"{name} is listed but was not run"


def test_transfer_announces_only_the_kernels_it_runs(tmp_path, capsys, monkeypatch):
    """`hexmap transfer` with --outside none samples the Locator's chunks in spatial order:
    the notice leaves out the scatter to input order and the flags pass, which it never
    runs (a warm second run said "compiling" for them); --outside nearest locates in input
    order and asks for them."""
    mesh_path, pts_path = tmp_path / "m.vtu", tmp_path / "p.npy"
    grid = box_grid((17, 17, 17))                   # above SMALL_CELLS: the kernels' path
    hexmap.write(mesh_path, grid.copy(point_data={"f": grid.points[:, 0].copy()}))
    np.save(pts_path, np.random.default_rng(1).uniform(-0.1, 1.1, (600, 3)))
    asked = []

    def cold(groups):
        asked.append(list(groups))
        return []

    monkeypatch.setattr(_common, "uncached_kernels", cold)
    for outside, flags, code in (("none", False, 1), ("nearest", True, 0)):
        asked.clear()                               # (exit 1: some points outside)
        assert main(["transfer", str(mesh_path), str(pts_path), "-o",
                     str(tmp_path / "o.npy"), "--outside", outside]) == code
        assert asked and all(("locate_flags" in g) == flags for g in asked), (outside, asked)
        assert all("locate_many" in g for g in asked)


def test_small_cli_jobs_never_import_numba(tmp_path, monkeypatch):
    """A small `hexmap locate` / `transfer` / `weights` (mesh size from the .vtu header,
    points from the .csv) runs in numpy from end to end, trilinear Newton, field sampling,
    nearest cells and the Bezier file included: numba made unimportable, the outputs are
    those of a process with the kernels."""
    import ast
    import importlib
    import subprocess
    import sys

    import pyvista as pv

    from hexmap.meshing.samples import projective_grid
    mesh, _ = projective_grid((4, 3, 3), seed=3)
    mesh = mesh.copy(point_data={"f": mesh.points @ [1.0, 2.0, -1.0]},
                     cell_data={"c": np.arange(mesh.n_cells, dtype=float)})
    hexmap.write(tmp_path / "m.vtu", mesh)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = np.random.default_rng(2).uniform(lo - 0.1, hi + 0.1, (300, 3))
    np.savetxt(tmp_path / "p.csv", pts, delimiter=",", header="x,y,z", comments="")
    # transfer interpolates trilinearly (the source's linear cells): Newton in numpy too
    jobs = {"loc": ["locate", "m.vtu", "p.csv", "-o", "{}.csv"],
            "tri": ["locate", "m.vtu", "p.csv", "-o", "{}.csv", "--coords", "trilinear"],
            "tra": ["transfer", "m.vtu", "p.csv", "-o", "{}.vtp", "--cell-fields", "all"],
            "near": ["locate", "m.vtu", "p.csv", "-o", "{}.csv", "--outside", "nearest"],
            "tnear": ["transfer", "m.vtu", "p.csv", "-o", "{}.vtp", "--outside", "nearest"],
            "wts": ["weights", "m.vtu", "-o", "{}.vtu", "--bezier", "{}_bez.vtu"]}
    # one process without numba runs every job; this one (kernels loaded) gives the answers
    # not quiet: the first-use notice's cache check must not load the kernels either
    runs = [[a.format(f"{name}_np") for a in argv] for name, argv in jobs.items()]
    # (the numpy path's time budget lifted: 5 jobs in one process, on a loaded machine)
    code = ("import sys\nsys.modules['numba'] = None\n"
            "from hexmap.query import locator\nlocator.SMALL_SECONDS = float('inf')\n"
            "from hexmap.cli.main import main\n"
            f"print([main(a) for a in {runs!r}])\n")
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    codes = ast.literal_eval(run.stdout.strip().splitlines()[-1])
    assert codes == [0 if "near" in name or name == "wts" else 1 for name in jobs], \
        run.stderr[-2000:]
    monkeypatch.chdir(tmp_path)
    importlib.import_module("hexmap.query._kernels")     # the Locator takes the kernels here
    for name, argv in jobs.items():
        assert main([a.format(f"{name}_nb") for a in argv] + ["-q"]) in (0, 1)
        if name == "wts":
            a, b = pv.read(tmp_path / "wts_np.vtu"), pv.read(tmp_path / "wts_nb.vtu")
            assert {"weights", "trilinear_distance"} <= set(a.cell_data.keys())
            for key in a.cell_data.keys():
                np.testing.assert_array_equal(a.cell_data[key], b.cell_data[key])
            assert (tmp_path / "wts_np_bez.vtu").stat().st_size > 0
        elif argv[4].endswith(".csv"):
            a = (tmp_path / f"{name}_np.csv").read_text()
            assert a == (tmp_path / f"{name}_nb.csv").read_text() and a.count("\n") == 301
        else:
            a, b = pv.read(tmp_path / f"{name}_np.vtp"), pv.read(tmp_path / f"{name}_nb.vtp")
            assert set(a.point_data.keys()) >= {"f", "valid", "cell_id"} | (
                {"c"} if name == "tra" else {"distance"})
            for key in a.point_data.keys():
                np.testing.assert_array_equal(a.point_data[key], b.point_data[key])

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
    from hexmap.cli._common import VERB_KERNELS, _kernels
    from hexmap.meshing.samples import box_grid
    for group, entries in VERB_KERNELS.items():
        for module, names in entries:
            mod = importlib.import_module(module)
            assert all(hasattr(mod, name) for name in names), (group, names)
    loc = hexmap.Locator(box_grid((3, 3, 3)))
    pts = np.random.default_rng(0).uniform(-0.5, 1.5, (2000, 3))
    loc.locate(pts, outside="nearest")
    for name, kernel in _kernels(["locate", "locate_many", "nearest"]):
        assert kernel.overloads, f"{name} is listed but was not run"

"""In-process tests of ``hexmap planarize``: exit codes, files, reports."""

import json
import os

import numpy as np
import pytest

pytest.importorskip("pyvista")

import hexmap  # noqa: E402
from hexmap.cell.geometry import quad_warps  # noqa: E402
from hexmap.cli.main import main  # noqa: E402
from hexmap.mesh.grid import grid_cells, grid_points  # noqa: E402

#: Default target of planarize (relative warp at round-off level).
TARGET = 1e-12


@pytest.fixture
def warped(tmp_path):
    rng = np.random.default_rng(11)
    pts = grid_points((3, 3, 2))
    pts = pts + 0.01 * rng.standard_normal(pts.shape)
    mesh = hexmap.Mesh(pts, grid_cells((3, 3, 2)), point_data={"f": pts @ [1.0, 2.0, -1.0]},
                       cell_data={"id": np.arange(18)})
    path = tmp_path / "warped.vtu"
    hexmap.write(path, mesh)
    return path


def test_planarize_writes_planar_mesh(tmp_path, warped, capsys):
    out = tmp_path / "flat.vtu"
    rc = main(["planarize", str(warped), "-o", str(out), "--json"])
    assert rc == 0
    cap = capsys.readouterr()
    report = json.loads(cap.out)
    assert report["ok"] and report["max_warp_after"] <= TARGET < report["max_warp_before"]
    assert report["cells_after"]["config1"] == 18
    assert report["max_conforming_face_mismatch"] is not None
    assert set(report["timings_s"]) >= {"setup", "gauss_newton", "drift", "check"}
    assert report["scaled_jacobian_after"]["min"] > 0 and report["n_quality_failed_cells"] == 0
    assert report["partial"] is None and report["plot"] is None      # keys of every run
    assert "result: OK" in cap.err and "relative warp of faces" in cap.err
    assert sorted(os.listdir(tmp_path)) == ["flat.vtu", "flat_faces.vtp", "warped.vtu"]
    mesh = hexmap.read(out)
    faces = hexmap.unique_faces(mesh.cells).faces
    assert np.nanmax(quad_warps(mesh.points[faces])[1]) <= TARGET
    np.testing.assert_array_equal(mesh.cell_data["id"], np.arange(18))
    src = hexmap.read(warped)
    np.testing.assert_array_equal(mesh.point_data["f"], src.point_data["f"])   # moves with
    np.testing.assert_allclose(mesh.point_data["displacement"], mesh.points - src.points,
                               rtol=0, atol=1e-15)
    assert rc == 0 and main(["check", str(out), "-q"]) == 0


def test_planarize_failure_lists_faces_and_writes_nothing(tmp_path, warped, capsys):
    out, partial = tmp_path / "flat.vtu", tmp_path / "partial.vtu"
    rc = main(["planarize", str(warped), "-o", str(out), "--pin-boundary", "--json", "-q",
               "--partial", str(partial)])
    assert rc == 1
    report = json.loads(capsys.readouterr().out)
    assert not report["ok"] and report["n_failed_faces"] > 0 and report["output"] is None
    assert all(f["why"] for f in report["failed_faces"])
    assert not out.exists() and partial.exists() and report["partial"] == str(partial)


def test_inverted_input_cells_point_to_fix_not_split(tmp_path, capsys):
    # The only failure a mirrored cell: the hint was "try --split", which drops that cell
    # (a hole, skipped_cells); `hexmap fix` repairs it (found by QA sweep 2).
    cells = grid_cells((2, 1, 1))
    cells[1] = cells[1][[4, 5, 6, 7, 0, 1, 2, 3]]
    path = tmp_path / "mirrored.vtu"
    hexmap.write(path, hexmap.Mesh(grid_points((2, 1, 1)), cells))
    assert main(["planarize", str(path), "-o", str(tmp_path / "out.vtu")]) == 1
    err = capsys.readouterr().err
    assert "1 cell(s) inverted in the input: run `hexmap fix` first" in err
    assert "try --split" not in err
    fixed = tmp_path / "fixed.vtu"
    assert main(["fix", str(path), "-o", str(fixed), "-q"]) == 0
    assert main(["planarize", str(fixed), "-o", str(tmp_path / "out.vtu"), "-q"]) == 0


def test_planarize_split(tmp_path, warped, capsys):
    out = tmp_path / "split.vtu"
    rc = main(["planarize", str(warped), "-o", str(out), "--split", "--json", "-q"])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_cells_after"] == 48 * 18 == report["n_config1_cells"]
    mesh = hexmap.read(out)
    np.testing.assert_allclose(mesh.point_data["f"], mesh.points @ [1.0, 2.0, -1.0], rtol=0,
                               atol=1e-12)


def test_planarize_pins_from_cli(tmp_path, warped, capsys):
    out = tmp_path / "flat.vtu"
    assert main(["planarize", str(warped), "-o", str(out), "--pin", "0,7,20", "-q"]) == 0
    np.testing.assert_array_equal(hexmap.read(out).points[[0, 7, 20]],
                                  hexmap.read(warped).points[[0, 7, 20]])


@pytest.mark.parametrize("argv, match", [
    (["--pin", "a,b"], "comma-separated point ids"),
    (["--target", "2"], "relative warp in"),
    (["--pin-mask", "nope"], "--pin-mask nope: not a point data array"),     # the flags,
    (["--pin", "0,9999"], "--pin 0,9999: point id(s) [9999] are not in"),    # not `pin_mask`
    (["--split", "--method", "lattice"], "exclude each other"),
    (["--partial", "p.vtp"], "--partial p.vtp: unknown mesh format"),    # before the run
    (["--feature-angle", "500"], "--feature-angle 500.0: expected degrees in [0, 180]"),
    (["--normal-weight", "nan"], "--normal-weight nan: must be a finite number > 0"),
])
def test_planarize_bad_arguments(tmp_path, warped, capsys, argv, match):
    rc = main(["planarize", str(warped), "-o", str(tmp_path / "o.vtu")] + argv)
    assert rc == 2
    assert match in capsys.readouterr().err


def test_options_a_method_would_ignore_are_refused(tmp_path, warped, capsys):
    # --method lattice refits every point (pinned ones moved by ~1e-2 while the report
    # counted them as fixed, exit 0); --split moves no point and ignored --plot, --partial,
    # --target and the pins without a word
    grid = hexmap.read(warped)
    vts = tmp_path / "warped.vts"
    hexmap.write(vts, hexmap.Mesh(grid.points, grid.cells, structured_shape=(3, 3, 2)))
    out = tmp_path / "o.vts"
    assert main(["planarize", str(vts), "-o", str(out), "--method", "lattice", "--pin",
                 "0,1"]) == 2
    assert "--pin: --method lattice" in capsys.readouterr().err
    for extra in (["--plot", str(tmp_path / "p.png")], ["--partial", str(tmp_path / "p.vtu")],
                  ["--target", "1e-6"], ["--pin-boundary"]):
        assert main(["planarize", str(warped), "-o", str(out), "--split"] + extra) == 2
        assert f"{extra[0]}: not used by --split" in capsys.readouterr().err
    assert not out.exists() and sorted(os.listdir(tmp_path)) == ["warped.vts", "warped.vtu"]


def test_renamed_stale_names_the_array_it_was_kept_as(tmp_path, warped, capsys):
    # with a before_max_warp in the input, max_warp was kept as before_before_max_warp
    # while the JSON said {"max_warp": "before_max_warp"}: the user's own array
    mesh = hexmap.read(warped)
    mesh.cell_data.update(max_warp=np.ones(mesh.n_cells), before_max_warp=np.zeros(mesh.n_cells))
    inp, out = tmp_path / "in.vtu", tmp_path / "out.vtu"
    hexmap.write(inp, mesh)
    assert main(["planarize", str(inp), "-o", str(out), "--json", "--drift", "0"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["renamed_stale"] == {"max_warp": "before_before_max_warp"}
    assert "max_warp (as before_before_max_warp)" in cap.err
    cd = hexmap.read(out).cell_data
    np.testing.assert_array_equal(cd["before_before_max_warp"], 1.0)
    np.testing.assert_array_equal(cd["before_max_warp"], 0.0)


def test_planarize_never_overwrites_input(warped, capsys):
    assert main(["planarize", str(warped), "-o", str(warped)]) == 2
    assert "this is an input file" in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["-o", "--partial"])
def test_faces_file_beside_the_output_is_checked_before_planarizing(tmp_path, warped, capsys,
                                                                   monkeypatch, flag):
    # OUT_faces.vtp was checked only when written, after the planarization (minutes on a
    # large mesh): a folder of that name failed then, with a message not naming -o
    import hexmap.meshing.planarize as planarize_module

    def no_planarizing(*args, **kwargs):
        raise AssertionError("planarized before refusing the output")
    monkeypatch.setattr(planarize_module, "planarize", no_planarizing)
    (tmp_path / "out_faces.vtp").mkdir()
    argv = ["-o", str(tmp_path / "out.vtu")] if flag == "-o" else \
        ["-o", str(tmp_path / "ok.vtu"), "--partial", str(tmp_path / "out.vtu")]
    assert main(["planarize", str(warped), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"{flag} {tmp_path / 'out.vtu'}: its faces file {tmp_path / 'out_faces.vtp'}: is a " \
        "folder" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out_faces.vtp", "warped.vtu"]


def test_planarize_plot_and_quality_options(tmp_path, warped, capsys):
    out, png = tmp_path / "flat.vtu", tmp_path / "flat.png"
    rc = main(["planarize", str(warped), "-o", str(out), "--plot", str(png), "--min-quality",
               "0.5", "--drift", "5", "-q", "--json"])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["plot"] == str(png) and report["min_quality"] == 0.5
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert main(["planarize", str(warped), "-o", str(out), "--min-quality", "high"]) == 2
    assert main(["planarize", str(warped), "-o", str(out), "--plot", "x.jpg"]) == 2
    assert "--min-quality 'high'" in capsys.readouterr().err


def test_arrays_of_the_input_geometry_are_kept_as_before(tmp_path, capsys):
    """planarize moves points: the cell arrays `check -o` and `weights` wrote for the old
    geometry (max_warp, config1, weights, ...) would read as the new mesh's; they are kept
    as before_<name> (not lost), the new status / max_face_warp written, and the summary
    says so.  The same for a mesh moved by `deform` (library)."""
    import pyvista as pv

    from hexmap.meshing.samples import box_grid
    checked = tmp_path / "wc.vtu"
    assert main(["check", "data/warped.vtu", "-o", str(checked), "-q"]) == 1
    out = tmp_path / "p.vtu"
    capsys.readouterr()
    assert main(["planarize", str(checked), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "kept as before_<name>" in err and "max_warp" in err
    cd = pv.read(out).cell_data
    assert "max_warp" not in cd and "config1" not in cd and "before_max_warp" in cd
    assert float(np.max(cd["before_max_warp"])) > 1e-3 and "max_face_warp" in cd
    lattice = box_grid((2, 2, 2))
    moved = hexmap.Mesh(lattice.points * 1.1, lattice.cells)
    mesh = box_grid((3, 3, 3))
    mesh = mesh.copy(cell_data={"weights": np.ones((mesh.n_cells, 8)),
                                "pressure": np.arange(mesh.n_cells, dtype=float)})
    got = hexmap.deform(mesh, lattice, moved)
    assert "weights" not in got.cell_data and "before_weights" in got.cell_data
    assert "pressure" in got.cell_data and got.renamed_stale == ("weights",)

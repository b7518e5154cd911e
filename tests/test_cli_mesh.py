"""In-process tests of ``hexmap mesh`` and ``hexmap lattice``: exit codes, files, reports."""

import json
import os

import numpy as np
import pytest
import pyvista as pv

import hexmap  # noqa: E402
from hexmap.cli.main import main  # noqa: E402

#: Same meaning as in test_lattice: round-off for O(1) coordinates and log weights.
#: fTetWild's tets are not deterministic; its slivers amplify the round-off of the split's
#: midpoints and centroids (seen: 2.3e-12 relative warp), still 10x inside the planarity
#: tolerance (1e-9) that makes a face planar.
SLIVER_ROUNDOFF = 1e-10


@pytest.fixture
def sphere_stl(tmp_path):
    path = tmp_path / "sphere.stl"
    pv.Sphere(theta_resolution=8, phi_resolution=8).save(path)
    return path


def test_mesh_surface(tmp_path, sphere_stl, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out, tets = tmp_path / "hex.vtu", tmp_path / "tets.vtu"
    rc = main(["mesh", str(sphere_stl), "-o", str(out), "--edge-length-rel", "0.3",
               "--no-optimize", "--threads", "1", "--tets-out", str(tets), "--json"])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_cells"] == 4 * report["n_tets"] == report["n_config1_cells"]
    assert report["max_warp"] < SLIVER_ROUNDOFF
    assert report["surface"]["closed"]
    assert set(report["timings_s"]) >= {"tetrahedralize", "split", "weights", "quality"}
    assert 0 < report["scaled_jacobian"]["min"] <= report["scaled_jacobian"]["p50"]
    assert sorted(os.listdir(tmp_path)) == ["hex.vtu", "sphere.stl", "tets.vtu"]
    mesh = hexmap.read(out)
    assert mesh.n_cells == report["n_cells"]
    assert mesh.cell_data["weights"].reshape(-1, 8).shape == (mesh.n_cells, 8)
    import hexmap.cell.weights as hw
    assert np.all(hw.is_birational(mesh.corners, mesh.cell_data["weights"].reshape(-1, 8)))
    # The tets written are the ones split: meshing them again gives the same cell count.
    out2 = tmp_path / "hex2.vtu"
    assert main(["mesh", str(tets), "-o", str(out2), "-q"]) == 0
    assert hexmap.read(out2).n_cells == mesh.n_cells


def test_mesh_errors(tmp_path, sphere_stl, capsys):
    assert main(["mesh", str(sphere_stl), "-o", str(sphere_stl)]) == 2
    assert "never overwrites" in capsys.readouterr().err
    assert main(["mesh", str(tmp_path / "nope.stl"), "-o", str(tmp_path / "x.vtu")]) == 2
    assert "surface file not found" in capsys.readouterr().err
    opened = tmp_path / "open.vtp"
    s = pv.Sphere(theta_resolution=8, phi_resolution=8)
    s.remove_cells([0]).save(opened)
    assert main(["mesh", str(opened), "-o", str(tmp_path / "x.vtu"), "--no-optimize"]) == 2
    assert "not closed" in capsys.readouterr().err
    assert main(["mesh", str(sphere_stl), "-o", str(tmp_path / "x.vtu"), "--edge-length", "1",
                 "--edge-length-rel", "0.1"]) == 2
    assert not (tmp_path / "x.vtu").exists()


@pytest.mark.parametrize("argv, want", [
    (["--shell", "0", "6", "1", "2"], "--shell 0 6 1 2: N and LAYERS must be integers >= 1"),
    (["--shell", "4", "6", "2", "1"], "--shell 4 6 2 1: N and LAYERS must be integers >= 1"),
    (["SURFACE", "--epsilon", "-1"], "--epsilon -1.0: must be a finite number > 0"),
    (["SURFACE", "--edge-length", "nan"], "--edge-length nan: must be a finite number > 0"),
    (["SURFACE", "--threads", "-2"], "--threads -2: must be >= 0"),
])
def test_mesh_options_refused_by_their_flags(tmp_path, sphere_stl, capsys, monkeypatch,
                                             argv, want):
    # the refusals named the library's arguments (`n`, `epsilon`), and fTetWild's came
    # only after reading the surface
    from hexmap.meshing import tetmesh
    monkeypatch.setattr(tetmesh, "surface_to_hexes",
                        lambda *a, **k: pytest.fail("meshed before refusing"))
    argv = [str(sphere_stl) if a == "SURFACE" else a for a in argv]
    assert main(["mesh", *argv, "-o", str(tmp_path / "x.vtu")]) == 2
    err = capsys.readouterr().err
    assert want in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x.vtu").exists()


def test_mesh_open_warn_is_one_diagnostic_line_and_quiet_with_q(tmp_path, capsys):
    # --open warn let the library's SurfaceWarning through as a Python warning (the source
    # file's path and line on stderr), which -q ('print nothing on stderr') did not silence
    import warnings

    from hexmap.meshing.tetmesh import SurfaceWarning
    opened = tmp_path / "open.vtp"
    pv.Sphere(theta_resolution=8, phi_resolution=8).remove_cells([0]).save(opened)
    args = ["mesh", str(opened), "--open", "warn", "--no-optimize", "--threads", "1",
            "--edge-length-rel", "0.3"]
    for quiet in ([], ["-q"]):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert main(args + ["-o", str(tmp_path / f"x{len(quiet)}.vtu"), *quiet]) in (0, 1)
        assert not [w for w in caught if issubclass(w.category, SurfaceWarning)]
        err = capsys.readouterr().err
        if quiet:
            assert err == ""
        else:
            lines = [line for line in err.splitlines() if "not closed" in line]
            assert len(lines) == 1 and lines[0].startswith(f"warning: {opened}: ")
            assert "tetmesh.py" not in err


def test_mesh_empty_stl_is_one_line(tmp_path, capfd, caplog):
    """An empty (0-byte) STL: VTK's reader error dump (pyvista logs it on the root logger
    and warns: 24 lines on a terminal) stays hidden; one error line remains."""
    import warnings
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["mesh", str(empty), "-o", str(tmp_path / "x.vtu"), "-q"]) == 2
    out, err = capfd.readouterr()
    assert err.count("\n") == 1 and "no triangles" in err and "empty.stl" in err
    assert "Traceback" not in err and "ERROR" not in err
    assert caught == [] and [r for r in caplog.records if r.levelname == "ERROR"] == []


def write_edits(path, edits):
    path.write_text(json.dumps({"edits": edits}))
    return path


def test_lattice_around_edit_refit(tmp_path, sphere_stl, capsys):
    edits = write_edits(tmp_path / "edits.json",
                        [{"family": "i", "index": 1, "offset": 0.05, "tilt": [0.05, 0.1, 0]}])
    out = tmp_path / "lat.vtu"
    rc = main(["lattice", "--around", str(sphere_stl), "--shape", "3", "2", "2",
               "--padding", "0.2", "--rotate", "pca", "--edits", str(edits), "-o", str(out),
               "--json", "-q"])
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["n_cells"] == 12 and rep["n_config1_cells"] == 12
    assert 0 <= rep["max_face_mismatch"] < SLIVER_ROUNDOFF
    lat = hexmap.read(out)
    # Move points freely, save, refit.
    rng = np.random.default_rng(0)
    moved = lat.copy(points=lat.points + rng.uniform(-0.01, 0.01, lat.points.shape))
    moved_path = tmp_path / "moved.vtu"
    hexmap.write(moved_path, moved)
    out2 = tmp_path / "refit.vtu"
    assert main(["lattice", "--refit", str(moved_path), "-o", str(out2), "--json", "-q"]) == 0
    rep2 = json.loads(capsys.readouterr().out)
    # the same keys in both modes (refit / object_points / n_edits were there or not)
    assert set(rep2) == set(rep) and rep2["object_points"] is None and rep["refit"] is None
    assert rep["n_edits"] == 1 and rep2["n_edits"] == 0 and rep2["bezier_file"] is None
    rep = rep2
    assert 0 < rep["refit"]["max_displacement"] < 0.1
    refit = hexmap.read(out2)
    disp = refit.point_data["refit_displacement"]
    assert disp.max() == pytest.approx(rep["refit"]["max_displacement"])


def test_lattice_rotate_angles_and_bezier(tmp_path, sphere_stl):
    out = tmp_path / "lat.vtu"
    args = ["lattice", "--around", str(sphere_stl), "--shape", "2", "2", "2",
            "--rotate", "10", "20", "30", "-o", str(out), "-q"]
    args += ["--bezier", str(tmp_path / "lat_bezier.vtu")]
    assert main(args) == 0
    assert out.exists()
    import vtk
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(tmp_path / "lat_bezier.vtu"))
    reader.Update()
    grid = reader.GetOutput()
    assert grid.GetNumberOfCells() == 8
    assert grid.GetCellType(0) == 79
    assert grid.GetNumberOfPoints() == 27        # shared points: weights agree


def test_lattice_fold_names_the_edit_or_the_refit(tmp_path, sphere_stl, capsys):
    # The refusal said "the plane edits fold the lattice" without naming which edit of the
    # file, and said so too for --refit of a folded lattice with no edits at all.
    out = str(tmp_path / "lat.vtu")
    edits = write_edits(tmp_path / "e.json", [{"family": "i", "index": 1, "offset": 0.01},
                                              {"family": "j", "index": 1, "offset": 5.0},
                                              {"family": "k", "index": 1, "offset": 0.01}])
    assert main(["lattice", "--around", str(sphere_stl), "--shape", "2", "2", "2",
                 "--edits", str(edits), "-o", out]) == 2
    err = capsys.readouterr().err
    assert 'edit 1 {"family": "j", "index": 1, "offset": 5.0} folds the lattice' in err
    lat = hexmap.PlaneLattice.box((3, 1, 1), [0, 0, 0], [1, 1, 1])
    points = lat.points.copy()
    points[lat.ijk[:, 0] == 1, 0] += 0.5                  # plane 1 beyond plane 2: folded
    hexmap.write(tmp_path / "folded.vtu", hexmap.Mesh(points, lat.cells,
                                                      point_data={"ijk": lat.ijk}))
    assert main(["lattice", "--refit", str(tmp_path / "folded.vtu"), "-o", out]) == 2
    err = capsys.readouterr().err
    assert "refitted to its points is folded before any edit" in err
    assert "plane edits" not in err
    assert not (tmp_path / "lat.vtu").exists()


def test_lattice_errors(tmp_path, sphere_stl, capsys):
    out = str(tmp_path / "lat.vtu")
    assert main(["lattice", "--around", str(sphere_stl), "-o", out]) == 2
    assert "--shape" in capsys.readouterr().err
    fold = write_edits(tmp_path / "fold.json", [{"family": "j", "index": 1, "offset": 5.0}])
    assert main(["lattice", "--around", str(sphere_stl), "--shape", "2", "2", "2",
                 "--edits", str(fold), "-o", out]) == 2
    assert "fold the lattice" in capsys.readouterr().err
    assert main(["lattice", "--around", str(sphere_stl), "--shape", "2", "2", "2",
                 "--rotate", "pca", "7", "-o", out]) == 2
    assert "--rotate takes" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["lattice", "--around", str(sphere_stl), "--shape", "2", "2", "2",
                 "--edits", str(bad), "-o", out]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    hexes = tmp_path / "plain.vtu"
    hexmap.write(hexes, hexmap.Mesh(np.eye(8, 3), np.arange(8)[None]))
    assert main(["lattice", "--refit", str(hexes), "-o", out]) == 2
    assert "not a structured lattice" in capsys.readouterr().err
    assert not os.path.exists(out)


def test_lattice_flags_named_in_errors_and_notes(tmp_path, sphere_stl, capsys):
    # a bad --shape / --padding was refused as "`shape` must be ..." / "`padding` must be
    # >= 0" (the library's arguments), and --padding with --refit was ignored without a word
    out = str(tmp_path / "lat.vtu")
    around = ["lattice", "--around", str(sphere_stl), "-o", out]
    assert main(around + ["--shape", "0", "2", "2"]) == 2
    assert "--shape 0 2 2: give 3 cell counts >= 1" in capsys.readouterr().err
    assert main(around + ["--shape", "2", "2", "2", "--padding", "-1"]) == 2
    assert "--padding -1.0: give a fraction >= 0" in capsys.readouterr().err
    assert main(["lattice", "--around", str(sphere_stl), "--shape", "2", "2", "2", "-o",
                 str(tmp_path / "lat.vtp")]) == 2
    assert f"-o {tmp_path / 'lat.vtp'}: unknown mesh format" in capsys.readouterr().err
    assert not os.path.exists(out)
    assert main(around + ["--shape", "2", "2", "2", "-q"]) == 0
    assert main(["lattice", "--refit", out, "--padding", "0.5", "-o",
                 str(tmp_path / "r.vtu")]) == 0
    assert "note: --padding is ignored with --refit" in capsys.readouterr().err
    # an edit the lattice refuses: which file and which edit (it was "`family` must be
    # one of ...", no file, no edit number)
    edits = write_edits(tmp_path / "e.json", [{"family": "i", "index": 1},
                                              {"family": "x", "index": 1}])
    assert main(around + ["--shape", "2", "2", "2", "--edits", str(edits)]) == 2
    assert f"--edits {edits}: edit 1: `family` must be one of" in capsys.readouterr().err


def test_mesh_of_a_tet_file_with_a_flat_tet_names_file_and_tet(tmp_path, capsys):
    # before: the flat tet became 4 hexahedra of no volume, written without a word
    import meshio
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]], dtype=float)
    src = tmp_path / "tets.vtu"
    meshio.write(src, meshio.Mesh(p, [("tetra", np.array([[0, 1, 2, 3], [0, 1, 2, 4]]))]))
    out = tmp_path / "hex.vtu"
    assert main(["mesh", str(src), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{src}: 1 of the 2 tetrahedra are flat" in err
    assert "the first from tet 1 with vertices [0, 1, 2, 4]" in err and "Remove such tets" in err
    assert not out.exists()


def test_mesh_shell_help_and_odd_n_theorem_2_cells(tmp_path, capsys):
    # --help said every --shell cell is in Configuration 2; for odd N the cells symmetric
    # across a panel's mid-plane are planar (Theorem 2), as the run's report counts them
    assert main(["mesh", "--shell", "3", "1", "0.5", "1", "-o", str(tmp_path / "s.vtu"),
                 "--json", "-q"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_theorem2_cells"] > 0 and report["n_theorem3_cells"] > 0
    assert main(["mesh", "--help"]) == 0
    assert "for odd N" in " ".join(capsys.readouterr().out.split())

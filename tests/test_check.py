"""check_mesh and ``hexmap check``: reports on sample meshes, the compiled kernel against
geometry.classify_cells, CLI exit codes and output files."""

import json
import os

import numpy as np
import pytest

import hexmap
from hexmap import TOL
from hexmap.cell import geometry
from hexmap.cell import reference as ref
from hexmap.cell.geometry import classify_compiled
from hexmap.cli.main import main
from hexmap.mesh.check import FACE_NONPLANAR, check_mesh, classify_blocks
from hexmap.meshing import samples

#: The compiled kernel does the numpy formulas in another summation order: last-bit
#: differences, well below any tolerance hexmap uses.
ROUNDOFF = 1e-12

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "data")

JSON_KEYS = {"n_cells", "n_other_cells", "n_faces", "max_warp", "n_nonplanar_faces",
             "n_config1_cells", "n_inverted_cells", "n_nonconvex_cells", "n_nonplanar_cells",
             "n_degenerate_cells", "n_duplicate_points", "tolerances", "warp_histogram",
             "quality", "offending_cells", "worst_cells", "ok", "problems"}


def warped_grid(seed=0, n_moved=3, shape=(4, 4, 4), amount=0.02):
    mesh = samples.box_grid(shape)
    rng = np.random.default_rng(seed)
    ni, nj, nk = shape
    interior = [i + (ni + 1) * (j + (nj + 1) * k) for i in range(1, ni) for j in range(1, nj)
                for k in range(1, nk)]
    moved = rng.choice(interior, n_moved, replace=False)
    pts = mesh.points.copy()
    pts[moved] += rng.normal(0, amount, (n_moved, 3))
    return hexmap.Mesh(pts, mesh.cells), moved


def hand_built():
    """Cube, inverted cube, collapsed edge, flat cell, non-convex planar cell."""
    cube = ref.IJK.astype(float)
    c = [cube, cube * [-1, 1, 1]]
    e = cube.copy()
    e[1] = e[0]
    c.append(e)
    f = cube.copy()
    f[4:] = f[:4]
    c.append(f)
    nc = cube.copy()
    nc[4:, 2] = 2.0 - 1.25 * nc[4:, 0] - 1.25 * nc[4:, 1]
    c.append(nc)
    return np.stack(c)


def test_projective_grid_passes():
    mesh, _ = samples.projective_grid((4, 3, 5), seed=1)
    report = check_mesh(mesh)
    d = report.to_dict()
    assert report.ok and d["ok"] and d["problems"] == []
    assert d["n_config1_cells"] == d["n_cells"] == 60
    assert d["n_nonplanar_faces"] == 0 and d["max_warp"] < TOL.planarity
    assert d["n_faces"] == 5 * 3 * 5 + 4 * 4 * 5 + 4 * 3 * 6
    assert d["quality"]["scaled_jacobian"]["min"] > 0


def test_warped_grid_flags_faces_and_cells():
    mesh, moved = warped_grid()
    report = check_mesh(mesh)
    d = report.to_dict()
    assert not report.ok
    # Every cell around a moved interior point (8 each) has a nonplanar face.
    around = np.flatnonzero(np.isin(mesh.cells, moved).any(axis=1))
    assert set(np.flatnonzero(report.status != geometry.CONFIG1)) == set(around)
    assert d["n_nonplanar_cells"] == around.size
    # A face is nonplanar exactly when a cell containing it has it nonplanar.
    cls = geometry.classify_cells(mesh.corners)
    bad_cell_faces = np.unique(report.faces.cell_faces[~cls.planar])
    assert np.array_equal(np.flatnonzero(report.face_status == FACE_NONPLANAR), bad_cell_faces)
    assert d["max_warp"] == pytest.approx(np.nanmax(cls.warp_rel), rel=ROUNDOFF)
    assert d["offending_cells"]["nonplanar"]["count"] == around.size
    assert all("not planar" in r for r in d["offending_cells"]["nonplanar"]["reasons"])
    assert sum(d["warp_histogram"]["counts"]) == d["n_faces"]


def test_compiled_kernel_matches_classify_cells():
    rng = np.random.default_rng(7)
    mesh, _ = warped_grid(seed=2, n_moved=20, shape=(5, 5, 5), amount=0.05)
    corners = np.concatenate([mesh.corners, hand_built(),
                              rng.normal(size=(200, 8, 3))])          # tangled cells too
    points = corners.reshape(-1, 3)
    cells = np.arange(points.shape[0]).reshape(-1, 8)
    fast = classify_compiled(points, cells)
    slow = geometry.classify_cells(corners)
    for name, expected in vars(slow).items():
        got = vars(fast)[name]
        if expected.dtype.kind == "f":
            np.testing.assert_allclose(got, expected, rtol=ROUNDOFF, atol=ROUNDOFF,
                                       equal_nan=True, err_msg=name)
        else:
            np.testing.assert_array_equal(got, expected, err_msg=name)
    assert set(np.unique(slow.status)) == {0, 1, 2, 3, 4}
    blocks = classify_blocks(points, cells, chunk=37, engine="numpy")
    np.testing.assert_array_equal(blocks.status, slow.status)


def test_engines_give_the_same_report():
    mesh, _ = warped_grid(seed=5)
    a = check_mesh(mesh, engine="numba", quality=False).to_dict()
    b = check_mesh(mesh, engine="numpy", quality=False, chunk=10).to_dict()
    for key in ("n_config1_cells", "n_nonplanar_faces", "offending_cells", "warp_histogram"):
        assert a[key] == b[key]
    with pytest.raises(hexmap.InvalidArgumentError, match="engine"):
        check_mesh(mesh, engine="gpu")


def test_topology_problems_fail_the_check():
    mesh = samples.box_grid((2, 2, 2))
    cells = mesh.cells.copy()
    cells[0] = cells[0][[4, 5, 6, 7, 0, 1, 2, 3]]
    d = check_mesh(hexmap.Mesh(mesh.points, cells)).to_dict()
    assert d["n_inverted_cells"] == 1 and d["n_inconsistent_faces"] == 3
    # A copy of point 0 used by cell 0 instead of point 0: every cell still passes, but the
    # duplicate point is reported and fails the check.
    pts = np.vstack([mesh.points, mesh.points[:1]])
    cells = mesh.cells.copy()
    cells[0, 0] = len(pts) - 1
    d = check_mesh(hexmap.Mesh(pts, cells), quality=False).to_dict()
    assert d["n_duplicate_points"] == 1 and d["duplicate_points"]["of"] == [0]
    assert not d["ok"] and d["n_config1_cells"] == 8


def test_report_keys_and_mixed_mesh():
    mesh = hexmap.read(os.path.join(DATA, "mixed.vtu"))
    d = check_mesh(mesh).to_dict()
    assert JSON_KEYS <= set(d)
    assert d["n_other_cells"] == {"wedge": 32, "pyramid": 16, "tetra": 16}
    assert d["ok"]
    json.dumps(d, allow_nan=True)


def test_progress_reaches_100():
    seen = []
    check_mesh(samples.box_grid((2, 2, 2)), quality=False, progress=seen.append)
    assert seen[0] == 0 and seen[-1] == 100 and seen == sorted(seen)


# ---- command line ------------------------------------------------------------------------
@pytest.fixture
def files(tmp_path):
    good, _ = samples.projective_grid((3, 3, 3), seed=3)
    bad, _ = warped_grid()
    hexmap.write(tmp_path / "good.vtu", good)
    hexmap.write(tmp_path / "bad.vtu", bad)
    return tmp_path


def test_cli_exit_codes_and_summary(files, capsys):
    assert main(["check", str(files / "good.vtu"), "-q"]) == 0
    out = capsys.readouterr().out
    assert "result: OK" in out and "27 Configuration 1" in out
    assert main(["check", str(files / "bad.vtu"), "-q"]) == 1
    out = capsys.readouterr().out
    assert "PROBLEMS FOUND" in out and "not planar" in out and "relative warp" in out


def test_cli_usage_errors_name_the_verb(files, capsys):
    # argparse's errors said "hexmap: error: unrecognized arguments" whatever the verb
    good = str(files / "good.vtu")
    for argv, want in ((["check", good, "--bogus"], "hexmap check: error: unrecognized "
                        "arguments: --bogus (`hexmap check --help` lists the arguments)"),
                       (["locate", good], "hexmap locate: error: the following arguments "
                        "are required"),
                       (["bogus"], "hexmap: error: argument VERB: invalid choice: 'bogus'")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert want in err and err.count("\n") == 1


def test_cli_json(files, capsys):
    assert main(["check", str(files / "bad.vtu"), "--json", "-q", "--no-quality"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert JSON_KEYS <= set(d)
    assert d["quality"] is None and d["n_nonplanar_faces"] > 0
    assert main(["check", str(files / "bad.vtu"), "--json", "-q",
                 "--planarity-tol", "0.5"]) == 0
    assert json.loads(capsys.readouterr().out)["tolerances"]["planarity"] == 0.5


def test_cli_output_files(files, capsys):
    import vtk
    out = files / "checked.vtu"
    assert main(["check", str(files / "bad.vtu"), "-o", str(out), "-q"]) == 1
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(out))
    reader.Update()
    data = reader.GetOutput().GetCellData()
    for name in ("status", "config1", "max_warp", "min_margin", "scaled_jacobian", "volume"):
        assert data.GetArray(name) is not None, name
    assert reader.GetOutput().GetNumberOfCells() == 64
    faces = vtk.vtkXMLPolyDataReader()
    faces.SetFileName(str(files / "checked_faces.vtp"))
    faces.Update()
    assert faces.GetOutput().GetNumberOfCells() == 5 * 4 * 4 * 3
    for name in ("warp", "warp_abs", "planar"):
        assert faces.GetOutput().GetCellData().GetArray(name) is not None, name
    assert not [p for p in os.listdir(files) if p.startswith(".")]   # no temporaries left


def test_cli_plot(files, capsys):
    png = files / "bad.png"
    assert main(["check", str(files / "bad.vtu"), "--plot", str(png), "-q"]) == 1
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv, match", [
    (["missing.vtu"], "not found"),
    (["{good}", "--planarity-tol", "-1"], "planarity-tol"),
    (["{good}", "-o", "{good}"], "input"),
    (["{good}", "--plot", "{dir}/x.jpg"], "png"),
    (["{good}", "--plot", "{dir}/nodir/x.png"], "--plot"),
    (["{good}", "-o", "{dir}/x.txt"], "unknown output format"),
])
def test_cli_errors_exit_2_with_one_line(files, capsys, argv, match):
    argv = [a.format(good=files / "good.vtu", dir=files) for a in argv]
    if argv[0] == "missing.vtu":
        argv[0] = str(files / "missing.vtu")
    before = (files / "good.vtu").read_bytes()
    assert main(["check", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0] and "Traceback" not in err[0]
    assert (files / "good.vtu").read_bytes() == before


def test_theorem3_cells_are_reported():
    # Four edge lines through V = (0, 0, 10); top corners at different heights on them: the
    # side faces are planar (two lines through V), the top face is a twisted quad.
    from hexmap.mesh import Mesh
    v = np.array([0.0, 0.0, 10.0])
    base = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=float)
    top = v + np.array([0.5, 0.6, 0.5, 0.6])[:, None] * (base - v)
    mesh = Mesh(np.vstack([base, top]), np.arange(8)[None, :])
    rep = check_mesh(mesh, quality=False)
    d = rep.to_dict()
    assert d["n_config1_cells"] == 0 and d["n_nonplanar_cells"] == 1
    assert d["n_config2_cells"] == 1 and d["config2_cells"]["axes"] == [2]
    assert "Theorem 3 applies" in rep.reason(0)
    assert rep.cell_arrays()["config2_axis"].tolist() == [2]


def test_quality_of_a_degenerate_cell_is_nan_not_verdicts_sentinel():
    """Verdict answers 1e30 for a cell with a zero-length edge; reported as NaN, so the
    scaled Jacobian's max/mean/percentiles stay those of the measurable cells."""
    corners = hand_built()[[0, 2]] + np.array([[[0.0, 0, 0]], [[3.0, 0, 0]]])
    mesh = hexmap.Mesh(corners.reshape(-1, 3), np.arange(16).reshape(2, 8))
    report = check_mesh(mesh)
    sj = report.quality["scaled_jacobian"]
    assert sj[0] == pytest.approx(1.0) and np.isnan(sj[1])
    assert report.to_dict()["quality"]["scaled_jacobian"]["max"] == pytest.approx(1.0)


def test_unreferenced_points_are_reported_not_a_problem():
    mesh = samples.box_grid((2, 1, 1))
    pts = np.concatenate([mesh.points, [[5.0, 5.0, 5.0], [6.0, 6.0, 6.0]]])
    report = check_mesh(hexmap.Mesh(pts, mesh.cells), quality=False)
    d = report.to_dict()
    assert d["n_unreferenced_points"] == 2 and d["unreferenced_points"] == [12, 13]
    assert report.ok
    used_by_other = hexmap.Mesh(pts, mesh.cells, other_cells=[("line", [[12, 13]])])
    assert check_mesh(used_by_other, quality=False).to_dict()["n_unreferenced_points"] == 0


def test_single_precision_points_are_explained(tmp_path, capsys):
    """A mesh stored with Float32 points (ParaView's common default) has faces warped by
    float32 rounding (~1e-7 > the 1e-9 tolerance): check says so, with the fix, and the fix
    works; a really warped mesh stored in float32, or a float64 one, gets no such line."""
    import pyvista as pv

    from hexmap.io import to_pyvista
    mesh = hexmap.read("data/projective_grid.vtu")
    grid = to_pyvista(mesh)
    grid.points = grid.points.astype(np.float32)
    path = tmp_path / "single.vtu"
    grid.save(path)
    assert pv.read(path).points.dtype == np.float32
    assert main(["check", str(path), "--json", "-q"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert not d["ok"] and d["single_precision_points"]
    assert any("single-precision (float32)" in p and "--planarity-tol 1e-6" in p
               for p in d["problems"])
    assert main(["check", str(path), "--planarity-tol", "1e-6", "--json", "-q"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["ok"] and not d["single_precision_points"]
    assert not check_mesh(mesh).to_dict()["single_precision_points"]
    warped = hexmap.read("data/warped.vtu")
    w32 = warped.copy(points=warped.points.astype(np.float32).astype(np.float64))
    assert not check_mesh(w32).to_dict()["single_precision_points"]


def test_faces_warped_by_the_rounding_of_far_coordinates_are_explained(tmp_path, capsys):
    """A planar grid of 0.25 cells moved to 1e9: an ulp there is 1.2e-7, and every face was
    reported nonplanar (warps ~1e-7) with no word of why -- planarize cannot do better and
    the user would look for a warped mesh.  check now says it is the coordinates' rounding,
    with the fix, and the fix works; a really warped mesh gets no such line."""
    from hexmap.meshing.samples import projective_grid
    mesh, _ = projective_grid((6, 5, 4), seed=3, strength=0.6)
    far = hexmap.Mesh(mesh.points + 1e9, mesh.cells)
    path = tmp_path / "far.vtu"
    hexmap.write(path, far)
    assert main(["check", str(path), "--json", "-q"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert not d["ok"] and d["coordinate_rounding"] and not d["single_precision_points"]
    line = [p for p in d["problems"] if "rounding coordinates as large as 1e+09" in p]
    assert line and "--planarity-tol 1e-06" in line[0]
    assert main(["check", str(path), "--planarity-tol", "1e-6", "--json", "-q"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["ok"] and not d["coordinate_rounding"]
    assert not check_mesh(mesh).to_dict()["coordinate_rounding"]
    warped = hexmap.read("data/warped.vtu")
    moved = hexmap.Mesh(warped.points + 1e9, warped.cells)
    assert not check_mesh(moved).to_dict()["coordinate_rounding"]


def test_parts_far_apart_have_no_false_duplicate_points():
    """Two grids of 3.3e-4 cells 1e9 apart: duplicates were points within 1e-12 of the
    bounding-box diagonal (1.7e-3 here), so 126 distinct points, 3.3e-4 apart, were reported
    as duplicates and `fix --merge-duplicates` merged them, collapsing every cell.  Real
    duplicates are still found there."""
    from hexmap.meshing.samples import box_grid
    g = box_grid((3, 3, 3), bounds=((0, 1e-3),) * 3)
    mesh = hexmap.Mesh(np.concatenate([g.points, g.points + 1e9]),
                       np.concatenate([g.cells, g.cells + g.n_points]))
    report = check_mesh(mesh, quality=False)
    assert report.ok and report.duplicate_ids.size == 0
    fixed, rep = hexmap.fix_mesh(mesh, merge_duplicates=True)
    assert rep.to_dict()["merged_duplicates"] == 0 and fixed.n_points == mesh.n_points
    twin = hexmap.Mesh(np.concatenate([mesh.points, mesh.points[-1:]]),
                       np.concatenate([mesh.cells[:-1], [mesh.cells[-1][:-1].tolist() + [
                           mesh.n_points]]]))
    report = check_mesh(twin, quality=False)
    assert report.duplicate_ids.tolist() == [mesh.n_points]


def test_check_o_vts_of_an_unstructured_mesh_is_refused_before_the_report(tmp_path, capsys):
    # the summary (or --json report) was printed in full, then the writer's error, exit 2
    out = tmp_path / "c.vts"
    for extra in ([], ["--json"]):
        assert main(["check", os.path.join(DATA, "mixed.vtu"), "-o", str(out)] + extra) == 2
        cap = capsys.readouterr()
        assert cap.out == "" and f"-o {out}: a .vts file holds a structured grid" in cap.err
    assert not out.exists()
    for verb in (["weights"], ["planarize", "--split"]):
        assert main(verb[:1] + [os.path.join(DATA, "mixed.vtu"), "-o", str(tmp_path / "w.vts"),
                                "-q"] + verb[1:]) == 2
        assert "write .vtu or .vtk instead" in capsys.readouterr().err


def test_coordinate_rounding_is_judged_face_by_face():
    # A warped grid of 1e-3 cells near the origin (2e-7 absolute, 2e-4 of a face: a warp
    # planarize removes) in a mesh whose other, planar part lies at 1e9: against the mesh's
    # largest |coordinate| (an ulp of 1.2e-7 there) every nonplanar face looked like the
    # rounding of its coordinates, and check advised --planarity-tol 1e-3 instead of
    # planarize; each face is now weighed against its own coordinates
    from hexmap.meshing.samples import box_grid
    g = box_grid((4, 4, 4))
    rng = np.random.default_rng(0)
    near = g.points / np.ptp(g.points) * 4e-3 + rng.normal(0, 2e-7, g.points.shape)
    mesh = hexmap.Mesh(np.concatenate([near, g.points + 1e9]),
                       np.concatenate([g.cells, g.cells + g.n_points]))
    rep = hexmap.check_mesh(mesh, quality=False)
    assert not rep.ok and rep.coordinate_rounding is None
    assert not any("rounding coordinates" in p for p in rep.problems)

"""``hexmap fix`` and ``hexmap.fix_mesh`` (issue 10): what ``check`` reports (unreferenced and
duplicate points, mirrored cells) and how it is repaired, point and cell data following."""

import json
from pathlib import Path

import meshio
import numpy as np
import pytest
from mixed import mixed_blocks, to_pyvista

import hexmap
from hexmap.cli.main import main
from hexmap.meshing.samples import box_grid, projective_grid


def _gmsh_like(path, n_extra=24):
    """A Gmsh export as it happens: geometry points no volume cell uses (24 of them) listed
    with the mesh nodes; point data f = x + 2y + 3z."""
    mesh, _ = projective_grid((3, 2, 2), seed=1)
    rng = np.random.default_rng(3)
    extra = rng.uniform(-1, 2, size=(n_extra, 3))
    # interleave the extra points with the mesh nodes, as Gmsh's numbering does
    order = rng.permutation(mesh.n_points + n_extra)
    points = np.vstack([mesh.points, extra])[order]
    new_id = np.empty(len(order), dtype=np.int64)
    new_id[order] = np.arange(len(order))
    cells = new_id[mesh.cells]
    f = points @ [1.0, 2.0, 3.0]
    meshio.write(str(path), meshio.Mesh(points, [("hexahedron", cells)], point_data={"f": f},
                                        cell_data={"c": [np.arange(len(cells)) * 1.0]}),
                 file_format="gmsh22", binary=True)    # meshio 5.3.5 ASCII + numpy 2: unreadable
    return mesh


def test_check_reports_unreferenced_and_duplicate_points(tmp_path, capsys):
    """Regression: a Gmsh file with 24 unreferenced points made a scikit-fem solve singular
    and check said nothing; duplicates are listed alongside."""
    _gmsh_like(tmp_path / "g.msh")
    main(["check", str(tmp_path / "g.msh"), "--json", "--no-quality"])
    d = json.loads(capsys.readouterr().out)
    assert d["n_unreferenced_points"] == 24 and len(d["unreferenced_points"]) == 24
    assert d["n_duplicate_points"] == 0
    box = box_grid((2, 1, 1))
    pts = np.vstack([box.points, box.points[[1, 4, 0]]])     # coincident copies
    cells = box.cells.copy()
    cells[1][cells[1] == 1] = 12                             # cell 1 uses the copies of
    cells[1][cells[1] == 4] = 13                             # two points it shares
    hexmap.write(tmp_path / "d.vtu", hexmap.Mesh(pts, cells))
    main(["check", str(tmp_path / "d.vtu"), "--json", "--no-quality"])
    d = json.loads(capsys.readouterr().out)
    assert d["n_duplicate_points"] == 3 and not d["ok"]
    assert d["duplicate_points"] == {"ids": [12, 13, 14], "of": [1, 4, 0]}
    assert d["unreferenced_points"] == [14]                  # the copy of point 0
    main(["check", str(tmp_path / "d.vtu"), "--no-quality"])
    text = capsys.readouterr().out
    assert "duplicate points: 3, unreferenced: 1" in text
    assert "removes the 1 unreferenced points" in text and "merges the 3 duplicate" in text


def test_fix_removes_unreferenced_points(tmp_path, capsys):
    original = _gmsh_like(tmp_path / "g.msh")
    assert main(["fix", str(tmp_path / "g.msh"), "-o", str(tmp_path / "f.msh"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_unreferenced"] == 24 and d["removed_unreferenced"] == 24
    assert d["n_points_after"] == original.n_points and d["n_mirrored"] == 0
    main(["check", str(tmp_path / "f.msh"), "--json", "--no-quality"])
    c = json.loads(capsys.readouterr().out)
    assert c["n_unreferenced_points"] == 0 and c["ok"]
    fixed = hexmap.read(tmp_path / "f.msh")
    np.testing.assert_allclose(fixed.point_data["f"], fixed.points @ [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(fixed.cell_data["c"], np.arange(fixed.n_cells))
    np.testing.assert_allclose(fixed.corners, original.corners)   # same cells, same order


def test_fix_reorders_scikit_fem_order(tmp_path, capsys):
    """Regression: ``hexmap.Mesh(m.p.T, m.t.T)`` of a scikit-fem mesh is inverted; fix puts
    it in VTK order, point data following, and check then passes Configuration 1."""
    skfem = pytest.importorskip("skfem")
    m = skfem.MeshHex.init_tensor(np.linspace(0, 1, 3), np.linspace(0, 2, 3), [0, 0.5, 1.0])
    u = m.p[0] ** 2 + m.p[2]                                  # a nodal solution
    raw = hexmap.Mesh(m.p.T, m.t.T, point_data={"u": u},
                      cell_data={"k": np.arange(m.t.shape[1])})
    hexmap.write(tmp_path / "s.vtu", raw)
    assert main(["check", str(tmp_path / "s.vtu"), "--no-quality", "--quiet"]) == 1
    capsys.readouterr()
    assert main(["fix", str(tmp_path / "s.vtu"), "-o", str(tmp_path / "f.vtu")]) == 0
    text = capsys.readouterr().out
    assert f"mirrored cells         {raw.n_cells} found, {raw.n_cells} reordered" in text
    assert main(["check", str(tmp_path / "f.vtu"), "--json", "--no-quality"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_config1_cells"] == raw.n_cells and d["n_inverted_cells"] == 0
    fixed = hexmap.read(tmp_path / "f.vtu")
    np.testing.assert_array_equal(fixed.cells, hexmap.io.from_skfem(m).cells)
    np.testing.assert_allclose(fixed.point_data["u"], u)
    np.testing.assert_array_equal(fixed.cell_data["k"], np.arange(raw.n_cells))


def test_fix_mirrors_cells_and_their_corner_arrays():
    box = box_grid((2, 2, 1))
    cells = box.cells.copy()
    cells[[1, 2]] = cells[[1, 2]][:, [4, 5, 6, 7, 0, 1, 2, 3]]
    w = np.tile(np.arange(8.0), (4, 1))
    mesh = hexmap.Mesh(box.points, cells, cell_data={"weights": w, "c": np.arange(4.0)})
    fixed, report = hexmap.fix_mesh(mesh)
    assert report.reordered_mirrored == 2 and report.reorderings["mirrored"] == 2
    np.testing.assert_array_equal(fixed.cells, box.cells)
    np.testing.assert_array_equal(fixed.cell_data["weights"][1], [4, 5, 6, 7, 0, 1, 2, 3])
    np.testing.assert_array_equal(fixed.cell_data["weights"][0], np.arange(8))
    np.testing.assert_array_equal(fixed.cell_data["c"], np.arange(4.0))
    assert hexmap.check_mesh(fixed, quality=False).ok
    kept, report = hexmap.fix_mesh(mesh, mirrored=False)
    assert report.n_mirrored == 2 and report.reordered_mirrored == 0
    np.testing.assert_array_equal(kept.cells, cells)


def test_fix_keeps_rational_bezier_cells(tmp_path, capsys):
    # hexmap fix of a `weights --bezier` file said "nothing to fix; OUT is a copy" and wrote
    # linear hexahedra (type 12) without the RationalWeights: the cells' weights were lost
    import pyvista as pv
    box = box_grid((2, 2, 1))
    cells = box.cells.copy()
    cells[1] = cells[1][[4, 5, 6, 7, 0, 1, 2, 3]]
    rw = np.tile(np.arange(1.0, 9.0), (4, 1))
    fixed, _ = hexmap.fix_mesh(hexmap.Mesh(box.points, cells, rational_weights=rw))
    assert fixed.cell_kind == "rational"
    np.testing.assert_array_equal(fixed.rational_weights[1], [5, 6, 7, 8, 1, 2, 3, 4])
    np.testing.assert_array_equal(fixed.rational_weights[0], np.arange(1.0, 9.0))
    mesh, _ = projective_grid((2, 2, 2), seed=0)
    src, bez, out = tmp_path / "m.vtu", tmp_path / "bez.vtu", tmp_path / "fixed.vtu"
    hexmap.write(src, mesh)
    assert main(["weights", str(src), "-o", str(tmp_path / "w.vtu"), "--bezier", str(bez),
                 "-q"]) == 0
    assert main(["fix", str(bez), "-o", str(out), "-q"]) == 0
    before, after = pv.read(bez), pv.read(out)
    assert set(after.celltypes) == {79}
    np.testing.assert_array_equal(after.point_data["RationalWeights"],
                                  before.point_data["RationalWeights"])
    # another format cannot hold them: refused naming what to do on the command line (the
    # message ended "pass rational='drop'", an argument of hexmap.write the CLI does not have)
    capsys.readouterr()
    assert main(["fix", str(bez), "-o", str(tmp_path / "fixed.vtk")]) == 2
    err = capsys.readouterr().err
    assert "fixed.vtk: the mesh's cells are rational Bézier hexahedra" in err
    assert "write a .vtu (from Python" in err


def test_fix_merges_duplicates_only_when_asked(tmp_path, capsys):
    box = box_grid((2, 1, 1))
    n = box.n_points
    pts = np.vstack([box.points, box.points[[1, 4]]])        # copies of two shared points
    cells = box.cells.copy()
    cells[1][cells[1] == 1] = n                              # cell 1 uses the copies:
    cells[1][cells[1] == 4] = n + 1                          # the two cells are not connected
    f = pts[:, 0] * 10
    hexmap.write(tmp_path / "d.vtu", hexmap.Mesh(pts, cells, point_data={"f": f}))
    main(["fix", str(tmp_path / "d.vtu"), "-o", str(tmp_path / "a.vtu"), "--json"])
    d = json.loads(capsys.readouterr().out)
    assert d["n_duplicates"] == 2 and d["merged_duplicates"] == 0 and d["n_duplicates_left"] == 2
    assert not d["changed"] and hexmap.read(tmp_path / "a.vtu").n_points == n + 2
    main(["fix", str(tmp_path / "d.vtu"), "-o", str(tmp_path / "b.vtu"), "--merge-duplicates"])
    assert "2 found, 2 merged" in capsys.readouterr().out
    merged = hexmap.read(tmp_path / "b.vtu")
    assert merged.n_points == n
    np.testing.assert_array_equal(merged.cells, box.cells)
    np.testing.assert_allclose(merged.point_data["f"], merged.points[:, 0] * 10)
    main(["check", str(tmp_path / "b.vtu"), "--json", "--no-quality"])
    c = json.loads(capsys.readouterr().out)
    assert c["n_duplicate_points"] == 0 and c["n_interior_faces"] == 1


def test_fix_keeps_other_cells_and_file_ids(tmp_path, capsys):
    points, blocks = mixed_blocks()
    points = np.vstack([points, [[9.0, 9.0, 9.0]]])          # one unreferenced point
    n = sum(len(c) for _, c in blocks)
    grid = to_pyvista(points, blocks, {"tag": np.arange(n)})
    grid.point_data["f"] = points[:, 2]
    grid.save(str(tmp_path / "m.vtu"))
    assert main(["fix", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "f.vtu"), "-q"]) == 0
    import pyvista as pv
    out = pv.read(str(tmp_path / "f.vtu"))
    np.testing.assert_array_equal(out.celltypes, grid.celltypes)
    np.testing.assert_array_equal(out.cell_data["tag"][out.celltypes == 12],
                                  np.flatnonzero(grid.celltypes == 12))
    assert out.n_points == grid.n_points - 1
    np.testing.assert_allclose(out.point_data["f"], out.points[:, 2])
    for i in range(n):                                       # same cells, corner for corner
        np.testing.assert_allclose(out.get_cell(i).points, grid.get_cell(i).points)


def test_fix_refuses_its_input_and_unknown_formats(tmp_path, capsys):
    hexmap.write(tmp_path / "m.vtu", box_grid((1, 1, 1)))
    assert main(["fix", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "m.vtu")]) == 2
    assert "input" in capsys.readouterr().err
    assert main(["fix", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "m.xyz")]) == 2
    assert "unknown output format" in capsys.readouterr().err


def test_merge_reports_point_data_that_differed(tmp_path, capsys):
    # before: the lowest id's values were kept without a word when the copies disagreed
    box = box_grid((2, 1, 1))
    n = box.n_points
    pts = np.vstack([box.points, box.points[[1, 4]]])
    cells = box.cells.copy()
    cells[1][cells[1] == 1] = n
    cells[1][cells[1] == 4] = n + 1
    same = pts[:, 0] * 10                                   # equal on the copies
    temp = same.copy()
    temp[n] += 1.0                                          # one copy disagrees
    vec = np.stack([same, same, same], axis=1)
    vec[n + 1, 2] = np.nan                                  # NaN against a number differs
    nan = np.full(len(pts), np.nan)                         # NaN against NaN does not
    hexmap.write(tmp_path / "d.vtu", hexmap.Mesh(pts, cells, point_data={
        "same": same, "temp": temp, "vec": vec, "nan": nan}))
    assert main(["fix", str(tmp_path / "d.vtu"), "-o", str(tmp_path / "b.vtu"),
                 "--merge-duplicates", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["conflicting_point_data"] == {"temp": 1, "vec": 1}
    main(["fix", str(tmp_path / "d.vtu"), "-o", str(tmp_path / "c.vtu"), "--merge-duplicates"])
    out = capsys.readouterr().out
    assert ("warning: merged points had other point data than the point kept: temp (1 points), "
            "vec (1 points); the lowest id's values were kept") in out
    fixed, report = hexmap.fix_mesh(hexmap.read(tmp_path / "d.vtu"))    # nothing merged
    assert report.conflicting_point_data == {}


def test_fix_says_which_arrays_the_output_format_drops(tmp_path, capsys):
    # fix -o m.inp / m.e: meshio's Abaqus writer drops all data, Exodus the cell data, and
    # the summary said "kept, with their cell data ... nothing to fix; OUT is a copy"
    grid = box_grid((2, 1, 1))
    mesh = grid.copy(point_data={"temp": grid.points[:, 0]},
                     cell_data={"mat": np.arange(2, dtype=np.int32)})
    hexmap.write(tmp_path / "m.vtu", mesh)
    assert main(["fix", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "f.inp")]) == 0
    out = capsys.readouterr().out
    assert "keeps no point data; not written: temp" in out
    assert "keeps no cell data; not written: mat" in out
    assert "OUT is a copy without those arrays" in out
    assert main(["fix", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "f.e"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["dropped"] == {"point_data": [],
                                                             "cell_data": ["mat"]}
    assert main(["fix", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "f.msh")]) == 0
    out = capsys.readouterr().out
    assert "warning" not in out and "OUT is a copy\n" in out


def test_fix_and_weights_say_when_the_output_renumbers_cells(tmp_path, capsys):
    # MED stores cells grouped by type: a mesh whose boundary quads come between its
    # hexahedra got other cell ids in OUT than in the input, without a word
    grid = box_grid((2, 1, 1))
    quad = grid.cells[0][[0, 1, 5, 4]]
    m = meshio.Mesh(grid.points, [("hexahedron", grid.cells[:1]), ("quad", quad[None]),
                                  ("hexahedron", grid.cells[1:])])
    meshio.write(tmp_path / "m.vtu", m)
    assert main(["fix", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "f.med")]) == 0
    assert "stores cells grouped by type (med)" in capsys.readouterr().out
    assert main(["weights", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "w.med")]) == 0
    assert "stores cells grouped by type (med)" in capsys.readouterr().err
    assert main(["fix", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "f.msh")]) == 0
    assert "grouped by type" not in capsys.readouterr().out


def test_cli_fix_help_says_named_flags_run_alone(capsys):
    # README / data/README read as if --merge-duplicates adds a repair; it runs alone (the
    # mirrored cell of inverted.vtu stays), and --help did not say so
    from hexmap.cli.main import main
    assert main(["fix", "--help"]) == 0
    assert "naming any runs only those named" in " ".join(capsys.readouterr().out.split())


def test_fix_refuses_a_vts_of_an_unstructured_mesh_before_repairing(tmp_path, monkeypatch,
                                                                     capsys):
    # the .vts writer refused it only after the repairs, naming neither -o nor the input
    from hexmap.mesh import repair

    def no_repair(*args, **kwargs):
        raise AssertionError("repaired before refusing the output")
    monkeypatch.setattr(repair, "fix_mesh", no_repair)
    src = Path(__file__).parents[1] / "data" / "inverted.vtu"
    out = tmp_path / "f.vts"
    assert main(["fix", str(src), "-o", str(out), "--mirrored"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"-o {out}: a .vts file holds a structured grid" in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_fix_and_weights_say_the_output_lacks_the_inputs_named_sets(tmp_path, capsys):
    # An Abaqus file's ELSET / NSET (materials, boundary conditions: meshio's cell_sets and
    # point_sets) were dropped by the meshio reader without a word, so `hexmap fix m.inp -o
    # out.inp` lost the material assignment silently
    from hexmap.cli.main import main
    from hexmap.mesh.grid import grid_cells, grid_points
    m = meshio.Mesh(grid_points((2, 2, 1)), [("hexahedron", grid_cells((2, 2, 1)))],
                    cell_sets={"STEEL": [np.array([0, 1])], "ALU": [np.array([2, 3])]},
                    point_sets={"FIXED": np.array([0, 1, 2])})
    src = tmp_path / "sets.inp"
    meshio.write(str(src), m)
    mesh = hexmap.read(src)
    assert mesh.dropped_sets == {"cell_sets": ["ALU", "STEEL"], "point_sets": ["FIXED"]}
    assert mesh.copy().dropped_sets == mesh.dropped_sets
    want = "lacks the input's named sets (cell sets ALU, STEEL; point sets FIXED)"
    assert main(["fix", str(src), "-o", str(tmp_path / "f.vtu"), "--json"]) == 0
    assert want in json.loads(capsys.readouterr().out)["sets_note"]
    assert main(["weights", str(src), "-o", str(tmp_path / "w.vtu")]) == 0
    assert want in capsys.readouterr().err
    # meshio's own Gmsh bookkeeping is no set of the user's; a file without sets: no note
    from hexmap.io._meshio import dropped_sets
    assert dropped_sets(meshio.Mesh(m.points, m.cells, cell_sets={
        "gmsh:bounding_entities": [np.zeros(4, int)]})) == {}
    assert hexmap.read(Path(__file__).parents[1] / "data" / "warped.vtu").dropped_sets == {}

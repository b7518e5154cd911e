"""In-process tests of ``hexmap deform``, ``parametric``, ``physical``, ``pull`` and ``push``."""

import json

import numpy as np
import pytest
import pyvista as pv

import hexmap
from hexmap.cli.main import main
from hexmap.io import read_points
from hexmap.meshing.samples import apply_homography, projective_grid

#: Round trips through files: binary formats are exact, CSV keeps 17 digits.
ROUND_TRIP = 1e-12


@pytest.fixture(scope="module")
def lattice_files(tmp_path_factory):
    """A sphere and two lattices around it (the second with two plane edits), made once."""
    tmp = tmp_path_factory.mktemp("ffd")
    sphere = pv.Sphere(radius=0.4, theta_resolution=24, phi_resolution=24)
    sphere.point_data["h"] = np.asarray(sphere.points[:, 2])
    sphere.save(tmp / "obj.vtp")
    edits = {"edits": [{"family": "k", "index": 3, "offset": 0.1, "tilt": [0.1, 0, 0]},
                       {"family": "i", "index": 1, "offset": -0.05}]}
    (tmp / "e.json").write_text(json.dumps(edits))
    assert main(["lattice", "--around", str(tmp / "obj.vtp"), "--shape", "4", "4", "4",
                 "-o", str(tmp / "src.vtu"), "-q"]) == 0
    assert main(["lattice", "--around", str(tmp / "obj.vtp"), "--shape", "4", "4", "4",
                 "--edits", str(tmp / "e.json"), "-o", str(tmp / "dst.vtu"), "-q"]) == 0
    return tmp, sphere


@pytest.fixture()
def ffd(lattice_files, tmp_path):
    """The lattice files copied into the test's own folder."""
    import shutil
    src, sphere = lattice_files
    for name in ("obj.vtp", "src.vtu", "dst.vtu"):
        shutil.copy(src / name, tmp_path / name)
    return tmp_path, sphere


def run(tmp, *args):
    return main(["deform", *args, "--lattice", str(tmp / "src.vtu"), "--to",
                 str(tmp / "dst.vtu"), "-q"])


def test_deform_surface_and_back(ffd):
    tmp, sphere = ffd
    assert run(tmp, str(tmp / "obj.vtp"), "-o", str(tmp / "def.vtp")) == 0
    out = pv.read(tmp / "def.vtp")
    assert np.abs(out.points - sphere.points).max() > 0.02
    np.testing.assert_array_equal(out.point_data["h"], sphere.point_data["h"])
    assert out.n_cells == sphere.n_cells
    # normals are transformed, not copied: they agree with the deformed surface's own
    fresh = out.compute_normals(point_normals=True, cell_normals=False, auto_orient_normals=False)
    cos = (out.point_data["Normals"] * fresh.point_data["Normals"]).sum(axis=1)
    assert cos.min() > 0.98
    assert (sphere.point_data["Normals"] * fresh.point_data["Normals"]).sum(axis=1).min() < 0.98
    assert run(tmp, str(tmp / "def.vtp"), "-o", str(tmp / "back.vtp"), "--inverse") == 0
    back = pv.read(tmp / "back.vtp")
    np.testing.assert_allclose(back.points, sphere.points, atol=ROUND_TRIP)


def test_cell_normals_are_transformed(ffd):
    # A surface's cell normals (compute_normals(cell_normals=True), the active cell normals
    # of many STL-derived .vtp files) were copied unchanged: up to 28 degrees off the
    # deformed faces. They are J^-T n at each face's centre, and the inverse undoes it.
    tmp, sphere = ffd
    surf = sphere.compute_normals(cell_normals=True, point_normals=False)
    surf.save(tmp / "cn.vtp")
    assert run(tmp, str(tmp / "cn.vtp"), "-o", str(tmp / "cn_def.vtp")) == 0
    out = pv.read(tmp / "cn_def.vtp")
    assert out.cell_data.active_normals_name == "Normals"
    faces, p = out.regular_faces, np.asarray(out.points, dtype=np.float64)
    true = np.cross(p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]])
    true /= np.linalg.norm(true, axis=1, keepdims=True)
    assert (true * surf.cell_data["Normals"]).sum(axis=1).min() < 0.95    # they do change
    assert (true * out.cell_data["Normals"]).sum(axis=1).min() > 1 - 1e-6
    # the same surface as a .vtu of triangles, with a line and a vertex cell before them
    grid = pv.UnstructuredGrid({pv.CellType.VERTEX: np.array([[0]]),
                                pv.CellType.LINE: np.array([[0, 1]]),
                                pv.CellType.TRIANGLE: faces}, np.asarray(sphere.points))
    grid.cell_data["Normals"] = np.r_[[[0, 0, 1], [1, 0, 0]], surf.cell_data["Normals"]]
    grid.save(tmp / "cn.vtu")
    assert run(tmp, str(tmp / "cn.vtu"), "-o", str(tmp / "cn_def.vtu")) == 0
    got = pv.read(tmp / "cn_def.vtu").cell_data["Normals"]
    assert (true * got[2:]).sum(axis=1).min() > 1 - 1e-6
    assert np.allclose(np.linalg.norm(got[:2], axis=1), 1)
    assert run(tmp, str(tmp / "cn_def.vtp"), "-o", str(tmp / "cn_back.vtp"), "--inverse") == 0
    back = pv.read(tmp / "cn_back.vtp")
    np.testing.assert_allclose(back.cell_data["Normals"], surf.cell_data["Normals"], atol=1e-6)


@pytest.mark.parametrize("ext", [".npy", ".csv"])
def test_surface_written_as_points_keeps_transformed_normals(ffd, ext):
    # A surface written as points (.npy/.csv columns) got its input's normals, copied
    # unchanged, while --json listed them in normals_transformed.
    tmp, sphere = ffd
    assert run(tmp, str(tmp / "obj.vtp"), "-o", str(tmp / "def.vtp")) == 0
    assert run(tmp, str(tmp / "obj.vtp"), "-o", str(tmp / f"pts{ext}")) == 0
    want = pv.read(tmp / "def.vtp").point_data["Normals"]
    if ext == ".npy":
        table = np.load(tmp / "pts.npy")
    else:
        table = np.genfromtxt(tmp / "pts.csv", delimiter=",", names=True)
    got = np.c_[table["Normals_0"], table["Normals_1"], table["Normals_2"]]
    np.testing.assert_allclose(got, want, atol=1e-7)
    assert np.abs(got - sphere.point_data["Normals"]).max() > 0.05
    # and a point cloud's normals columns are transformed: the inverse gives them back
    # (they were copied, so the round trip kept the deformed normals)
    assert run(tmp, str(tmp / f"pts{ext}"), "-o", str(tmp / f"back{ext}"), "--inverse") == 0
    if ext == ".npy":
        table = np.load(tmp / "back.npy")
    else:
        table = np.genfromtxt(tmp / "back.csv", delimiter=",", names=True)
    back = np.c_[table["Normals_0"], table["Normals_1"], table["Normals_2"]]
    np.testing.assert_allclose(back, sphere.point_data["Normals"], atol=1e-6)
    np.testing.assert_array_equal(table["h"], sphere.point_data["h"])


def test_structured_npy_keeps_its_multi_component_fields(ffd):
    # A structured .npy's (3,) field (normals, a velocity) was dropped without a word: only
    # scalar fields came along. It is kept (as NAME_0..2 columns), normals transformed.
    tmp, sphere = ffd
    pts = np.asarray(sphere.points, dtype=np.float64)
    rec = np.zeros(len(pts), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("id", "i4"),
                                    ("v", "f4", (3,)), ("Normals", "f4", (3,))])
    rec["x"], rec["y"], rec["z"] = pts.T
    rec["id"], rec["v"] = np.arange(len(pts)), pts * 2
    rec["Normals"] = sphere.point_data["Normals"]
    np.save(tmp / "rec.npy", rec)
    assert run(tmp, str(tmp / "rec.npy"), "-o", str(tmp / "rec_d.npy"), "--chunk-size",
               "100") == 0
    assert run(tmp, str(tmp / "obj.vtp"), "-o", str(tmp / "def.vtp")) == 0
    out = np.load(tmp / "rec_d.npy")
    np.testing.assert_array_equal(out["id"], rec["id"])
    np.testing.assert_array_equal(np.c_[out["v_0"], out["v_1"], out["v_2"]], rec["v"])
    assert out["v_0"].dtype == np.float32
    np.testing.assert_allclose(np.c_[out["Normals_0"], out["Normals_1"], out["Normals_2"]],
                               pv.read(tmp / "def.vtp").point_data["Normals"], atol=1e-7)


@pytest.mark.parametrize("ext", [".npy", ".csv"])
def test_deform_points_streamed(ffd, ext):
    tmp, sphere = ffd
    pts = np.asarray(sphere.points, dtype=np.float64)
    src = tmp / f"p{ext}"
    if ext == ".npy":
        np.save(src, pts)
    else:
        np.savetxt(src, pts, delimiter=",", header="x,y,z", comments="")
    assert run(tmp, str(src), "-o", str(tmp / f"d{ext}"), "--chunk-size", "100") == 0
    assert run(tmp, str(tmp / f"d{ext}"), "-o", str(tmp / f"b{ext}"), "--inverse") == 0
    np.testing.assert_allclose(read_points(tmp / f"b{ext}"), pts, atol=ROUND_TRIP)
    whole = pv.read(tmp / "obj.vtp")
    assert run(tmp, str(tmp / "obj.vtp"), "-o", str(tmp / "d.vtp")) == 0
    np.testing.assert_allclose(read_points(tmp / f"d{ext}"), pv.read(tmp / "d.vtp").points,
                               atol=ROUND_TRIP)
    assert whole.n_points == len(pts)


def test_deform_points_with_plot(ffd, capsys, monkeypatch):
    # --plot of a .csv/.npy object read OUT back before the command had put it in place
    # (every output appears at the end): "d.npy: points file not found", exit 2, no output.
    # (The picture itself: test_deform_volume_mesh_strict_and_plot; here what it is given.)
    import hexmap.cli.deform as cli_deform
    tmp, sphere = ffd
    pts = np.asarray(sphere.points, dtype=np.float64)
    np.save(tmp / "p.npy", pts)
    drawn = {}
    monkeypatch.setattr(cli_deform, "plot", lambda path, before, after, *a, **k: drawn.update(
        before=np.asarray(before.points), after=np.asarray(after.points)))
    assert run(tmp, str(tmp / "p.npy"), "-o", str(tmp / "d.npy"), "--plot",
               str(tmp / "d.png")) == 0, capsys.readouterr().err
    np.testing.assert_array_equal(drawn["before"], pts)
    np.testing.assert_array_equal(drawn["after"], read_points(tmp / "d.npy"))
    assert np.abs(drawn["after"] - pts).max() > 0.01


def test_deform_outside_policy_and_json(ffd, capsys):
    tmp, sphere = ffd
    pts = np.r_[np.asarray(sphere.points), [[5.0, 5.0, 5.0]]]
    np.save(tmp / "p.npy", pts)
    capsys.readouterr()
    assert main(["deform", str(tmp / "p.npy"), "--lattice", str(tmp / "src.vtu"), "--to",
                 str(tmp / "dst.vtu"), "-o", str(tmp / "d.npy"), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["outside"] == 1 and report["points"] == len(pts)
    np.testing.assert_array_equal(read_points(tmp / "d.npy")[-1], [5.0, 5.0, 5.0])
    assert run(tmp, str(tmp / "p.npy"), "-o", str(tmp / "e.npy"), "--outside", "error",
               "--chunk-size", "100") == 2              # row counted over all chunks
    assert "point %d" % (len(pts) - 1) in capsys.readouterr().err
    assert not (tmp / "e.npy").exists()
    # a mesh object: the message named the library's outside='keep', not the flag
    pv.PolyData(pts).save(tmp / "p.vtp")
    assert run(tmp, str(tmp / "p.vtp"), "-o", str(tmp / "e.vtp"), "--outside", "error") == 2
    err = capsys.readouterr().err
    assert f"p.vtp: point {len(pts) - 1} [5.0, 5.0, 5.0] is outside the lattice" in err
    assert "--outside keep" in err and "outside='keep'" not in err
    assert not (tmp / "e.vtp").exists()


def test_deform_volume_mesh_strict_and_plot(ffd, capsys):
    tmp, _ = ffd
    vol = pv.ImageData(dimensions=(6, 6, 6), spacing=(0.12,) * 3, origin=(-0.3,) * 3)
    vol = vol.cast_to_unstructured_grid()
    vol.cell_data["id"] = np.arange(vol.n_cells)
    vol.save(tmp / "vol.vtu")
    assert run(tmp, str(tmp / "vol.vtu"), "-o", str(tmp / "vdef.vtu"), "--strict", "--plot",
               str(tmp / "ba.png")) == 0
    out = pv.read(tmp / "vdef.vtu")
    np.testing.assert_array_equal(out.cell_data["id"], np.arange(vol.n_cells))
    assert (tmp / "ba.png").stat().st_size > 10_000
    # A sliver tetrahedron whose apex sits 1e-3 off its base's centroid, on the side to
    # which the deformed base plane bends (the map is not affine): it turns inside out.
    base = np.array([[-0.4, -0.4, 0.0], [0.4, -0.4, 0.2], [0.0, 0.4, 0.2]])
    normal = np.cross(base[1] - base[0], base[2] - base[0])
    apex = base.mean(axis=0) - 1e-3 * normal / np.linalg.norm(normal)
    tet = pv.UnstructuredGrid({pv.CellType.TETRA: np.array([[0, 1, 2, 3]])},
                              np.r_[base, [apex]])
    tet.save(tmp / "tet.vtu")
    capsys.readouterr()
    assert main(["deform", str(tmp / "tet.vtu"), "--lattice", str(tmp / "src.vtu"), "--to",
                 str(tmp / "dst.vtu"), "-o", str(tmp / "tdef.vtu"), "--strict"]) == 1
    assert "1 tetra cell(s) inverted" in capsys.readouterr().err
    assert not (tmp / "tdef.vtu").exists()
    assert run(tmp, str(tmp / "tet.vtu"), "-o", str(tmp / "tdef.vtu")) == 1
    assert (tmp / "tdef.vtu").exists()
    # the same apex on the other side of the base stays valid
    tet.points[3] = base.mean(axis=0) + 1e-3 * normal / np.linalg.norm(normal)
    tet.save(tmp / "tet2.vtu")
    assert run(tmp, str(tmp / "tet2.vtu"), "-o", str(tmp / "t2def.vtu"), "--strict") == 0


def test_deform_json_of_a_strict_refusal_has_the_keys_of_every_run(ffd, capsys):
    # the JSON of a run --strict refused lacked n_inverted_cells and seconds
    tmp, _ = ffd
    base = np.array([[-0.4, -0.4, 0.0], [0.4, -0.4, 0.2], [0.0, 0.4, 0.2]])
    normal = np.cross(base[1] - base[0], base[2] - base[0])
    apex = base.mean(axis=0) - 1e-3 * normal / np.linalg.norm(normal)   # turns inside out
    pv.UnstructuredGrid({pv.CellType.TETRA: np.array([[0, 1, 2, 3]])},
                        np.r_[base, [apex]]).save(tmp / "tet.vtu")
    reports = []
    for strict in ([], ["--strict"]):
        assert run(tmp, str(tmp / "tet.vtu"), "-o", str(tmp / "t.vtu"), "--json", *strict) == 1
        reports.append(json.loads(capsys.readouterr().out))
    written, refused = reports
    assert set(refused) == set(written) and written["written"] and not refused["written"]
    assert refused["n_inverted_cells"] == written["n_inverted_cells"] == {"tetra": 1}
    assert set(refused["seconds"]) == set(written["seconds"])


def test_deform_keeps_the_old_geometrys_cell_arrays_as_before(ffd, capsys):
    # docs/deform.md: a volume mesh's cell arrays of its old geometry (hexmap check -o's
    # max_warp, config1, ...) are kept as before_<name>; the CLI copied them unchanged, to
    # be read as the deformed cells'
    tmp, _ = ffd
    box = hexmap.meshing.samples.box_grid((2, 2, 2), bounds=((-0.3, 0.3),) * 3)
    hexmap.write(tmp / "box.vtu", box.copy(cell_data={
        "max_warp": np.zeros(8), "config1": np.ones(8, dtype=np.uint8), "id": np.arange(8)}))
    assert run(tmp, str(tmp / "box.vtu"), "-o", str(tmp / "d.vtu"), "--json") == 0
    report = json.loads(capsys.readouterr().out)
    assert report["renamed_stale"] == {"config1": "before_config1",
                                       "max_warp": "before_max_warp"}
    cd = pv.read(tmp / "d.vtu").cell_data
    assert sorted(cd.keys()) == ["before_config1", "before_max_warp", "id"]
    assert run(tmp, str(tmp / "obj.vtp"), "-o", str(tmp / "s.vtp"), "--json") == 0
    assert json.loads(capsys.readouterr().out)["renamed_stale"] == {}     # a surface: none


def _frustum():
    """One thin Configuration 1 hexahedron (a frustum 1e-3 high over a base in the plane of
    the sliver tetrahedron above) that the fixture's deformation turns inside out."""
    base = np.array([[-0.4, -0.4, 0.0], [0.4, -0.4, 0.2], [0.0, 0.4, 0.2]])
    normal = np.cross(base[1] - base[0], base[2] - base[0])
    normal /= np.linalg.norm(normal)
    e1 = (base[1] - base[0]) / np.linalg.norm(base[1] - base[0])
    e2 = np.cross(normal, e1)
    centre = base.mean(axis=0)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) * 0.5 - 0.25
    quad = centre + uv[:, :1] * e1 + uv[:, 1:] * e2
    top = centre + 1e-3 * normal + 0.1 * (quad - centre)
    return hexmap.Mesh(np.r_[quad, top], np.arange(8)[None],
                       cell_data={"config1": np.ones(1, dtype=np.uint8), "id": np.zeros(1)})


def test_deform_checks_a_bezier_file_as_its_linear_twin(ffd, capsys):
    # A rational Bezier .vtu (VTK type 79, as hexmap weights --bezier writes it) is a volume
    # mesh of hexahedra: its cells were not checked for inversion (--strict wrote them) and
    # its old geometry's cell arrays (config1, weights, ...) were copied unchanged
    tmp, _ = ffd
    mesh = _frustum()
    assert hexmap.classify_cells(mesh.corners).config1.all()
    hexmap.write(tmp / "lin.vtu", mesh)
    hexmap.write_bezier(tmp / "bez.vtu", mesh, hexmap.hexahedral_weights(mesh.corners).weights)
    reports = {}
    for name in ("lin", "bez"):
        assert run(tmp, str(tmp / f"{name}.vtu"), "-o", str(tmp / f"{name}_d.vtu"),
                   "--json") == 1
        reports[name] = json.loads(capsys.readouterr().out)
        assert run(tmp, str(tmp / f"{name}.vtu"), "-o", str(tmp / f"{name}_s.vtu"),
                   "--strict") == 1
        assert not (tmp / f"{name}_s.vtu").exists()
    assert reports["bez"]["n_inverted_cells"] == reports["lin"]["n_inverted_cells"] == \
        {"hexahedron": 1}
    assert reports["bez"]["renamed_stale"]["config1"] == "before_config1"
    cd = pv.read(tmp / "bez_d.vtu").cell_data
    assert "before_config1" in cd and "config1" not in cd
    np.testing.assert_array_equal(cd["id"], [0])


def test_deform_makes_a_bezier_file_linear_as_the_library_does(ffd, capsys):
    # The RationalWeights of a hexmap weights --bezier file are the old cells' birational
    # weights: the CLI kept them active on the moved control points (ParaView drew, and
    # hexmap.read / transfer used, the old weights on the new cells), where hexmap.deform
    # of the same Mesh makes the cells linear and keeps the weights as before_...
    tmp, _ = ffd
    mesh = hexmap.meshing.samples.box_grid((2, 2, 2), bounds=((-0.3, 0.3),) * 3)
    w = hexmap.hexahedral_weights(mesh.corners, free=[1, 2, 1, 1]).weights
    hexmap.write_bezier(tmp / "bez.vtu", mesh, w)
    assert run(tmp, str(tmp / "bez.vtu"), "-o", str(tmp / "d.vtu"), "--json") == 0
    report = json.loads(capsys.readouterr().out)
    assert report["renamed_stale"]["RationalWeights"] == "before_RationalWeights"
    out = pv.read(tmp / "d.vtu")
    assert set(np.asarray(out.celltypes)) == {12}
    assert out.GetPointData().GetRationalWeights() is None
    assert "HigherOrderDegrees" not in out.cell_data
    bez = pv.read(tmp / "bez.vtu")
    np.testing.assert_array_equal(out.point_data["before_RationalWeights"],
                                  bez.point_data["RationalWeights"])
    moved = hexmap.read(tmp / "d.vtu")
    assert moved.cell_kind == "linear"
    lib = hexmap.deform(hexmap.read(tmp / "bez.vtu"), hexmap.read(tmp / "src.vtu"),
                        hexmap.read(tmp / "dst.vtu"))
    assert lib.cell_kind == "linear"
    np.testing.assert_allclose(moved.corners, lib.corners, rtol=0, atol=1e-15)


def test_deform_of_bezier_cells_of_several_degrees(ffd, capsys):
    # Type 79 cells of degrees 1 and 2 in one .vtu: pyvista's cells_dict rows of type 79 are
    # ragged there, and the inversion check that now reads the degree-1 ones ended in
    # "unexpected ValueError: setting an array element with a sequence"; the 8-point cells
    # are checked (taken from VTK's arrays), the others left unchecked, as for one degree
    from hexmap.io.objects import volume_blocks
    tmp, _ = ffd
    box = hexmap.meshing.samples.box_grid((1, 1, 1), bounds=((-0.3, 0.3),) * 3)
    quad = np.array([[i, j, k] for k in (0, 0.5, 1) for j in (0, 0.5, 1) for i in (0, 0.5, 1)])
    pts = np.r_[box.points, quad * 0.2 - 0.1, box.points[box.cells[0]] * 0.5]
    cells = np.r_[8, box.cells[0], 27, np.arange(8, 35), 8, np.arange(35, 43)]
    grid = pv.UnstructuredGrid(cells, np.full(3, 79, np.uint8), pts)
    grid.point_data["RationalWeights"] = np.ones(len(pts))
    grid.GetPointData().SetActiveRationalWeights("RationalWeights")
    grid.cell_data["HigherOrderDegrees"] = np.array([[1, 1, 1], [2, 2, 2], [1, 1, 1]], float)
    (name, conn, ids), = volume_blocks(grid)
    assert name == "hexahedron" and ids.tolist() == [0, 2]
    np.testing.assert_array_equal(conn, [box.cells[0], np.arange(35, 43)])
    grid.save(tmp / "mixed.vtu")
    assert run(tmp, str(tmp / "mixed.vtu"), "-o", str(tmp / "d.vtu"), "-q") in (0, 1)
    assert "unexpected" not in capsys.readouterr().err
    assert pv.read(tmp / "d.vtu").n_cells == 3


def test_deform_volume_mesh_to_gmsh_msh_is_gmsh(ffd, capsys):
    # -o OUT.msh went through meshio's first writer for .msh, ANSYS Fluent (and failed on
    # line cells): a .msh is Gmsh, as hexmap.write and every other verb write it
    tmp, _ = ffd
    box = hexmap.meshing.samples.box_grid((3, 3, 3), bounds=((-0.3, 0.3),) * 3)
    quads = box.faces.faces[box.faces.boundary]
    grid = hexmap.io.to_pyvista(box)
    ug = pv.UnstructuredGrid({pv.CellType.QUAD: quads, pv.CellType.HEXAHEDRON: box.cells,
                              pv.CellType.LINE: np.array([[0, 1]])}, grid.points)
    ug.point_data["h"] = np.asarray(ug.points[:, 2])
    ug.save(tmp / "obj.vtu")
    assert run(tmp, str(tmp / "obj.vtu"), "-o", str(tmp / "def.msh")) == 0, capsys.readouterr()
    assert capsys.readouterr().err == ""
    assert (tmp / "def.msh").read_bytes().startswith(b"$MeshFormat")
    back = hexmap.read(tmp / "def.msh")
    want = hexmap.read(tmp / "obj.vtu")
    assert back.n_cells == box.n_cells and back.other_cell_counts == {"quad": len(quads),
                                                                      "line": 1}
    np.testing.assert_array_equal(back.file_ids, want.file_ids)
    np.testing.assert_array_equal(back.point_data["h"], want.point_data["h"])
    assert np.abs(back.points - want.points).max() > 0.01      # it was deformed


def test_deform_refuses_bad_input(ffd, capsys):
    tmp, _ = ffd
    obj = str(tmp / "obj.vtp")
    assert run(tmp, obj, "-o", obj) == 2
    assert "input file" in capsys.readouterr().err
    assert run(tmp, str(tmp / "missing.vtp"), "-o", str(tmp / "x.vtp")) == 2
    assert "not found" in capsys.readouterr().err
    assert run(tmp, obj, "-o", str(tmp / "x.vtp"), "--plot", str(tmp / "x.jpg")) == 2
    assert ".png" in capsys.readouterr().err
    assert run(tmp, obj, "-o", str(tmp / "x.vti")) == 2
    assert "no longer regular" in capsys.readouterr().err
    assert run(tmp, obj, "-o", str(tmp / "x.xyz")) == 2
    assert f"-o {tmp / 'x.xyz'}: unknown output format '.xyz'" in capsys.readouterr().err
    assert not (tmp / "x.xyz").exists()
    np.save(tmp / "p.npy", np.zeros((3, 3)))
    assert run(tmp, str(tmp / "p.npy"), "-o", str(tmp / "x.vtu")) == 2
    assert "written as points" in capsys.readouterr().err
    other = hexmap.meshing.samples.box_grid((2, 2, 2))
    hexmap.write(tmp / "other.vtu", other)
    assert main(["deform", obj, "--lattice", str(tmp / "src.vtu"), "--to",
                 str(tmp / "other.vtu"), "-o", str(tmp / "x.vtp"), "-q"]) == 2
    assert "differ in topology" in capsys.readouterr().err
    moved = hexmap.read(tmp / "dst.vtu")
    pts = moved.points.copy()
    pts[62] += 0.05                                  # one interior point moved alone
    hexmap.write(tmp / "warped.vtu", moved.copy(points=pts))
    assert main(["deform", obj, "--lattice", str(tmp / "src.vtu"), "--to",
                 str(tmp / "warped.vtu"), "-o", str(tmp / "x.vtp"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "outside Configuration 1" in err and "--refit" in err


@pytest.mark.parametrize("obj, out, pattern", [
    ("obj.vtp", "x.xyz", "-o {out}: unknown output format '.xyz'; write the object as .vtu"),
    ("src.vtu", "x.stl", "-o {out}: .stl holds surfaces; the object is a UnstructuredGrid"),
    ("src.vtu", "x.vts", "-o {out}: a .vts file holds structured grids only"),
    ("obj.vtp", "x.png", "-o and --plot name the same file"),
])
def test_deform_refuses_an_output_it_cannot_write_before_deforming(ffd, capsys, monkeypatch,
                                                                   obj, out, pattern):
    # these were refused only at the write, after the lattices were read and every point
    # deformed, and an unknown extension's message named the temporary file (.x.xyz.*.tmp)
    def no_deformation(*args, **kwargs):
        raise AssertionError("deformed before refusing the output")
    monkeypatch.setattr(hexmap, "Deformation", no_deformation)
    tmp, _ = ffd
    out = tmp / out
    assert run(tmp, str(tmp / obj), "-o", str(out), "--plot", str(tmp / "x.png")) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and pattern.format(out=out) in err, err
    assert ".tmp" not in err
    assert sorted(p.name for p in tmp.iterdir()) == ["dst.vtu", "obj.vtp", "src.vtu"]


@pytest.fixture()
def grid_files(tmp_path):
    mesh, h = projective_grid((3, 3, 2), seed=2)
    hexmap.write(tmp_path / "m.vtu", mesh)
    x = apply_homography(h, np.random.default_rng(0).uniform(0.01, 0.99, (300, 3)))
    np.save(tmp_path / "x.npy", x)
    return tmp_path, mesh, h, x


@pytest.mark.parametrize("ext", [".npy", ".csv", ".vtp"])
def test_parametric_physical_round_trip(grid_files, ext):
    tmp, mesh, h, x = grid_files
    assert main(["parametric", str(tmp / "m.vtu"), str(tmp / "x.npy"), "-o",
                 str(tmp / f"par{ext}"), "-q"]) == 0
    assert main(["physical", str(tmp / "m.vtu"), str(tmp / f"par{ext}"), "-o",
                 str(tmp / f"phys{ext}"), "--chunk-size", "7", "-q"]) == 0
    np.testing.assert_allclose(read_points(tmp / f"phys{ext}"), x, atol=ROUND_TRIP)


def test_parametric_index_columns_and_outside(grid_files, capsys):
    tmp, mesh, h, x = grid_files
    index = np.random.default_rng(1).uniform(0, 1, (50, 3)) * [3, 3, 2]
    np.save(tmp / "idx.npy", index)
    assert main(["physical", str(tmp / "m.vtu"), str(tmp / "idx.npy"), "-o",
                 str(tmp / "p.npy"), "-q"]) == 0
    assert main(["parametric", str(tmp / "m.vtu"), str(tmp / "p.npy"), "-o",
                 str(tmp / "back.npy"), "-q"]) == 0
    back = np.load(tmp / "back.npy")
    np.testing.assert_allclose(np.c_[back["I_s"], back["J_t"], back["K_u"]], index,
                               atol=ROUND_TRIP)
    np.save(tmp / "far.npy", np.r_[x[:3], [[99.0, 99.0, 99.0]]])
    assert main(["parametric", str(tmp / "m.vtu"), str(tmp / "far.npy"), "-o",
                 str(tmp / "f.csv"), "-q"]) == 1
    capsys.readouterr()
    assert main(["parametric", str(tmp / "m.vtu"), str(tmp / "far.npy"), "-o",
                 str(tmp / "h.csv"), "--outside", "error"]) == 2
    err = capsys.readouterr().err
    assert "point 3" in err
    # the hint named locate's '--outside nearest', which parametric refuses as an invalid
    # choice; it names the values this verb has
    assert "use --outside none to accept" in err and "nearest" not in err
    assert main(["physical", str(tmp / "m.vtu"), str(tmp / "f.csv"), "-o",
                 str(tmp / "q.csv"), "-q"]) == 1           # the outside row is NaN


@pytest.mark.parametrize("header", ["s,t,u", "x,y,z", "id,s,t,u"])
def test_physical_names_the_missing_columns_of_a_csv_header(grid_files, capsys, header):
    # a header without cell_id or I_s was read as a data row: "a row after line 0 is not
    # numbers (could not convert string 's' ...)" instead of naming the columns it needs
    tmp, *_ = grid_files
    (tmp / "p.csv").write_text(f"{header}\n" + ("0," if header.count(",") == 3 else "")
                               + "0.5,0.5,0.5\n")
    assert main(["physical", str(tmp / "m.vtu"), str(tmp / "p.csv"), "-o",
                 str(tmp / "q.csv"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "expected cell_id, s, t, u or I_s, J_t, K_u" in err and err.count("\n") == 1
    assert not (tmp / "q.csv").exists()


def test_pull_and_push_through_files(grid_files):
    tmp, mesh, h, x = grid_files
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    img = pv.ImageData(dimensions=(12, 12, 12), spacing=(hi - lo) / 11, origin=lo)
    img.point_data["ct"] = np.asarray(img.points) @ np.array([1.0, 2.0, 3.0])
    img.save(tmp / "ct.vti")
    assert main(["pull", str(tmp / "m.vtu"), str(tmp / "ct.vti"), "-o",
                 str(tmp / "straight.vti"), "--samples-per-cell", "3", "-q"]) == 0
    straight = pv.read(tmp / "straight.vti")
    assert tuple(straight.dimensions) == (10, 10, 7)
    np.testing.assert_allclose(straight.spacing, 1 / 3)
    space = hexmap.ParametricSpace(mesh)
    np.testing.assert_allclose(straight.point_data["ct"],
                               space.to_physical(np.asarray(straight.points)) @ [1.0, 2.0, 3.0],
                               atol=1e-9)
    assert main(["push", str(tmp / "m.vtu"), str(tmp / "straight.vti"), str(tmp / "x.npy"),
                 "-o", str(tmp / "back.npy"), "-q"]) == 0
    back = np.load(tmp / "back.npy")
    assert back["valid"].all()
    assert main(["pull", str(tmp / "m.vtu"), str(tmp / "ct.vti"), "-o",
                 str(tmp / "cells.npz"), "--samples-per-cell", "2", "-q"]) == 0
    with np.load(tmp / "cells.npz") as z:
        assert z["ct"].shape == (mesh.n_cells, 2, 2, 2)
    assert main(["push", str(tmp / "m.vtu"), str(tmp / "cells.npz"), str(tmp / "ct.vti"),
                 "-o", str(tmp / "pushed.vti"), "-q"]) == 1    # image corners outside the mesh
    pushed = pv.read(tmp / "pushed.vti")
    ok = pushed.point_data["valid"] == 1
    assert ok.sum() > 0
    # pushed-back values are the trilinear interpolation of exact samples of a smooth field
    assert np.nanmax(np.abs(pushed.point_data["ct"][ok] - img.point_data["ct"][ok])) < 0.2
    # the target's own "ct" is kept (it was replaced): as transfer keeps a target's arrays
    np.testing.assert_array_equal(pushed.point_data["target_ct"], img.point_data["ct"])
    assert main(["push", str(tmp / "m.vtu"), str(tmp / "cells.npz"), str(tmp / "m.vtu"),
                 "-o", str(tmp / "pm.vtu"), "-q"]) == 0
    assert "ct" in hexmap.read(tmp / "pm.vtu").point_data


def test_push_to_a_rectilinear_grid_gives_the_same_grid(grid_files):
    # A .vtr TARGET with a .vtr OUT was refused ("unknown mesh format"), though transfer
    # writes such a target back as the same kind of grid and push did for a .vti
    tmp, mesh, h, x = grid_files
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    img = pv.ImageData(dimensions=(8, 8, 8), spacing=(hi - lo) / 7, origin=lo)
    img.point_data["ct"] = np.asarray(img.points) @ np.array([1.0, 2.0, 3.0])
    img.save(tmp / "ct8.vti")
    assert main(["pull", str(tmp / "m.vtu"), str(tmp / "ct8.vti"), "-o",
                 str(tmp / "c8.npz"), "--samples-per-cell", "2", "-q"]) == 0
    rect = pv.RectilinearGrid(*(np.linspace(lo[a], hi[a], 4 + a) for a in range(3)))
    rect.point_data["own"] = np.arange(rect.n_points, dtype=np.float64)
    rect.save(tmp / "r.vtr")
    assert main(["push", str(tmp / "m.vtu"), str(tmp / "c8.npz"), str(tmp / "r.vtr"),
                 "-o", str(tmp / "pr.vtr"), "-q"]) in (0, 1)
    out = pv.read(tmp / "pr.vtr")
    assert isinstance(out, pv.RectilinearGrid)
    np.testing.assert_array_equal(out.points, rect.points)
    np.testing.assert_array_equal(out.point_data["own"], rect.point_data["own"])
    assert "ct" in out.point_data and "valid" in out.point_data
    want = main(["push", str(tmp / "m.vtu"), str(tmp / "c8.npz"), str(tmp / "r.vtr"),
                 "-o", str(tmp / "pr.npy"), "-q"])
    assert want in (0, 1)
    np.testing.assert_array_equal(np.load(tmp / "pr.npy")["ct"], out.point_data["ct"])


def test_pull_push_refuse_bad_input(grid_files, capsys):
    tmp, mesh, h, x = grid_files
    m = str(tmp / "m.vtu")
    assert main(["pull", m, m, "-o", str(tmp / "x.png")]) == 2
    assert ".vti" in capsys.readouterr().err
    # the flag's name, not the library argument's, and the least value for each output
    assert main(["pull", m, m, "-o", str(tmp / "c.npz"), "--samples-per-cell", "1"]) == 2
    err = capsys.readouterr().err
    assert "--samples-per-cell 1: give an integer >= 2 for a .npz" in err
    assert "samples_per_cell" not in err
    assert main(["pull", m, m, "-o", str(tmp / "c.vti"), "--samples-per-cell", "0"]) == 2
    assert "--samples-per-cell 0: give an integer >= 1 for a .vti" in capsys.readouterr().err
    assert not (tmp / "c.npz").exists() and not (tmp / "c.vti").exists()
    assert main(["push", m, m, str(tmp / "x.npy"), "-o", str(tmp / "y.npy")]) == 2
    assert ".vti (index space) or .npz" in capsys.readouterr().err
    assert main(["physical", m, str(tmp / "nope.npy"), "-o", str(tmp / "y.npy")]) == 2
    assert "not found" in capsys.readouterr().err
    np.save(tmp / "cells.npy", np.array([[0, 0.5, 0.5, 0.5], [99, 0.5, 0.5, 0.5]]))
    assert main(["physical", m, str(tmp / "cells.npy"), "-o", str(tmp / "y.npy")]) == 2
    assert "cell_id must lie in -1..17" in capsys.readouterr().err
    np.save(tmp / "bad.npy", np.zeros((4, 5)))
    assert main(["physical", m, str(tmp / "bad.npy"), "-o", str(tmp / "y.npy")]) == 2
    assert "(k, 3) / (k, 4)" in capsys.readouterr().err


def test_deform_image_object_becomes_structured_grid(ffd):
    tmp, _ = ffd
    img = pv.ImageData(dimensions=(5, 4, 3), spacing=(0.1,) * 3, origin=(-0.2, -0.2, -0.1))
    img.point_data["v"] = np.arange(img.n_points, dtype=float)
    img.save(tmp / "img.vti")
    assert run(tmp, str(tmp / "img.vti"), "-o", str(tmp / "img.vts")) == 0
    out = pv.read(tmp / "img.vts")
    assert tuple(out.dimensions) == (5, 4, 3)
    np.testing.assert_array_equal(out.point_data["v"], img.point_data["v"])
    expect = hexmap.deform(np.asarray(img.points, dtype=float), hexmap.read(tmp / "src.vtu"),
                           hexmap.read(tmp / "dst.vtu"))
    np.testing.assert_allclose(out.points, expect, atol=ROUND_TRIP)


def test_deform_writes_any_object_to_vtu(ffd, capsys):
    # '-o X.vti' is refused saying 'write it as .vts (structured grid) or .vtu', and the
    # refusal of other formats says '.vtu, .vtk (any object)'; but a structured grid or a
    # surface to .vtu failed ('could not write a StructuredGrid in this format')
    tmp, sphere = ffd
    img = pv.ImageData(dimensions=(5, 4, 3), spacing=(0.1,) * 3, origin=(-0.2, -0.2, -0.1))
    img.point_data["v"] = np.arange(img.n_points, dtype=float)
    img.save(tmp / "img.vti")
    assert run(tmp, str(tmp / "img.vti"), "-o", str(tmp / "img.vti2.vti")) == 2
    assert "or .vtu" in capsys.readouterr().err
    assert run(tmp, str(tmp / "img.vti"), "-o", str(tmp / "img.vts")) == 0
    assert run(tmp, str(tmp / "img.vti"), "-o", str(tmp / "img.vtu")) == 0
    grid, ugrid = pv.read(tmp / "img.vts"), pv.read(tmp / "img.vtu")
    assert isinstance(ugrid, pv.UnstructuredGrid) and ugrid.n_cells == img.n_cells
    np.testing.assert_array_equal(ugrid.points, grid.points)
    np.testing.assert_array_equal(ugrid.point_data["v"], img.point_data["v"])
    assert run(tmp, str(tmp / "obj.vtp"), "-o", str(tmp / "obj.vtu")) == 0
    assert run(tmp, str(tmp / "obj.vtp"), "-o", str(tmp / "obj_d.vtp")) == 0
    surf = pv.read(tmp / "obj.vtu")
    assert surf.n_cells == sphere.n_cells
    np.testing.assert_array_equal(surf.points, pv.read(tmp / "obj_d.vtp").points)


def test_pull_push_need_a_grid_for_index_space(tmp_path, capsys):
    tet_pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    pts, cells = hexmap.tets_to_hexes(tet_pts, np.array([[0, 1, 2, 3]]))
    mesh = hexmap.Mesh(pts, cells, point_data={"f": pts[:, 0]})
    hexmap.write(tmp_path / "t.vtu", mesh)
    m = str(tmp_path / "t.vtu")
    assert main(["pull", m, m, "-o", str(tmp_path / "a.vti")]) == 2
    assert "not a structured grid" in capsys.readouterr().err
    assert main(["pull", m, m, "-o", str(tmp_path / "a.npz"), "--samples-per-cell", "2",
                 "-q"]) == 0
    grid = hexmap.RegularGrid([0, 0, 0], [1, 1, 1], (2, 2, 2), {"g": np.zeros(8)})
    from hexmap.io.image import write_image
    write_image(tmp_path / "g.vti", grid)
    np.save(tmp_path / "x.npy", np.array([[0.1, 0.1, 0.1]]))
    assert main(["push", m, str(tmp_path / "g.vti"), str(tmp_path / "x.npy"), "-o",
                 str(tmp_path / "y.npy")]) == 2
    assert "needs a structured mesh" in capsys.readouterr().err
    assert main(["push", m, str(tmp_path / "a.npz"), str(tmp_path / "x.npy"), "-o",
                 str(tmp_path / "y.npy"), "-q"]) == 0
    # f = x sampled at the corners and pushed back trilinearly in stu: close to 0.1, not
    # exact, since the cell's map is rational, not trilinear, in stu
    np.testing.assert_allclose(np.load(tmp_path / "y.npy")["f"], 0.1, atol=1e-2)
    pts[0] += [0.0, 0.0, 0.3]                      # fold a cell: not Configuration 1
    pts[4] += [0.05, -0.02, 0.04]                  # and warp faces: not Configuration 2
    hexmap.write(tmp_path / "bad.vtu", hexmap.Mesh(pts, cells))
    assert main(["parametric", str(tmp_path / "bad.vtu"), str(tmp_path / "x.npy"), "-o",
                 str(tmp_path / "z.npy"), "--strict"]) == 2
    err = capsys.readouterr().err
    assert "outside Configurations 1 and 2" in err and err.count("bad.vtu") == 1
    # without --strict the warped cell takes the trilinear map: an answer, exact = 0
    np.save(tmp_path / "x2.npy", np.array([[0.18, 0.17, 0.22]]))
    assert main(["parametric", str(tmp_path / "bad.vtu"), str(tmp_path / "x2.npy"), "-o",
                 str(tmp_path / "z.npy"), "-q"]) == 0
    rec = np.load(tmp_path / "z.npy")
    assert rec["inside"][0] == 1 and rec["exact"][0] == 0


def test_deform_of_a_point_cloud_keeps_its_other_columns(tmp_path):
    """A .csv / structured .npy point cloud's other columns (ids, values) were dropped by
    deform (only x, y, z written back); they come along unchanged, in their own dtypes
    for .npy, and the points are the library's deformation of the same points."""
    from hexmap.meshing.samples import box_grid
    rng = np.random.default_rng(3)
    p = rng.uniform(0.1, 0.9, (7, 3))
    lat = box_grid((2, 2, 2))
    moved = hexmap.Mesh(lat.points * [1.0, 1.1, 0.9] + 0.05 * lat.points ** 2, lat.cells)
    hexmap.write(tmp_path / "l.vtu", lat)
    hexmap.write(tmp_path / "m.vtu", moved)
    want = hexmap.deform(p, lat, moved)
    (tmp_path / "c.csv").write_text("id,x,y,z,value\n" + "".join(
        f"{i},{float(q[0])!r},{float(q[1])!r},{float(q[2])!r},{1.5 * i!r}\n"
        for i, q in enumerate(p)))
    a = np.zeros(7, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("id", "i4"), ("rho", "f4")])
    a["x"], a["y"], a["z"] = p.T
    a["id"], a["rho"] = np.arange(7), 2.5
    np.save(tmp_path / "c.npy", a)
    for name in ("c.csv", "c.npy"):
        out = tmp_path / ("d" + name[1:])
        assert main(["deform", str(tmp_path / name), "--lattice", str(tmp_path / "l.vtu"),
                     "--to", str(tmp_path / "m.vtu"), "-o", str(out), "-q"]) == 0
        got = (np.load(out) if name.endswith(".npy")
               else np.genfromtxt(out, delimiter=",", names=True))
        np.testing.assert_allclose(np.stack([got["x"], got["y"], got["z"]], 1), want,
                                   rtol=0, atol=1e-15)
        np.testing.assert_array_equal(got["id"], np.arange(7))
    assert np.load(tmp_path / "d.npy").dtype["id"] == np.int32
    np.testing.assert_array_equal(np.load(tmp_path / "d.npy")["rho"], np.float32(2.5))
    np.testing.assert_array_equal(np.genfromtxt(tmp_path / "d.csv", delimiter=",",
                                                names=True)["value"], 1.5 * np.arange(7))
    # a text field: refused naming it (it was dropped from OUT without a word), as a CSV
    # with a text column is
    b = np.zeros(7, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("label", "U8")])
    b["x"], b["y"], b["z"] = p.T
    np.save(tmp_path / "t.npy", b)
    assert main(["deform", str(tmp_path / "t.npy"), "--lattice", str(tmp_path / "l.vtu"),
                 "--to", str(tmp_path / "m.vtu"), "-o", str(tmp_path / "dt.npy"), "-q"]) == 2
    assert not (tmp_path / "dt.npy").exists()


def test_deform_says_which_arrays_the_output_format_drops(ffd, capsys):
    # -o OUT.inp (meshio's Abaqus writer) and .stl drop the object's arrays without a word;
    # the run says so, in its messages and its JSON, as hexmap fix does
    tmp, _ = ffd
    box = hexmap.meshing.samples.box_grid((2, 2, 2), bounds=((-0.3, 0.3),) * 3)
    grid = hexmap.io.to_pyvista(box)
    grid.point_data["h"] = np.asarray(grid.points[:, 2])
    grid.cell_data["mat"] = np.arange(grid.n_cells)
    grid.save(tmp / "obj.vtu")
    argv = ["deform", str(tmp / "obj.vtu"), "--lattice", str(tmp / "src.vtu"), "--to",
            str(tmp / "dst.vtu")]
    assert main(argv + ["-o", str(tmp / "d.inp"), "--json"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["dropped"] == {"point_data": ["h"], "cell_data": ["mat"]}
    assert "keeps no point data; not written: h" in out.err
    assert "keeps no cell data; not written: mat" in out.err
    assert main(argv + ["-o", str(tmp / "d.vtu"), "--json"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["dropped"] == {"point_data": [], "cell_data": []}
    assert "keeps no" not in out.err
    assert main(["deform", str(tmp / "obj.vtp"), "--lattice", str(tmp / "src.vtu"), "--to",
                 str(tmp / "dst.vtu"), "-o", str(tmp / "d.stl")]) == 0
    assert "keeps no point data; not written: Normals, h" in capsys.readouterr().err


@pytest.mark.parametrize("ext", [".ply", ".obj"])
def test_ply_and_obj_outputs_keep_the_point_normals(ffd, capsys, ext):
    # .ply / .obj write the active point normals as the file's vertex normals (transformed,
    # read back as Normals), but the run said "keeps no point data; not written: Normals"
    tmp, _ = ffd
    assert run(tmp, str(tmp / "obj.vtp"), "-o", str(tmp / "def.vtp")) == 0
    capsys.readouterr()
    assert main(["deform", str(tmp / "obj.vtp"), "--lattice", str(tmp / "src.vtu"), "--to",
                 str(tmp / "dst.vtu"), "-o", str(tmp / f"d{ext}"), "--json"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["dropped"]["point_data"] == ["h"]
    assert "not written: h (" in out.err
    np.testing.assert_allclose(pv.read(tmp / f"d{ext}").point_data["Normals"],
                               pv.read(tmp / "def.vtp").point_data["Normals"], atol=1e-6)

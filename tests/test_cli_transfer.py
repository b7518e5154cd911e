"""``hexmap transfer`` / ``locate`` on real meshes (issue 10): the source's own interpolation,
output names that never replace a field, cell arrays only when asked, surfaces in and out."""

import json
from pathlib import Path

import numpy as np
import pytest

import hexmap
from hexmap.cli.main import main
from hexmap.io.bezier import write_bezier
from hexmap.meshing.samples import apply_homography, projective_grid

ROUNDOFF = 1e-12


def trilinear_basis(stu):
    """(k, 8) trilinear basis at ``stu`` in VTK_HEXAHEDRON corner order (independent of
    hexmap's kernels)."""
    s, t, u = stu.T
    a, b, c = 1 - s, 1 - t, 1 - u
    return np.stack([a * b * c, s * b * c, s * t * c, a * t * c,
                     a * b * u, s * b * u, s * t * u, a * t * u], axis=1)


def xyz(p):
    return p[:, 0] * p[:, 1] * p[:, 2]


@pytest.fixture()
def projective(tmp_path):
    """A projective (non-affine) grid with f = x*y*z at its points as .vtu (linear cells)
    and as rational Bézier cells whose weights make each cell the projective map."""
    mesh, h = projective_grid((3, 3, 3), seed=4, strength=0.5)
    mesh = mesh.copy(point_data={"f": xyz(mesh.points)})
    hexmap.write(tmp_path / "linear.vtu", mesh)
    weights = hexmap.hexahedral_weights(mesh.corners).weights
    write_bezier(tmp_path / "bezier.vtu", mesh, weights)
    rng = np.random.default_rng(3)
    pts = apply_homography(h, rng.uniform(0.02, 0.98, size=(60, 3)))
    np.save(tmp_path / "p.npy", pts)
    return tmp_path, mesh, weights, pts


def test_transfer_interpolates_as_the_source_cells_mean(projective, capsys):
    # A Q1 / VTK hexahedron field: the rational default was ~1e-3 off (issue 10); now a
    # .vtu source is interpolated trilinearly and a Bézier source with its own weights.
    d, mesh, weights, pts = projective
    cid, stu = hexmap.Locator(mesh).locate(pts, coords="trilinear")
    assert (cid >= 0).all()
    corners = mesh.corners[cid]
    basis = trilinear_basis(stu)
    np.testing.assert_allclose(np.einsum("kv,kva->ka", basis, corners), pts, atol=ROUNDOFF)
    f_v = mesh.point_data["f"][mesh.cells[cid]]
    trilinear = (basis * f_v).sum(axis=1)
    _, bstu = hexmap.Locator(mesh, weights=weights).locate(pts)
    wb = trilinear_basis(bstu) * weights[cid]
    rational = (wb * f_v).sum(axis=1) / wb.sum(axis=1)
    assert np.abs(rational - trilinear).max() > 1e3 * ROUNDOFF    # the two bases differ here

    assert main(["transfer", str(d / "linear.vtu"), str(d / "p.npy"), "-o", str(d / "t.npy"),
                 "--json"]) == 0
    out = capsys.readouterr()
    report = json.loads(out.out)
    assert report["coords"] == "trilinear" and report["source_cells"] == "linear"
    assert "interpolated trilinear: the source's own (linear hexahedra)" in out.err
    np.testing.assert_allclose(np.load(d / "t.npy")["f"], trilinear, rtol=0, atol=ROUNDOFF)

    assert hexmap.read(d / "bezier.vtu").cell_kind == "rational"
    assert main(["transfer", str(d / "bezier.vtu"), str(d / "p.npy"), "-o", str(d / "b.npy"),
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["coords"] == "birational" and report["source_cells"] == "rational"
    np.testing.assert_allclose(np.load(d / "b.npy")["f"], rational, rtol=0, atol=ROUNDOFF)

    # --coords overrides the source's meaning, both ways.
    assert main(["transfer", str(d / "linear.vtu"), str(d / "p.npy"), "-o", str(d / "r.npy"),
                 "--coords", "birational", "-q"]) == 0
    forced = np.load(d / "r.npy")["f"]
    assert np.abs(forced - trilinear).max() > 1e3 * ROUNDOFF
    assert main(["transfer", str(d / "bezier.vtu"), str(d / "p.npy"), "-o", str(d / "l.npy"),
                 "--coords", "trilinear", "-q"]) == 0
    np.testing.assert_allclose(np.load(d / "l.npy")["f"], trilinear, rtol=0, atol=ROUNDOFF)


def test_library_sample_follows_the_mesh_cell_kind(projective):
    d, mesh, weights, pts = projective
    bez = hexmap.read(d / "bezier.vtu")
    np.testing.assert_array_equal(bez.copy().rational_weights, bez.rational_weights)
    got = hexmap.sample(bez, pts, point_data=["f"])
    want = hexmap.sample(mesh, pts, coords="birational", weights=weights)
    np.testing.assert_allclose(got["f"], want["f"], rtol=0, atol=ROUNDOFF)
    lin = hexmap.sample(mesh, pts)
    tri = hexmap.sample(mesh, pts, coords="trilinear")
    np.testing.assert_array_equal(lin["f"], tri["f"])
    with pytest.raises(hexmap.errors.InvalidArgumentError, match="`coords` must be one of"):
        hexmap.sample(mesh, pts, coords="rational")


@pytest.fixture()
def fields(tmp_path):
    mesh, h = projective_grid((2, 2, 2), seed=1)
    n = mesh.n_cells
    mesh = mesh.copy(point_data={"valid": np.full(mesh.n_points, 7.0),
                                 "x": 2 * mesh.points[:, 0], "g": mesh.points[:, 1]},
                     cell_data={"material": np.arange(n, dtype=np.int32) + 10,
                                "weights": np.ones((n, 8)), "rho": np.linspace(1, 2, n)})
    hexmap.write(tmp_path / "m.vtu", mesh)
    pts = apply_homography(h, np.random.default_rng(1).uniform(size=(20, 3)))
    pts[0] = [40.0, 40.0, 40.0]
    np.save(tmp_path / "p.npy", pts)
    return tmp_path, mesh, pts


def test_reserved_names_never_replace_a_field(fields, capsys):
    # A source field named `valid` was silently replaced by the mask, one named `x`
    # written as a second `x` column of the CSV.
    d, mesh, pts = fields
    assert main(["transfer", str(d / "m.vtu"), str(d / "p.npy"), "-o", str(d / "t.csv"),
                 "--json"]) == 1                        # point 0 is outside
    out = capsys.readouterr()
    assert "source field 'valid' written as 'source_valid'" in out.err
    assert "source field 'x' written as 'source_x'" in out.err
    assert json.loads(out.out)["renamed"]["source"] == {"valid": "source_valid",
                                                        "x": "source_x"}
    header = (d / "t.csv").read_text().splitlines()[0].split(",")
    assert header == ["x", "y", "z", "source_valid", "source_x", "g", "valid", "cell_id",
                      "exact"]
    rec = np.genfromtxt(d / "t.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(rec["x"], pts[:, 0])
    np.testing.assert_array_equal(rec["valid"], [0] + [1] * 19)
    np.testing.assert_allclose(rec["source_valid"][1:], 7.0, atol=ROUNDOFF)
    np.testing.assert_allclose(rec["source_x"][1:], 2 * pts[1:, 0], atol=ROUNDOFF)

    # A mesh target keeps its own arrays: the sampled ones do not replace them.
    target = mesh.copy(point_data={"g": np.zeros(mesh.n_points)})
    hexmap.write(d / "target.vtu", target)
    assert main(["transfer", str(d / "m.vtu"), str(d / "target.vtu"), "-o", str(d / "o.vtu"),
                 "--fields", "g"]) == 0
    assert "target point array 'g' written as 'target_g'" in capsys.readouterr().err
    got = hexmap.read(d / "o.vtu")
    np.testing.assert_array_equal(got.point_data["target_g"], 0.0)
    np.testing.assert_allclose(got.point_data["g"], mesh.points[:, 1], atol=ROUNDOFF)


def test_cell_arrays_only_when_asked_dtype_kept_no_second_weights(fields, capsys):
    d, mesh, pts = fields
    args = ["transfer", str(d / "m.vtu"), str(d / "p.npy"), "-q"]
    assert main(args + ["-o", str(d / "a.npy")]) == 1
    assert not {"material", "rho", "weights"} & set(np.load(d / "a.npy").dtype.names)
    assert main(args + ["-o", str(d / "b.npy"), "--cell-fields", "all"]) == 1
    rec = np.load(d / "b.npy")
    assert "weights" not in rec.dtype.names and "weights_0" not in rec.dtype.names
    assert rec["material"].dtype == np.int32          # integer cell data stays integer
    np.testing.assert_array_equal(rec["material"], np.where(rec["cell_id"] >= 0,
                                                            rec["cell_id"] + 10, 0))
    assert np.isnan(rec["rho"][0]) and rec["rho"].dtype == np.float64
    # Mesh to mesh: `weights` was written as point data beside the target's cell weights.
    assert main(["transfer", str(d / "m.vtu"), str(d / "m.vtu"), "-o", str(d / "o.vtu"), "-q",
                 "--cell-fields", "all"]) == 0
    got = hexmap.read(d / "o.vtu")
    assert "weights" not in got.point_data and "weights" in got.cell_data
    # the target's own cell arrays keep their names; the sampled ones beside them do not
    # take the same name as point data
    assert got.point_data["source_material"].dtype == np.int32
    assert "material" not in got.point_data and "material" in got.cell_data
    assert main(["transfer", str(d / "m.vtu"), str(d / "m.vtu"), "-o", str(d / "w.vtu"),
                 "--cell-fields", "weights,rho"]) == 0
    assert "'weights' written as 'source_weights'" in capsys.readouterr().err
    got = hexmap.read(d / "w.vtu")
    assert got.point_data["source_weights"].shape == (mesh.n_points, 8)
    assert set(got.cell_data) == {"material", "weights", "rho"}


def test_transfer_outside_nearest_writes_distance_as_locate(fields):
    d, mesh, pts = fields
    args = [str(d / "m.vtu"), str(d / "p.npy"), "--outside", "nearest", "-q"]
    assert main(["transfer"] + args + ["-o", str(d / "t.npy")]) == 0
    assert main(["locate"] + args + ["-o", str(d / "l.npy")]) == 0
    t, loc = np.load(d / "t.npy"), np.load(d / "l.npy")
    np.testing.assert_array_equal(t["distance"], loc["distance"])
    assert t["distance"][0] > 60 and (t["distance"][1:] == 0).all()
    assert main(["transfer", str(d / "m.vtu"), str(d / "p.npy"), "-o", str(d / "n.npy"),
                 "-q"]) == 1
    assert "distance" not in np.load(d / "n.npy").dtype.names


@pytest.fixture()
def surfaces(tmp_path):
    import pyvista as pv
    mesh, _ = projective_grid((2, 2, 2), seed=1)
    mesh = mesh.copy(point_data={"f": 1 + mesh.points @ [1.0, -2.0, 0.5]})
    hexmap.write(tmp_path / "m.vtu", mesh)
    centre = mesh.points.mean(axis=0)
    sphere = pv.Sphere(radius=0.15, center=centre, theta_resolution=10, phi_resolution=8)
    for ext in (".stl", ".ply", ".vtp"):
        sphere.save(tmp_path / f"s{ext}")
    quads = pv.Plane(center=centre, i_resolution=3, j_resolution=2, i_size=0.2, j_size=0.2)
    quads.save(tmp_path / "q.obj")
    return tmp_path, mesh


@pytest.mark.parametrize("name", ["s.stl", "s.ply", "s.vtp", "q.obj"])
@pytest.mark.parametrize("ext", [".vtp", ".vtu"])
def test_surfaces_in_surfaces_out(surfaces, name, ext):
    # .stl/.ply/.obj were refused as points, and a .vtp surface lost its polygons.
    import pyvista as pv
    d, mesh = surfaces
    src = pv.read(d / name)
    for verb in ("transfer", "locate"):
        out = d / f"{verb}{ext}"
        assert main([verb, str(d / "m.vtu"), str(d / name), "-o", str(out), "-q"]) == 0
        got = pv.read(out)
        assert got.n_points == src.n_points and got.n_cells == src.n_cells
        np.testing.assert_array_equal(got.points, src.points)
        if ext == ".vtp":
            np.testing.assert_array_equal(got.faces, src.faces)
        else:
            assert got.cells.size == src.faces.size
        assert (got.point_data["cell_id" if verb == "transfer" else "inside"] >= 0).all()
        if verb == "transfer":
            np.testing.assert_allclose(got.point_data["f"], 1 + src.points @ [1.0, -2.0, 0.5],
                                       atol=ROUNDOFF)
    assert main(["locate", str(d / "m.vtu"), str(d / name), "-o", str(d / "pts.csv")]) == 0


def test_surface_to_points_file_says_the_polygons_stay_behind(surfaces, capsys):
    d, _ = surfaces
    assert main(["transfer", str(d / "m.vtu"), str(d / "s.stl"), "-o", str(d / "t.csv")]) == 0
    assert "a csv file holds points only: write .vtp or .vtu to keep them" in \
        capsys.readouterr().err
    assert main(["transfer", str(d / "m.vtu"), str(d / "s.stl"), "-o", str(d / "t.vts")]) == 2


def test_locate_on_a_bezier_file_uses_its_weights(projective):
    # The file's cells are its rational maps: their birational coordinates are those of the
    # file's weights, not of weights computed again.
    d, mesh, weights, pts = projective
    assert main(["locate", str(d / "bezier.vtu"), str(d / "p.npy"), "-o", str(d / "l.npy"),
                 "-q"]) == 0
    rec = np.load(d / "l.npy")
    cid, stu = hexmap.Locator(mesh, weights=weights).locate(pts)
    np.testing.assert_array_equal(rec["cell_id"], cid)
    np.testing.assert_allclose(np.stack([rec["s"], rec["t"], rec["u"]], 1), stu, atol=1e-14)


def test_mesh_rational_weights_are_checked():
    mesh, _ = projective_grid((1, 1, 1))
    with pytest.raises(hexmap.errors.InvalidMeshError, match=r"`rational_weights` must have"):
        hexmap.Mesh(mesh.points, mesh.cells, rational_weights=np.ones((2, 8)))
    assert hexmap.Mesh(mesh.points, mesh.cells).cell_kind == "linear"
    assert "rational Bézier" in repr(mesh.copy().__class__(
        mesh.points, mesh.cells, rational_weights=np.ones((1, 8))))


@pytest.mark.parametrize("ext", [".vti", ".vtr"])
def test_grid_target_all_outside_is_a_readable_file(tmp_path, ext, capsys):
    # a .vti / .vtr TARGET wholly outside the source: its vector field is NaN everywhere,
    # and pyvista's inline-binary save wrote its L2_NORM_RANGE as "-nan", which VTK's
    # reader (ParaView's, hexmap's) refused: "Error reading InformationKey element"
    import pyvista as pv
    mesh = box_grid_vel()
    hexmap.write(tmp_path / "src.vtu", mesh)
    if ext == ".vti":
        grid = pv.ImageData(dimensions=(3, 3, 3), origin=(100.0, 100.0, 100.0))
    else:
        c = np.array([100.0, 101.0, 103.0])
        grid = pv.RectilinearGrid(c, c, c)
    grid.save(tmp_path / f"t{ext}")
    out = tmp_path / f"out{ext}"
    assert main(["transfer", str(tmp_path / "src.vtu"), str(tmp_path / f"t{ext}"), "-o",
                 str(out), "-q"]) == 1
    assert "InformationKey" not in out.read_text(errors="replace")
    back = hexmap.read(out)                      # was refused: VTK could not read it
    assert np.isnan(back.point_data["vel"]).all() and not back.point_data["valid"].any()
    assert type(pv.read(out)) is type(grid)


def box_grid_vel():
    from hexmap.meshing.samples import box_grid
    grid = box_grid((2, 2, 2))
    return grid.copy(point_data={"vel": grid.points.copy()})


def test_transfer_and_push_refuse_outputs_they_cannot_write_before_sampling(tmp_path, capsys,
                                                                          monkeypatch):
    # -o .vts of a target that is no structured grid was refused by the writer after every
    # point was sampled; push checked a points TARGET's -o after building its parametric
    # space (conforming weights: minutes on a large mesh)
    from hexmap.cli import push
    from hexmap.query import transfer
    data = Path(__file__).parents[1] / "data"
    grid, mixed = str(data / "projective_grid.vtu"), str(data / "mixed.vtu")
    field = tmp_path / "f.npz"
    assert main(["pull", grid, grid, "-o", str(field), "-q"]) == 0

    def no_work(*args, **kwargs):
        raise AssertionError("worked before refusing the output")
    monkeypatch.setattr(transfer, "sample", no_work)
    monkeypatch.setattr(push, "_pushed", no_work)
    out = tmp_path / "o.vts"
    for argv in (["transfer", grid, mixed], ["push", grid, str(field), mixed]):
        assert main([*argv, "-o", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"-o {out}: a .vts file holds a structured" in err
    monkeypatch.setattr(push, "build_space", no_work)
    out = tmp_path / "o.vtk"
    assert main(["push", grid, str(field), str(data / "points.csv"), "-o", str(out)]) == 2
    assert f"-o {out}: points are written as" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.npz"]

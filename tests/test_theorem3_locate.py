"""Exact location, transfer and weights on Configuration 2 cells (Theorem 3), every verb.

Oracle, from the definition: a point is in a cell iff the cell's own closed-form inverse
(``hexmap.quadric_inverse`` / ``hexmap.inverse``) gives ``stu`` in ``[0, 1]^3`` and the
forward map of that ``stu`` returns the point.  The lowest such cell id wins.
"""

import numpy as np
import pytest

import hexmap
from hexmap.cli.main import main
from hexmap.meshing.samples import projective_grid
from hexmap.meshing.shell import cubed_sphere, extrude_rays

#: Reference-coordinate slack of the oracle's ``[0, 1]`` test and the forward residual (in
#: cell sizes) it accepts: round-off of the closed form, far below the locator's 1e-10
#: tolerance, so points the two disagree on are within 1e-9 of a face and are skipped.
ORACLE_SLACK = 1e-9

#: Round trip ``forward(inverse(x))``: a few ulps of the cell size.
ROUND_TRIP = 1e-12


def oracle(loc, points):
    """(k,) lowest cell whose own inverse puts the point in [0, 1]^3 and maps back, -1 none;
    and a (k,) mask of points within ORACLE_SLACK of some cell's boundary (ambiguous)."""
    maps = loc.maps
    k, n = len(points), loc.n_cells
    best = np.full(k, -1)
    near = np.zeros(k, dtype=bool)
    for c in range(n):
        cid = np.full(k, c)
        stu = maps.inverse(points, cid)
        low, high = stu.min(axis=1), stu.max(axis=1)
        inside = (low >= -ORACLE_SLACK) & (high <= 1 + ORACLE_SLACK)
        x = maps.forward(np.clip(np.nan_to_num(stu), 0, 1), cid)
        back = np.linalg.norm(x - points, axis=1) <= ORACLE_SLACK * maps.size[c]
        hit = inside & back
        near |= hit & ((low < ORACLE_SLACK) | (high > 1 - ORACLE_SLACK))
        best = np.where((best < 0) & hit, c, best)
    return best, near


@pytest.mark.parametrize("projection", ["equiangular", "gnomonic"])
def test_shell_is_configuration_2_and_locates_exactly(projection):
    # n even: no cell is mirror-symmetric across a panel's mid-plane (such a cell has planar
    # spheres-side faces, a trapezoid: Configuration 1), so every cell is in Configuration 2.
    mesh = cubed_sphere(4, 1, r_inner=0.4, r_outer=1.0, projection=projection)
    report = hexmap.check_mesh(mesh, quality=False)
    d = report.to_dict()
    assert d["n_config1_cells"] == 0 and d["n_config2_cells"] == mesh.n_cells
    assert report.ok and (report.theorem == 3).all()
    kind, _, _ = hexmap.classify_config2(mesh.corners)
    assert (kind == 2).all()
    loc = hexmap.Locator(mesh)
    assert set(loc.maps.theorem.tolist()) == {3} and set(loc.maps.axis.tolist()) == {2}
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1.05, 1.05, (2000, 3))
    res = loc.locate(pts)
    want, near = oracle(loc, pts)
    clear = ~near
    assert clear.sum() > 1900
    np.testing.assert_array_equal(res.cell_ids[clear], want[clear])
    assert (res.cell_ids >= 0).sum() > 500
    inside = res.cell_ids >= 0
    back = loc.maps.forward(res.stu[inside], res.cell_ids[inside])
    assert np.abs(back - pts[inside]).max() <= ROUND_TRIP * loc.maps.size.max()
    numpy_path = hexmap.Locator(mesh, engine="numpy").locate(pts)
    np.testing.assert_array_equal(numpy_path.cell_ids, res.cell_ids)
    np.testing.assert_allclose(numpy_path.stu, res.stu, rtol=0, atol=1e-12, equal_nan=True)


def test_odd_shells_mix_configurations_1_and_2():
    # n odd: the cells across a panel's mid-planes are trapezoids with planar faces.
    mesh = cubed_sphere(3, 1)
    report = hexmap.check_mesh(mesh, quality=False)
    assert report.ok and set(report.theorem.tolist()) == {2, 3}
    loc = hexmap.Locator(mesh)
    np.testing.assert_array_equal(loc.maps.theorem, report.theorem)


def test_points_on_curved_faces_are_inside_lowest_id_wins():
    mesh = cubed_sphere(4, 3)
    loc = hexmap.Locator(mesh)
    rng = np.random.default_rng(2)
    c = rng.integers(0, mesh.n_cells, 200)
    stu = rng.uniform(0.05, 0.95, (200, 3))
    stu[:, 2] = rng.integers(0, 2, 200)                   # on the inner or outer curved face
    x = loc.maps.forward(stu, c)
    res = loc.locate(x)
    assert (res.cell_ids >= 0).all()
    # Interior curved faces are shared with the next layer: the lower id wins, and the
    # coordinates are that cell's (u = 0 or 1 on the shared face).
    want, _ = oracle(loc, x)
    np.testing.assert_array_equal(res.cell_ids, want)
    np.testing.assert_allclose(loc.maps.forward(res.stu, res.cell_ids), x, rtol=0,
                               atol=ROUND_TRIP * loc.maps.size.max())


def test_mixed_theorem_2_and_3_cells_in_one_mesh():
    shell = cubed_sphere(2, 1)
    grid, _ = projective_grid((2, 2, 2), seed=4)
    pts = np.concatenate([shell.points, grid.points + [3.0, 0.0, 0.0]])
    cells = np.concatenate([shell.cells, grid.cells + shell.n_points])
    mesh = hexmap.Mesh(pts, cells)
    res = hexmap.assign_weights(mesh, theorem="auto")
    assert res.valid.all()
    assert (res.theorem[:shell.n_cells] == 3).all() and (res.theorem[shell.n_cells:] == 2).all()
    loc = hexmap.Locator(mesh, weights=res.weights)
    assert np.array_equal(loc.maps.theorem, res.theorem)
    rng = np.random.default_rng(5)
    lo, hi = grid.points.min(axis=0) + [3, 0, 0], grid.points.max(axis=0) + [3, 0, 0]
    q = np.concatenate([rng.uniform(-1, 1, (1500, 3)), rng.uniform(lo, hi, (1500, 3))])
    got = loc.locate(q)
    want, near = oracle(loc, q)
    np.testing.assert_array_equal(got.cell_ids[~near], want[~near])
    assert (got.cell_ids >= shell.n_cells).sum() > 100 and (
        (got.cell_ids >= 0) & (got.cell_ids < shell.n_cells)).sum() > 100
    # Theorem 3 weights given for a Theorem 2 weight set: refused, naming the cells.
    with pytest.raises(hexmap.NotBirationalError, match="weights are not birational"):
        hexmap.Locator(mesh, weights=np.ones((mesh.n_cells, 8)))


def test_affine_field_transfers_exactly_on_a_shell():
    mesh = cubed_sphere(3, 2)
    mesh.point_data["f"] = 2.0 + mesh.points @ np.array([1.0, -3.0, 0.5])
    rng = np.random.default_rng(6)
    pts = rng.uniform(-1, 1, (4000, 3))
    for coords in ("birational", "trilinear"):
        out = hexmap.sample(mesh, pts, coords=coords)
        ok = out["valid"] == 1
        assert ok.sum() > 1000
        exact = 2.0 + pts[ok] @ np.array([1.0, -3.0, 0.5])
        np.testing.assert_allclose(out["f"][ok], exact, rtol=0, atol=1e-12)


def test_extruded_rays_are_configuration_2():
    # A bumpy quad patch extruded from a focus below it.
    a, b = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 4), indexing="ij")
    z = 2.0 + 0.2 * np.random.default_rng(8).uniform(-1, 1, a.shape)    # no planar quads
    points = np.stack([a.ravel(), b.ravel(), z.ravel()], axis=1)
    idx = np.arange(20).reshape(5, 4)
    quads = np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(),
                      idx[:-1, 1:].ravel()], axis=1)
    mesh = extrude_rays(points, quads, focus=[0.1, -0.2, -1.0], factors=[1.0, 1.2, 1.5])
    kind, _, _ = hexmap.classify_config2(mesh.corners)
    assert (kind == 2).all() and mesh.n_cells == 24
    loc = hexmap.Locator(mesh)
    x = loc.maps.forward(np.full((mesh.n_cells, 3), 0.5), np.arange(mesh.n_cells))
    np.testing.assert_array_equal(loc.locate(x).cell_ids, np.arange(mesh.n_cells))


def test_shell_validators():
    with pytest.raises(hexmap.InvalidArgumentError, match="0 < inner < outer"):
        cubed_sphere(2, 1, r_inner=1.0, r_outer=0.5)
    with pytest.raises(hexmap.InvalidArgumentError, match="`layers` must be an integer >= 1"):
        cubed_sphere(2, 0)
    with pytest.raises(hexmap.InvalidArgumentError, match="`n` must be an integer >= 1"):
        cubed_sphere(0, 1)
    with pytest.raises(hexmap.InvalidArgumentError, match="`projection` must be one of"):
        cubed_sphere(2, 1, projection="mercator")
    with pytest.raises(hexmap.InvalidArgumentError, match="increasing positive"):
        extrude_rays(np.eye(3) + 1, [[0, 1, 2, 0]], [0, 0, 0], [1.0, 1.0])
    with pytest.raises(hexmap.InvalidArgumentError, match="lies at the focus"):
        extrude_rays(np.zeros((4, 3)), [[0, 1, 2, 3]], [0, 0, 0], [1.0, 2.0])


def test_cli_weights_locate_transfer_on_a_shell(tmp_path, capsys):
    mesh = cubed_sphere(2, 2)
    mesh.point_data["f"] = mesh.points[:, 0] - 2 * mesh.points[:, 2]
    hexmap.write(tmp_path / "shell.vtu", mesh)
    rng = np.random.default_rng(7)
    pts = rng.uniform(-0.9, 0.9, (500, 3))
    np.save(tmp_path / "p.npy", pts)
    assert main(["weights", str(tmp_path / "shell.vtu"), "-o", str(tmp_path / "w.vtu"),
                 "--theorem", "auto", "--bezier", str(tmp_path / "b.vtu"), "-q"]) == 0
    w = hexmap.read(tmp_path / "w.vtu")
    assert (w.cell_data["theorem"] == 3).all()
    code = main(["locate", str(tmp_path / "w.vtu"), str(tmp_path / "p.npy"),
                 "-o", str(tmp_path / "loc.npy"), "--weights", "weights", "-q"])
    assert code == 1                                     # some points are outside the shell
    rec = np.load(tmp_path / "loc.npy")
    want = hexmap.Locator(w, weights=w.cell_data["weights"]).locate(pts)
    np.testing.assert_array_equal(rec["cell_id"], want.cell_ids)
    assert main(["transfer", str(tmp_path / "w.vtu"), str(tmp_path / "p.npy"),
                 "-o", str(tmp_path / "t.npy"), "--weights", "weights", "-q"]) == 1
    t = np.load(tmp_path / "t.npy")
    ok = t["valid"] == 1
    np.testing.assert_allclose(t["f"][ok], pts[ok, 0] - 2 * pts[ok, 2], rtol=0, atol=1e-12)
    # VTK's rational Bezier cells evaluate the same map as hexmap.forward.
    back, wb = hexmap.read_bezier(tmp_path / "b.vtu")
    import vtk
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(tmp_path / "b.vtu"))
    reader.Update()
    grid = reader.GetOutput()
    stu = np.array([0.3, 0.6, 0.2])
    for c in range(0, grid.GetNumberOfCells(), 5):
        cell = grid.GetCell(c)
        weights = [0.0] * cell.GetNumberOfPoints()
        x = [0.0, 0.0, 0.0]
        cell.EvaluateLocation(vtk.reference(0), stu.tolist(), x, weights)
        want_x = hexmap.forward(back.corners[c:c + 1], wb[c:c + 1], stu[None])[0]
        np.testing.assert_allclose(x, want_x, rtol=0, atol=1e-12)


@pytest.mark.parametrize("projection", ["equiangular", "gnomonic"])
def test_conforming_weights_close_the_curved_faces_of_a_shell(projection):
    # One solve over Theorem 3's G: neighbouring cells agree on their shared spherical and
    # planar faces to round-off (per-cell "closest" weights leave gaps of 1e-2 in log).
    mesh = cubed_sphere(4, 2, projection=projection)
    res = hexmap.assign_weights(mesh, theorem="auto", strategy="conforming")
    assert res.valid.all() and (res.theorem == 3).all()
    assert np.nanmax(res.conforming.face_mismatch) < 1e-12
    assert np.nanmax(res.cell_face_mismatch) < 1e-12
    closest = hexmap.assign_weights(mesh, theorem="auto")
    _, mismatch = hexmap.mesh.conforming.face_mismatches(mesh.cells, closest.weights)
    assert np.nanmax(mismatch) > 1e-3
    assert hexmap.is_birational_112(mesh.corners, res.weights, axis=2).all()
    # A point on a shared curved face maps from both cells to the same place.
    loc = hexmap.Locator(mesh, weights=res.weights)
    inner = np.flatnonzero(mesh.cell_data["layer"] == 1)[:10]
    stu = np.column_stack([np.full(10, 0.3), np.full(10, 0.7), np.zeros(10)])
    below = inner - 16                  # cells run panel by panel, layer by layer: n^2 = 16
    x = loc.maps.forward(stu, inner)
    y = loc.maps.forward(stu + [0, 0, 1], below)
    np.testing.assert_allclose(x, y, rtol=0, atol=1e-13)


def test_cli_mesh_shell(tmp_path, capsys):
    out = tmp_path / "shell.vtu"
    assert main(["mesh", "--shell", "4", "2", "0.5", "1", "-o", str(out), "--weights",
                 "conforming", "--json", "-q"]) == 0
    import json
    report = json.loads(capsys.readouterr().out)
    assert report["n_theorem3_cells"] == report["n_cells"] == 192
    assert report["max_face_mismatch"] < 1e-12
    mesh = hexmap.read(out)
    assert (mesh.cell_data["theorem"] == 3).all() and (mesh.cell_data["quadric_axis"] == 2).all()
    loc = hexmap.Locator(mesh, weights=mesh.cell_data["weights"])
    assert (loc.maps.theorem == 3).all()
    assert main(["check", str(out), "-q"]) == 0
    assert "or 2 (192, Theorem 3)" in capsys.readouterr().out
    assert main(["mesh", "-o", str(tmp_path / "x.vtu")]) == 2
    assert "give INPUT" in capsys.readouterr().err
    assert main(["mesh", "--shell", "4", "x", "1", "2", "-o", str(tmp_path / "x.vtu")]) == 2
    assert "two integers, two numbers" in capsys.readouterr().err


@pytest.mark.parametrize("axis", [0, 1])
def test_quadric_pair_along_s_or_t(axis):
    # The same shell with every cell relabelled (cyclically, orientation kept) so that the
    # radial axis is s or t: the same cells are found, and stu is the relabelled one.
    from hexmap.cell.quadric import AXIS_ORDER, CORNER_PERM
    mesh = cubed_sphere(4, 1)
    cells = np.empty_like(mesh.cells)
    cells[:, CORNER_PERM[axis]] = mesh.cells
    relabelled = hexmap.Mesh(mesh.points, cells)
    loc = hexmap.Locator(relabelled)
    assert (loc.maps.axis == axis).all() and (loc.maps.theorem == 3).all()
    pts = np.random.default_rng(9).uniform(-1, 1, (2000, 3))
    a, b = loc.locate(pts), hexmap.Locator(mesh).locate(pts)
    np.testing.assert_array_equal(a.cell_ids, b.cell_ids)
    ok = a.cell_ids >= 0
    np.testing.assert_allclose(a.stu[ok][:, AXIS_ORDER[axis]], b.stu[ok], rtol=0, atol=1e-12)

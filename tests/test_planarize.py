"""Tests of :func:`hexmap.planarize` and :func:`hexmap.split_to_planar`."""

import numpy as np
import pytest

import hexmap
from hexmap.cell.geometry import CONFIG1, INVERTED, classify_cells, quad_warps
from hexmap.mesh.grid import grid_cells, grid_points
from hexmap.meshing.samples import projective_grid

#: The default target of planarize: relative warp at round-off level.
TARGET = hexmap.planarize.__kwdefaults__["target"]
#: Affine data through averages of points: a few ulps of O(1) values.
ROUNDOFF = 1e-12


def warped_grid(shape=(3, 3, 3), amp=0.03, twist=0.0, seed=0):
    """A unit box grid, every point moved by ``amp`` cell sizes at random, twisted about z."""
    rng = np.random.default_rng(seed)
    pts = grid_points(shape)
    pts = pts + amp / max(shape) * rng.standard_normal(pts.shape)
    if twist:
        a = twist * pts[:, 2]
        x, y = pts[:, 0] - 0.5, pts[:, 1] - 0.5
        pts = np.stack([np.cos(a) * x - np.sin(a) * y + 0.5,
                        np.sin(a) * x + np.cos(a) * y + 0.5, pts[:, 2]], axis=1)
    return hexmap.Mesh(pts, grid_cells(shape))


def all_config1(mesh):
    return bool(classify_cells(mesh.corners).config1.all())


def max_face_warp(mesh):
    return float(np.nanmax(quad_warps(mesh.points[hexmap.unique_faces(mesh.cells).faces])[1]))


def test_known_planar_solution_interior_noise():
    """A projective grid (planar) with its interior points moved: the boundary pinned, the
    planar grid is a solution; planarize reaches the target near it."""
    mesh, _ = projective_grid((3, 3, 3), seed=1)
    faces = hexmap.unique_faces(mesh.cells)
    interior = np.setdiff1d(np.arange(mesh.n_points), faces.faces[faces.boundary])
    rng = np.random.default_rng(2)
    noise = np.zeros_like(mesh.points)
    noise[interior] = 1e-3 * rng.standard_normal((interior.size, 3))
    res = hexmap.planarize(mesh.copy(points=mesh.points + noise), pin_boundary=True)
    assert res.ok, res.failed_faces[:3]
    assert max_face_warp(res.mesh) <= TARGET
    assert all_config1(res.mesh)
    # It lands on a planar mesh as close as the perturbation (not somewhere far away).
    assert np.abs(res.mesh.points - mesh.points).max() < 10 * np.abs(noise).max()
    np.testing.assert_array_equal(res.mesh.points[faces.faces[faces.boundary]],
                                  mesh.points[faces.faces[faces.boundary]])


@pytest.mark.parametrize("seed", [0, 1])
def test_warped_and_twisted_grids_converge(seed):
    mesh = warped_grid((4, 4, 4), amp=0.05, twist=0.4, seed=seed)
    res = hexmap.planarize(mesh)
    assert res.ok
    assert max_face_warp(res.mesh) <= TARGET
    assert (res.status_after == CONFIG1).all()
    d = res.to_dict()
    assert d["max_warp_after"] <= TARGET < d["max_warp_before"]
    assert 0 < d["max_displacement_rel"] < 0.2
    assert np.isfinite(res.boundary_drift).sum() == np.unique(
        res.faces.faces[res.faces.boundary]).size
    np.testing.assert_allclose(res.mesh.point_data["displacement"],
                               res.mesh.points - mesh.points, rtol=0, atol=0)


def test_already_planar_unchanged():
    mesh, _ = projective_grid((3, 2, 2), seed=3)
    mesh.point_data["f"] = mesh.points[:, 0].copy()
    res = hexmap.planarize(mesh)
    assert res.ok and not res.history
    np.testing.assert_array_equal(res.mesh.points, mesh.points)
    assert res.displacement.max() == 0 and res.to_dict()["max_displacement_rel"] == 0
    np.testing.assert_array_equal(res.mesh.point_data["f"], mesh.point_data["f"])


def test_pins_hold():
    mesh = warped_grid((3, 3, 3), amp=0.03, seed=4)
    mesh.point_data["hold"] = (np.arange(mesh.n_points) % 7 == 0).astype(np.int8)
    pin = np.array([5, 21, 42])
    res = hexmap.planarize(mesh, pin=pin, pin_mask="hold")
    held = np.union1d(pin, np.flatnonzero(mesh.point_data["hold"]))
    np.testing.assert_array_equal(res.mesh.points[held], mesh.points[held])
    assert res.fixed[held].all()
    assert res.ok


def test_pin_features_and_boundary():
    mesh = warped_grid((3, 3, 3), amp=0.02, seed=5)
    res = hexmap.planarize(mesh, pin_features=True)
    corners_edges = (res.kind == 2) | (res.kind == 3)
    assert corners_edges.sum() == 8 + 12 * 2          # 8 corners, 2 inner points per edge
    np.testing.assert_array_equal(res.mesh.points[corners_edges], mesh.points[corners_edges])
    res = hexmap.planarize(mesh, pin_boundary=True)
    b = np.unique(res.faces.faces[res.faces.boundary])
    np.testing.assert_array_equal(res.mesh.points[b], mesh.points[b])
    # Boundary faces with 4 pinned, warped corners cannot be fixed: reported, with why.
    assert not res.ok
    on_boundary = [f for f in res.failed_faces if res.faces.boundary[f["face"]]]
    assert on_boundary and all("fixed" in f["why"] for f in on_boundary)
    assert all(f["warp"] > TARGET and f["why"] for f in res.failed_faces)
    worst = res.failed_faces[0]
    assert worst["warp"] == pytest.approx(float(np.nanmax(res.warp_after)))


def test_no_inversion_on_thin_cells_next_to_warped_face():
    """A row of cells, one of them very thin, beside a strongly warped face: every step is
    checked, so no cell ever ends inverted or non-convex, whatever planarity is reached."""
    pts = grid_points((3, 1, 1), spacing=[np.array([0, 1, 1.01, 2.0]), np.array([0, 1.0]),
                                          np.array([0, 1.0])])
    mesh = hexmap.Mesh(pts, grid_cells((3, 1, 1)))
    # Warp the face between cells 1 (thin) and 2: move one of its corners 80 % of the way
    # through the thin cell, and the opposite corner of cell 2 across, so cell 1 is barely
    # convex and the planar solution nearby would push through it.
    corner = int(np.flatnonzero((pts[:, 0] == 1.01) & (pts[:, 1] == 1) & (pts[:, 2] == 1))[0])
    far = int(np.flatnonzero((pts[:, 0] == 2.0) & (pts[:, 1] == 0) & (pts[:, 2] == 0))[0])
    p = mesh.points.copy()
    p[corner, 0] -= 0.008
    p[far] += [0.3, -0.2, 0.25]
    mesh = mesh.copy(points=p)
    before = classify_cells(mesh.corners)
    assert before.min_margin.min() > 0 and max_face_warp(mesh) > 1e-3
    res = hexmap.planarize(mesh, pin_boundary=False)
    after = classify_cells(res.mesh.corners)
    assert (after.volume > 0).all()
    assert (after.min_margin > 0).all()
    assert not (res.status_after == INVERTED).any()
    if res.ok:
        assert all_config1(res.mesh)
    else:
        assert res.failed_faces and res.failed_cells


def test_inverted_input_cell_is_reported_not_repaired():
    mesh = warped_grid((2, 1, 1), amp=0.02, seed=6)
    cells = mesh.cells.copy()
    cells[1] = cells[1][[4, 5, 6, 7, 0, 1, 2, 3]]            # mirror: negative volume
    res = hexmap.planarize(hexmap.Mesh(mesh.points, cells))
    assert res.inverted_input.tolist() == [1]
    assert res.status_after[1] == INVERTED and not res.ok
    assert any(c["cell"] == 1 and "not repaired" in c["why"] for c in res.failed_cells)


def test_unused_points_stay_and_mixed_cells_kept():
    mesh = warped_grid((2, 2, 2), amp=0.03, seed=7)
    extra = np.array([[5.0, 5.0, 5.0], [6.0, 5.0, 5.0], [5.0, 6.0, 5.0], [5.0, 5.0, 6.0],
                      [9.0, 9.0, 9.0]])
    pts = np.concatenate([mesh.points, extra])
    p = mesh.n_points
    tet = np.array([[p, p + 1, p + 2, 0]])                     # shares point 0 with a hex
    mixed = hexmap.Mesh(pts, mesh.cells, other_cells=[("tetra", tet)])
    res = hexmap.planarize(mixed)
    assert res.ok
    np.testing.assert_array_equal(res.mesh.points[p:], extra)   # unused and tet points
    np.testing.assert_array_equal(res.mesh.points[0], pts[0])
    assert res.mesh.other_cell_counts == {"tetra": 1}
    assert res.to_dict()["other_cells"] == {"tetra": 1}
    assert res.to_dict()["points"]["fixed"] == 6


def test_lattice_method():
    lat = hexmap.PlaneLattice.box((3, 2, 2), (0, 0, 0), (1, 1, 1))
    mesh = lat.to_mesh()
    rng = np.random.default_rng(8)
    moved = mesh.copy(points=mesh.points + 1e-3 * rng.standard_normal(mesh.points.shape))
    res = hexmap.planarize(moved, method="lattice")
    assert res.ok and res.method == "lattice"
    assert max_face_warp(res.mesh) <= TARGET
    with pytest.raises(hexmap.InvalidMeshError, match="not a structured lattice"):
        hexmap.planarize(hexmap.Mesh(mesh.points, mesh.cells), method="lattice")


def test_validation():
    mesh = warped_grid((1, 1, 1))
    with pytest.raises(hexmap.InvalidArgumentError, match="`target` must be"):
        hexmap.planarize(mesh, target=0)
    with pytest.raises(hexmap.InvalidArgumentError, match="`method` must be"):
        hexmap.planarize(mesh, method="magic")
    with pytest.raises(hexmap.InvalidArgumentError, match="`mesh` must be a hexmap.Mesh"):
        hexmap.planarize(mesh.points)
    with pytest.raises(hexmap.InvalidArgumentError, match="`pin` must hold point ids"):
        hexmap.planarize(mesh, pin=[99])
    with pytest.raises(hexmap.InvalidArgumentError, match="not a point data array"):
        hexmap.planarize(mesh, pin_mask="nope")
    with pytest.raises(hexmap.InvalidArgumentError, match="`pin_mask` must have shape"):
        hexmap.planarize(mesh, pin_mask=np.ones(3))
    with pytest.raises(hexmap.InvalidArgumentError, match="`max_iter`"):
        hexmap.planarize(mesh, max_iter=-1)
    with pytest.raises(hexmap.InvalidArgumentError, match="`normal_weight` must be"):
        hexmap.planarize(mesh, normal_weight=0)
    for angle in (500, -1, float("nan"), "30"):      # 500 was taken as no feature edges
        with pytest.raises(hexmap.InvalidArgumentError, match="`feature_angle` must be"):
            hexmap.planarize(mesh, feature_angle=angle)
    with pytest.raises(hexmap.InvalidArgumentError, match="`mesh` must be a hexmap.Mesh"):
        hexmap.split_to_planar(mesh.points)


def test_split_is_planar_convex_and_exact_on_affine_data():
    mesh = warped_grid((2, 2, 1), amp=0.1, twist=0.5, seed=9)
    a, b = np.array([1.0, -2.0, 0.5]), 3.0
    mesh.point_data["affine"] = mesh.points @ a + b
    mesh.point_data["vec"] = np.stack([mesh.points[:, 0], 2 * mesh.points[:, 2]], axis=1)
    mesh.cell_data["id"] = np.arange(mesh.n_cells) * 10
    res = hexmap.split_to_planar(mesh)
    out = res.mesh
    assert res.n_cells_after == 48 * mesh.n_cells and res.growth == 48
    assert not res.skipped_cells.size
    assert all_config1(out)
    assert max_face_warp(out) <= ROUNDOFF
    np.testing.assert_allclose(out.point_data["affine"], out.points @ a + b, rtol=0,
                               atol=ROUNDOFF)
    np.testing.assert_allclose(out.point_data["vec"][:, 1], 2 * out.points[:, 2], rtol=0,
                               atol=ROUNDOFF)
    np.testing.assert_array_equal(out.cell_data["id"], 10 * out.cell_data["source_cell"])
    faces = hexmap.unique_faces(out.cells)
    assert faces.nonmanifold.size == 0
    # Conforming: the refined boundary is the input boundary cut in 2 triangles x 3 quads.
    in_faces = hexmap.unique_faces(mesh.cells)
    assert int(faces.boundary.sum()) == 6 * int(in_faces.boundary.sum())


def test_local_global_warm_start_and_progress():
    mesh = warped_grid((3, 3, 3), amp=0.05, seed=10)
    seen = []
    res = hexmap.planarize(mesh, local_global=5, progress=lambda it, w: seen.append(w))
    assert res.ok
    phases = [h["phase"] for h in res.history]
    assert phases[0] == "local_global" and "gauss_newton" in phases
    lg = [h["max_warp"] for h in res.history if h["phase"] == "local_global"]
    assert lg[-1] < float(np.nanmax(res.warp_before))       # the warm start helps
    assert seen[0] == pytest.approx(float(np.nanmax(res.warp_before)))
    assert seen[-1] <= TARGET


def test_relax_keeps_planarity_and_lowers_weighted_displacement():
    mesh = warped_grid((3, 3, 3), amp=0.05, twist=0.3, seed=13)
    res = hexmap.planarize(mesh, relax=5)
    assert res.ok
    relaxed = [h["weighted_displacement"] for h in res.history if h["phase"] == "relax"]
    assert relaxed == sorted(relaxed, reverse=True)


def test_conforming_mismatch_after_planarize_is_reported():
    mesh = warped_grid((2, 2, 2), amp=0.03, seed=12)
    res = hexmap.planarize(mesh)
    mismatch = res.conforming_mismatch()
    # planar faces after planarize: the conforming weights agree across every interior
    # face up to round-off (measured ~9e-16 here)
    assert mismatch is not None and 0 <= mismatch < 1e-10


def test_back_off_holds_the_points_of_cells_a_step_would_break():
    """The solver never accepts a step that ``bad_cells`` rejects: with a guard refusing any
    motion of cell 0, its points end held and unmoved, and the rest still converges."""
    from hexmap.meshing import _planarsolve as ps
    mesh = warped_grid((3, 1, 1), amp=0.05, seed=14)
    faces = hexmap.unique_faces(mesh.cells)
    fixed = np.zeros(mesh.n_points, dtype=bool)
    kind, normal, tangent, _ = ps.vertex_frames(mesh.points, faces.faces, faces.boundary, 30.0,
                                                fixed)
    B = ps.reduction(kind, normal, tangent, fixed, 1.0)
    x0 = mesh.points
    guarded = mesh.cells[0]

    def bad(points):
        moved = np.abs(points[guarded] - x0[guarded]).max() > 0
        return np.array([0]) if moved else np.zeros(0, np.int64)

    active = np.ones(B.shape[1], dtype=bool)
    held = np.zeros(mesh.n_points, dtype=bool)
    history = []
    x, stop = ps.levenberg_marquardt(x0, x0, faces.faces, B, bad, TARGET, 50, active,
                                     np.repeat(np.arange(mesh.n_points), 3), held, mesh.cells,
                                     history, lambda it, w: None)
    assert held[guarded].all()
    np.testing.assert_array_equal(x[guarded], x0[guarded])
    assert any("held_cells" in h for h in history)
    # Faces away from the held cell reach the target; those touching it cannot all.
    warp = quad_warps(x[faces.faces])[1]
    touch = np.isin(faces.faces, guarded).any(axis=1)
    assert warp[~touch].max() <= TARGET
    assert stop != "converged" and warp[touch].max() > TARGET


def bent_grid(shape=(4, 3, 3), radius=1.5, taper=0.4):
    """A unit box grid bent about an axis and tapered: curved boundary, warped faces."""
    pts = grid_points(shape)
    x, y, z = pts.T
    bent = np.stack([(radius + x) * np.cos(z / radius) - radius, y * (1 - taper * z),
                     (radius + x) * np.sin(z / radius)], axis=1)
    return hexmap.Mesh(bent, grid_cells(shape))


def test_drift_phase_brings_the_boundary_back_to_the_input_surface():
    """The drift phase (default) lowers the boundary drift of Gauss-Newton alone (what
    planarize gave before it) on a curved mesh, and keeps every face planar."""
    mesh = bent_grid()
    plain = hexmap.planarize(mesh, drift=0)
    res = hexmap.planarize(mesh)
    assert plain.ok and res.ok
    assert max_face_warp(res.mesh) <= TARGET and all_config1(res.mesh)
    before = plain.to_dict()["max_boundary_drift_rel"]
    after = res.to_dict()["max_boundary_drift_rel"]
    assert after < 0.1 * before
    assert any(h["phase"] == "drift" for h in res.history) and "drift" in res.timings
    # Measured against the features (lines and corners) the drift is not worse either.
    features = hexmap.planarize(mesh, drift_metric="features")
    assert features.ok
    assert features.to_dict()["max_boundary_drift_rel"] <= before


def test_quality_floor_keeps_the_scaled_jacobian():
    from hexmap.meshing.planarize import QUALITY_FRACTION
    mesh = warped_grid((4, 4, 4), amp=0.05, twist=0.6, seed=0)
    res = hexmap.planarize(mesh)
    free = hexmap.planarize(mesh, min_quality=None)
    assert res.ok and free.ok
    floor = QUALITY_FRACTION * res.scaled_jacobian_before
    # Without the floor some cell falls below it; with it (the default) none does.
    assert (free.scaled_jacobian_after < floor).any()
    assert (res.scaled_jacobian_after >= floor).all() and not res.quality_failed_cells
    d = res.to_dict()
    assert d["scaled_jacobian_after"]["min"] == pytest.approx(res.scaled_jacobian_after.min())
    assert d["min_quality"] == "auto" and free.to_dict()["min_quality"] is None
    # One number: every cell above it, or at least as good as it was.
    fixed = hexmap.planarize(mesh, min_quality=0.6)
    assert fixed.ok
    assert (fixed.scaled_jacobian_after >= np.minimum(0.6, fixed.scaled_jacobian_before)
            - 1e-6).all()


def test_quality_floor_gives_way_to_planarity_and_says_where():
    """A floor no planar mesh can keep (0.99) blocks Gauss-Newton; it is released on the
    cells it blocked, the mesh is planarized, and those cells are listed."""
    mesh = warped_grid((4, 4, 4), amp=0.05, twist=0.6, seed=0)
    res = hexmap.planarize(mesh, min_quality=0.99)
    assert res.ok and max_face_warp(res.mesh) <= TARGET
    assert any("quality_floor_released" in h for h in res.history)
    failed = res.quality_failed_cells
    assert failed and res.to_dict()["n_quality_failed_cells"] == len(failed)
    for f in failed:
        assert f["scaled_jacobian"] < f["floor"]
        assert f["scaled_jacobian"] == pytest.approx(res.scaled_jacobian_after[f["cell"]])


def test_faces_left_at_the_rounding_of_far_coordinates_say_so():
    # A warped grid of 0.33 cells moved to 1e6: float64 holds its faces planar to ~1e-10
    # there, so the default target 1e-12 fails on hundreds of faces, each with "no descent
    # ... (try more iterations, a larger feature angle, fewer pins, or --split)" -- none of
    # which helps.  Such faces now say it is the coordinates' rounding and which --target
    # can be held; that target then succeeds.
    mesh = warped_grid()
    far = hexmap.Mesh(mesh.points + 1e6, mesh.cells)
    res = hexmap.planarize(far)
    assert not res.ok and res.failed_faces and not res.failed_cells
    assert all("rounding its coordinates" in f["why"] and "--target 1e-" in f["why"]
               for f in res.failed_faces)
    assert "--target 1e-09" in res.failed_faces[0]["why"]        # the worst face's
    assert hexmap.planarize(far, target=1e-9).ok
    assert not any("rounding" in f["why"]
                   for f in hexmap.planarize(mesh, max_iter=1).failed_faces)

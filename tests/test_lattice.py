"""Tests for hexmap.meshing.lattice: plane lattices, edits, refit, shared birational weights."""

import numpy as np
import pytest

from hexmap.cell import geometry
from hexmap.errors import InvalidArgumentError, InvalidMeshError
from hexmap.meshing import samples
from hexmap.meshing.lattice import PlaneLattice, intersect_planes, lattice_structure, refit

#: Round-off for coordinates of size ~1 after a 3x3 solve and a few products.
ROUNDOFF = 1e-12

#: Face mismatch (in log weight) that counts as round-off: logs of O(1) numbers.
MISMATCH_ROUNDOFF = 1e-12


def random_plane_lattice(seed, shape=(3, 4, 2), tilt=0.08, offset=0.03):
    """A box lattice with every plane independently offset and tilted: no family is a
    pencil (checked in the test)."""
    rng = np.random.default_rng(seed)
    lat = PlaneLattice.box(shape, [0, 0, 0], [1, 1, 1])
    for f in range(3):
        for i in range(shape[f] + 1):
            lat = lat.move_plane(f, i, offset=rng.uniform(-offset, offset),
                                 tilt=rng.uniform(-tilt, tilt, 3))
    return lat


def test_box_is_the_grid():
    lat = PlaneLattice.box((3, 4, 2), [0, 0, 0], [1, 1, 1])
    np.testing.assert_allclose(lat.points, samples.grid_points((3, 4, 2)), atol=ROUNDOFF)
    np.testing.assert_array_equal(lat.cells, samples.grid_cells((3, 4, 2)))
    mesh = lat.to_mesh()
    assert mesh.structured_shape == (3, 4, 2)
    np.testing.assert_allclose(mesh.point_data["weights"], 1.0)


@pytest.mark.parametrize("seed", range(4))
def test_random_plane_lattice_has_shared_birational_weights(seed):
    lat = random_plane_lattice(seed)
    # Not pencils: the planes of a family span more than a 2-d space of R^4.
    for fam in lat.planes:
        assert np.linalg.matrix_rank(fam, tol=1e-6) > 2
    cls = lat.check()
    assert np.nanmax(cls.warp_rel) < ROUNDOFF
    mesh = lat.to_mesh()
    weights = mesh.cell_data["weights"]
    # One weight per point (shared by construction), and Theorem 2 form per cell.
    np.testing.assert_array_equal(weights, mesh.point_data["weights"][mesh.cells])
    import hexmap.cell.weights as hw
    assert np.all(hw.is_birational(mesh.corners, weights))


@pytest.mark.parametrize("seed", range(3))
def test_conforming_solver_reaches_zero_mismatch_on_plane_lattices(seed):
    import hexmap.mesh.conforming as conf
    lat = random_plane_lattice(seed, shape=(4, 3, 3), tilt=0.06)
    lat.check()
    mesh = lat.to_mesh()
    res = conf.conforming_weights(mesh.points, mesh.cells)
    assert np.all(res.valid)
    assert res.face_mismatch.max() < MISMATCH_ROUNDOFF
    _, mismatch = conf.face_mismatches(mesh.cells, mesh.cell_data["weights"])
    assert mismatch.max() < MISMATCH_ROUNDOFF


def test_shared_weights_give_one_map_across_faces():
    import hexmap.cell.mapping as mapping
    lat = random_plane_lattice(7, shape=(2, 1, 1))
    mesh = lat.to_mesh()
    w = mesh.cell_data["weights"]
    rng = np.random.default_rng(0)
    tu = rng.uniform(size=(50, 2))
    # Cell 0 at s = 1 and cell 1 at s = 0 parametrize the shared face.
    a = mapping.forward(mesh.corners[[0] * 50], w[[0] * 50],
                        np.column_stack([np.ones(50), tu]))
    b = mapping.forward(mesh.corners[[1] * 50], w[[1] * 50],
                        np.column_stack([np.zeros(50), tu]))
    np.testing.assert_allclose(a, b, atol=ROUNDOFF)


def test_projective_grid_is_a_plane_lattice():
    mesh, _ = samples.projective_grid((3, 3, 3), seed=3)
    lat, moved, rms = refit(mesh.points, mesh.structured_shape)
    assert moved.max() < ROUNDOFF
    assert max(r.max() for r in rms) < ROUNDOFF


def test_refit_moved_points():
    lat = random_plane_lattice(1)
    rng = np.random.default_rng(5)
    noise = 0.01
    moved_pts = lat.points + rng.uniform(-noise, noise, lat.points.shape)
    fitted, moved, _ = refit(moved_pts, lat.shape)
    fitted.check()
    # Every vertex is the intersection of its planes again; it moved by about the noise.
    assert moved.max() < 5 * np.sqrt(3) * noise
    np.testing.assert_allclose(moved, np.linalg.norm(fitted.points - moved_pts, axis=1))
    # Refitting a plane lattice moves nothing (idempotent).
    _, again, _ = refit(fitted.points, lat.shape)
    assert again.max() < ROUNDOFF


def test_offset_and_tilt():
    lat = PlaneLattice.box((4, 2, 2), [0, 0, 0], [1, 1, 1])
    moved = lat.move_plane("i", 2, offset=0.1)
    on_plane = lat.ijk[:, 0] == 2
    np.testing.assert_allclose(moved.points[on_plane, 0], 0.6, atol=ROUNDOFF)
    np.testing.assert_allclose(moved.points[~on_plane], lat.points[~on_plane], atol=ROUNDOFF)
    tilted = lat.move_plane("i", 2, tilt=[0.0, 0.2, 0.0])
    x = tilted.points[on_plane]
    n = tilted.planes[0][2]
    np.testing.assert_allclose(n[0] + x @ n[1:], 0, atol=ROUNDOFF)
    assert np.ptp(x[:, 0]) > 0.1          # really tilted
    np.testing.assert_allclose(x.mean(axis=0)[0], 0.5, atol=ROUNDOFF)   # about its anchor
    same = lat.apply_edits([{"family": "i", "index": 2, "offset": 0.1}])
    np.testing.assert_allclose(same.points, moved.points)


def test_around_padding_and_rotation():
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(500, 3)) * [3.0, 1.0, 0.3]
    lat = PlaneLattice.around(pts, (2, 2, 2), padding=0.1)
    lo, hi = lat.points.min(axis=0), lat.points.max(axis=0)
    ext = pts.max(axis=0) - pts.min(axis=0)
    np.testing.assert_allclose(lo, pts.min(axis=0) - 0.1 * ext, atol=ROUNDOFF * 10)
    np.testing.assert_allclose(hi, pts.max(axis=0) + 0.1 * ext, atol=ROUNDOFF * 10)
    # PCA: rotate the object; the lattice's first axis follows its long axis.
    from scipy.spatial.transform import Rotation
    rot = Rotation.from_euler("xyz", [30, 20, 10], degrees=True).as_matrix()
    turned = pts @ rot.T
    plat = PlaneLattice.around(turned, (2, 2, 2), padding=0.0, rotate="pca")
    assert abs(plat.planes[0][0, 1:] @ rot[:, 0]) > 0.99
    local = plat.points @ plat.planes[0][0, 1:]
    assert np.ptp(local) > 0.95 * np.ptp(turned @ rot[:, 0])
    elat = PlaneLattice.around(pts, (1, 1, 1), rotate=[0, 0, 90])
    # 90 degrees about z: the families' normals are y, -x and z, and the cell is valid
    normals = np.array([plane[0, 1:] for plane in elat.planes])
    np.testing.assert_allclose(np.abs(normals), np.abs([[0, 1, 0], [1, 0, 0], [0, 0, 1]]),
                               atol=1e-12)
    assert elat.check().config1.all()
    flat = PlaneLattice.around(np.array([[0, 0, 0], [1, 1, 0.0]]), (1, 1, 1), padding=0.0)
    assert np.ptp(flat.points[:, 2]) > 0      # flat axis padded


def test_lattice_structure_from_ijk_permuted():
    lat = random_plane_lattice(4)
    mesh = lat.to_mesh()
    perm = np.random.default_rng(0).permutation(mesh.n_points)
    inv = np.argsort(perm)
    from hexmap.mesh import Mesh
    shuffled = Mesh(mesh.points[perm], inv[mesh.cells],
                    point_data={"ijk": mesh.point_data["ijk"][perm]})
    shape, grid = lattice_structure(shuffled)
    assert shape == lat.shape
    np.testing.assert_array_equal(grid, lat.points)
    with pytest.raises(InvalidMeshError, match="not a structured lattice"):
        lattice_structure(Mesh(mesh.points, mesh.cells))


def test_intersect_parallel_planes_is_nan():
    p = np.array([0.0, 1, 0, 0])
    out = intersect_planes(p, p + [1, 0, 0, 0], np.array([0.0, 0, 0, 1]))
    assert np.isnan(out).all()


def test_validation_errors():
    lat = PlaneLattice.box((2, 2, 2), [0, 0, 0], [1, 1, 1])
    with pytest.raises(InvalidArgumentError, match="`family` must be one of"):
        lat.move_plane("x", 0)
    with pytest.raises(InvalidArgumentError, match="out of range for family 'j'"):
        lat.move_plane("j", 5)
    with pytest.raises(InvalidArgumentError, match=r"numbered 0\.\.2 \(the last is 2\)"):
        lat.apply_edits([{"family": "k", "index": -1, "offset": 0.1}])
    with pytest.raises(InvalidArgumentError, match="must be an integer"):
        lat.move_plane("i", 1.5)
    with pytest.raises(InvalidArgumentError, match="`shape` must be 3 positive"):
        PlaneLattice.box((2, 0, 2), [0, 0, 0], [1, 1, 1])
    with pytest.raises(InvalidArgumentError, match="lower < upper"):
        PlaneLattice.box((2, 2, 2), [0, 0, 0], [1, 0, 1])
    with pytest.raises(InvalidArgumentError, match="unknown key"):
        lat.apply_edits([{"family": "i", "index": 0, "shift": 1}])
    with pytest.raises(InvalidArgumentError, match="must be an object with 'family'"):
        lat.apply_edits([{"index": 0}])
    with pytest.raises(InvalidArgumentError, match="`tilt` must be 3 finite"):
        lat.move_plane("i", 0, tilt=[1, 2])
    with pytest.raises(InvalidArgumentError, match="`rotate` must be None, 'pca'"):
        PlaneLattice.around(np.eye(3), (1, 1, 1), rotate="spin")
    with pytest.raises(InvalidArgumentError, match="single point"):
        PlaneLattice.around(np.zeros((4, 3)), (1, 1, 1))
    with pytest.raises(InvalidArgumentError, match="`padding` must be >= 0"):
        PlaneLattice.around(np.eye(3), (1, 1, 1), padding=-1)
    with pytest.raises(InvalidArgumentError, match=r"must have shape \(27, 3\)"):
        PlaneLattice.fit(np.zeros((5, 3)), (2, 2, 2))
    with pytest.raises(InvalidArgumentError, match="non-zero"):
        PlaneLattice([np.zeros((2, 4))] * 3)
    folded = lat.move_plane("i", 1, offset=0.7)      # crosses plane i = 2
    with pytest.raises(InvalidMeshError, match="fold the lattice"):
        folded.check()
    with pytest.raises(InvalidMeshError, match="at infinity"):
        lat.with_plane("i", 1, [0.0, 0, 1, 0]).check()


def test_edits_of_the_wrong_type_are_refused_not_cast():
    # An edits file's "index": 1.5 or true moved plane 1 (int() cast), "offset": "a" or
    # null was an unexpected ValueError / TypeError (found by QA sweep 2).
    lat = PlaneLattice.box((2, 2, 2), [0, 0, 0], [1, 1, 1])
    for index in (1.5, True, "1", None):
        with pytest.raises(InvalidArgumentError, match="edit 0: 'index' must be an integer"):
            lat.apply_edits([{"family": "i", "index": index, "offset": 0.1}])
    for bad in ({"offset": "a"}, {"offset": None}, {"offset": True}, {"tilt": "abc"},
                {"tilt": [0, "x", 0]}, {"tilt": 0.1}):
        with pytest.raises(InvalidArgumentError, match="edit 0: 'offset' must be a number"):
            lat.apply_edits([{"family": "i", "index": 1, **bad}])
    with pytest.raises(InvalidArgumentError, match="`family` must be one of"):
        lat.apply_edits([{"family": True, "index": 1}])         # was family 'j'
    same = lat.apply_edits([{"family": "i", "index": 1.0, "offset": 1, "tilt": [0, 0, 0]}])
    np.testing.assert_array_equal(same.points, lat.move_plane("i", 1, offset=1.0).points)


def test_classification_of_lattice_cells_matches_geometry():
    lat = random_plane_lattice(9)
    cls = geometry.classify_cells(lat.points[lat.cells])
    assert np.all(cls.config1)


@pytest.mark.parametrize("damage", ["repeated", "fractional", "nan"])
def test_lattice_structure_refuses_a_damaged_ijk(damage):
    # A grid index given twice left one grid place unset (np.empty garbage) and a
    # fractional one was truncated: hexmap lattice --refit fitted planes to the wrong
    # points (vertices moved by 0.2-1.4 of a unit lattice) and exited 0.
    from hexmap.mesh.mesh import Mesh
    lat = PlaneLattice.box((3, 2, 2), [0, 0, 0], [1, 1, 1])
    ijk = lat.ijk.astype(float)
    if damage == "repeated":
        ijk[5] = ijk[6]
    elif damage == "fractional":
        ijk[3, 0] = 0.5
    else:
        ijk[3, 0] = np.nan
    mesh = Mesh(lat.points, lat.cells, point_data={"ijk": ijk})
    with pytest.raises(InvalidMeshError, match="not a full lattice index"):
        lattice_structure(mesh)
    shape, grid = lattice_structure(Mesh(lat.points, lat.cells, point_data={"ijk": lat.ijk}))
    assert shape == (3, 2, 2) and np.array_equal(grid, lat.points)


def test_a_tilted_float32_sheet_is_padded_as_flat():
    # A plane surface tilted in space (float32 points, as pv.Plane gives) is flat only to
    # round-off in the lattice frame: its ~4e-8 thickness counted as extent, so the lattice
    # was 1e-8 thick and every edit across it folded a cell. Padded as a flat axis, it is as
    # thick as an exactly flat sheet's.
    g = np.linspace(-0.5, 0.5, 11)
    u, v = np.meshgrid(g, g)
    n = np.array([1.0, 2.0, 3.0]) / np.sqrt(14)
    e1 = np.cross(n, [0, 0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    sheet = (u.reshape(-1, 1) * e1 + v.reshape(-1, 1) * e2).astype(np.float32).astype(float)
    lat = PlaneLattice.around(sheet, (3, 3, 2), rotate="pca")
    thickness = np.ptp(lat.points @ lat.planes[2][0, 1:])
    assert thickness > 0.1                       # 2 x 0.1 x the largest extent (~1.4)
    lat.move_plane("k", 1, offset=0.03, tilt=(0.02, 0, 0)).check()

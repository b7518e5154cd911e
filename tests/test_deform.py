"""Tests for hexmap.query.deform: free-form deformation through a lattice pair, exact inverse."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hexmap
from hexmap import PlaneLattice
from hexmap.errors import InvalidArgumentError, InvalidMeshError, NotBirationalError
from hexmap.query.deform import Deformation, corner_jacobians, deform, inverted_cells

#: Round trips and identities hold to this fraction of the object size: a few closed-form
#: inverses and forward maps of O(1) coordinates.
ROUND_TRIP = 1e-12


def box(shape=(4, 4, 4)):
    return PlaneLattice.box(shape, [0, 0, 0], [1, 1, 1])


def edited(lattice, seed, offset=0.04, tilt=0.08):
    """``lattice`` with random offsets and tilts of its interior planes (boundary fixed)."""
    rng = np.random.default_rng(seed)
    for f in range(3):
        for i in range(1, lattice.shape[f]):
            lattice = lattice.move_plane(f, i, offset=rng.uniform(-offset, offset),
                                         tilt=rng.uniform(-tilt, tilt, 3))
    lattice.check()
    return lattice


def sample_points(k, seed, lo=0.0, hi=1.0):
    return np.random.default_rng(seed).uniform(lo, hi, (k, 3))


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("shape", [(4, 4, 4), (2, 3, 5)])
def test_forward_then_inverse_is_the_identity(seed, shape):
    src = box(shape)
    dst = edited(src, seed)
    d = Deformation(src, dst)
    x = sample_points(2000, seed)
    y = d.forward(x)
    assert np.abs(y - x).max() > 1e-3                     # it does deform
    np.testing.assert_allclose(d.inverse(y), x, atol=ROUND_TRIP)
    assert d.face_mismatch == {"source": pytest.approx(0, abs=1e-12),
                               "target": pytest.approx(0, abs=1e-12)}


def test_identity_lattice_pair_is_the_identity():
    lat = edited(box(), 5)
    x = sample_points(2000, 1)
    np.testing.assert_allclose(deform(x, lat, lat), x, atol=ROUND_TRIP)


@pytest.mark.parametrize("seed", range(3))
def test_deformations_compose(seed):
    a = box((3, 3, 3))
    b = edited(a, seed)
    c = edited(a, seed + 10)
    x = sample_points(1500, seed)
    two_steps = deform(deform(x, a, b), b, c)
    np.testing.assert_allclose(two_steps, deform(x, a, c), atol=ROUND_TRIP)
    # and back: C -> A by the inverse equals the inverse steps
    y = deform(x, a, c)
    np.testing.assert_allclose(deform(deform(y, b, c, inverse=True), a, b, inverse=True), x,
                               atol=ROUND_TRIP)


def test_points_on_faces_edges_and_corners_deform_like_their_neighbours():
    src = box((3, 3, 3))
    dst = edited(src, 2, offset=0.06, tilt=0.12)
    d = Deformation(src, dst)
    rng = np.random.default_rng(3)
    third = np.array([1 / 3, 2 / 3])
    on = [np.c_[np.full(50, third[0]), rng.uniform(0, 1, (50, 2))],            # faces
          np.c_[np.full(50, third[1]), np.full(50, third[0]), rng.uniform(0, 1, 50)],  # edges
          np.array([[third[0], third[1], third[0]], [third[1]] * 3])]            # vertices
    x = np.concatenate(on)
    y = d.forward(x)
    # Images computed through every cell that contains the point agree.
    loc = d.source_locator
    for c in range(d.n_cells):
        stu = loc.maps.inverse(x, cell_ids=np.full(len(x), c))
        inside = np.all((stu > -1e-12) & (stu < 1 + 1e-12), axis=1)
        if inside.any():
            yc = d.target_locator.maps.forward(stu[inside], cell_ids=np.full(inside.sum(), c))
            np.testing.assert_allclose(yc, y[inside], atol=ROUND_TRIP)
    # Neighbours a hair away on either side land a hair away.
    for eps in (1e-7, -1e-7):
        near = d.forward(x + eps)
        assert np.abs(near - y).max() < 1e-5


def test_boundary_points_move_with_the_boundary_plane():
    src = box((2, 2, 2))
    dst = src.move_plane("k", 2, offset=0.2, tilt=(0.1, 0.0, 0.0))
    x = np.c_[sample_points(100, 4)[:, :2], np.ones(100)]      # on the top face z = 1
    y = deform(x, src, dst)
    top = dst.planes[2][-1]
    np.testing.assert_allclose(top[0] + y @ top[1:], 0.0, atol=ROUND_TRIP)
    assert np.abs(y - x).max() > 0.1


def test_outside_points_keep_or_error():
    src = box((2, 2, 2))
    dst = edited(src, 0)
    x = np.r_[sample_points(10, 0), [[2.0, 0.5, 0.5], [-0.5, 0.5, 0.5]]]
    report = {}
    y = deform(x, src, dst, report=report)
    np.testing.assert_array_equal(y[-2:], x[-2:])
    assert report["outside"] == 2 and report["points"] == 12
    assert (report["cell_ids"][-2:] == -1).all()
    with pytest.raises(InvalidArgumentError, match=r"point 10 \[2.0, 0.5, 0.5\] is outside the "
                                                   "source lattice"):
        deform(x, src, dst, outside="error")
    with pytest.raises(InvalidArgumentError, match="`outside` must be"):
        deform(x, src, dst, outside="nearest")
    with pytest.raises(InvalidArgumentError, match="NaN or infinite"):
        deform(np.array([[np.nan, 0, 0]]), src, dst)


def test_mesh_object_keeps_its_data_and_reports_inversions():
    src = box((2, 2, 2))
    dst = edited(src, 1)
    obj = hexmap.meshing.samples.box_grid((3, 3, 3), bounds=((0.1, 0.9),) * 3)
    obj = obj.copy(point_data={"f": obj.points[:, 0]}, cell_data={"c": np.arange(27.0)})
    report = {}
    out = deform(obj, src, dst, report=report)
    assert isinstance(out, hexmap.Mesh)
    np.testing.assert_array_equal(out.point_data["f"], obj.points[:, 0])
    np.testing.assert_array_equal(out.cells, obj.cells)
    assert report["inverted_cells"] == {}
    back = deform(out, src, dst, inverse=True)
    np.testing.assert_allclose(back.points, obj.points, atol=ROUND_TRIP)


def test_a_deformed_bezier_mesh_does_not_keep_the_old_cells_weights(tmp_path):
    # The weights of rational Bézier cells are birational for the old corners only: kept on
    # the moved points (birational in 0 of 8 cells here), the mesh was still "rational" and
    # hexmap.write wrote them as the new cells' weights
    mesh, _ = hexmap.meshing.samples.projective_grid((2, 2, 2), seed=1)
    w = hexmap.hexahedral_weights(mesh.corners).weights
    bez = hexmap.Mesh(mesh.points, mesh.cells, rational_weights=w)
    src = PlaneLattice.around(mesh.points, (2, 2, 2), padding=0.2)
    out = deform(bez, src, src.move_plane("k", 1, offset=0.05, tilt=(0.2, 0.1, 0)))
    assert out.cell_kind == "linear" and out.renamed_stale == ("rational_weights",)
    np.testing.assert_array_equal(out.cell_data["before_rational_weights"], w)
    hexmap.write(tmp_path / "d.vtu", out)
    assert hexmap.read(tmp_path / "d.vtu").cell_kind == "linear"
    assert bez.cell_kind == "rational"                      # the input is left as it was


def test_a_pyvista_object_is_refused_with_the_way_to_deform_it():
    # hexmap.deform(pv.Sphere(), ...) said "`points` must have shape (k, 3); got ()"
    # (found by QA sweep 2).
    import pyvista as pv
    sphere = pv.Sphere(radius=0.4)
    src = PlaneLattice.around(np.asarray(sphere.points), (2, 2, 2))
    dst = src.move_plane("k", 2, offset=0.1)
    with pytest.raises(InvalidArgumentError, match=r"`obj` must be \(k, 3\) points or a "
                       r"hexmap.Mesh; got PolyData.*np.asarray\(obj.points\)"):
        deform(sphere, src, dst)
    moved = deform(np.asarray(sphere.points), src, dst)     # the way it names
    assert moved.shape == (sphere.n_points, 3)


def test_inverted_cells_finds_flipped_corners():
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    hexes = hexmap.meshing.samples.box_grid((1, 1, 1))
    assert (corner_jacobians(tet, [[0, 1, 2, 3]], "tetra") > 0).all()
    assert (corner_jacobians(hexes.points, hexes.cells, "hexahedron") > 0).all()
    flipped = tet.copy()
    flipped[3, 2] = -0.1                           # apex through the base
    bad = inverted_cells(tet, flipped, [("tetra", np.array([[0, 1, 2, 3]])),
                                        ("triangle", np.array([[0, 1, 2]]))])
    assert bad == {"tetra": [0]}
    dent = hexes.points.copy()
    dent[6] = [0.2, 0.2, 0.2]                      # corner (1,1,1) pushed past the centre
    assert inverted_cells(hexes.points, dent, [("hexahedron", hexes.cells)])["hexahedron"] == [0]
    # a left-handed input cell that stays left-handed is not reported
    mirror = tet * [-1, 1, 1]
    assert len(inverted_cells(mirror, mirror * 1.5, [("tetra", np.array([[0, 1, 2, 3]]))])
               ["tetra"]) == 0


def test_lattices_must_match_and_be_birational():
    src = box((2, 2, 2))
    with pytest.raises(InvalidMeshError, match="differ in topology"):
        Deformation(src, box((2, 2, 3)))
    moved = src.to_mesh()
    pts = moved.points.copy()
    pts[13] += [0.2, 0.1, 0.0]                     # the centre point moved alone: faces warp
    with pytest.raises(NotBirationalError, match=r"8 of 8 cell\(s\) are outside Configuration "
                                                 r"1.*hexmap lattice --refit"):
        Deformation(src, moved.copy(points=pts))
    with pytest.raises(InvalidArgumentError, match="`source` must be"):
        Deformation(np.zeros((8, 3)), src)
    with pytest.raises(InvalidArgumentError, match="`target_weights`"):
        Deformation(src, src, target_weights="unit")


def test_stale_lattice_weights_are_replaced():
    src = box((2, 2, 2)).to_mesh()                 # cell data weights: all 1
    dst = edited(box((2, 2, 2)), 3).to_mesh()
    dst.cell_data["weights"] = src.cell_data["weights"]   # stale: not birational for dst
    d = Deformation(src, dst)
    x = sample_points(500, 2)
    np.testing.assert_allclose(d.inverse(d.forward(x)), x, atol=ROUND_TRIP)


@settings(max_examples=12)
@given(st.lists(st.tuples(st.sampled_from("ijk"), st.integers(0, 3),
                          st.floats(-0.06, 0.06), st.floats(-0.1, 0.1), st.floats(-0.1, 0.1)),
                min_size=1, max_size=4),
       st.integers(0, 2 ** 16))
def test_any_plane_edit_round_trips(edits, seed):
    src = box((3, 3, 3))
    dst = src
    for family, index, offset, tx, ty in edits:
        dst = dst.move_plane(family, index, offset=offset, tilt=(tx, ty, 0.0))
    try:
        dst.check()
    except InvalidMeshError:
        return                                     # the edit folds the lattice: refused
    x = sample_points(300, seed, lo=-0.2, hi=1.2)   # some points outside: kept in place
    d = Deformation(src, dst)
    report = {}
    y = d.forward(x, report=report)
    outside = report["cell_ids"] < 0
    np.testing.assert_array_equal(y[outside], x[outside])
    back = d.inverse(y[~outside])
    np.testing.assert_allclose(back, x[~outside], atol=ROUND_TRIP)


def test_jacobian_matches_finite_differences_and_affine_maps():
    src = box((3, 3, 3))
    dst = edited(src, 4, offset=0.05, tilt=0.1)
    d = Deformation(src, dst)
    x = sample_points(50, 6, lo=0.05, hi=0.95)
    jac = d.jacobian(x)
    h = 1e-6
    fd = np.stack([(d.forward(x + h * e) - d.forward(x - h * e)) / (2 * h) for e in np.eye(3)],
                  axis=2)
    np.testing.assert_allclose(jac, fd, atol=1e-6)        # central differences: O(h^2) + 1e-10/h
    inv = d.jacobian(d.forward(x), inverse=True)
    np.testing.assert_allclose(inv @ jac, np.broadcast_to(np.eye(3), jac.shape), atol=1e-10)
    # An affine lattice pair: the Jacobian is the matrix, normals go by its inverse transpose.
    A = np.array([[1.2, 0.3, 0.0], [0.0, 0.9, 0.2], [0.1, 0.0, 1.1]])
    mesh = src.to_mesh()
    moved = mesh.copy(points=mesh.points @ A.T + [0.5, -0.2, 0.1])
    moved.cell_data.clear()
    d = Deformation(mesh, moved)
    np.testing.assert_allclose(d.jacobian(x), np.broadcast_to(A, (50, 3, 3)), atol=1e-12)
    n = np.random.default_rng(0).normal(size=(50, 3))
    got = d.transform_normals(x, n)
    want = np.linalg.solve(A.T, n.T).T
    np.testing.assert_allclose(got, want / np.linalg.norm(want, axis=1, keepdims=True),
                               atol=1e-12)
    far = np.array([[5.0, 5.0, 5.0]])
    np.testing.assert_array_equal(d.jacobian(far)[0], np.eye(3))
    with pytest.raises(InvalidArgumentError, match=r"`normals` must have shape \(50, 3\)"):
        d.transform_normals(x, n[:3])



def test_a_plane_lattice_without_weights_deforms_as_the_one_hexmap_lattice_writes():
    # A lattice without cell data weights (a .vts, a Mesh of a lattice's points) got the
    # minimum-norm conforming weights, another birational family than the |det(normals)|
    # of hexmap lattice: the same tilted lattice, once with and once without weights, was
    # not the identity (points moved ~1e-3), and editing one plane moved points in cells
    # the edit did not touch.
    axes = hexmap.meshing.lattice.rotation_matrix((20, 10, 30))
    src = edited(PlaneLattice.box((3, 3, 3), [0, 0, 0], [1, 1, 1], axes=axes), 3)
    dst = src.move_plane("i", 1, offset=0.03)
    with_w = src.to_mesh()
    bare = hexmap.Mesh(src.points, src.cells, structured_shape=src.shape)
    perm = np.random.default_rng(0).permutation(src.n_points)    # unstructured, with ijk
    inv = np.argsort(perm)
    weights = {"weights": with_w.cell_data["weights"]}
    cases = [(bare, with_w, np.arange(src.n_points)),
             (hexmap.Mesh(src.points[perm], inv[src.cells], point_data={"ijk": src.ijk[perm]}),
              hexmap.Mesh(src.points[perm], inv[src.cells], cell_data=weights), perm),
             (hexmap.Mesh(src.points[perm], inv[src.cells]),      # a grid by its connectivity
              hexmap.Mesh(src.points[perm], inv[src.cells], cell_data=weights), perm)]
    x = src.points[src.cells].mean(axis=1)                                       # cell centres
    far = x[src.ijk[src.cells[:, 0], 0] == 2]                      # cells not touching i = 1
    for other, ref, order in cases:
        assert np.abs(Deformation(ref, other).forward(x) - x).max() < ROUND_TRIP
        assert np.abs(Deformation(other, ref).forward(x) - x).max() < ROUND_TRIP
        moved = Deformation(other, hexmap.Mesh(dst.points[order], other.cells)).forward(far)
        assert np.abs(moved - far).max() < ROUND_TRIP
    stu = hexmap.ParametricSpace(with_w).to_parametric(x).stu
    assert np.abs(hexmap.ParametricSpace(bare).to_parametric(x).stu - stu).max() < ROUND_TRIP


def test_a_left_handed_lattice_pair_deforms_as_its_mirror_image():
    # A structured lattice whose index runs along -x (as some grid tools write it) has every
    # cell negatively oriented: each was refused as "inverted", with the advice to edit
    # planes. Renumbered across s, it deforms as the mirror image of the right-handed pair.
    src = edited(box((2, 3, 2)), 1)
    dst = edited(src, 2, offset=0.03, tilt=0.05)
    mirror = np.diag([-1.0, 1.0, 1.0])
    left = [hexmap.Mesh(m.points @ mirror, m.cells, structured_shape=m.structured_shape)
            for m in (src.to_mesh(), dst.to_mesh())]
    x = sample_points(500, 7)
    ffd = Deformation(*left)
    want = Deformation(src, dst).forward(x) @ mirror
    assert np.abs(ffd.forward(x @ mirror) - want).max() < ROUND_TRIP
    assert np.abs(ffd.inverse(want) - x @ mirror).max() < ROUND_TRIP
    assert ffd.face_mismatch == {"source": 0.0, "target": 0.0} or \
        max(ffd.face_mismatch.values()) < 1e-12


@pytest.mark.parametrize("which", ["source_weights", "target_weights"])
def test_given_weights_that_are_not_birational_are_refused_when_built(which):
    # explicit target weights failed only at the first forward() (the target's Locator is
    # built on first use), and neither refusal named the argument
    from hexmap.errors import NotBirationalError
    from hexmap.meshing.samples import box_grid
    m = box_grid((2, 2, 2))
    w = np.ones((m.n_cells, 8))
    w[0, 0] = 5.0
    with pytest.raises(NotBirationalError, match=rf"`{which}`: 1 of 8 cell\(s\)"):
        hexmap.Deformation(m, m, **{which: w})
    hexmap.Deformation(m, m, **{which: np.ones((m.n_cells, 8))})      # box cells: fine

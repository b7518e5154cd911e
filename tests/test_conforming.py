"""Property tests for hexmap.mesh.conforming: zero mismatch where an exact solution exists
(projective grids, plane lattices, glued projective grids, tet-split meshes), reduced
mismatch where it does not (a bent pencil chain), birational weights always, refusals."""


import cells  # noqa: E402  (tests/cells.py; tests/conftest.py puts tests/ on sys.path)
import numpy as np
import pytest

import hexmap
from hexmap.cell import weights as hw
from hexmap.errors import InvalidArgumentError
from hexmap.mesh.conforming import face_mismatches
from hexmap.meshing.lattice import PlaneLattice
from hexmap.meshing.samples import projective_grid, random_homography

#: Mismatch (in log weight) that counts as zero: logs of O(1) weights solved to a relative
#: residual of 1e-13 (the solver's atol) with a well-conditioned exact solution; measured
#: <= 2e-14.
MISMATCH_ROUNDOFF = 1e-12

#: The same on a Delaunay tet split of random points: it keeps slivers (volume down to 1e-6),
#: whose nearly flat hexes carry D's with relative round-off ~eps * cond (cond ~1e3 there).
SLIVER_MISMATCH = 1e-10

#: Interaction terms of every cell's weights: always of the Theorem 2 form, whatever the
#: solution, up to round-off of logs of O(1) numbers.
INTERACTION_ROUNDOFF = 1e-12


def check_birational(points, cells_, result):
    corners = points[cells_]
    assert result.valid.all()
    assert (result.weights > 0).all()
    assert hw.interaction_terms(corners, result.weights).max() <= INTERACTION_ROUNDOFF
    assert (np.stack([result.alpha, result.beta, result.gamma]) < 0).all()


def objective(cells_, weights, n_points):
    """The least-squares objective: sum over (cell, corner) of (log w - mean log w at the
    point)^2, i.e. with the best point logs for these weights."""
    lw = np.log(weights).ravel()
    ids = cells_.ravel()
    count = np.bincount(ids, minlength=n_points)
    mean = np.bincount(ids, lw, minlength=n_points) / np.maximum(count, 1)
    return float(((lw - mean[ids]) ** 2).sum())


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("strength", [0.3, 0.6])
def test_projective_grid_conforms_exactly(seed, strength):
    h = random_homography(np.random.default_rng(seed), strength)
    mesh, h = projective_grid((3, 4, 2), homography=h)
    r = hexmap.conforming_weights(mesh.points, mesh.cells)
    check_birational(mesh.points, mesh.cells, r)
    assert r.face_mismatch.max() <= MISMATCH_ROUNDOFF
    assert r.point_mismatch.max() <= MISMATCH_ROUNDOFF
    assert len(r.faces) == 2 * 4 * 2 + 3 * 3 * 2 + 3 * 4 * 1      # interior faces
    # closest (cell by cell) does not conform on a perspective grid
    closest = hw.hexahedral_weights(mesh.points[mesh.cells]).weights
    assert face_mismatches(mesh.cells, closest)[1].max() > 1e3 * MISMATCH_ROUNDOFF
    # the reported face mismatch is face_mismatches of the returned weights
    pairs, mm = face_mismatches(mesh.cells, r.weights)
    np.testing.assert_array_equal(pairs, r.faces)
    np.testing.assert_allclose(mm, r.face_mismatch, rtol=0, atol=MISMATCH_ROUNDOFF)


def random_plane_lattice(rng, shape=(3, 2, 3), tilt=0.15, offset=0.05):
    """A box lattice with every plane independently offset and tilted: three families of
    arbitrary planes, no family a pencil (the planes of a family do not share a line)."""
    for _ in range(50):
        lat = PlaneLattice.box(shape, [0, 0, 0], [1, 1, 1],
                               axes=cells.random_rotation(rng), origin=rng.normal(size=3))
        for f in range(3):
            for i in range(shape[f] + 1):
                lat = lat.move_plane(f, i, offset=rng.uniform(-offset, offset),
                                     tilt=rng.uniform(-tilt, tilt, 3))
        try:
            lat.check()
        except hexmap.InvalidMeshError:
            continue
        return lat
    raise RuntimeError("no convex lattice drawn")


def is_pencil(planes):
    """True if all ``(m, 4)`` planes contain one common line (rank of the stack <= 2)."""
    sv = np.linalg.svd(planes, compute_uv=False)
    return sv[2] <= 1e-9 * sv[0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_plane_lattice_conforms_exactly(seed):
    lat = random_plane_lattice(np.random.default_rng(seed))
    assert not any(is_pencil(p) for p in lat.planes)
    r = hexmap.conforming_weights(lat.points, lat.cells)
    check_birational(lat.points, lat.cells, r)
    assert r.face_mismatch.max() <= MISMATCH_ROUNDOFF
    assert r.point_mismatch.max() <= MISMATCH_ROUNDOFF
    # the lattice's own shared weights are one exact solution too
    vw = lat.vertex_weights()[lat.cells]
    assert hexmap.is_birational(lat.points[lat.cells], vw).all()
    assert face_mismatches(lat.cells, vw)[1].max() <= MISMATCH_ROUNDOFF


def test_glued_projective_grids_conform_exactly():
    # Not a lattice (grid surfaces bend at the interface) but every cell is a perspective
    # box whose denominators agree across the interface: an exact solution exists.
    points, cells_, den = cells.glued_projective_grids(np.random.default_rng(3))
    assert face_mismatches(cells_, den[cells_])[1].max() <= MISMATCH_ROUNDOFF
    r = hexmap.conforming_weights(points, cells_)
    check_birational(points, cells_, r)
    assert r.face_mismatch.max() <= MISMATCH_ROUNDOFF
    assert r.point_mismatch.max() <= MISMATCH_ROUNDOFF


def test_tet_split_mesh_conforms_with_closest_already():
    # tet-split hexes are perspective images of a cube (docs/meshing.md): even the per-cell
    # `closest` weights agree across faces (recorded: measured <= 1e-14), and
    # `conforming` keeps that.
    rng = np.random.default_rng(4)
    pts = rng.uniform(size=(30, 3))
    from scipy.spatial import Delaunay
    tets = Delaunay(pts).simplices
    keep = np.abs(hexmap.meshing.tetsplit.tet_volumes(pts, tets)) > 1e-6
    points, cells_ = hexmap.tets_to_hexes(pts, tets[keep])
    closest = hw.hexahedral_weights(points[cells_]).weights
    _, mm = face_mismatches(cells_, closest)
    assert mm.max() <= SLIVER_MISMATCH
    r = hexmap.conforming_weights(points, cells_)
    check_birational(points, cells_, r)
    assert r.face_mismatch.max() <= SLIVER_MISMATCH


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_bent_chain_conforms_exactly_closest_does_not(seed):
    # A chain of cells whose j and k grid surfaces bend at every interface (planes of
    # pencils): not a lattice.  Finding: it still conforms exactly.  Two cells sharing a
    # planar face S have D = det(n_S, n_tau_j, n_nu_k) = |l_j x l_k| |n_S x n_tau_j|
    # |n_S x n_nu_k| on that face (l the unit edge directions in S): the face alone fixes D
    # up to one factor per j and per k, which the free weights absorb.  `closest` does not
    # conform; conforming reduces the mismatch to round-off and never increases the
    # least-squares objective.
    points, cells_ = cells.pencil_chain(np.random.default_rng(seed), n_cells=5)
    closest = hw.hexahedral_weights(points[cells_]).weights
    r = hexmap.conforming_weights(points, cells_)
    check_birational(points, cells_, r)
    assert objective(cells_, r.weights, len(points)) <= objective(cells_, closest, len(points))
    _, mm_closest = face_mismatches(cells_, closest)
    assert mm_closest.max() > 1e3 * MISMATCH_ROUNDOFF
    assert r.face_mismatch.max() <= MISMATCH_ROUNDOFF
    # point_mismatch is the spread of log w over the cells sharing each point
    pm = hexmap.conforming_weights(points, cells_).point_mismatch
    lw = np.log(closest)
    spread = np.array([np.ptp(lw[cells_ == p]) for p in range(len(points))])
    assert spread.max() > 1e3 * MISMATCH_ROUNDOFF and pm.max() <= MISMATCH_ROUNDOFF


def test_offset_far_from_origin():
    mesh, _ = projective_grid((2, 2, 2), seed=5, strength=0.5)
    shift = np.array([1e6, -2e6, 0.5e6])
    r0 = hexmap.conforming_weights(mesh.points, mesh.cells)
    r1 = hexmap.conforming_weights(mesh.points + shift, mesh.cells)
    # coordinates lose ~1e-10 relative to the unit-size mesh; the mismatch stays at that
    # input-representation level and the weights agree to it (times the solve's condition)
    assert r1.face_mismatch.max() <= 1e-8
    np.testing.assert_allclose(r1.weights, r0.weights, rtol=1e-7)


def test_invalid_cells_are_flagged():
    mesh, _ = projective_grid((2, 1, 1), seed=6)
    points = mesh.points.copy()
    cells_ = mesh.cells
    points[cells_[1, 6]] += [0.0, 0.0, 0.3]          # warp a face of cell 1 only
    assert hexmap.classify_cells(points[cells_]).config1.tolist() == [True, False]
    r = hexmap.conforming_weights(points, cells_)
    np.testing.assert_array_equal(r.valid, [True, False])
    assert np.isnan(r.weights[1]).all() and np.isnan(r.alpha[1])
    assert (r.weights[0] > 0).all()
    assert hexmap.is_birational(points[cells_[:1]], r.weights[:1]).all()


@pytest.mark.parametrize("bad, match", [
    (np.zeros((2, 7), dtype=np.int64), r"`cells` must be an integer array of shape \(n, 8\)"),
    (np.zeros((2, 8)), r"`cells` must be an integer array of shape \(n, 8\); got float64"),
    (np.zeros(8, dtype=np.int64), r"`cells` must be an integer array of shape \(n, 8\)"),
])
def test_bad_cells(bad, match):
    mesh, _ = projective_grid((1, 1, 1))
    with pytest.raises(InvalidArgumentError, match=match):
        hexmap.conforming_weights(mesh.points, bad)


def test_nan_points():
    mesh, _ = projective_grid((1, 1, 1))
    points = mesh.points.copy()
    points[3, 1] = np.nan
    with pytest.raises(InvalidArgumentError, match=r"NaN or infinite coordinates"):
        hexmap.conforming_weights(points, mesh.cells)


@pytest.mark.parametrize("bad", [-1.0, 0.0])
def test_face_mismatch_of_non_positive_weights_is_nan_without_warnings(bad):
    # a user's --weights array with w <= 0 (hexmap parametric --weights NAME) printed numpy's
    # "invalid value encountered in log" on stderr above the one error line
    import warnings
    mesh, _ = projective_grid((2, 1, 1), seed=0)
    w = np.ones((2, 8))
    w[0, :] = bad
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pairs, mismatch = face_mismatches(mesh.cells, w)
    assert len(pairs) == 1 and np.isnan(mismatch).all()

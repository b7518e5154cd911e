"""Property tests for hexmap.cell.weights (Theorem 2): positivity, rank conditions, the free-weight
strategies, invariance under plane rescaling and affine maps, projective boxes, refusals."""

import zlib

import cells  # noqa: E402  (tests/cells.py; tests/conftest.py puts tests/ on sys.path)
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hexmap
from hexmap.cell import geometry
from hexmap.cell import reference as ref
from hexmap.cell import weights as hw
from hexmap.errors import InvalidArgumentError, NotBirationalError
from hexmap.meshing.samples import projective_grid

#: Relative round-off of weights computed twice by different but equivalent routes (scaled
#: planes, an affine image, explicit vs formula): a few dozen flops on O(1) numbers, each
#: exact to eps = 2.2e-16, then exp/log; measured <= 1e-13 on the well-shaped families.
WEIGHT_RTOL = 1e-11

#: Second singular value / first of the rank-condition matrices (3.13)-(3.15): exactly 0 for
#: birational weights, round-off of products w * D otherwise (measured <= 2e-15).
RANK_RTOL = 1e-12

#: Interaction terms (non-affine part of log w - log|D|) of the weights the library computes:
#: round-off of logs of O(1) numbers (measured <= 1.1e-14 on every family).
INTERACTION_ROUNDOFF = 1e-12

#: Relative perturbation of one weight that must be detected: the interaction term it
#: creates is 0.5 * 1e-6 (the diagonal of I - P is 1/2), far above TOL.birational = 1e-9.
PERTURBATION = 1e-6

#: Affine invariance of weights through a random well-conditioned linear map (singular
#: values within [0.3, 3]): the map costs a few ulps per coordinate; D's of flat cells
#: amplify that (see test_mapping's notes), so only well-shaped families are checked at this
#: level; measured <= 3e-13.
AFFINE_RTOL = 1e-10

#: Round-off of weights built from determinants of rounded normals, in units of eps times
#: the determinants' condition number (cells.determinant_condition): each D sees ~4
#: roundings per normal and w[1,1,1] = D111 D000^2 / (D100 D010 D001) w100 w010 w001 / w000^2
#: combines 7 of them (measured <= 300).
DET_ULPS = 1024
EPS = np.finfo(np.float64).eps

WELL_SHAPED = ("projective", "planar", "tetsplit")
N = 40
STRATEGY_KW = {"unit": dict(strategy="unit"), "closest": dict(strategy="closest")}


def weights_for(corners, strategy, rng):
    if strategy == "explicit":
        return hw.hexahedral_weights(corners, free=cells.random_free(rng, len(corners)))
    return hw.hexahedral_weights(corners, **STRATEGY_KW[strategy])


def theorem2(d, free):
    """Theorem 2 written out from docs/theory.md, independently of the library: ``D (n, 8)`` and
    ``free (n, 4)`` (w000, w100, w010, w001) -> ``(n, 8)`` weights."""
    c = free[:, 0] / d[:, 0]
    alpha = free[:, 1] / d[:, 1] / c
    beta = free[:, 2] / d[:, 3] / c
    gamma = free[:, 3] / d[:, 4] / c
    i, j, k = ref.IJK.T
    return alpha[:, None] ** i * beta[:, None] ** j * gamma[:, None] ** k * d * c[:, None]


def assert_rel_close(actual, desired, rtol):
    """``|actual - desired| <= rtol |desired|`` with a per-row ``rtol (n,)``."""
    err = np.abs(actual - desired) / np.abs(desired)
    worst = (err / rtol[:, None]).max()
    assert worst <= 1.0, f"relative error {worst:.3g} x tolerance"


# -- positivity, validity, rank conditions ------------------------------------------------

@pytest.mark.parametrize("family", cells.FAMILIES)
@pytest.mark.parametrize("strategy", ["unit", "closest", "explicit"])
def test_weights_positive_and_birational(family, strategy):
    rng = np.random.default_rng(zlib.crc32(repr((family, strategy)).encode()))
    corners = cells.family_corners(family, rng, N)
    assert geometry.classify_cells(corners).config1.all()
    r = weights_for(corners, strategy, rng)
    assert r.valid.all()
    assert np.isfinite(r.weights).all() and (r.weights > 0).all()
    # Configuration 1: alpha, beta, gamma < 0.
    for const in (r.alpha, r.beta, r.gamma):
        assert (const < 0).all()
    assert hexmap.is_birational(corners, r.weights).all()
    assert hw.interaction_terms(corners, r.weights).max() <= INTERACTION_ROUNDOFF
    # (3.13)-(3.15): each 2x4 matrix has rank 1.
    sv = np.linalg.svd(hw.rank_condition_matrices(corners, r.weights), compute_uv=False)
    assert (sv[..., 1] <= RANK_RTOL * sv[..., 0]).all(), (sv[..., 1] / sv[..., 0]).max()
    assert (sv[..., 0] > 0).all()


def test_projective_images_of_boxes_are_config1():
    # docs/theory.md: a bounded convex projective image of a box satisfies Configuration 1, even with
    # denominators varying by a factor 10 over the box.
    boxes = cells.ProjectiveBoxes(np.random.default_rng(1), 200, ratio=10.0)
    cls = geometry.classify_cells(boxes.corners)
    assert cls.config1.all(), np.unique(cls.status, return_counts=True)


@pytest.mark.parametrize("family", WELL_SHAPED)
def test_perturbing_one_weight_is_not_birational(family):
    rng = np.random.default_rng(3)
    corners = cells.family_corners(family, rng, 16)
    w = hw.hexahedral_weights(corners).weights
    for v in range(8):
        bad = w.copy()
        bad[:, v] *= 1.0 + PERTURBATION
        assert not hexmap.is_birational(corners, bad).any()
        sv = np.linalg.svd(hw.rank_condition_matrices(corners, bad), compute_uv=False)
        assert (sv[..., 1] > 1e3 * RANK_RTOL * sv[..., 0]).any(axis=(1)).all()
        with pytest.raises(NotBirationalError, match=r"not birational for 16 cell\(s\)"):
            hexmap.inverse(corners, bad, corners[:, 0])
    # Only the perturbed cell is named.
    bad = w.copy()
    bad[5, 6] *= 1.0 + PERTURBATION
    with pytest.raises(NotBirationalError, match=r"1 cell\(s\) \(first ids: \[5\]\)"):
        hexmap.inverse(corners, bad, corners[:, 0])


# -- strategies -----------------------------------------------------------------------------

@pytest.mark.parametrize("family", cells.FAMILIES)
def test_explicit_free_weights_are_kept_and_follow_theorem2(family):
    rng = np.random.default_rng(4)
    corners = cells.family_corners(family, rng, N)
    free = cells.random_free(rng, N)
    r = hw.hexahedral_weights(corners, free=free)
    np.testing.assert_allclose(r.weights[:, [0, 1, 3, 4]], free, rtol=WEIGHT_RTOL, atol=0)
    d, _ = hw.cell_determinants(corners)
    np.testing.assert_allclose(r.weights, theorem2(d, free), rtol=WEIGHT_RTOL, atol=0)
    # The same free weights for every cell, shape (4,), equals the broadcast (n, 4).
    one = hw.hexahedral_weights(corners, free=free[0])
    two = hw.hexahedral_weights(corners, free=np.broadcast_to(free[0], (N, 4)))
    np.testing.assert_array_equal(one.weights, two.weights)
    unit = hw.hexahedral_weights(corners, strategy="unit")
    np.testing.assert_array_equal(unit.weights, hw.hexahedral_weights(corners, free=np.ones(4))
                                  .weights)


@pytest.mark.parametrize("family", cells.FAMILIES)
def test_closest_minimises_the_log_weights(family):
    rng = np.random.default_rng(5)
    corners = cells.family_corners(family, rng, N)
    r = hw.hexahedral_weights(corners, strategy="closest")
    lw = np.log(r.weights)
    # Normal equations of min sum (log w)^2 over the 4 free numbers: X^T log w = 0.
    assert np.abs(lw @ hw.DESIGN).max() <= INTERACTION_ROUNDOFF * 8
    # ... and no other birational choice is closer to 1: try random ones.
    other = np.log(hw.hexahedral_weights(corners, free=cells.random_free(rng, N, 2.0)).weights)
    assert ((lw ** 2).sum(axis=1) <= (other ** 2).sum(axis=1) + 1e-12).all()


def test_closest_is_all_ones_on_parallelepipeds():
    # An affine image of a cube: |D| is the same at every corner, so the closest weights are
    # exactly 1 and the map is the ordinary trilinear (here affine) one.
    rng = np.random.default_rng(6)
    a = np.stack([cells.random_affine(rng) for _ in range(N)])
    corners = np.einsum("nij,vj->nvi", a, ref.IJK.astype(float)) + rng.normal(size=(N, 1, 3))
    r = hw.hexahedral_weights(corners)
    np.testing.assert_allclose(r.weights, 1.0, rtol=WEIGHT_RTOL)
    np.testing.assert_allclose(np.stack([r.alpha, r.beta, r.gamma]), -1.0, rtol=WEIGHT_RTOL)


# -- invariances ----------------------------------------------------------------------------

@given(seed=st.integers(0, 2**32 - 1), family=st.sampled_from(cells.FAMILIES))
@settings(max_examples=15, deadline=None, derandomize=True)
def test_weights_do_not_depend_on_plane_scaling(seed, family):
    # Scaling plane a by lambda (any sign) scales every D it enters by lambda; Theorem 2's
    # weights for given free weights do not change (the scale cancels through alpha, ...).
    rng = np.random.default_rng(seed)
    corners = cells.family_corners(family, rng, 8)
    _, _, planes = hw.cell_determinants(corners, planes=True)
    lam = np.exp(rng.uniform(-3, 3, (8, 6))) * rng.choice([-1.0, 1.0], (8, 6))
    scaled = cells.plane_determinants(planes * lam[:, :, None])
    d = cells.plane_determinants(planes)
    free = cells.random_free(rng, 8)
    # Rounding the scaled normals perturbs them by ~eps; D of a flat cell is a determinant
    # of nearly coplanar normals and amplifies that by its condition number.
    rtol = np.maximum(WEIGHT_RTOL, DET_ULPS * EPS * cells.determinant_condition(planes))
    assert_rel_close(theorem2(scaled, free), theorem2(d, free), rtol)
    # hexmap computes D from the edges at each corner (weights.corner_determinants): the
    # same number for exactly planar faces; for faces planar only within tolerance (the
    # 'far' family is rounded at 1e6) the two differ by O(warp).  The library follows its
    # formula exactly:
    np.testing.assert_allclose(hw.hexahedral_weights(corners, free=free).weights,
                               theorem2(hw.corner_determinants(corners), free),
                               rtol=WEIGHT_RTOL)


@given(seed=st.integers(0, 2**32 - 1), family=st.sampled_from(WELL_SHAPED),
       strategy=st.sampled_from(["unit", "closest", "explicit"]))
@settings(max_examples=20, deadline=None, derandomize=True)
def test_weights_invariant_under_affine_maps(seed, family, strategy):
    # With unit normals, x -> A x + b turns D into det(A^-T) D / (|A^-T n_sigma_i|
    # |A^-T n_tau_j| |A^-T n_nu_k|): a product of one factor per plane, which the free-weight
    # normalisation absorbs.  So for the same free weights, and for `closest` (its weights
    # are exp((I - P) log|D|), and log|D| only changes by a log-affine term), the 8 weights
    # are the same for the cell and its image (det A > 0 keeps the orientation).
    rng = np.random.default_rng(seed)
    corners = cells.family_corners(family, rng, 8)
    a = cells.random_affine(rng)
    image = corners @ a.T + rng.normal(size=3) * 10
    free = cells.random_free(rng, 8)
    kw = dict(free=free) if strategy == "explicit" else STRATEGY_KW[strategy]
    w0 = hw.hexahedral_weights(corners, **kw)
    w1 = hw.hexahedral_weights(image, **kw)
    assert w1.valid.all()
    np.testing.assert_allclose(w1.weights, w0.weights, rtol=AFFINE_RTOL)
    # (alpha, beta, gamma are not invariant: they go with unit-normal planes, whose scale the
    # map changes; the inverse map itself is, see test_mapping.)


# -- projective images of boxes -------------------------------------------------------------

@given(seed=st.integers(0, 2**32 - 1), ratio=st.floats(3.0, 10.0))
@settings(max_examples=15, deadline=None, derandomize=True)
def test_projective_box_weights_are_the_denominators(seed, ratio):
    boxes = cells.ProjectiveBoxes(np.random.default_rng(seed), 10, ratio=ratio)
    den = boxes.denominators()
    assert den.min(axis=1) == pytest.approx(1.0) and den.max() == pytest.approx(ratio)
    _, _, planes = hw.cell_determinants(boxes.corners, planes=True)
    # strong perspective makes flat cells, whose D's carry eps * condition of round-off
    tol = np.maximum(INTERACTION_ROUNDOFF, DET_ULPS * EPS * cells.determinant_condition(planes))
    for strategy in ("unit", "closest"):
        w = hw.hexahedral_weights(boxes.corners, strategy=strategy).weights
        # up to the free-weight normalisation: log(w / den) is affine in (i, j, k)
        r = np.log(w / den)
        assert (np.abs(r - r @ hw.AFFINE_PROJECTOR.T).max(axis=1) <= tol).all()
    # with the denominators' own free weights, exactly the denominators
    w = hw.hexahedral_weights(boxes.corners, free=den[:, [0, 1, 3, 4]]).weights
    assert_rel_close(w, den, np.maximum(WEIGHT_RTOL, tol))
    assert hexmap.is_birational(boxes.corners, den).all()


# Regression: D of flat cells was once a determinant of nearly coplanar unit normals, and
# the exact weights of thin cells were refused; weights.corner_determinants fixed it.
@pytest.mark.parametrize("aspect", [1e-3])
def test_exact_weights_of_thin_projective_boxes_are_birational(aspect):
    rng = np.random.default_rng(0)
    boxes = cells.ProjectiveBoxes(rng, 300, ratio=5.0)
    corners = cells.squeeze(boxes.corners, rng, aspect)   # affine: same denominators
    assert geometry.classify_cells(corners).config1.all()
    assert hexmap.is_birational(corners, boxes.denominators()).all()


# -- refusals -------------------------------------------------------------------------------

def bad_cells():
    """One cell of each non-Configuration-1 class, labelled."""
    cube = ref.IJK.astype(float)
    nonplanar = cube.copy()
    nonplanar[6] += [0.0, 0.0, 0.2]
    nonconvex = cube.copy()          # every face planar, corner 6 dips below nu0
    nonconvex[4:, 2] = 2.0 - 1.25 * cube[4:, 0] - 1.25 * cube[4:, 1]
    inverted = cube[[0, 3, 2, 1, 4, 7, 6, 5]]
    degenerate = cube.copy()
    degenerate[[4, 5, 6, 7]] = cube[[0, 1, 2, 3]]
    collapsed = cube.copy()
    collapsed[1] = collapsed[0]
    return {"nonplanar": nonplanar, "nonconvex": nonconvex, "inverted": inverted,
            "degenerate": degenerate, "collapsed": collapsed}


@pytest.mark.parametrize("name", list(bad_cells()))
@pytest.mark.parametrize("strategy", ["unit", "closest", "explicit"])
def test_non_config1_cells_are_flagged_with_nan(name, strategy):
    rng = np.random.default_rng(7)
    good = cells.family_corners("planar", rng, 3)
    corners = np.concatenate([good[:1], bad_cells()[name][None], good[1:]])
    assert not geometry.classify_cells(corners[1:2]).config1[0]
    kw = dict(free=np.full(4, 2.0)) if strategy == "explicit" else STRATEGY_KW[strategy]
    r = hw.hexahedral_weights(corners, **kw)
    np.testing.assert_array_equal(r.valid, [True, False, True, True])
    assert np.isnan(r.weights[1]).all()
    assert np.isnan([r.alpha[1], r.beta[1], r.gamma[1]]).all()
    # The valid cells are unaffected by their invalid neighbour in the batch.
    alone = hw.hexahedral_weights(good, **kw)
    np.testing.assert_array_equal(r.weights[[0, 2, 3]], alone.weights)
    assert not hexmap.is_birational(corners, np.ones((4, 8)))[1]
    assert hw.interaction_terms(corners, np.ones((4, 8)))[1] == np.inf


def test_empty_input():
    r = hw.hexahedral_weights(np.zeros((0, 8, 3)))
    assert r.weights.shape == (0, 8) and r.valid.shape == (0,)


@pytest.mark.parametrize("shape", [(2, 8, 2), (2, 7, 3), (8, 3), (2, 8, 3, 1)])
def test_bad_corner_shapes(shape):
    with pytest.raises(InvalidArgumentError, match=r"`corners` must have shape \(n, 8, 3\)"):
        hw.hexahedral_weights(np.zeros(shape))
    with pytest.raises(InvalidArgumentError, match=r"`corners` must have shape"):
        hexmap.is_birational(np.zeros(shape), np.ones((2, 8)))


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_corners(value):
    corners = cells.family_corners("planar", np.random.default_rng(8), 3)
    corners[2, 5, 1] = value
    with pytest.raises(InvalidArgumentError, match=r"NaN or infinite coordinates in cells \[2\]"):
        hw.hexahedral_weights(corners)


@pytest.mark.parametrize("free", [np.ones(3), np.ones((2, 4)), np.ones((5, 8))])
def test_bad_free_shapes(free):
    corners = cells.family_corners("planar", np.random.default_rng(9), 5)
    with pytest.raises(InvalidArgumentError, match=r"`free` must have shape \(4,\) or \(n, 4\)"):
        hw.hexahedral_weights(corners, free=free)


@pytest.mark.parametrize("free", ["abc", [1, None, 1, "x"]])
def test_non_numeric_free_is_refused(free):
    # was a bare ValueError / TypeError from np.asarray (found by QA sweep 2)
    corners = cells.family_corners("planar", np.random.default_rng(9), 5)
    with pytest.raises(InvalidArgumentError, match=r"`free` must be 4 numbers"):
        hw.hexahedral_weights(corners, free=free)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf])
def test_free_must_be_positive_and_finite(bad):
    corners = cells.family_corners("planar", np.random.default_rng(10), 5)
    free = np.ones((5, 4))
    free[3, 2] = bad
    with pytest.raises(InvalidArgumentError, match=r"`free` weights must be finite and > 0"):
        hw.hexahedral_weights(corners, free=free)
    with pytest.raises(InvalidArgumentError, match=r"`free` weights must be finite and > 0"):
        hw.hexahedral_weights(corners, free=free[3])


def test_unknown_and_conforming_strategies():
    corners = cells.family_corners("planar", np.random.default_rng(11), 2)
    with pytest.raises(InvalidArgumentError, match=r"`strategy` must be one of .*'nearest'"):
        hw.hexahedral_weights(corners, strategy="nearest")
    with pytest.raises(InvalidArgumentError, match=r"conforming_weights\(points, cells\)"):
        hw.hexahedral_weights(corners, strategy="conforming")


def test_is_birational_and_conforming_and_assign_validate_their_arguments():
    # is_birational with (3, 8) weights for 5 cells: a numpy broadcast error;
    # conforming_weights with ids past the points: an IndexError; assign_weights(theorem=2):
    # refused as "must be one of ('2', 'auto')" (found by QA sweep 2).
    from hexmap.meshing.samples import projective_grid
    corners = cells.family_corners("planar", np.random.default_rng(9), 5)
    with pytest.raises(InvalidArgumentError, match=r"`weights` must have shape \(5, 8\)"):
        hexmap.is_birational(corners, np.ones((3, 8)))
    mesh, _ = projective_grid((2, 2, 1))
    with pytest.raises(InvalidArgumentError, match="point ids outside"):
        hexmap.conforming_weights(mesh.points, mesh.cells + mesh.n_points)
    assert (hexmap.assign_weights(mesh, theorem=2).theorem == 2).all()
    assert hexmap.conforming_weights(mesh.points, mesh.cells, theorem=2).valid.all()


def test_float32_corners_say_why_they_get_no_weights():
    # before: all-NaN weights, valid False everywhere, and no word about the cause
    import warnings

    from hexmap.meshing.samples import box_grid, projective_grid
    from hexmap.tolerances import TOL
    mesh, _ = projective_grid((3, 3, 3), seed=1)
    c32 = mesh.corners.astype(np.float32)
    with pytest.warns(UserWarning, match=r"corners are float32.*27 of 27 cells got no weights"
                                         r" \(valid False\), 27 of them only for that.*"
                                         r"planarity=1e-06"):
        res = hexmap.hexahedral_weights(c32)
    assert not res.valid.any()
    warped = box_grid((2, 1, 1))
    pts = warped.points.copy()
    pts[warped.cells[1, 6]] += 0.2                          # really warped, in float64 too
    w32 = pts[warped.cells].astype(np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                      # no warning where it is not so
        assert hexmap.hexahedral_weights(c32, tol=TOL.with_(planarity=1e-6)).valid.all()
        assert hexmap.hexahedral_weights(mesh.corners).valid.all()
        assert hexmap.hexahedral_weights(w32).valid.tolist() == [True, False]


# -- extreme scales ---------------------------------------------------------------------------

@pytest.mark.parametrize("scale", [2.0 ** -200, 1e-60, 1e60, 2.0 ** 200])
@pytest.mark.parametrize("compiled", [False, True])
def test_weights_of_very_small_and_very_large_cells(scale, compiled):
    # D is of degree 0 in the edges but was computed as det^2 / (three cross norms), of
    # degree 6: cells with edges below ~1e-51 or beyond ~1e51 got 0 / 0 or inf / inf, so
    # hexahedral_weights said valid with NaN weights (and theorem 2 from assign_weights)
    # while check_mesh said every cell was Configuration 1.  The edges are now scaled by a
    # power of 2 first: exact, so a power-of-2 scale gives the very same bits.
    mesh, _ = projective_grid((3, 2, 2), seed=5)
    d0 = hw.corner_determinants(mesh.corners, compiled=compiled)
    d = hw.corner_determinants(mesh.corners * scale, compiled=compiled)
    exact = np.log2(scale) == np.round(np.log2(scale))
    if exact:
        np.testing.assert_array_equal(d, d0)
    else:
        np.testing.assert_allclose(d, d0, rtol=1e-13)
    w0 = hw.hexahedral_weights(mesh.corners).weights
    res = hw.hexahedral_weights(mesh.corners * scale)
    assert res.valid.all() and np.isfinite(res.weights).all()
    np.testing.assert_allclose(res.weights, w0, rtol=1e-13)
    if compiled:        # the one-pass kernel of hexahedral_weights on >= 20,000 cells
        pts, cl = hw.corner_rows(mesh.corners * scale)
        wc = hw.compiled_weights(pts, cl, np.ones(mesh.n_cells, bool)).weights
        np.testing.assert_allclose(wc, w0, rtol=1e-13)
    loc = hexmap.Locator(hexmap.Mesh(mesh.points * scale, mesh.cells))
    assert loc.exact.all()

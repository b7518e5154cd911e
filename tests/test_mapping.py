"""Property tests for hexmap.cell.mapping: round trips, corners, projective oracles, Jacobian,
affine and translation invariance, CellMaps, refusals."""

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
from hexmap.cell.mapping import CellMaps
from hexmap.errors import InvalidArgumentError, NotBirationalError

EPS = np.finfo(np.float64).eps

# Tolerances.  A point x is only known to about eps * max(|x|, size) (its representation);
# the reference coordinates move by that times |J^-1|, so every stu comparison is made
# relative to  kappa = |J^-1|_2 * size  (1 for a unit cube, large for thin cells and strong
# perspective) and to the position  scale = 1 + |x| / size  (1e6 for the far family).

#: Round trip inverse(forward(stu)) in units of eps * kappa * scale: the forward sum, the
#: plane evaluations and the quotient (3.11), ~20 roundings; measured <= 280 on all families over 200 seeds
#: (thin/stretched flat cells included: their D's are nearly singular determinants).
ROUNDTRIP_ULPS = 1024

#: The project's absolute target: round trips exact to 1e-12 wherever the cell is not
#: ill-conditioned (kappa <= KAPPA_WELL) and near the origin; measured <= 8.2e-13 over 200
#: seeds (planar family).  At kappa ~1e3 the error is eps * kappa * ~280 ~ 4e-12 (stretched
#: cells, measured 3.6e-12), so the absolute target is only asserted up to kappa 1e2.
ROUNDTRIP_ABS = 1e-12
KAPPA_WELL = 1e2

#: forward(inverse(x)) relative to the cell size, in units of eps * cond(J) * scale (the stu
#: error above mapped back through J); measured <= 30.
FORWARD_ULPS = 1024

#: Central finite differences with step H in stu: truncation H^2 |phi'''| / 6 (phi''' of a
#: ratio-10 perspective map is ~10^3 |J|) plus rounding eps |x| / H: ~1e-7 relative to |J|.
H = 1e-5
JACOBIAN_RTOL = 1e-6

#: Far from the origin (1e6): ulp(1e6) = 1.2e-10 is the input representation limit of every
#: coordinate; for cells of size 1 there, stu cannot be known better than ulp(1e6) * kappa
#: (kappa = |J^-1| size): FAR_ULPS of that (measured <= 0.55).  The well-shaped cells used
#: (tet-split of tets with quality >= 0.3, kappa <= 15) then stay within 1e-9 (measured 5e-10).
FAR_ULPS = 4
FAR_STU = 1e-9

N = 60


def kappas(corners, weights, stu):
    """``(k,)`` kappa = |J^-1|_2 * size, ``(k,)`` cond(J), ``(k,)`` scale = 1 + |x0| / size."""
    jac = hexmap.jacobian(corners, weights, stu)
    sv = np.linalg.svd(jac, compute_uv=False)
    size = geometry.cell_sizes(corners - corners[:, :1])
    scale = 1.0 + np.linalg.norm(corners[:, 0], axis=1) / size
    return size / sv[:, -1], sv[:, 0] / sv[:, -1], scale


def weights_for(corners, strategy, rng):
    if strategy == "explicit":
        return hw.hexahedral_weights(corners, free=cells.random_free(rng, len(corners))).weights
    return hw.hexahedral_weights(corners, strategy=strategy).weights


def assert_within(err, tol, what):
    worst = np.max(err / tol)
    assert worst <= 1.0, f"{what}: error {worst:.3g} x tolerance (max error {err.max():.3g})"


# -- round trips ----------------------------------------------------------------------------

@pytest.mark.parametrize("family", cells.FAMILIES)
@pytest.mark.parametrize("strategy", ["unit", "closest", "explicit"])
def test_inverse_of_forward(family, strategy):
    rng = np.random.default_rng(zlib.crc32(repr((family, strategy, 1)).encode()))
    corners = cells.family_corners(family, rng, N)
    w = weights_for(corners, strategy, rng)
    stu = cells.random_stu(rng, N)
    back = hexmap.inverse(corners, w, hexmap.forward(corners, w, stu))
    err = np.abs(back - stu).max(axis=1)
    kappa, _, scale = kappas(corners, w, stu)
    assert_within(err, ROUNDTRIP_ULPS * EPS * kappa * scale, "inverse(forward(stu))")
    if family != "far":
        well = kappa <= KAPPA_WELL
        assert well.sum() >= N // 3 or family in ("thin", "stretched")
        assert (err[well] <= ROUNDTRIP_ABS).all(), err[well].max()


@pytest.mark.parametrize("family", cells.FAMILIES)
@pytest.mark.parametrize("strategy", ["unit", "closest", "explicit"])
def test_forward_of_inverse_inside(family, strategy):
    rng = np.random.default_rng(zlib.crc32(repr((family, strategy, 2)).encode()))
    corners = cells.family_corners(family, rng, N)
    w = weights_for(corners, strategy, rng)
    x = cells.random_inside_points(rng, corners)
    stu = hexmap.inverse(corners, w, x)
    kappa, cond, scale = kappas(corners, w, np.clip(stu, 0, 1))
    slack = ROUNDTRIP_ULPS * EPS * kappa * scale
    assert ((stu >= -slack[:, None]) & (stu <= 1 + slack[:, None])).all()   # inside
    size = geometry.cell_sizes(corners - corners[:, :1])
    err = np.linalg.norm(hexmap.forward(corners, w, stu) - x, axis=1) / size
    assert_within(err, FORWARD_ULPS * EPS * cond * scale, "forward(inverse(x))")


@given(seed=st.integers(0, 2**32 - 1), family=st.sampled_from(cells.FAMILIES),
       strategy=st.sampled_from(["unit", "closest", "explicit"]),
       margin=st.sampled_from([0.0, 0.3]))
@settings(max_examples=25, deadline=None, derandomize=True)
def test_round_trip_hypothesis(seed, family, strategy, margin):
    rng = np.random.default_rng(seed)
    corners = cells.family_corners(family, rng, 6)
    w = weights_for(corners, strategy, rng)
    stu = cells.random_stu(rng, 6, margin=margin)
    err = np.abs(hexmap.inverse(corners, w, hexmap.forward(corners, w, stu)) - stu).max(axis=1)
    kappa, _, scale = kappas(corners, w, stu)
    assert_within(err, ROUNDTRIP_ULPS * EPS * kappa * scale, "inverse(forward(stu))")


@pytest.mark.parametrize("family", cells.FAMILIES)
def test_corners_map_to_corners(family):
    rng = np.random.default_rng(12)
    corners = cells.family_corners(family, rng, N)
    w = weights_for(corners, "explicit", rng)
    size = geometry.cell_sizes(corners - corners[:, :1])
    for v in range(8):
        stu = np.broadcast_to(ref.IJK[v].astype(float), (N, 3))
        x = hexmap.forward(corners, w, stu)
        # B is exactly 0 or 1 at a corner: only the local-frame shift rounds.
        scale = 1.0 + np.linalg.norm(corners[:, 0], axis=1) / size
        err = np.linalg.norm(x - corners[:, v], axis=1) / size
        assert_within(err, 4 * EPS * scale, f"forward at corner {v}")
        kappa, _, scale = kappas(corners, w, stu)
        err = np.abs(hexmap.inverse(corners, w, corners[:, v]) - ref.IJK[v]).max(axis=1)
        assert_within(err, ROUNDTRIP_ULPS * EPS * kappa * scale, f"inverse at corner {v}")


# -- projective images of boxes: exact oracle ---------------------------------------------

def mobius_inverse(sigma, a):
    """Inverse of the reparametrization ``m_a(s) = a s / ((1 - s) + a s)`` of [0, 1]."""
    return sigma / (a * (1.0 - sigma) + sigma)


@given(seed=st.integers(0, 2**32 - 1), ratio=st.floats(3.0, 10.0),
       strategy=st.sampled_from(["unit", "closest", "explicit"]))
@settings(max_examples=15, deadline=None, derandomize=True)
def test_projective_box_inverse_is_the_projective_inverse(seed, ratio, strategy):
    rng = np.random.default_rng(seed)
    boxes = cells.ProjectiveBoxes(rng, 10, ratio=ratio)
    den = boxes.denominators()
    size = geometry.cell_sizes(boxes.corners - boxes.corners[:, :1])
    # With the denominators as weights the rational map *is* the projective map ...
    stu = cells.random_stu(rng, 10)
    kappa, cond, _ = kappas(boxes.corners, den, stu)
    err = np.linalg.norm(hexmap.forward(boxes.corners, den, stu)
                         - boxes.forward(stu[:, None])[:, 0], axis=1) / size
    assert_within(err, FORWARD_ULPS * EPS * cond, "forward vs projective map")
    # ... and its closed-form inverse is the projective inverse.
    y = cells.random_inside_points(rng, boxes.corners)
    exact = boxes.inverse(y[:, None])[:, 0]
    kappa, _, _ = kappas(boxes.corners, den, np.clip(exact, 0, 1))
    err = np.abs(hexmap.inverse(boxes.corners, den, y) - exact).max(axis=1)
    assert_within(err, ROUNDTRIP_ULPS * EPS * kappa, "inverse vs projective inverse")
    # Other birational weights den * c a^i b^j g^k reparametrize each axis by a Moebius map:
    # phi_w(s, t, u) = phi_den(m_a(s), m_b(t), m_g(u)), so the inverse is m^-1 of the
    # projective inverse.
    w = weights_for(boxes.corners, strategy, rng)
    r = w / den
    abg = r[:, [1, 3, 4]] / r[:, [0]]
    err = np.abs(hexmap.inverse(boxes.corners, w, y) - mobius_inverse(exact, abg)).max(axis=1)
    assert_within(err, 4 * ROUNDTRIP_ULPS * EPS * kappa, "inverse vs reparametrized inverse")


# -- level sets -----------------------------------------------------------------------------

@pytest.mark.parametrize("family", ["projective", "planar", "tetsplit"])
def test_level_sets_are_planes(family):
    # s = const is a plane of the pencil sigma0, sigma1 (docs/theory.md): points with one fixed
    # reference coordinate are coplanar, although the map is not affine.
    rng = np.random.default_rng(13)
    corners = cells.family_corners(family, rng, 10)
    w = weights_for(corners, "explicit", rng)
    size = geometry.cell_sizes(corners - corners[:, :1])
    for axis in range(3):
        stu = cells.random_stu(rng, 10, 12)
        stu[:, :, axis] = rng.uniform(0, 1, (10, 1))
        x = hexmap.forward(np.repeat(corners, 12, axis=0), np.repeat(w, 12, axis=0),
                           stu.reshape(-1, 3)).reshape(10, 12, 3)
        x = x - x.mean(axis=1, keepdims=True)
        sv = np.linalg.svd(x, compute_uv=False)
        assert (sv[:, 2] / size <= 1e3 * EPS).all(), (sv[:, 2] / size).max()
        assert (sv[:, 1] / size > 1e-3).all()     # and not a line


# -- Jacobian -------------------------------------------------------------------------------

@pytest.mark.parametrize("family", ["projective", "planar", "tetsplit", "thin", "stretched"])
def test_jacobian_matches_central_differences(family):
    rng = np.random.default_rng(14)
    corners = cells.family_corners(family, rng, N)
    w = weights_for(corners, "explicit", rng)
    stu = cells.random_stu(rng, N, margin=H)
    jac = hexmap.jacobian(corners, w, stu)
    fd = np.empty_like(jac)
    for a in range(3):
        step = np.zeros(3)
        step[a] = H
        fd[:, :, a] = (hexmap.forward(corners, w, stu + step)
                       - hexmap.forward(corners, w, stu - step)) / (2 * H)
    err = np.linalg.norm(jac - fd, axis=(1, 2)) / np.linalg.norm(jac, axis=(1, 2))
    assert (err <= JACOBIAN_RTOL).all(), err.max()


@pytest.mark.parametrize("family", cells.FAMILIES)
def test_jacobian_determinant_positive(family):
    rng = np.random.default_rng(15)
    corners = cells.family_corners(family, rng, N)
    w = weights_for(corners, "explicit", rng)
    pts = np.concatenate([cells.random_stu(rng, N, 20),
                          np.broadcast_to(ref.IJK.astype(float), (N, 8, 3))], axis=1)
    k = pts.shape[1]
    jac = hexmap.jacobian(np.repeat(corners, k, axis=0), np.repeat(w, k, axis=0),
                          pts.reshape(-1, 3))
    assert (np.linalg.det(jac) > 0).all()


# -- invariance -----------------------------------------------------------------------------

@given(seed=st.integers(0, 2**32 - 1), family=st.sampled_from(["projective", "planar",
                                                                 "tetsplit"]),
       strategy=st.sampled_from(["unit", "closest"]))
@settings(max_examples=20, deadline=None, derandomize=True)
def test_inverse_commutes_with_affine_maps(seed, family, strategy):
    rng = np.random.default_rng(seed)
    corners = cells.family_corners(family, rng, 8)
    a = cells.random_affine(rng)
    b = rng.normal(size=3) * 5
    image = corners @ a.T + b
    x = cells.random_inside_points(rng, corners)
    stu0 = hexmap.inverse(corners, weights_for(corners, strategy, rng), x)
    w1 = weights_for(image, strategy, rng)
    stu1 = hexmap.inverse(image, w1, x @ a.T + b)
    kappa, _, scale = kappas(image, w1, np.clip(stu0, 0, 1))
    # the image's coordinates are rounded once more (|A| ~ 3): a factor 4 on the tolerance
    assert_within(np.abs(stu1 - stu0).max(axis=1), 4 * ROUNDTRIP_ULPS * EPS * kappa * scale,
                  "stu(A x + b) vs stu(x)")


def test_results_do_not_depend_on_position():
    rng = np.random.default_rng(16)
    corners = cells.tetsplit_corners(rng, N, min_quality=0.3)
    corners /= geometry.cell_sizes(corners - corners[:, :1])[:, None, None]   # size 1
    shift = cells.far_offsets(rng, N)
    far = corners + shift[:, None, :]
    w0 = hw.hexahedral_weights(corners).weights
    w1 = hw.hexahedral_weights(far).weights
    # the shifted corners carry ulp(1e6) = 1.2e-10 of rounding, relative to cells of size
    # ~1: the weights move by about that (times the determinants' condition, <= 10 here)
    np.testing.assert_allclose(w1, w0, rtol=1e3 * FAR_STU)
    stu = cells.random_stu(rng, N)
    x0 = hexmap.forward(corners, w0, stu)
    x1 = hexmap.forward(far, w1, stu)
    assert np.abs(x1 - shift - x0).max() <= FAR_STU
    kappa = kappas(corners, w0, stu)[0]
    for x in (x1, x0 + shift):
        err = np.abs(hexmap.inverse(far, w1, x) - stu).max(axis=1)
        assert_within(err, FAR_ULPS * np.spacing(cells.FAR) * kappa, "stu far from the origin")
        assert err.max() <= FAR_STU
    j0 = hexmap.jacobian(corners, w0, stu)
    j1 = hexmap.jacobian(far, w1, stu)
    assert np.abs(j1 - j0).max() <= 1e2 * FAR_STU


# -- CellMaps -------------------------------------------------------------------------------

def test_cell_maps_agree_with_one_shot_functions():
    rng = np.random.default_rng(17)
    corners = cells.family_corners("planar", rng, 10)
    w = weights_for(corners, "explicit", rng)
    maps = CellMaps(corners, w)
    assert maps.n_cells == 10
    assert (maps.abg < 0).all()
    ids = rng.integers(0, 10, 50)
    stu = cells.random_stu(rng, 50)
    x = maps.forward(stu, ids)
    np.testing.assert_array_equal(x, hexmap.forward(corners[ids], w[ids], stu))
    np.testing.assert_array_equal(maps.inverse(x, ids), hexmap.inverse(corners[ids], w[ids], x))
    np.testing.assert_array_equal(maps.jacobian(stu, ids),
                                  hexmap.jacobian(corners[ids], w[ids], stu))
    # face-plane distances: positive inside, zero on the faces of the corners
    assert (maps.plane_values(x, ids) > 0).all()
    v = maps.plane_values(corners[:, 6], None)              # corner 6 = (1, 1, 1)
    size = geometry.cell_sizes(corners - corners[:, :1])
    assert (np.abs(v[:, [1, 3, 5]]) <= 1e3 * EPS * size[:, None]).all()
    assert (v[:, [0, 2, 4]] > 0).all()


# -- refusals -------------------------------------------------------------------------------

def test_inverse_refuses_cells_outside_configuration1():
    cube = ref.IJK.astype(float)
    warped = cube.copy()
    warped[6, 2] += 0.3
    with pytest.raises(NotBirationalError, match=r"outside Configuration 1"):
        hexmap.inverse(warped[None], np.ones((1, 8)), np.full((1, 3), 0.5))
    with pytest.raises(NotBirationalError, match=r"first ids: \[0\]"):
        CellMaps(warped[None], np.ones((1, 8)))


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan])
def test_inverse_refuses_non_positive_weights(bad):
    corners = cells.family_corners("planar", np.random.default_rng(18), 3)
    w = hw.hexahedral_weights(corners).weights
    w[1, 2] = bad
    with pytest.raises(NotBirationalError, match=r"1 cell\(s\) \(first ids: \[1\]\)"):
        hexmap.inverse(corners, w, corners[:, 0])


def test_bad_shapes():
    corners = cells.family_corners("planar", np.random.default_rng(19), 3)
    w = hw.hexahedral_weights(corners).weights
    stu = np.full((3, 3), 0.5)
    with pytest.raises(InvalidArgumentError, match=r"`weights` must have shape \(3, 8\)"):
        hexmap.forward(corners, w[:, :7], stu)
    with pytest.raises(InvalidArgumentError, match=r"`weights` must have shape \(3, 8\)"):
        hexmap.inverse(corners, w[:2], stu)
    with pytest.raises(InvalidArgumentError, match=r"`stu` must have shape \(3, 3\)"):
        hexmap.forward(corners, w, stu[:, :2])
    with pytest.raises(InvalidArgumentError, match=r"`stu` must have shape \(3, 3\)"):
        hexmap.jacobian(corners, w, stu[:2])
    with pytest.raises(InvalidArgumentError, match=r"`points` must have shape \(k, 3\)"):
        hexmap.inverse(corners, w, stu[:, :2])
    with pytest.raises(InvalidArgumentError, match=r"`corners` must have shape \(n, 8, 3\)"):
        hexmap.forward(corners[:, :6], w, stu)
    maps = CellMaps(corners, w)
    with pytest.raises(InvalidArgumentError, match=r"without `cell_ids`, one row per cell"):
        maps.inverse(np.zeros((5, 3)))
    with pytest.raises(InvalidArgumentError, match=r"`cell_ids` must be an integer array of "
                                                   r"shape \(2,\)"):
        maps.forward(stu[:2], np.array([0.0, 1.0]))
    with pytest.raises(InvalidArgumentError, match=r"`cell_ids` must be an integer array"):
        maps.forward(stu[:2], np.array([0, 1, 2]))
    with pytest.raises(InvalidArgumentError, match=r"`cell_ids` must lie in 0..2; got 0..3"):
        maps.inverse(stu[:2], np.array([0, 3]))
    with pytest.raises(InvalidArgumentError, match=r"`cell_ids` must lie in 0..2; got -1..1"):
        maps.jacobian(stu[:2], np.array([-1, 1]))


def test_outside_points_get_coordinates_outside_the_unit_cube():
    rng = np.random.default_rng(20)
    corners = cells.family_corners("tetsplit", rng, 10)
    w = hw.hexahedral_weights(corners).weights
    stu = cells.random_stu(rng, 10) + np.array([1.2, 0, 0])     # beyond s = 1
    # the rational map extends outside the cube; its inverse continues it
    x = hexmap.forward(corners, w, stu)
    back = hexmap.inverse(corners, w, x)
    assert (back[:, 0] > 1).all()
    np.testing.assert_allclose(back, stu, rtol=0, atol=1e-9)


def test_theorem3_weights_refusal_names_the_locator():
    # hexmap.inverse of a cubed-sphere shell with the weights assign_weights calls valid
    # (Theorem 3) said only "compute them with hexmap weights", which gives the same
    # weights again (found by QA sweep 2).
    from hexmap.meshing.shell import cubed_sphere
    mesh = cubed_sphere(2, 1)
    r = hexmap.assign_weights(mesh)
    assert (r.theorem == 3).all() and r.valid.all()
    x = hexmap.forward(mesh.corners, r.weights, np.full((mesh.n_cells, 3), 0.5))
    with pytest.raises(hexmap.NotBirationalError, match="Theorem 3 .* hexmap.Locator"):
        hexmap.inverse(mesh.corners, r.weights, x)
    res = hexmap.Locator(mesh, weights=r.weights).locate(x)
    np.testing.assert_allclose(res.stu, 0.5, atol=1e-12)


@pytest.mark.parametrize("arg", ["corners", "weights", "stu"])
@pytest.mark.parametrize("dtype", [complex, bool, object])
def test_entry_points_refuse_non_real_dtypes(arg, dtype):
    # complex corners, weights or coordinates lost their imaginary part with a
    # ComplexWarning, booleans and objects were taken as numbers: silently other cells
    corners = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                         [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]], dtype=float)
    weights = hexmap.hexahedral_weights(corners).weights
    args = {"corners": corners, "weights": weights, "stu": np.full((1, 3), 0.25)}
    args[arg] = args[arg].astype(dtype)
    with pytest.raises(InvalidArgumentError, match=f"`{arg}` must be a float or integer"):
        hexmap.forward(args["corners"], args["weights"], args["stu"])
    if arg != "stu":
        with pytest.raises(InvalidArgumentError, match=f"`{arg}` must be a float or integer"):
            hexmap.inverse(args["corners"], args["weights"], np.full((1, 3), 0.25))
    if arg == "corners":
        with pytest.raises(InvalidArgumentError, match="`corners` must be a float or integer"):
            hexmap.hexahedral_weights(args["corners"])


def test_forward_refuses_weights_that_are_not_positive():
    # All-zero (or negative) weights gave NaN points with numpy's RuntimeWarning, or points
    # on the wrong side of the cell; NaN rows (cells with no weights) still give NaN
    import warnings

    from hexmap.errors import InvalidArgumentError
    from hexmap.meshing.samples import box_grid
    corners = box_grid((2, 1, 1)).corners
    stu = np.full((2, 3), 0.5)
    w = np.ones((2, 8))
    for bad in (0.0, -1.0):
        w2 = w.copy()
        w2[1, 3] = bad
        with pytest.raises(InvalidArgumentError, match=r"`weights` must be positive; row 1"):
            hexmap.forward(corners, w2, stu)
        with pytest.raises(InvalidArgumentError, match="row 1"):
            hexmap.jacobian(corners, w2, stu)
    w2 = w.copy()
    w2[1] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        x = hexmap.forward(corners, w2, stu)
    assert np.isfinite(x[0]).all() and np.isnan(x[1]).all()


@pytest.mark.parametrize("arg", ["corners", "weights", "stu", "points"])
def test_masked_arrays_are_refused_not_unmasked(arg):
    # numpy's conversions drop a MaskedArray's mask: the hidden values were used as valid
    # corners, weights or points (e.g. a masked point located as if it were data)
    from hexmap.meshing.samples import box_grid
    mesh = box_grid((2, 1, 1))
    corners = mesh.corners
    weights = hexmap.hexahedral_weights(corners).weights
    args = {"corners": corners, "weights": weights, "stu": np.full((2, 3), 0.25),
            "points": np.full((2, 3), 0.25)}
    mask = np.zeros(args[arg].shape, dtype=bool)
    mask[(0,) * mask.ndim] = True
    args[arg] = np.ma.MaskedArray(args[arg], mask=mask)
    call = {"corners": lambda: hexmap.hexahedral_weights(args["corners"]),
            "weights": lambda: hexmap.forward(corners, args["weights"], args["stu"]),
            "stu": lambda: hexmap.forward(corners, weights, args["stu"]),
            "points": lambda: hexmap.Locator(mesh).locate(args["points"])}[arg]
    with pytest.raises(InvalidArgumentError, match=rf"`{arg}` is a masked array with 1 masked "
                                                   rf"value.*{arg}\.filled\(np\.nan\)"):
        call()
    # without masked entries a MaskedArray is an array
    np.testing.assert_array_equal(
        hexmap.Locator(mesh).locate(np.ma.MaskedArray(np.full((2, 3), 0.25))).cell_ids, 0)


@pytest.mark.parametrize("arg", ["points", "cells"])
def test_masked_mesh_arrays_are_refused(arg):
    # hexmap.Mesh (and the tet-split's connectivity) took a MaskedArray's hidden values as
    # the mesh's points or cells: a masked point was located in as if it were data
    from hexmap.meshing.samples import box_grid
    mesh = box_grid((2, 1, 1))
    arrays = {"points": mesh.points, "cells": mesh.cells}
    mask = np.zeros(arrays[arg].shape, dtype=bool)
    mask[0, 0] = True
    arrays[arg] = np.ma.MaskedArray(arrays[arg], mask=mask)
    with pytest.raises(InvalidArgumentError, match=rf"`{arg}` is a masked array with 1 masked"):
        hexmap.Mesh(arrays["points"], arrays["cells"])
    tets = np.ma.MaskedArray([[0, 1, 2, 3]], mask=[[True, False, False, False]])
    with pytest.raises(InvalidArgumentError, match=r"`tets` is a masked array"):
        hexmap.tets_to_hexes(np.eye(4, 3), tets)
    # unmasked MaskedArrays are arrays
    same = hexmap.Mesh(np.ma.MaskedArray(mesh.points), np.ma.MaskedArray(mesh.cells))
    np.testing.assert_array_equal(same.points, mesh.points)

"""Property tests for hexmap.cell.quadric (Theorem 3, cells of type (1,1,2) and permutations).

Configuration 2 cells are drawn as the paper's Discussion says: a point V and four lines
through it, p[i,j,0] and p[i,j,1] on line (i,j) (V near, far, at infinity).  The u-faces of
these cells are twisted on purpose, so nothing here is Theorem 2 in disguise.
"""

import pathlib

import cells  # noqa: E402  (tests/cells.py; tests/conftest.py puts tests/ on sys.path)
import numpy as np
import pytest

import hexmap
from hexmap.cell import quadric as qd
from hexmap.cell import reference as ref
from hexmap.cell import weights as hw
from hexmap.cell.geometry import planarity_residuals
from hexmap.cell.mapping import forward, jacobian
from hexmap.errors import InvalidArgumentError, NotBirationalError

#: Round trip in reference coordinates for unit-size cells placed up to 1e3 from the origin:
#: the coordinates themselves carry 1e3 * 2.2e-16 ~ 2e-13 of round-off; measured <= 2e-13.
ROUND_TRIP = 1e-12
#: The same in physical coordinates (absolute, cells of size ~1 at distance <= 1e3).
ROUND_TRIP_X = 1e-11
#: Weights computed by two equivalent routes (another Q, scaled planes, permuted axes):
#: a few dozen flops on O(1) numbers then exp/log; measured <= 6e-13.
WEIGHT_RTOL = 1e-11
#: Second / first singular value of the rank matrices (4.5), (4.6) for (4.3) weights:
#: round-off of products; measured <= 1e-15.
RANK_RTOL = 1e-12
#: A non-affine term of this size in log w must be detected (far above TOL.birational).
PERTURBATION = 1e-6
#: Moving a cell by 1e5 rounds its corners by ~1e5 * 1.1e-16 = 1e-11 (relative to size 1):
#: planarity / concurrency stay far inside TOL, weights move by about that much.
SHIFT = 1e5
SHIFT_RTOL = 1e-8

KINDS = ("near", "below", "far", "infinity")


def config2_cells(rng, n, kind="near", offset=1e3):
    """``(corners (n, 8, 3), V (n, 4))``: Configuration 2 cells (quadric pair along u).

    Bottom corners ``b[i,j] = (i, j, 0.15 (-1)^(i+j))`` plus noise (twisted: the u = 0 face
    is a genuine saddle); top corners ``b + L e``, ``L = 1 + 0.1 (-1)^(i+j)`` plus noise (the
    u = 1 face twisted too), with ``e`` the unit direction towards V (``near``:
    V about 2.5 above, edges converge; ``below``: V 2.5 below, edges diverge; ``far``: V at
    1e6; ``infinity``: all ``e`` equal, V = (0, e)).  Then a random rotation and a shift.
    """
    vtk = ref.IJK_TO_VTK
    c = np.empty((n, 8, 3))
    height = {"near": 2.5, "below": -2.5, "far": 1e6, "infinity": np.inf}[kind]
    V = np.zeros((n, 4))
    if np.isfinite(height):
        V[:, 0] = 1.0
        V[:, 1:] = np.stack([0.5 + 0.2 * rng.standard_normal(n),
                             0.5 + 0.2 * rng.standard_normal(n), np.full(n, height)], axis=1)
    else:
        V[:, 1:] = np.array([0.0, 0.0, 1.0]) + 0.2 * rng.standard_normal((n, 3))
    for i in range(2):
        for j in range(2):
            b = np.array([i, j, 0.15 * (-1) ** (i + j)]) + 0.08 * rng.standard_normal((n, 3))
            if np.isfinite(height):
                e = (V[:, 1:] - b) * np.sign(height)
            else:
                e = V[:, 1:].copy()
            e /= np.linalg.norm(e, axis=1, keepdims=True)
            c[:, vtk[i, j, 0]] = b
            length = 1.0 + 0.1 * (-1) ** (i + j) + rng.uniform(-0.05, 0.05, (n, 1))
            c[:, vtk[i, j, 1]] = b + length * e
    rot = cells.random_rotation(rng)
    shift = rng.uniform(-offset, offset, (n, 1, 3))
    corners = c @ rot.T + shift
    Vg = np.concatenate([V[:, :1], V[:, 1:] @ rot.T + V[:, :1] * shift[:, 0]], axis=1)
    return corners, Vg / np.linalg.norm(Vg, axis=1, keepdims=True)


def permuted(corners, axis):
    """The same cells relabelled so that their quadric pair lies along ``axis``.

    Uses a *transposition* of reference axes (not the module's cyclic permutation) and a
    mirror of space to keep the VTK orientation positive.
    """
    if axis == 2:
        return corners.copy(), np.arange(8)
    swap = [0, 1, 2]
    swap[axis], swap[2] = 2, axis
    perm = np.array([ref.IJK_TO_VTK[tuple(ijk[swap])] for ijk in ref.IJK])
    out = np.empty_like(corners)
    out[:, perm] = corners
    out[..., 0] *= -1.0
    return out, perm


def _round_trip(rng, corners, weights, axis=None):
    stu = rng.uniform(0.0, 1.0, (len(corners), 3))
    x = forward(corners, weights, stu)
    back = qd.quadric_inverse(corners, weights, x, axis=axis)
    return np.abs(back - stu).max(), np.abs(forward(corners, weights, back) - x).max()


@pytest.mark.parametrize("kind", KINDS)
def test_generated_cells_are_config2_with_quadric_u_faces(kind):
    rng = np.random.default_rng(1)
    corners, V = config2_cells(rng, 100, kind)
    _, warp = planarity_residuals(corners)
    assert (warp[:, :4] < 1e-12).all()                 # planar sides by construction
    assert (warp[:, 4:] > 1e-3).all()                  # genuinely non-planar u = 0, 1 faces
    found, Vf, info = qd.classify_config2(corners)
    assert (found == 2).all()
    assert (info["config2"][:, :2] == False).all()     # noqa: E712 (the other axes fail)
    # V is the common point of the edge lines (up to sign as a homogeneous vector).
    assert np.abs(np.abs(np.einsum("na,na->n", Vf, V)) - 1).max() < 1e-9
    # Non-degenerate: positive Jacobian determinant all over the cell (unit weights).
    stu = rng.uniform(0, 1, (100, 3))
    assert (np.linalg.det(jacobian(corners, np.ones((100, 8)), stu)) > 0).all()


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("strategy", ["closest", "unit"])
def test_round_trip(kind, strategy):
    rng = np.random.default_rng(2)
    corners, _ = config2_cells(rng, 200, kind)
    r = hexmap.quadric_weights(corners, strategy=strategy)
    assert r.valid.all() and (r.axis == 2).all()
    assert (r.weights > 0).all()
    assert (r.alpha < 0).all() and (r.beta < 0).all() and (r.gamma > 0).all()
    err_stu, err_x = _round_trip(rng, corners, r.weights)
    assert err_stu <= ROUND_TRIP and err_x <= ROUND_TRIP_X
    # Corners to corners.
    for v in range(8):
        got = qd.quadric_inverse(corners, r.weights, corners[:, v])
        assert np.abs(got - ref.IJK[v]).max() <= ROUND_TRIP


def test_free_weights_are_kept_and_round_trip():
    # At the origin: free weights spread over [0.1, 10] squash the map (Jacobian singular
    # values down to 0.015), which would amplify the 1e-13 round-off of far coordinates.
    rng = np.random.default_rng(3)
    corners, _ = config2_cells(rng, 100, "near", offset=0.0)
    free = cells.random_free(rng, 100)
    r = hexmap.quadric_weights(corners, free=free)
    np.testing.assert_allclose(r.weights[:, [0, 1, 3, 4]], free, rtol=WEIGHT_RTOL)
    assert _round_trip(rng, corners, r.weights)[0] <= ROUND_TRIP
    assert hexmap.is_birational_112(corners, r.weights).all()


def test_forward_of_inverse_for_points_around_the_cell():
    rng = np.random.default_rng(4)
    corners, _ = config2_cells(rng, 100, "below", offset=0.0)
    w = hexmap.quadric_weights(corners).weights
    x = cells.random_inside_points(rng, corners)
    stu = qd.quadric_inverse(corners, w, x)
    assert np.abs(forward(corners, w, stu) - x).max() <= ROUND_TRIP


@pytest.mark.parametrize("kind", ["near", "infinity"])
def test_independent_of_the_choice_of_q(kind):
    rng = np.random.default_rng(5)
    corners, _ = config2_cells(rng, 100, kind)
    base = hexmap.quadric_weights(corners)
    q = rng.uniform(-5.0, 5.0, (100, 2))
    q[:, 1] += np.sign(q[:, 1] - q[:, 0]) * 0.5            # Q0 != Q1
    other = hexmap.quadric_weights(corners, q=q)
    np.testing.assert_allclose(other.weights, base.weights, rtol=WEIGHT_RTOL)
    stu = rng.uniform(0, 1, (100, 3))
    x = forward(corners, base.weights, stu)
    maps = qd.QuadricMaps(corners, base.weights, q=q)
    assert np.abs(maps.inverse(x) - stu).max() <= ROUND_TRIP


def test_independent_of_plane_scaling():
    rng = np.random.default_rng(6)
    corners, _ = config2_cells(rng, 100, "near", offset=0.0)
    g = qd._axis_geometry(corners, 2, hexmap.TOL)
    scale = np.exp(rng.uniform(-2, 2, (100, 4))) * rng.choice([-1.0, 1.0], (100, 4))
    sig = g["planes"][:, :2] * scale[:, :2, None]
    tau = g["planes"][:, 2:4] * scale[:, 2:, None]
    t = qd.config2_terms(sig, tau, g["local"])
    ok = np.ones(100, dtype=bool)
    w0 = hw.weights_from_determinants(g["G"], ok).weights
    w1 = hw.weights_from_determinants(t["G"], ok).weights
    np.testing.assert_allclose(w1, w0, rtol=WEIGHT_RTOL)
    # eps sigma0 is invariant: eps scales by scale1 / scale0.
    np.testing.assert_allclose(t["eps"], g["eps"] * scale[:, 1] / scale[:, 0], rtol=WEIGHT_RTOL)


def test_eps_equals_paper_E_ratio_for_finite_V():
    """eps = sigma1(Q) / sigma0(Q) is the paper's E1 / E0 (Lemma 4.2) when V is finite."""
    rng = np.random.default_rng(7)
    corners, _ = config2_cells(rng, 100, "near", offset=0.0)
    g = qd._axis_geometry(corners, 2, hexmap.TOL)
    p = g["planes"]
    e0, e1 = (qd._det3(p[:, i, 1:], p[:, 2, 1:], p[:, 3, 1:]) for i in range(2))
    np.testing.assert_allclose(g["eps"], e1 / e0, rtol=1e-10)


def test_position_independence():
    rng = np.random.default_rng(8)
    corners, _ = config2_cells(rng, 50, "near", offset=0.0)
    a = hexmap.quadric_weights(corners)
    b = hexmap.quadric_weights(corners + SHIFT * np.array([0.3, -0.8, 0.5]))
    assert b.valid.all()
    np.testing.assert_allclose(b.weights, a.weights, rtol=SHIFT_RTOL)


@pytest.mark.parametrize("axis", [0, 1])
def test_permuted_types(axis):
    rng = np.random.default_rng(9 + axis)
    corners, _ = config2_cells(rng, 100, "near")
    moved, perm = permuted(corners, axis)
    found, _, _ = qd.classify_config2(moved)
    assert (found == axis).all()
    r = hexmap.quadric_weights(moved)
    base = hexmap.quadric_weights(corners)
    assert r.valid.all() and (r.axis == axis).all()
    np.testing.assert_allclose(r.weights[:, perm], base.weights, rtol=WEIGHT_RTOL)
    err_stu, err_x = _round_trip(rng, moved, r.weights)
    assert err_stu <= ROUND_TRIP and err_x <= ROUND_TRIP_X
    # The constant of the quadric axis is the positive one.
    abg = np.stack([r.alpha, r.beta, r.gamma], axis=1)
    assert (abg[:, axis] > 0).all() and (np.delete(abg, axis, axis=1) < 0).all()


def test_mixed_axes_in_one_call():
    rng = np.random.default_rng(11)
    parts = [config2_cells(rng, 30, "near")[0]]
    parts += [permuted(config2_cells(rng, 30, "infinity")[0], a)[0] for a in (0, 1)]
    corners = np.concatenate(parts)
    r = hexmap.quadric_weights(corners)
    assert r.valid.all()
    assert (r.axis == np.repeat([2, 0, 1], 30)).all()
    assert _round_trip(rng, corners, r.weights)[0] <= ROUND_TRIP


def _parallelogram_prisms(rng, n):
    """Remark 4.3: sigma0 || sigma1 and tau0 || tau1 (xy footprint a parallelogram, parallel
    edges), both u-faces twisted, then a random affine map."""
    a = np.array([1.0, 0.0]) + 0.2 * rng.standard_normal((n, 2))
    b = np.array([0.0, 1.0]) + 0.2 * rng.standard_normal((n, 2))
    c = np.empty((n, 8, 3))
    for v, (i, j, k) in enumerate(ref.IJK):
        z0 = 0.15 * (-1) ** (i + j) + 0.05 * rng.standard_normal(n)
        c[:, v, :2] = i * a + j * b
        c[:, v, 2] = z0 if k == 0 else 0.0
    for v, (i, j, k) in enumerate(ref.IJK):
        if k == 1:
            c[:, v, 2] = c[:, ref.IJK_TO_VTK[i, j, 0], 2] + rng.uniform(0.8, 1.2, n)
    return np.einsum("ij,nvj->nvi", cells.random_affine(rng), c) + rng.standard_normal((n, 1, 3))


def test_remark_4_3_unit_weights_are_birational():
    rng = np.random.default_rng(12)
    corners = _parallelogram_prisms(rng, 50)
    assert (qd.classify_config2(corners)[0] == 2).all()
    ones = np.ones((50, 8))
    assert hexmap.is_birational_112(corners, ones).all()
    np.testing.assert_allclose(hexmap.quadric_weights(corners).weights, ones, rtol=WEIGHT_RTOL)
    assert _round_trip(rng, corners, ones)[0] <= ROUND_TRIP
    # ... whereas for generic parallel edges unit weights are not birational.
    generic, _ = config2_cells(rng, 50, "infinity")
    assert not hexmap.is_birational_112(generic, ones).any()


def test_interaction_test_is_equivalent_to_rank_conditions():
    """log w - log|G| affine  <=>  (4.5) and (4.6) have rank 1 (paper's own matrices)."""
    rng = np.random.default_rng(13)
    corners, _ = config2_cells(rng, 60, "near", offset=0.0)
    w = hexmap.quadric_weights(corners, free=cells.random_free(rng, 60)).weights
    i, j, k = ref.IJK.T

    def rank_ratios(weights):
        sv = np.linalg.svd(qd.quadric_rank_matrices(corners, weights, 2), compute_uv=False)
        return sv[..., 1] / sv[..., 0]                     # (n, 2): (4.5), (4.6)

    cases = {                       # weights factor -> (rank-1 (4.5)?, rank-1 (4.6)?)
        "affine": (np.exp(0.3 + 0.2 * i - 0.7 * j + 0.4 * k), (True, True)),
        "jk": (np.exp(0.1 * j * k), (True, False)),
        "ik": (np.exp(0.1 * i * k), (False, True)),
        "ij": (np.exp(0.1 * i * j), (False, False)),
        "ijk": (np.exp(0.1 * i * j * k), (False, False)),
    }
    for name, (factor, (r45, r46)) in cases.items():
        ww = w * factor
        ratios = rank_ratios(ww)
        assert ((ratios[:, 0] <= RANK_RTOL) == r45).all(), name
        assert ((ratios[:, 1] <= RANK_RTOL) == r46).all(), name
        assert (hexmap.is_birational_112(corners, ww) == (r45 and r46)).all(), name
    # Random weights: neither.
    rnd = np.exp(rng.uniform(-1, 1, (60, 8)))
    assert (rank_ratios(rnd) > 1e-6).all() and not hexmap.is_birational_112(corners, rnd).any()


def test_perturbed_weights_are_refused():
    rng = np.random.default_rng(14)
    corners, _ = config2_cells(rng, 20, "near")
    w = hexmap.quadric_weights(corners).weights
    bad = w.copy()
    bad[7, 6] *= 1 + PERTURBATION
    assert hexmap.is_birational_112(corners, bad).sum() == 19
    x = forward(corners, w, rng.uniform(0, 1, (20, 3)))
    with pytest.raises(NotBirationalError, match=r"not birational of type \(1,1,2\) for 1 "
                                                 r"cell\(s\) \(first ids: \[7\]\)"):
        qd.quadric_inverse(corners, bad, x)


def test_projective_boxes_agree_with_theorem_2():
    """Planar faces with concurrent edges (projective boxes): not Configuration 2 (B.1 fails:
    kind -1), but with an explicit axis the (4.3) family is Theorem 2's, for every axis."""
    rng = np.random.default_rng(15)
    pb = cells.ProjectiveBoxes(rng, 60)
    found, V, info = qd.classify_config2(pb.corners)
    assert (found == -1).all() and np.isnan(V).all() and info["config2"].all()
    h = hexmap.hexahedral_weights(pb.corners)
    stu = rng.uniform(0, 1, (60, 3))
    x = forward(pb.corners, h.weights, stu)
    for axis in range(3):
        r = hexmap.quadric_weights(pb.corners, axis=axis)
        assert r.valid.all()
        np.testing.assert_allclose(r.weights, h.weights, rtol=WEIGHT_RTOL)
        assert np.abs(qd.quadric_inverse(pb.corners, h.weights, x, axis=axis) - stu).max() \
            <= ROUND_TRIP
    assert hexmap.quadric_weights(pb.corners).valid.sum() == 0


def test_config1_cells_and_non_concurrent_cells_are_refused():
    rng = np.random.default_rng(16)
    planar = cells.planar_corners(rng, 40)                 # generic Configuration 1
    found, _, info = qd.classify_config2(planar)
    assert (found == -1).all() and (info["concurrency"] > 1e-6).all()
    # Planar sides, twisted u-faces, but the 4 edge lines are not concurrent.
    moved = planar.copy()
    lam = rng.uniform(0.6, 1.4, (40, 4))
    for c, (i, j) in enumerate(((0, 0), (1, 0), (1, 1), (0, 1))):
        lo, hi = ref.IJK_TO_VTK[i, j, 0], ref.IJK_TO_VTK[i, j, 1]
        moved[:, hi] = planar[:, lo] + lam[:, c, None] * (planar[:, hi] - planar[:, lo])
    found, _, info = qd.classify_config2(moved)
    assert (info["side_warp"][:, 2] < 1e-12).all() and (info["pair_warp"][:, 2] > 1e-6).all()
    assert (found == -1).all()
    r = hexmap.quadric_weights(moved)
    assert not r.valid.any() and np.isnan(r.weights).all() and (r.axis == -1).all()
    with pytest.raises(NotBirationalError, match="outside Configuration 2"):
        qd.QuadricMaps(moved)
    # Random warped boxes.
    box = ref.IJK[None].astype(float) + 0.1 * rng.standard_normal((40, 8, 3))
    assert (qd.classify_config2(box)[0] == -1).all()
    assert np.isnan(hexmap.quadric_weights(box).weights).all()


def test_argument_validation():
    rng = np.random.default_rng(17)
    corners, _ = config2_cells(rng, 3, "near")
    with pytest.raises(InvalidArgumentError, match=r"`corners` must have shape \(n, 8, 3\)"):
        hexmap.quadric_weights(corners[:, :4])
    with pytest.raises(InvalidArgumentError, match="`axis` must be 0"):
        hexmap.quadric_weights(corners, axis=3)
    with pytest.raises(InvalidArgumentError, match="`axis` must be None"):
        hexmap.quadric_weights(corners, axis=np.array([2, 2]))
    with pytest.raises(InvalidArgumentError, match="`strategy` must be 'closest' or 'unit'"):
        hexmap.quadric_weights(corners, strategy="conforming")
    with pytest.raises(InvalidArgumentError, match=r"`free` must have shape"):
        hexmap.quadric_weights(corners, free=np.ones(3))
    w = hexmap.quadric_weights(corners).weights
    with pytest.raises(InvalidArgumentError, match=r"`weights` must have shape \(3, 8\)"):
        qd.quadric_inverse(corners, w[:, :4], corners[:, 0])
    with pytest.raises(InvalidArgumentError, match=r"`points` must have shape \(k, 3\)"):
        qd.quadric_inverse(corners, w, corners[:, 0, :2])


def test_docs_example_runs():
    """The example of docs/theorem3.md runs as written (its asserts are the checks)."""
    text = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "theorem3.md").read_text()
    code = text.split("## Example", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    exec(compile(code, "docs/theorem3.md", "exec"), {})

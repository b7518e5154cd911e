"""geometry: face planes, warps and Configuration 1 on hand-built cells."""

import numpy as np
import pytest

import hexmap
from hexmap import TOL
from hexmap.cell import geometry
from hexmap.cell import reference as ref
from hexmap.cell.geometry import CONFIG1, DEGENERATE, INVERTED, NONCONVEX, NONPLANAR

#: Round-off allowed on unit-size cells built from exact coordinates.
EXACT = 1e-12

CUBE = ref.IJK.astype(np.float64)


def sheared():
    return CUBE @ np.array([[1.0, 0.4, 0.2], [0.0, 1.0, 0.3], [0.0, 0.0, 1.0]]).T


def frustum():
    """A truncated square pyramid: bottom [0, 2]^2 at z = 0, top [0.5, 1.5]^2 at z = 1."""
    c = CUBE.copy()
    c[:, :2] *= 2.0
    top = c[:, 2] == 1
    c[top, :2] = 0.5 + 0.5 * c[top, :2]
    return c


def warped_face():
    c = CUBE.copy()
    c[6, 2] += 0.1          # corner (1, 1, 1) lifted: faces sigma1, tau1, nu1 not planar
    return c


def mirrored():
    return CUBE * np.array([-1.0, 1.0, 1.0])


def nonconvex_planar():
    """Vertical sides, top face planar but tilted so far that corner 6 dips below the
    bottom plane: every face is planar, vertex 6 violates nu0."""
    c = CUBE.copy()
    c[4:, 2] = 2.0 - 1.25 * c[4:, 0] - 1.25 * c[4:, 1]
    return c


def collapsed_edge():
    c = CUBE.copy()
    c[5] = c[4]             # edge 4-5 collapsed: a wedge-like cell
    return c


CASES = {
    "cube": (CUBE, CONFIG1),
    "sheared": (sheared(), CONFIG1),
    "frustum": (frustum(), CONFIG1),
    "warped_face": (warped_face(), NONPLANAR),
    "mirrored": (mirrored(), INVERTED),
    "nonconvex_planar": (nonconvex_planar(), NONCONVEX),
    "collapsed_edge": (collapsed_edge(), DEGENERATE),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_status_of_hand_built_cells(name):
    corners, expected = CASES[name]
    cls = geometry.classify_cells(corners[None])
    assert cls.status[0] == expected, cls.reason(0)
    assert isinstance(cls.reason(0), str)


def test_reasons_name_the_problem():
    cls = geometry.classify_cells(np.stack([c for c, _ in CASES.values()]))
    names = list(CASES)
    assert "configuration 1" in cls.reason(names.index("cube"))
    assert "not planar" in cls.reason(names.index("warped_face"))
    assert "inverted" in cls.reason(names.index("mirrored"))
    r = cls.reason(names.index("nonconvex_planar"))
    assert "vertex 6" in r and "nu0" in r
    assert "edge 4-5" in cls.reason(names.index("collapsed_edge"))


def test_nonconvex_cell_has_planar_faces():
    cls = geometry.classify_cells(nonconvex_planar()[None])
    assert cls.planar.all()
    assert cls.volume[0] > 0
    assert cls.min_margin[0] < 0


def test_warped_face_warp_value():
    # Corner 6 lifted by d = 0.1 along z leaves the vertical faces planar; on nu1 the
    # diagonals are e02 = (1, 1, d), e13 = (-1, 1, 0), m = e02 x e13 = (-d, -d, 2) and
    # h = |m . (q1 - q0)| / (2 |m|) = d / (2 sqrt(4 + 2 d^2)), L = |e02| = sqrt(2 + d^2).
    d = 0.1
    absolute, relative = geometry.planarity_residuals(warped_face()[None])
    flagged = [ref.FACE_NAMES[f] for f in np.flatnonzero(relative[0] > TOL.planarity)]
    assert flagged == ["nu1"]
    h = d / (2 * np.sqrt(4 + 2 * d * d))
    assert absolute[0, 5] == pytest.approx(h, rel=EXACT)
    assert relative[0, 5] == pytest.approx(h / np.sqrt(2 + d * d), rel=EXACT)
    assert np.all(absolute[0, :5] <= EXACT)


def test_face_planes_point_inward():
    for corners in (CUBE, sheared(), frustum()):
        planes, valid = geometry.face_planes(corners[None])
        assert valid.all()
        centroid = corners.mean(axis=0)
        assert np.all(geometry.evaluate_planes(planes[0], centroid) > 0)
        # The opposite face's vertices are strictly inside.
        for f in range(6):
            opposite = corners[ref.FACES[ref.OPPOSITE_FACE[f]]]
            assert np.all(geometry.evaluate_planes(planes[0, f], opposite) > 0)
            # The face's own vertices lie on the plane.
            own = corners[ref.FACES[f]]
            assert np.allclose(geometry.evaluate_planes(planes[0, f], own), 0, atol=EXACT)
        assert np.allclose(np.linalg.norm(planes[0, :, 1:], axis=1), 1, atol=EXACT)


def test_reference_faces_are_outward_counter_clockwise():
    centre = CUBE.mean(axis=0)
    for f in range(6):
        q = CUBE[ref.FACES[f]]
        normal = np.cross(q[1] - q[0], q[2] - q[0])
        assert normal @ (q.mean(axis=0) - centre) > 0, ref.FACE_NAMES[f]
        axis = np.zeros(3)
        axis[ref.FACE_AXIS[f]] = 1 if ref.FACE_SIDE[f] else -1
        assert np.allclose(normal / np.linalg.norm(normal), axis)


def test_signed_volume_and_sizes():
    c = np.stack([CUBE, 2 * CUBE, mirrored()])
    assert np.allclose(geometry.signed_volumes(c), [1, 8, -1], atol=EXACT)
    assert np.allclose(geometry.cell_sizes(c), [np.sqrt(3), 2 * np.sqrt(3), np.sqrt(3)])


def test_classification_is_scale_and_translation_invariant():
    rng = np.random.default_rng(4)
    corners = np.stack([c for c, _ in CASES.values()])
    base = geometry.classify_cells(corners).status
    for scale in (1e-6, 1e6):
        shift = rng.normal(size=3) * 1e3 * scale
        moved = geometry.classify_cells(corners * scale + shift).status
        assert np.array_equal(moved, base)


def test_tolerance_switches_planarity():
    c = CUBE.copy()
    c[6, 2] += 1e-7
    assert geometry.classify_cells(c[None]).status[0] == NONPLANAR
    assert geometry.classify_cells(c[None], tol=TOL.with_(planarity=1e-6)).status[0] == CONFIG1


def test_projective_grid_samples_are_configuration1_for_every_seed():
    """samples.projective_grid promises Configuration 1; seeds whose random affine part had
    det < 0 (73, 125, 140, 165, ... of 0..999) used to give an inverted grid."""
    from hexmap.meshing.samples import projective_grid
    for seed in range(300):
        mesh, h = projective_grid((2, 2, 2), seed=seed)
        assert np.linalg.det(h) > 0
        assert geometry.classify_cells(mesh.corners).config1.all(), seed


@pytest.mark.parametrize("bad", [np.zeros((3, 8)), np.zeros((8, 3)), "abc"])
def test_classifiers_refuse_what_is_not_corners(bad):
    # classify_cells / planarity_residuals / face_planes of an (8, 3) cell or (n, 8) cells
    # ended in an IndexError (found by QA sweep 2).
    for f in (hexmap.classify_cells, hexmap.planarity_residuals, hexmap.face_planes):
        with pytest.raises(hexmap.InvalidArgumentError, match="`corners` must"):
            f(bad)

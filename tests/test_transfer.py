"""Tests for hexmap.query.transfer.sample: affine fields exactly, cell data, outside, targets."""

import numpy as np
import pytest

from hexmap import sample
from hexmap.errors import InvalidArgumentError
from hexmap.mesh import Mesh
from hexmap.meshing.samples import apply_homography, box_grid, projective_grid
from hexmap.meshing.tetsplit import tets_to_hexes
from hexmap.query.locator import Locator

#: Affine fields are reproduced by both bases up to round-off: values O(10), a sum of 8
#: products, so ~1e-14; 1e-12 leaves a 100x margin.
AFFINE_TOL = 1e-12

A = np.array([[1.0, -2.0, 3.0], [0.5, 4.0, -1.0]])
B = np.array([2.0, -7.0])


def affine(x):
    return x @ A.T + B


def tet_mesh():
    # Two tetrahedra sharing a face, split into 8 hexahedra.
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1.0]])
    p, c = tets_to_hexes(pts, np.array([[0, 1, 2, 3], [1, 2, 3, 4]]))
    return Mesh(p, c)


def with_fields(mesh):
    return mesh.copy(point_data={"f": affine(mesh.points), "x": mesh.points[:, 0].copy(),
                                 "n": np.arange(mesh.n_points)},
                     cell_data={"id": np.arange(mesh.n_cells) * 1.0,
                                "t": np.ones((mesh.n_cells, 3, 3))})


@pytest.mark.parametrize("coords", ["birational", "trilinear"])
@pytest.mark.parametrize("kind", ["projective", "tetsplit"])
def test_affine_fields_exact(coords, kind):
    if kind == "projective":
        mesh, h = projective_grid((3, 4, 2), seed=5)
        pts = apply_homography(h, np.random.default_rng(0).uniform(size=(500, 3)))
    else:
        mesh = tet_mesh()
        w = np.random.default_rng(1).dirichlet(np.ones(4), size=500)
        pts = w @ np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    src = with_fields(mesh)
    out = sample(src, pts, coords=coords)
    assert out["valid"].all()
    assert np.abs(out["f"] - affine(pts)).max() <= AFFINE_TOL
    assert np.abs(out["x"] - pts[:, 0]).max() <= AFFINE_TOL
    np.testing.assert_array_equal(out["id"], out["cell_id"])
    assert out["t"].shape == (500, 3, 3) and out["f"].shape == (500, 2)
    assert out["n"].dtype == np.float64


def test_outside_and_nearest():
    src = with_fields(box_grid((2, 2, 2)))
    pts = np.array([[0.5, 0.5, 0.5], [2.0, 0.5, 0.5]])
    out = sample(src, pts)
    np.testing.assert_array_equal(out["valid"], [1, 0])
    np.testing.assert_array_equal(out["cell_id"][1], -1)
    assert np.isnan(out["f"][1]).all() and np.isnan(out["id"][1])
    near = sample(src, pts, outside="nearest")
    np.testing.assert_array_equal(near["valid"], [1, 0])
    assert near["cell_id"][1] >= 0
    np.testing.assert_allclose(near["x"], [0.5, 1.0], atol=AFFINE_TOL)
    with pytest.raises(InvalidArgumentError, match="inside no cell"):
        sample(src, pts, outside="error")


def test_mesh_target_and_prebuilt_locator():
    src = with_fields(box_grid((3, 3, 3)))
    target = box_grid((2, 2, 2), bounds=((0.1, 0.9), (0.1, 0.9), (0.1, 0.9)))
    loc = Locator(src)
    got = sample(src, target, point_data=["f"], cell_data=[], locator=loc, chunk_size=5)
    assert isinstance(got, Mesh)
    assert set(got.point_data) == {"f", "valid", "cell_id", "exact"}
    assert np.abs(got.point_data["f"] - affine(target.points)).max() <= AFFINE_TOL


def test_validation():
    src = with_fields(box_grid((1, 1, 1)))
    with pytest.raises(InvalidArgumentError, match="source has no point data"):
        sample(src, np.zeros((1, 3)), point_data=["nope"])
    with pytest.raises(InvalidArgumentError, match="`source` must be a hexmap.Mesh"):
        sample(np.zeros((1, 8, 3)), np.zeros((1, 3)))
    with pytest.raises(InvalidArgumentError, match="`locator` has 8 cells"):
        sample(src, np.zeros((1, 3)), locator=Locator(box_grid((2, 2, 2))))
    both = src.copy(cell_data={"f": np.zeros(1)})
    with pytest.raises(InvalidArgumentError, match="both point data and cell data"):
        sample(both, np.zeros((1, 3)))
    with pytest.raises(InvalidArgumentError, match=r"`points` must have shape"):
        sample(src, np.zeros(3))


def test_complex_and_string_fields_are_refused_not_truncated():
    # A complex point field came back as its real part (a ComplexWarning only), a string
    # field was a ValueError (found by QA sweep 2).
    mesh = box_grid((2, 2, 2))
    z = mesh.points[:, 0] + 1j * mesh.points[:, 1]
    pts = [[0.3, 0.6, 0.2]]
    for kind, data in (("point", {"z": z}), ("cell", {"z": np.arange(8) * 1j}),
                       ("point", {"z": np.array(["a"] * mesh.n_points)})):
        src = mesh.copy(**{f"{kind}_data": data})
        with pytest.raises(InvalidArgumentError, match=f"source {kind} data 'z' has dtype"):
            sample(src, pts)
        assert set(sample(src, pts, **{f"{kind}_data": []})) == {"valid", "cell_id", "exact"}
    src = mesh.copy(point_data={"z_re": z.real, "z_im": z.imag})    # the way it names
    out = sample(src, pts)
    np.testing.assert_allclose(out["z_re"] + 1j * out["z_im"], [0.3 + 0.6j], atol=1e-14)


@pytest.mark.parametrize("outside", ["none", "nearest"])
def test_report_counts_unconverged_newton(monkeypatch, outside):
    # Newton failures must not vanish in a transfer (the values there are not trustworthy):
    # simulate one by marking the first located point of each Newton call unconverged.
    src = with_fields(projective_grid((2, 2, 2), seed=1)[0])
    pts = src.corners.mean(axis=1)
    report = {}
    sample(src, pts, coords="trilinear", outside=outside, report=report)
    assert report == {"unconverged": 0, "coords": "trilinear", "renamed": {},
                      "approximate": 0}
    real = Locator._trilinear

    def failing(self, *args):
        out, it, conv = real(self, *args)
        conv[0] = False
        return out, it, conv

    monkeypatch.setattr(Locator, "_trilinear", failing)
    sample(src, pts, coords="trilinear", outside=outside, report=report, chunk_size=3)
    assert report["unconverged"] == 3                 # chunks of 3, 3, 2 points
    assert report["approximate"] == 0
    sample(src, pts, report=report)                   # linear cells: trilinear by default
    assert report["unconverged"] == 1 and report["coords"] == "trilinear"
    sample(src, pts, coords="birational", report=report)
    assert report["unconverged"] == 0                 # birational: no Newton

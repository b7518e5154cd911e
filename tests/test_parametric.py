"""Tests for hexmap.query.parametric: cell and index coordinates, grid recognition, pull and push."""

import numpy as np
import pytest

import hexmap
from hexmap.errors import InvalidArgumentError, InvalidMeshError
from hexmap.mesh.structured import RegularGrid, grid_coordinates, mesh_grid
from hexmap.meshing.samples import apply_homography, projective_grid
from hexmap.meshing.tetsplit import tets_to_hexes
from hexmap.query.parametric import ParametricSpace

#: Round-off for index coordinates of size ~N after a plane evaluation and a division.
ROUNDOFF = 1e-12

#: Fields affine in the parameters go through pull and push with this error at most:
#: one closed-form inverse, one forward map and a trilinear interpolation of O(1) values.
AFFINE_EXACT = 1e-11


@pytest.fixture(scope="module")
def grid_space():
    mesh, h = projective_grid((3, 4, 2), seed=1)
    return ParametricSpace(mesh), mesh, h


def inside_points(h, shape, k, seed):
    """Random points of the mesh: images of random index coordinates."""
    rng = np.random.default_rng(seed)
    return apply_homography(h, rng.uniform(0.02, 0.98, (k, 3))), rng


def test_index_coordinates_of_a_projective_grid(grid_space):
    space, mesh, h = grid_space
    assert space.shape == (3, 4, 2)
    rng = np.random.default_rng(0)
    index = rng.uniform(0, 1, (500, 3)) * np.array(space.shape)
    x = space.to_physical(index)
    res = space.to_parametric(x)
    assert res.inside.all()
    np.testing.assert_allclose(res.index, index, atol=ROUNDOFF)
    # index coordinates are cell coordinates shifted by the cell's grid position
    np.testing.assert_allclose(space.to_physical(res.stu, cell_ids=res.cell_ids), x,
                               atol=ROUNDOFF)


def test_grid_corners_map_to_mesh_points(grid_space):
    space, mesh, _ = grid_space
    np.testing.assert_allclose(space.to_physical(space.grid.astype(float)), mesh.points,
                               atol=ROUNDOFF)


def test_outside_points_and_index_beyond_the_box(grid_space):
    space, mesh, _ = grid_space
    far = np.array([[100.0, 100.0, 100.0]])
    res = space.to_parametric(far)
    assert res.cell_ids[0] == -1 and np.isnan(res.index).all()
    assert np.isnan(space.to_physical(np.array([[-0.1, 0.5, 0.5]]))).all()
    with pytest.raises(InvalidArgumentError, match="inside no cell") as err:
        space.to_parametric(far, outside="error")
    # the refusal was Locator's, whose 'outside=nearest' to_parametric refuses just below
    assert "outside='none'" in str(err.value) and "nearest" not in str(err.value)
    with pytest.raises(InvalidArgumentError, match="point 1 .* NaN or infinite"):
        space.to_parametric(np.r_[mesh.points[:1], [[np.nan, 0.0, 0.0]]], outside="error")
    with pytest.raises(InvalidArgumentError, match="`outside` must be"):
        space.to_parametric(far, outside="nearest")


def _scrambled(mesh, seed):
    """The same mesh with cells shuffled and every other cell's corners renumbered by a
    rotation of the cube (so its local axes differ from the grid's)."""
    rng = np.random.default_rng(seed)
    cells = mesh.cells[rng.permutation(mesh.n_cells)]
    turn = np.array([1, 2, 3, 0, 5, 6, 7, 4])          # quarter turn about u
    flip = np.array([4, 5, 6, 7, 0, 1, 2, 3])[[0, 3, 2, 1, 4, 7, 6, 5]]   # u reversed, mirrored
    cells[::2] = cells[::2][:, turn]
    cells[1::4] = cells[1::4][:, flip]
    return hexmap.Mesh(mesh.points, cells)


@pytest.mark.parametrize("seed", range(3))
def test_unstructured_grid_is_recognised(grid_space, seed):
    space, mesh, h = grid_space
    other = _scrambled(mesh, seed)
    assert other.structured_shape is None
    G = grid_coordinates(other.cells, other.n_points)
    assert G is not None
    assert sorted(G.max(axis=0)) == sorted(space.shape)
    s2 = ParametricSpace(other)
    x, _ = inside_points(h, space.shape, 300, seed)
    res = s2.to_parametric(x)
    assert res.inside.all()
    np.testing.assert_allclose(s2.to_physical(res.index), x, atol=ROUNDOFF)
    # the recognised index coordinates are the structured ones up to a signed axis permutation
    ref = space.to_parametric(x).index
    corr = np.corrcoef(np.c_[ref, res.index].T)[:3, 3:]
    assert np.allclose(np.abs(corr).max(axis=1), 1.0)


def test_non_grids_are_not_recognised():
    tet_pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    pts, cells = tets_to_hexes(tet_pts, np.array([[0, 1, 2, 3]]))
    assert grid_coordinates(cells, len(pts)) is None        # 4 hexes around a centre
    mesh, _ = projective_grid((2, 2, 2), seed=0)
    assert grid_coordinates(mesh.cells[:7], mesh.n_points) is None   # a corner cell missing
    two = np.r_[mesh.cells[:1], mesh.cells[7:] + 0]
    assert grid_coordinates(two, mesh.n_points) is None      # disconnected (corners touch)


def test_per_cell_only_mesh():
    tet_pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    pts, cells = tets_to_hexes(tet_pts, np.array([[0, 1, 2, 3]]))
    space = ParametricSpace(hexmap.Mesh(pts, cells))
    assert space.shape is None
    x = np.array([[0.1, 0.1, 0.1], [0.3, 0.2, 0.1]])
    res = space.to_parametric(x)
    assert res.index is None and res.inside.all()
    np.testing.assert_allclose(space.to_physical(res.stu, res.cell_ids), x, atol=ROUNDOFF)
    with pytest.raises(InvalidArgumentError, match="not a structured grid"):
        space.to_physical(x)
    with pytest.raises(InvalidMeshError, match="not a structured grid"):
        ParametricSpace(hexmap.Mesh(pts, cells), grid=True)


def test_plane_lattice_is_a_parametric_space():
    lat = hexmap.PlaneLattice.box((2, 3, 2), [0, 0, 0], [2, 3, 2]).move_plane(
        "i", 1, offset=0.1, tilt=(0.1, 0.05, 0))
    space = ParametricSpace(lat)
    assert space.shape == (2, 3, 2)
    np.testing.assert_allclose(space.to_physical(np.array([[1.0, 0.0, 0.0]])),
                               lat.points[[1]], atol=ROUNDOFF)
    assert mesh_grid(lat.to_mesh()) is not None


def test_push_of_index_coordinate_is_exact(grid_space):
    space, mesh, h = grid_space
    x, _ = inside_points(h, space.shape, 400, 3)
    index = space.to_parametric(x).index
    out = space.push(lambda X: X, x)
    np.testing.assert_array_equal(out["field"], index)
    grid = space.index_grid(1)
    grid.point_data["I"] = grid.points[:, 0]
    pushed = space.push(grid, x)
    np.testing.assert_allclose(pushed["I"], index[:, 0], atol=ROUNDOFF)
    assert pushed["valid"].all()


def test_push_to_a_mesh_or_image_keeps_the_targets_arrays(grid_space):
    # ParametricSpace.push(field, target) replaced a target array with a pushed field's
    # name (and valid / cell_id) without a word; sample and `hexmap push` keep it as
    # target_<name> (found by QA sweep 2).
    space, mesh, _ = grid_space
    grid = space.index_grid(1)
    grid.point_data["f"] = grid.points[:, 0]
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    image = RegularGrid(lo, (hi - lo) / 3, (4, 4, 4), {"f": np.arange(64.0),
                                                       "valid": np.ones(64)})
    target_mesh = mesh.copy(point_data={"f": np.arange(float(mesh.n_points))})
    for target in (image, target_mesh):
        out = space.push(grid, target)
        np.testing.assert_array_equal(out.point_data["target_f"], target.point_data["f"])
        assert {"f", "valid", "cell_id"} <= set(out.point_data)
    assert "target_valid" in space.push(grid, image).point_data


@pytest.mark.parametrize("to", ["index", "cells"])
def test_pull_then_push_of_affine_field_is_exact(grid_space, to):
    space, mesh, h = grid_space
    a, b = np.array([0.7, -1.3, 2.1]), 0.4

    def physical(points):       # a physical field affine in the index coordinates
        return space.to_parametric(points).index @ a + b

    pulled = space.pull(physical, to=to, samples_per_cell=2)
    x, _ = inside_points(h, space.shape, 500, 4)
    pushed = space.push(pulled, x)["field"]
    np.testing.assert_allclose(pushed, physical(x), atol=AFFINE_EXACT)


def test_pull_of_a_mesh_field_and_of_an_image(grid_space):
    space, mesh, h = grid_space
    f = mesh.points @ np.array([1.0, 2.0, -1.0]) + 3
    src = mesh.copy(point_data={"f": f})
    grid = space.pull(src, to="index", samples_per_cell=3)
    expect = grid.points.copy()
    phys = space.to_physical(expect)
    # the field is affine in space, so interpolation in the source mesh reproduces it
    np.testing.assert_allclose(grid.point_data["f"], phys @ [1.0, 2.0, -1.0] + 3,
                               atol=AFFINE_EXACT)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    img = RegularGrid(lo, (hi - lo) / 9, (10, 10, 10))
    img.point_data["v"] = img.points @ np.array([0.5, 0.0, 1.0])
    cells = space.pull(img, to="cells", samples_per_cell=3)
    pts = space.to_physical(np.tile(space.cell_samples_stu(3), (mesh.n_cells, 1)),
                            cell_ids=np.repeat(np.arange(mesh.n_cells), 27))
    np.testing.assert_allclose(cells["v"].reshape(-1), pts @ [0.5, 0.0, 1.0],
                               atol=AFFINE_EXACT)


@pytest.mark.parametrize("to", ["index", "cells"])
def test_pull_of_a_mesh_gives_its_fields_only(grid_space, to):
    # sample()'s bookkeeping arrays (valid, cell_id, exact) are not fields: an 'exact'
    # pulled along was counted as a field by hexmap pull and pushed back as a blend of 0/1
    space, mesh, _ = grid_space
    src = mesh.copy(point_data={"f": mesh.points[:, 0]})
    for names in (None, ["f"]):
        pulled = space.pull(src, to=to, samples_per_cell=2, names=names)
        fields = pulled.point_data if to == "index" else pulled
        assert sorted(fields) == ["f"]


@pytest.mark.parametrize("to", ["index", "cells"])
def test_pull_push_of_smooth_field_converges_at_second_order(grid_space, to):
    space, mesh, h = grid_space
    x, _ = inside_points(h, space.shape, 3000, 5)

    def physical(points):
        return np.sin(2 * points[:, 0]) * np.cos(points[:, 1]) + points[:, 2] ** 2

    errors = []
    for m in (2, 4, 8) if to == "index" else (3, 5, 9):
        pulled = space.pull(physical, to=to, samples_per_cell=m)
        errors.append(np.abs(space.push(pulled, x)["field"] - physical(x)).max())
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((rates > 1.7) & (rates < 2.5)), rates


def test_regular_grid_needs_three_numbers_an_axis():
    # RegularGrid(origin, spacing, (30, 30)) was numpy's "cannot reshape array of size 2
    # into shape (3,)" (found by QA sweep 2)
    for args in (((0, 0), (1, 1, 1), (2, 2, 2)), ((0, 0, 0), 1.0, (2, 2, 2)),
                 ((0, 0, 0), (1, 1, 1), (2, 2))):
        with pytest.raises(InvalidArgumentError, match="must be 3 numbers"):
            RegularGrid(*args)


def test_regular_grid_interpolation():
    img = RegularGrid([1.0, 2.0, 3.0], [0.5, 0.25, 1.0], (4, 5, 3))
    img.point_data["a"] = img.points @ np.array([1.0, -2.0, 0.5])
    img.point_data["vec"] = np.c_[img.points, img.points[:, 0]]
    rng = np.random.default_rng(7)
    x = img.origin + rng.uniform(0, 1, (200, 3)) * img.spacing * (np.array(img.dims) - 1)
    out = img.interpolate(x)
    np.testing.assert_allclose(out["a"], x @ [1.0, -2.0, 0.5], atol=ROUNDOFF)
    assert out["vec"].shape == (200, 4)
    assert np.isnan(img.interpolate(np.array([[0.0, 0.0, 0.0]]))["a"]).all()


def test_validation(grid_space):
    space, mesh, _ = grid_space
    with pytest.raises(InvalidArgumentError, match="dims >= 2"):
        RegularGrid([0, 0, 0], [1, 1, 1], (1, 3, 3))
    with pytest.raises(InvalidArgumentError, match="has 3 rows"):
        RegularGrid([0, 0, 0], [1, 1, 1], (2, 2, 2), {"a": np.zeros(3)})
    with pytest.raises(InvalidArgumentError, match="`weights` must be 'auto'"):
        ParametricSpace(mesh, weights="closest")
    with pytest.raises(InvalidArgumentError, match="`mesh` must be"):
        ParametricSpace(mesh.points)
    with pytest.raises(InvalidArgumentError, match="`samples_per_cell` must be an integer >= 2"):
        space.pull(lambda p: p[:, 0], to="cells", samples_per_cell=1)
    with pytest.raises(InvalidArgumentError, match="`samples_per_cell` must be an integer"):
        space.pull(lambda p: p[:, 0], samples_per_cell=1.5)
    with pytest.raises(InvalidArgumentError, match="`to` must be"):
        space.pull(lambda p: p[:, 0], to="faces")
    with pytest.raises(InvalidArgumentError, match=r"must have shape \(24, m, m, m"):
        space.push({"f": np.zeros((24, 2, 3, 2))}, mesh.points[:2])
    with pytest.raises(InvalidArgumentError, match="no field 'g'"):
        space.push({"f": np.zeros((24, 2, 2, 2))}, mesh.points[:2], names=["g"])
    with pytest.raises(InvalidArgumentError, match="`field` must be"):
        space.push(3.0, mesh.points[:2])
    with pytest.raises(InvalidArgumentError, match="`cell_ids` must"):
        space.to_physical(np.zeros((2, 3)), cell_ids=np.array([0, 99]))
    with pytest.raises(InvalidArgumentError, match="no array"):
        space.pull(mesh.copy(point_data={"f": mesh.points[:, 0]}), names=["g"])


def test_cell_coordinates_beyond_the_cell_give_nan(tmp_path, capsys):
    """to_physical with cell coordinates: s = 1.5 is no point of its cell (the map would
    extrapolate): NaN and valid = 0, exit 1, as index coordinates beyond the grid; round-off
    beyond [0, 1] (1 + 1e-10, -1e-12) still maps; hexmap.forward evaluates anywhere."""
    from hexmap.cli.main import main
    from hexmap.query.parametric import STU_SLACK, ParametricSpace
    mesh = hexmap.read("data/projective_grid.vtu")
    space = ParametricSpace(mesh)
    stu = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [1 + 1e-10, 0.0, -1e-12],
                    [0.5, -2 * STU_SLACK, 0.5]])
    out = space.to_physical(stu, cell_ids=np.array([0, 0, 3, 1]))
    assert np.isfinite(out[[0, 2]]).all() and np.isnan(out[[1, 3]]).all()
    c = mesh.corners[[0]]
    ext = hexmap.forward(c, space.maps.weights[[0]], stu[[1]])
    assert np.isfinite(ext).all()
    p = tmp_path / "p.csv"
    p.write_text("cell_id,s,t,u\n0,0.5,0.5,0.5\n0,1.5,0.5,0.5\n")
    assert main(["physical", "data/projective_grid.vtu", str(p), "-o",
                 str(tmp_path / "q.csv"), "-q"]) == 1
    rows = np.genfromtxt(tmp_path / "q.csv", delimiter=",", names=True)
    assert rows["valid"].tolist() == [1, 0] and np.isnan(rows["x"][1])


def test_auto_takes_the_files_theorem3_weights():
    # weights="auto" takes the mesh's cell data `weights` when they are birational, but it
    # tested them by Theorem 2 only: a mesh with Theorem 3 cells (hexmap weights --theorem
    # auto, hexmap mesh --shell) had its weights replaced by conforming ones without a
    # word, so ParametricSpace, push and deform disagreed with `hexmap locate --weights`.
    from hexmap.meshing.samples import box_grid
    from hexmap.meshing.shell import cubed_sphere
    from hexmap.query.parametric import shared_weights
    box, shell = box_grid((2, 2, 2)), cubed_sphere(2, 1, r_inner=0.5, r_outer=1.0)
    mesh = hexmap.Mesh(np.vstack([box.points, shell.points + [3.0, 0.0, 0.0]]),
                       np.vstack([box.cells, shell.cells + box.n_points]))
    free = np.tile([1.0, 1.3, 0.8, 1.1], (mesh.n_cells, 1))
    res = hexmap.assign_weights(mesh, theorem="auto", strategy="explicit", free=free)
    assert (res.theorem == 3).any() and np.isfinite(res.weights).all()
    given = mesh.copy(cell_data={"weights": res.weights})
    w, _ = shared_weights(given)
    np.testing.assert_array_equal(w, res.weights)
    stu = np.array([[0.2, 0.7, 0.4]])
    c = int(np.flatnonzero(res.theorem == 3)[0])
    x = hexmap.forward(mesh.corners[[c]], res.weights[[c]], stu)
    back = ParametricSpace(given).to_parametric(x)
    assert back.cell_ids.tolist() == [c]
    np.testing.assert_allclose(back.stu, stu, atol=1e-12)
    # weights of neither theorem are still replaced (stale ones of moved points)
    bad = res.weights.copy()
    bad[c] = [1, 2, 3, 4, 5, 6, 7, 8]
    w2, _ = shared_weights(mesh.copy(cell_data={"weights": bad}))
    assert not np.array_equal(w2, bad)


def test_pull_of_a_lattice_mesh_names_the_argument_that_selects_fields():
    # A lattice's to_mesh() holds 'weights' as point and as cell data; pulling it as the
    # field failed with sample()'s "select one with `point_data=` / `cell_data=`", which
    # pull() does not take: the message now names `names=` (hexmap pull --fields).
    lat = hexmap.PlaneLattice.around(np.random.default_rng(0).random((50, 3)), (3, 3, 3),
                                     padding=0.1)
    mesh = lat.to_mesh()
    mesh.point_data["f"] = mesh.points @ [1.0, 2.0, 3.0]
    space = hexmap.ParametricSpace(lat)
    with pytest.raises(InvalidArgumentError, match=r"'weights' is both .*`names=\[\.\.\.\]`"
                       r" \(hexmap pull --fields A,B\)"):
        space.pull(mesh, to="index")
    grid = space.pull(mesh, to="index", names=["f"])
    np.testing.assert_allclose(grid.point_data["f"],
                               space.to_physical(grid.points) @ [1.0, 2.0, 3.0], atol=1e-12)

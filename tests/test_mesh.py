"""Tests of the Mesh object: validation at construction, cached arrays, duplicate points."""

import numpy as np
import pytest

from hexmap.errors import InvalidMeshError
from hexmap.mesh import Mesh
from hexmap.mesh.grid import grid_cells, grid_points
from hexmap.meshing.samples import box_grid


def _box():
    return grid_points((2, 1, 1)), grid_cells((2, 1, 1))


def test_basic_properties():
    pts, cells = _box()
    m = Mesh(pts, cells, point_data={"f": np.arange(12.0)}, cell_data={"c": [1, 2]},
             other_cells=[("quad", [[0, 1, 4, 3]]), ("quad", [[1, 2, 5, 4]]),
                          ("line", [[0, 1]])], structured_shape=(2, 1, 1), source="a.vtu")
    assert (m.n_points, m.n_cells) == (12, 2)
    assert m.points.dtype == np.float64 and m.cells.dtype == np.int64
    assert m.corners.shape == (2, 8, 3)
    np.testing.assert_array_equal(m.corners[1, 0], pts[cells[1, 0]])
    assert m.other_cell_counts == {"quad": 2, "line": 1}
    assert "structured (2, 1, 1)" in repr(m) and "quad" in repr(m)
    c = m.copy(points=pts + 1.0)
    np.testing.assert_array_equal(c.points, pts + 1.0)
    assert c.structured_shape == (2, 1, 1) and c.source == "a.vtu"
    assert c.cell_data.keys() == {"c"}


@pytest.mark.parametrize("points, cells, kw, match", [
    (np.zeros((12, 2)), None, {}, r"`points` must have shape \(p, 3\); got \(12, 2\)"),
    (None, np.zeros((2, 4), int), {}, r"`cells` must have shape \(n, 8\); got \(2, 4\)"),
    (None, np.zeros((0, 8), int), {}, "no hexahedra"),
    (None, np.zeros((2, 8)), {}, "integer point indices"),
    (None, np.full((2, 8), 12), {}, r"outside 0\.\.11"),
    (None, np.full((2, 8), -1), {}, "outside"),
    (None, None, {"point_data": {"f": np.zeros(3)}}, "point data 'f' has 3 rows"),
    (None, None, {"cell_data": {"c": np.zeros(3)}}, "cell data 'c' has 3 rows"),
    # a vector field by component (scikit-fem's u[basis.nodal_dofs]): named as transposed
    (None, None, {"point_data": {"u": np.zeros((3, 12))}},
     r"point data 'u' has 3 rows; the mesh has 12 points\. It looks transposed: pass u\.T"),
    (None, None, {"cell_data": {"c": np.zeros((4, 2))}}, r"It looks transposed: pass c\.T"),
    # a scalar: len() of an unsized object was a bare TypeError
    (None, None, {"point_data": {"s": np.float64(1.0)}}, "point data 's' has 0 rows"),
    (None, None, {"structured_shape": (3, 1, 1)}, "does not match 2 cells"),
])
def test_validation(points, cells, kw, match):
    pts, cl = _box()
    with pytest.raises(InvalidMeshError, match=match):
        Mesh(pts if points is None else points, cl if cells is None else cells, **kw)


def test_nan_points_name_the_source():
    pts, cells = _box()
    pts[3, 1] = np.nan
    pts[5, 0] = np.inf
    with pytest.raises(InvalidMeshError, match=r"^bad\.vtu: 2 point\(s\) have NaN or infinite.*"
                                                r"\[3, 5\]"):
        Mesh(pts, cells, source="bad.vtu")


def test_duplicate_points_none():
    assert box_grid((2, 2, 2)).duplicate_points() == []


def test_duplicate_points_exact_and_distance():
    m = box_grid((2, 1, 1))
    pts = np.vstack([m.points, m.points[[4, 0, 4]], m.points[7] + 1e-9])   # ids 12, 13, 14, 15
    dup = Mesh(pts, m.cells)
    groups = dup.duplicate_points()
    assert [g.tolist() for g in groups] == [[0, 13], [4, 12, 14]]
    near = dup.duplicate_points(distance=1e-6)
    assert [g.tolist() for g in near] == [[0, 13], [4, 12, 14], [7, 15]]
    assert all(g.dtype == np.int64 for g in near)


def test_finite_check_survives_overflowing_sums():
    """The one-pass finiteness check sums the coordinates: a sum that overflows must not
    reject finite points, and one bad value among huge ones is still named."""
    base = box_grid((1, 1, 1))
    huge = base.points * 1.7e308 / 2 + 1.7e308 / 2
    mesh = Mesh(huge, base.cells)
    assert np.isfinite(mesh.points).all()
    huge[5, 1] = np.inf
    with pytest.raises(InvalidMeshError, match=r"1 point\(s\) have NaN or infinite "
                       r"coordinates \(first ids: \[5\]\)"):
        Mesh(huge, base.cells)


@pytest.mark.parametrize("block", [("tetra", [[0, 1, 2, 1000]]), ("tetra", [[0, 1, 2, -1]]),
                                   ("tetra", [[0, 1, 2]]), ("wedge", [0, 1, 2, 3, 4, 5])])
def test_corrupt_other_cells_are_refused(block):
    # Kept without a word, written to a .vtu that hexmap.read refuses, and check_mesh /
    # fix_mesh / deform ended in an IndexError (found by QA sweep 2).
    grid = box_grid((1, 1, 1))
    with pytest.raises(InvalidMeshError, match="`other_cells` block"):
        Mesh(grid.points, grid.cells, other_cells=[block])
    ok = Mesh(grid.points, grid.cells, other_cells=[("tetra", [[0, 1, 2, 4]]),
                                                    ("polygon5", np.zeros((0, 5), int))])
    assert [t for t, _ in ok.other_cells] == ["tetra", "polygon5"]

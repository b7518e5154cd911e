"""Tests for hexmap.io.image: .vti files as RegularGrid."""

import numpy as np
import pytest
import pyvista as pv

from hexmap.errors import MeshFileNotFoundError, MeshFormatError
from hexmap.io.image import read_image, write_image
from hexmap.mesh.structured import RegularGrid


def test_write_then_read_is_exact(tmp_path):
    grid = RegularGrid([0.5, -1.0, 2.0], [0.1, 0.2, 0.3], (4, 3, 5))
    grid.point_data["a"] = np.random.default_rng(0).normal(size=grid.n_points)
    grid.point_data["v"] = grid.points
    write_image(tmp_path / "g.vti", grid)
    back = read_image(tmp_path / "g.vti")
    assert back.dims == grid.dims
    np.testing.assert_array_equal(back.origin, grid.origin)
    np.testing.assert_array_equal(back.spacing, grid.spacing)
    np.testing.assert_array_equal(back.point_data["a"], grid.point_data["a"])
    np.testing.assert_array_equal(back.points, pv.read(tmp_path / "g.vti").points)


def test_cell_data_only_images_become_point_data(tmp_path):
    img = pv.ImageData(dimensions=(3, 3, 3))
    img.cell_data["c"] = np.ones(img.n_cells)
    img.save(tmp_path / "c.vti")
    np.testing.assert_allclose(read_image(tmp_path / "c.vti").point_data["c"], 1.0)


def test_refusals(tmp_path):
    with pytest.raises(MeshFileNotFoundError, match="not found"):
        read_image(tmp_path / "none.vti")
    (tmp_path / "x.vtu").write_text("")
    with pytest.raises(MeshFormatError, match="must be a .vti"):
        read_image(tmp_path / "x.vtu")
    pv.ImageData(dimensions=(3, 3, 1)).save(tmp_path / "flat.vti")
    with pytest.raises(MeshFormatError, match="at least 2 points on each axis"):
        read_image(tmp_path / "flat.vti")
    grid = RegularGrid([0, 0, 0], [1, 1, 1], (2, 2, 2))
    with pytest.raises(MeshFormatError, match="written as .vti"):
        write_image(tmp_path / "g.vtk", grid)
    (tmp_path / "bad.vti").write_text("not xml")
    with pytest.raises(MeshFormatError, match="bad.vti: not a readable VTK XML .vti file"):
        read_image(tmp_path / "bad.vti")

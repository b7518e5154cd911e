"""Tests for hexmap.meshing.tetmesh: fTetWild wrapper, surface checks, volume-mesh splitting."""

import os

import numpy as np
import pytest
import pytetwild  # noqa: F401
import pyvista as pv

from hexmap.cell import geometry  # noqa: E402
from hexmap.errors import InvalidArgumentError, InvalidMeshError, MeshFileNotFoundError  # noqa: E402
from hexmap.io import read_surface
from hexmap.meshing import tetmesh
from hexmap.meshing.tetsplit import tet_volumes

#: Coarse, unoptimised fTetWild settings: well under a second on the tiny spheres below.
FAST = dict(edge_length_rel=0.3, optimize=False, threads=1)

#: Relative face warp allowed (warp over the face's longer diagonal).  The split faces are
#: planar in exact arithmetic; in floating point, unoptimised fTetWild output has slivers
#: whose skinny faces amplify the rounding of the split points in the warp formula (absolute
#: warps up to 1.2e-13 seen; fTetWild is not deterministic).  Far below hexmap's planarity
#: tolerance (TOL.planarity = 1e-9), which is what Configuration 1 needs.
RELATIVE_WARP = 1e-11


def sphere(res=8):
    s = pv.Sphere(theta_resolution=res, phi_resolution=res)
    return np.asarray(s.points, float), np.asarray(s.regular_faces, int)


def assert_birational_mesh(mesh):
    corners = mesh.corners
    _, warp = geometry.planarity_residuals(corners - corners[:, :1])
    assert np.nanmax(warp) < RELATIVE_WARP
    assert np.all(geometry.classify_cells(corners).config1)


def test_surface_to_hexes_keeps_cwd_clean(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = tetmesh.surface_to_hexes(sphere(), **FAST)
    assert os.listdir(tmp_path) == []           # no __tracked_surface.stl left behind
    assert os.getcwd() == str(tmp_path)
    assert res.mesh.n_cells == 4 * len(res.tet_cells)
    assert res.surface.closed
    assert set(res.timings) == {"read", "tetrahedralize", "split"}
    assert_birational_mesh(res.mesh)
    np.testing.assert_array_equal(res.mesh.cell_data["source_cell"][:8], [0] * 4 + [1] * 4)


def test_optimised_run_and_absolute_edge_length(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    pts, faces = sphere()
    tet_points, tets, _ = tetmesh.tetrahedralize(pts, faces, edge_length=0.5, threads=1)
    assert len(tets) > 0
    assert np.all(tet_volumes(tet_points, tets) > 0)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("suffix", [".stl", ".ply", ".obj", ".vtp"])
def test_read_surface_formats(tmp_path, suffix):
    path = tmp_path / f"box{suffix}"
    pv.Cube().save(path) if suffix != ".obj" else pv.Cube().triangulate().save(path)
    points, faces = read_surface(str(path))
    assert faces.shape == (12, 3)
    rep = tetmesh.check_surface(points, faces)
    assert rep.closed and rep.n_degenerate_faces == 0


def test_open_surface_error_and_warning(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    pts, faces = sphere()
    opened = faces[1:]
    with pytest.raises(InvalidMeshError, match="not closed: 3 open edge"):
        tetmesh.tetrahedralize(pts, opened, **FAST)
    with pytest.warns(tetmesh.SurfaceWarning, match="open edge"):
        _, tets, rep = tetmesh.tetrahedralize(pts, opened, open_surface="warn", **FAST)
    assert rep.n_open_edges == 3


def test_nonmanifold_edges_counted():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]])
    faces = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]])
    assert tetmesh.check_surface(pts, faces).n_nonmanifold_edges == 1


def test_bad_input_errors(tmp_path):
    pts, faces = sphere()
    with pytest.raises(InvalidArgumentError, match=r"`faces` must have shape \(f, 3\)"):
        tetmesh.tetrahedralize(pts, np.zeros((0, 3), int))
    with pytest.raises(InvalidArgumentError, match=r"`points` must have shape \(p, 3\)"):
        tetmesh.tetrahedralize(np.zeros((0, 3)), faces)
    flat = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]])
    with pytest.raises(InvalidMeshError, match="degenerate"):
        tetmesh.tetrahedralize(flat, np.array([[0, 1, 2], [0, 2, 1]]))
    with pytest.raises(InvalidArgumentError, match="not both"):
        tetmesh.tetrahedralize(pts, faces, edge_length=0.1, edge_length_rel=0.1)
    with pytest.raises(InvalidArgumentError, match=r"`edge_length_rel` must be in \(0, 1\]"):
        tetmesh.tetrahedralize(pts, faces, edge_length_rel=2.0)
    with pytest.raises(InvalidArgumentError, match="`edge_length` must be a positive"):
        tetmesh.tetrahedralize(pts, faces, edge_length=-1.0)
    with pytest.raises(InvalidArgumentError, match="`epsilon` must be positive"):
        tetmesh.tetrahedralize(pts, faces, epsilon=0.0)
    with pytest.raises(InvalidArgumentError, match="`threads` must be >= 0"):
        tetmesh.tetrahedralize(pts, faces, threads=-2)
    with pytest.raises(InvalidArgumentError, match="`open_surface` must be"):
        tetmesh.tetrahedralize(pts, faces, open_surface="ignore")
    with pytest.raises(InvalidMeshError, match="NaN"):
        tetmesh.check_surface(np.full((3, 3), np.nan), np.array([[0, 1, 2]]))
    with pytest.raises(MeshFileNotFoundError, match="surface file not found"):
        read_surface(str(tmp_path / "missing.stl"))
    empty = tmp_path / "empty.vtp"
    pv.PolyData().save(empty)
    with pytest.raises(InvalidMeshError, match="no triangles"):
        read_surface(str(empty))


def tet_grid():
    return pv.ImageData(dimensions=(3, 3, 3)).to_tetrahedra().clean()


@pytest.mark.parametrize("suffix", [".vtu", ".msh"])
def test_volume_tet_mesh_file(tmp_path, suffix):
    grid = tet_grid()
    path = tmp_path / f"tets{suffix}"
    if suffix == ".msh":
        import meshio
        meshio.write(path, meshio.Mesh(np.asarray(grid.points), [("tetra",
                     grid.cells_dict[pv.CellType.TETRA])]), file_format="gmsh22", binary=False)
    else:
        grid.save(path)
    res = tetmesh.volume_to_hexes(str(path))
    assert res.mesh.n_cells == 4 * grid.n_cells
    assert_birational_mesh(res.mesh)


def test_volume_mixed_mesh(tmp_path):
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1],
                    [1, 1, 1], [0, 1, 1], [0.5, 0.5, 1.6], [2, 0, 0], [2, 1, 0], [2, 0.5, 1]],
                   float)
    cells = {pv.CellType.HEXAHEDRON: np.array([[0, 1, 2, 3, 4, 5, 6, 7]]),
             pv.CellType.PYRAMID: np.array([[4, 5, 6, 7, 8]]),
             pv.CellType.TETRA: np.array([[1, 9, 10, 11]]),
             pv.CellType.WEDGE: np.array([[1, 2, 5, 9, 10, 11]])}
    path = tmp_path / "mixed.vtu"
    pv.UnstructuredGrid(cells, pts).save(path)
    res = tetmesh.volume_to_hexes(str(path))
    assert res.n_nonconforming == 1      # the hexahedron's top face under the pyramid
    assert res.mesh.n_cells == 1 + 4 * (1 + 3 + 2)
    assert np.sum(res.mesh.cell_data["source_cell"] < 0) == 1
    assert np.all(geometry.classify_cells(res.mesh.corners).config1)


def test_volume_unsupported_types(tmp_path):
    pts = np.asarray(tet_grid().points)
    path = tmp_path / "quadratic.vtu"
    qt = pv.UnstructuredGrid({pv.CellType.QUADRATIC_TETRA: np.arange(10)[None]},
                             np.random.default_rng(0).uniform(size=(10, 3)))
    qt.save(path)
    with pytest.raises(InvalidMeshError, match="not supported"):
        tetmesh.volume_to_hexes(str(path))
    surf = tmp_path / "tris.vtu"
    pv.UnstructuredGrid({pv.CellType.TRIANGLE: np.array([[0, 1, 2]])}, pts[:3]).save(surf)
    with pytest.raises(InvalidMeshError, match="no volume cells"):
        tetmesh.volume_to_hexes(str(surf))




def test_a_flat_tet_from_the_mesher_is_reported_as_the_mesher_s(monkeypatch):
    # not "remove such tets from the mesh": the user gave a surface, fTetWild made the tets
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]], dtype=float)
    monkeypatch.setattr(tetmesh, "tetrahedralize",
                        lambda *a, **k: (pts, np.array([[0, 1, 2, 3], [0, 1, 2, 4]]), {}))
    tri = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    with pytest.raises(InvalidMeshError, match=r"the tetrahedral mesh fTetWild made of it is "
                                               r"not usable \(1 of the 2 tetrahedra are flat"
                                               r".*try another --edge-length-rel"):
        tetmesh.surface_to_hexes((pts[:4], tri))

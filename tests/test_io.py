"""Tests of hexmap.io: write-read round trips for every claimed format, node orders, mixed
meshes, every error path, atomic output, point clouds."""

import os
import sys

import numpy as np
import pytest
import pyvista as pv
import vtk

import hexmap
from hexmap import io as hio
from hexmap.cell.reference import IJK
from hexmap.errors import (
    InvalidArgumentError,
    InvalidMeshError,
    MeshFileNotFoundError,
    MeshFormatError,
    MissingDependencyError,
    OutputExistsError,
)
from hexmap.io import _vtk as hvtk
from hexmap.mesh import Mesh
from hexmap.mesh.grid import grid_cells
from hexmap.meshing.samples import box_grid, projective_grid

#: Legacy ASCII .vtk stores about 11 significant digits; every other format is exact.
ASCII_VTK_RTOL = 1e-9

OTHER = [("tetra", [[0, 1, 3, 12]]), ("wedge", [[0, 1, 3, 12, 13, 15]]),
         ("pyramid", [[0, 1, 4, 3, 12]]), ("quad", [[0, 1, 4, 3], [1, 2, 5, 4]]),
         ("triangle", [[0, 1, 3]]), ("line", [[0, 1], [1, 2]]), ("vertex", [[5]])]


def sample(shape=(3, 2, 2), other=False):
    """A projective grid with float/int/vector point and cell data (structured unless mixed)."""
    m, _ = projective_grid(shape, seed=1)
    rng = np.random.default_rng(2)
    pd = {"temperature": rng.standard_normal(m.n_points), "velocity": rng.standard_normal((m.n_points, 3))}
    cd = {"material": np.arange(m.n_cells, dtype=np.int32) % 3, "pressure": rng.standard_normal(m.n_cells)}
    return Mesh(m.points, m.cells, point_data=pd, cell_data=cd,
                other_cells=OTHER if other else None,
                structured_shape=None if other else m.structured_shape)


# (extension, write kwargs, point data kept, cell data kept, structured kept, module needed)
FORMATS = [
    (".vtu", {}, True, True, True, None),
    (".vtu", {"binary": False}, True, True, True, None),
    (".vtk", {}, True, True, True, None),
    (".vtk", {"binary": False}, True, True, True, None),
    (".vts", {}, True, True, True, None),
    (".vts", {"binary": False}, True, True, True, None),
    (".msh", {}, True, True, False, None),
    (".msh", {"binary": False}, True, True, False, None),
    (".inp", {}, False, False, False, None),
    (".med", {}, True, True, False, "h5py"),
    (".e", {}, True, False, False, "netCDF4"),
    (".exo", {}, True, False, False, "netCDF4"),
    (".xdmf", {}, True, True, False, "h5py"),
]


def _ids(f):
    return f[0] + ("-ascii" if f[1].get("binary") is False else "")


def assert_same(got, want, rtol=0.0, point_data=True, cell_data=True):
    np.testing.assert_allclose(got.points, want.points, rtol=rtol, atol=0)
    np.testing.assert_array_equal(got.cells, want.cells)
    for kind, keep in (("point_data", point_data), ("cell_data", cell_data)):
        if not keep:
            continue
        g, w = getattr(got, kind), getattr(want, kind)
        for name, arr in w.items():
            assert name in g, f"{kind} {name!r} lost; got {sorted(g)}"
            np.testing.assert_allclose(np.asarray(g[name], float).reshape(arr.shape), arr,
                                       rtol=rtol, atol=0)


@pytest.mark.parametrize("fmt", FORMATS, ids=_ids)
def test_round_trip(tmp_path, fmt):
    ext, kw, pdata, cdata, structured, module = fmt
    mesh = sample()
    path = tmp_path / f"mesh{ext}"
    hexmap.write(path, mesh, **kw)
    got = hexmap.read(path)
    rtol = ASCII_VTK_RTOL if ext == ".vtk" and kw.get("binary") is False else 0.0
    assert_same(got, mesh, rtol, pdata, cdata)
    assert got.source == str(path)
    assert got.structured_shape == (mesh.structured_shape if structured else None)
    assert got.other_cells == []
    assert sorted(os.listdir(tmp_path)) == [path.name]          # no temporary files left


#: other-cell types a meshio writer cannot store (abaqus) or cannot read back (xdmf vertex).
UNSUPPORTED_OTHER = {".inp": "pyramid, vertex", ".xdmf": "vertex"}


@pytest.mark.parametrize("fmt", [f for f in FORMATS if f[0] not in (".vts",)], ids=_ids)
def test_mixed_round_trip_keep(tmp_path, fmt):
    ext, kw, pdata, cdata, _, module = fmt
    mesh = sample(other=True)
    path = tmp_path / f"mixed{ext}"
    unsupported = UNSUPPORTED_OTHER.get(ext)
    if unsupported:
        with pytest.raises(MeshFormatError, match=rf"cannot store {unsupported} cells; write "
                                                  r"\.vtu \(from Python, other_cells='drop'"):
            hexmap.write(path, mesh, other_cells="keep", **kw)
        assert not path.exists()
        mesh = Mesh(mesh.points, mesh.cells, mesh.point_data, mesh.cell_data,
                    [(t, c) for t, c in mesh.other_cells if t not in unsupported])
    hexmap.write(path, mesh, other_cells="keep", **kw)
    got = hexmap.read(path)
    rtol = ASCII_VTK_RTOL if ext == ".vtk" and kw.get("binary") is False else 0.0
    assert_same(got, mesh, rtol, pdata, cdata)
    want = {t: np.asarray(c) for t, c in OTHER if t not in (unsupported or "")}
    assert got.other_cell_counts == {t: len(c) for t, c in want.items()}
    for t, c in got.other_cells:
        np.testing.assert_array_equal(c, want[t])
    assert hexmap.read(path, keep_other=False).other_cells == []


@pytest.mark.parametrize("ext", [".vtu", ".vtk", ".msh"])
def test_mixed_drop(tmp_path, ext):
    mesh = sample(other=True)
    hexmap.write(tmp_path / f"m{ext}", mesh, other_cells="drop")
    got = hexmap.read(tmp_path / f"m{ext}")
    assert got.other_cells == [] and got.n_cells == mesh.n_cells
    assert_same(got, mesh)


@pytest.mark.parametrize("version", ["gmsh22", "gmsh"])
@pytest.mark.parametrize("binary", [True, False])
def test_gmsh_read_both_versions(tmp_path, version, binary):
    import meshio
    mesh = sample()
    path = tmp_path / "v.msh"
    meshio.write(path, meshio.Mesh(mesh.points, [("hexahedron", mesh.cells)]),
                 file_format=version, binary=binary)
    assert path.read_bytes().splitlines()[1].startswith(b"4.1" if version == "gmsh" else b"2.2")
    assert_same(hexmap.read(path), mesh, point_data=False, cell_data=False)


def test_structured_shape_survives_vts(tmp_path):
    mesh = sample((4, 3, 2))
    hexmap.write(tmp_path / "s.vts", mesh)
    grid = pv.read(tmp_path / "s.vts")
    assert tuple(grid.dimensions) == (5, 4, 3)
    np.testing.assert_array_equal(grid.points, mesh.points)   # (I, J, K) order, I fastest
    back = hexmap.read(tmp_path / "s.vts")
    assert back.structured_shape == (4, 3, 2)
    hexmap.write(tmp_path / "s2.vts", back)
    assert hexmap.read(tmp_path / "s2.vts").structured_shape == (4, 3, 2)


def test_legacy_structured_vtk(tmp_path):
    mesh = sample((2, 3, 2))
    grid = hvtk.mesh_to_sgrid(mesh)
    writer = vtk.vtkStructuredGridWriter()
    writer.SetFileTypeToBinary()
    writer.SetFileName(str(tmp_path / "s.vtk"))
    writer.SetInputData(grid)
    writer.Write()
    got = hexmap.read(tmp_path / "s.vtk")
    assert got.structured_shape == (2, 3, 2)
    assert_same(got, mesh)


def test_unstructured_vtu_without_grid_order_is_not_structured(tmp_path):
    mesh = sample()
    shuffled = Mesh(mesh.points, mesh.cells[::-1])
    hexmap.write(tmp_path / "u.vtu", shuffled)
    assert hexmap.read(tmp_path / "u.vtu").structured_shape is None


def _tagged_vtu(path, cells, points, shape):
    """A .vtu of ``cells`` that carries hexmap's structured-shape field data ``shape``."""
    grid = pv.UnstructuredGrid({pv.CellType.HEXAHEDRON: np.asarray(cells)}, points)
    grid.field_data[hvtk.SHAPE_FIELD] = np.asarray(shape, dtype=np.int64)
    grid.save(path)


def _broken_grids(shape):
    """The cells of ``grid_cells(shape)`` changed in ways that keep them hexahedra of the
    same points: none is numbered as the grid (but "two cells swapped" of one cell)."""
    g = grid_cells(shape)
    out = {}
    out["last corner of the last cell"] = g.copy()
    out["last corner of the last cell"][-1, 7] = 0
    swapped = g.copy()
    swapped[[0, -1]] = swapped[[-1, 0]]
    out["two cells swapped"] = swapped
    turned = g.copy()
    turned[len(g) // 2] = turned[len(g) // 2][[1, 2, 3, 0, 5, 6, 7, 4]]
    out["one cell's corners turned"] = turned
    out["every cell's corners turned"] = g[:, [1, 2, 3, 0, 5, 6, 7, 4]]
    out["reversed"] = g[::-1]
    return out


@pytest.mark.parametrize("block", [None, 5])
def test_structured_tag_is_checked_against_the_cells(tmp_path, monkeypatch, block):
    # A .vtu tagged with a grid shape is structured only when its cells are numbered as
    # that grid (checked block by block: ``block`` cells at a time as well).
    if block is not None:
        monkeypatch.setattr(hvtk, "STRUCTURE_BLOCK", block)
    shape = (4, 3, 2)
    mesh = sample(shape)
    _tagged_vtu(tmp_path / "ok.vtu", mesh.cells, mesh.points, shape)
    assert hexmap.read(tmp_path / "ok.vtu").structured_shape == shape
    for name, cells in _broken_grids(shape).items():
        _tagged_vtu(tmp_path / "bad.vtu", cells, mesh.points, shape)
        got = hexmap.read(tmp_path / "bad.vtu")
        np.testing.assert_array_equal(got.cells, cells)
        assert got.structured_shape is None, name
    for wrong in ((3, 4, 2), (2, 3, 4), (24, 1, 1), (4, 3), (4, 3, 0)):   # the cells, another tag
        _tagged_vtu(tmp_path / "tag.vtu", mesh.cells, mesh.points, wrong)
        assert hexmap.read(tmp_path / "tag.vtu").structured_shape is None, wrong


@pytest.mark.parametrize("shape", [(4, 3, 2), (1, 1, 1), (1, 5, 1), (7, 1, 3)])
def test_is_structured_is_the_comparison_with_grid_cells(monkeypatch, shape):
    # The blockwise test gives the answer of comparing with the whole grid_cells(shape).
    monkeypatch.setattr(hvtk, "STRUCTURE_BLOCK", 4)
    points = np.random.default_rng(0).random((int(np.prod(np.add(shape, 1))), 3))
    for cells in [grid_cells(shape), *_broken_grids(shape).values()]:
        mesh = Mesh(points, cells)
        for s in {shape, shape[::-1], (shape[0], shape[2], shape[1])}:
            want = bool(np.array_equal(grid_cells(s), cells))
            assert hvtk._is_structured(mesh, np.array(s)) == want, (cells, s)


@pytest.mark.parametrize("kind", ["vti", "vtr"])
def test_image_and_rectilinear(tmp_path, kind):
    if kind == "vti":
        grid = pv.ImageData(dimensions=(4, 3, 2), spacing=(0.5, 1.0, 2.0), origin=(1, 2, 3))
    else:
        grid = pv.RectilinearGrid(np.array([0.0, 1.0, 3.0, 6.0]), np.array([0.0, 2.0, 2.5]),
                                  np.array([-1.0, 0.0]))
    grid.cell_data["id"] = np.arange(grid.n_cells)
    grid.point_data["x"] = np.asarray(grid.points)[:, 0].copy()
    grid.save(tmp_path / f"g.{kind}")
    got = hexmap.read(tmp_path / f"g.{kind}")
    assert got.structured_shape == (3, 2, 1)
    np.testing.assert_array_equal(got.cells, grid_cells((3, 2, 1)))
    np.testing.assert_array_equal(got.points, grid.points)
    np.testing.assert_array_equal(got.cell_data["id"], np.arange(6))
    np.testing.assert_array_equal(got.point_data["x"], got.points[:, 0])
    _check_hex_order(got)


def _check_hex_order(mesh):
    """Axis-aligned cells: VTK hex corner v sits at the cell's min + IJK[v] * size."""
    lo, hi = mesh.corners.min(axis=1), mesh.corners.max(axis=1)
    expect = lo[:, None, :] + IJK[None, :, :] * (hi - lo)[:, None, :]
    np.testing.assert_array_equal(mesh.corners, expect)


def test_voxels_reordered(tmp_path):
    image = pv.ImageData(dimensions=(3, 4, 2), spacing=(1.0, 0.5, 2.0))
    ugrid = image.cast_to_unstructured_grid()
    assert set(ugrid.celltypes) == {vtk.VTK_VOXEL}
    ugrid.cell_data["id"] = np.arange(ugrid.n_cells)
    writer = vtk.vtkXMLUnstructuredGridWriter()
    writer.SetFileName(str(tmp_path / "vox.vtu"))
    writer.SetInputData(ugrid)
    writer.Write()
    got = hexmap.read(tmp_path / "vox.vtu")
    np.testing.assert_array_equal(got.cells, grid_cells((2, 3, 1)))
    _check_hex_order(got)
    np.testing.assert_array_equal(got.cell_data["id"], np.arange(6))


def test_pixels_become_quads(tmp_path):
    pts = box_grid((1, 1, 1)).points
    cells = np.array([8, 0, 1, 2, 3, 4, 5, 6, 7, 4, 0, 1, 2, 3])    # hex + pixel (0, 1, 2, 3)
    ugrid = pv.UnstructuredGrid(cells, np.array([12, 8], np.uint8), pts)
    ugrid.save(tmp_path / "p.vtu")
    got = hexmap.read(tmp_path / "p.vtu")
    assert got.other_cells[0][0] == "quad"
    np.testing.assert_array_equal(got.other_cells[0][1], [[0, 1, 3, 2]])


def test_to_pyvista_does_not_share_the_meshs_arrays():
    # The grid's points and point data were the mesh's own arrays: translating or editing
    # the pyvista grid in place moved the hexmap.Mesh (its cached corners and faces stale)
    # (found by QA sweep 2).
    mesh = sample()
    mesh.point_data["f"] = mesh.points[:, 0].copy()
    points, f, corners = mesh.points.copy(), mesh.point_data["f"].copy(), mesh.corners.copy()
    grid = hio.to_pyvista(mesh)
    grid.points[:] += 1.0
    grid.point_data["f"][:] = -1.0
    np.testing.assert_array_equal(mesh.points, points)
    np.testing.assert_array_equal(mesh.point_data["f"], f)
    np.testing.assert_array_equal(mesh.corners, corners)


def test_pyvista_round_trip():
    mesh = sample(other=True)
    grid = hio.to_pyvista(mesh)
    assert isinstance(grid, pv.UnstructuredGrid)
    assert grid.n_cells == mesh.n_cells + sum(len(c) for _, c in OTHER)
    assert np.all(grid.celltypes[:mesh.n_cells] == vtk.VTK_HEXAHEDRON)
    assert np.isnan(grid.cell_data["pressure"][mesh.n_cells:]).all()
    back = hio.from_pyvista(grid)
    assert_same(back, mesh)
    assert back.other_cell_counts == mesh.other_cell_counts
    assert hio.to_pyvista(mesh, other_cells="drop").n_cells == mesh.n_cells
    vol = hio.to_pyvista(sample()).compute_cell_sizes()["Volume"]
    assert (vol > 0).all()                                          # VTK agrees on orientation
    assert hio.from_pyvista(pv.ImageData(dimensions=(2, 3, 4))).structured_shape == (1, 2, 3)


def test_from_pyvista_of_an_explicit_structured_grid_adds_no_arrays():
    # pyvista's cast_to_unstructured_grid added cell arrays BLOCK_I, BLOCK_J, BLOCK_K
    grid = pv.ImageData(dimensions=(4, 3, 2)).cast_to_structured_grid()
    grid.cell_data["c"] = np.arange(grid.n_cells, dtype=float)
    esg = grid.cast_to_explicit_structured_grid()
    mesh = hio.from_pyvista(esg)
    assert list(mesh.cell_data) == ["c"] and mesh.n_cells == esg.n_cells
    assert np.array_equal(mesh.cell_data["c"], esg.cell_data["c"])
    assert np.array_equal(mesh.points, esg.points)
    centres = mesh.corners.mean(axis=1)
    assert np.allclose(centres, esg.cell_centers().points, rtol=0, atol=1e-14)
    assert hexmap.check_mesh(mesh, quality=False).ok


# ----------------------------------------------------------------------------- errors

def test_missing_file(tmp_path):
    with pytest.raises(MeshFileNotFoundError, match=r"nope\.vtu: mesh file not found"):
        hexmap.read(tmp_path / "nope.vtu")


def test_xdmf_whose_h5_is_missing_names_that_file(tmp_path):
    # not "corrupt": the .xdmf is fine, the heavy-data file it names is not beside it
    pytest.importorskip("h5py")
    import meshio

    m = box_grid((2, 2, 2))             # meshio's default: the arrays in an .h5 beside it
    meshio.write(tmp_path / "m.xdmf", meshio.Mesh(m.points, [("hexahedron", m.cells)]))
    h5 = [p for p in tmp_path.iterdir() if p.suffix == ".h5"]
    assert len(h5) == 1
    h5[0].rename(tmp_path / "elsewhere.h5")
    with pytest.raises(MeshFormatError, match=r"m\.xdmf: the data file it refers to is missing "
                                              rf"\(.*{h5[0].name}\); keep the files it names"):
        hexmap.read(tmp_path / "m.xdmf")


def test_folder_is_not_a_mesh(tmp_path):
    (tmp_path / "d.vtu").mkdir()
    with pytest.raises(MeshFormatError, match=r"d\.vtu: is a folder"):
        hexmap.read(tmp_path / "d.vtu")


def test_unknown_extension(tmp_path):
    (tmp_path / "m.stl").write_text("solid")
    with pytest.raises(MeshFormatError, match=r"m\.stl: unknown mesh format '\.stl'; hexmap "
                                              r"reads \.vtu, \.vtk, \.vts"):
        hexmap.read(tmp_path / "m.stl")
    with pytest.raises(MeshFormatError, match=r"unknown output format '\.stl'.*\.vtu"):
        hexmap.write(tmp_path / "m.stl", sample())


@pytest.mark.parametrize("ext, content", [
    (".vtu", "<VTKFile garbage"),
    (".vtu", '<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0">\n'
             '<UnstructuredGrid><Piece NumberOfPoints="8" NumberOfCells="1"><Points>'),
    (".vts", "not xml"),
    (".vtk", "# vtk DataFile Version 4.2\nbroken\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 8 "
             "double\n0 0 0\n"),
    (".vtk", "hello"),
    (".msh", "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n1 2\n"),
    (".inp", "*NODE\n1, a, b\n"),
])
def test_corrupt_files(tmp_path, ext, content):
    path = tmp_path / f"bad{ext}"
    path.write_text(content)
    with pytest.raises((MeshFormatError, InvalidMeshError), match=rf"bad\{ext}: "):
        hexmap.read(path)


def test_meshio_system_exit_becomes_error(tmp_path, monkeypatch):
    import meshio

    def exits(*args, **kwargs):
        sys.exit("meshio gave up")
    monkeypatch.setattr(meshio, "read", exits)
    (tmp_path / "m.msh").write_text("x")
    with pytest.raises(MeshFormatError, match=r"m\.msh: meshio could not read it \(meshio gave up\)"):
        hexmap.read(tmp_path / "m.msh")


@pytest.mark.parametrize("ext, found", [(".vtu", "2 triangle, 1 tetra"),
                                        (".msh", "1 tetra, 2 triangle")])
def test_no_hexahedra(tmp_path, ext, found):
    import meshio
    pts = box_grid((1, 1, 1)).points
    meshio.write(tmp_path / f"t{ext}", meshio.Mesh(pts, [("tetra", [[0, 1, 2, 4]]),
                                                         ("triangle", [[0, 1, 2], [1, 2, 3]])]),
                 **({"file_format": "gmsh22"} if ext == ".msh" else {}))
    with pytest.raises(InvalidMeshError, match=rf"t\{ext}: no hexahedra found \(cells: {found}\); "
                                               "hexmap needs hexahedral cells"):
        hexmap.read(tmp_path / f"t{ext}")


def test_no_cells(tmp_path):
    pv.PolyData(np.zeros((3, 3))).cast_to_unstructured_grid().save(tmp_path / "empty.vtu")
    with pytest.raises(InvalidMeshError, match=r"empty\.vtu: .*(no cells|no hexahedra)"):
        hexmap.read(tmp_path / "empty.vtu")


def test_indices_out_of_range(tmp_path):
    pts = box_grid((1, 1, 1)).points
    bad = pv.UnstructuredGrid(np.array([8, 0, 1, 2, 3, 4, 5, 6, 99]), np.array([12], np.uint8), pts)
    bad.save(tmp_path / "oor.vtu")
    with pytest.raises(InvalidMeshError, match=r"oor\.vtu: 1 cell\(s\) reference point indices "
                                               r"outside 0\.\.7"):
        hexmap.read(tmp_path / "oor.vtu")
    mixed = pv.UnstructuredGrid(np.array([8, 0, 1, 2, 3, 4, 5, 6, 7, 2, 0, 50]),
                                np.array([12, 3], np.uint8), pts)
    mixed.save(tmp_path / "oor2.vtu")
    with pytest.raises(InvalidMeshError, match=r"oor2\.vtu: line cells reference point indices"):
        hexmap.read(tmp_path / "oor2.vtu")


def test_nan_coordinates_name_the_file(tmp_path):
    grid = hio.to_pyvista(sample())
    grid.points[4] = [np.nan, 0, np.inf]
    grid.save(tmp_path / "nan.vtu")
    with pytest.raises(InvalidMeshError, match=r"nan\.vtu: 1 point\(s\) have NaN or infinite"):
        hexmap.read(tmp_path / "nan.vtu")


def test_structured_without_cells(tmp_path):
    grid = pv.StructuredGrid(*np.meshgrid(np.arange(3.0), np.arange(4.0), [0.0], indexing="ij"))
    grid.save(tmp_path / "flat.vts")
    with pytest.raises(InvalidMeshError, match=r"flat\.vts: the structured grid has \(3, 4, 1\) "
                                               r"points, so no hexahedral cells"):
        hexmap.read(tmp_path / "flat.vts")


def test_vts_needs_structured_mesh(tmp_path):
    with pytest.raises(MeshFormatError, match=r"u\.vts: a \.vts file needs a structured mesh"):
        hexmap.write(tmp_path / "u.vts", sample(other=True), other_cells="drop")
    with pytest.raises(MeshFormatError, match=r"cannot hold the mesh's 9 non-hexahedral cells"):
        hexmap.write(tmp_path / "u.vts", Mesh(*_points_cells(), other_cells=OTHER,
                                              structured_shape=(3, 2, 2)))
    assert list(tmp_path.iterdir()) == []


def _points_cells():
    m = sample()
    return m.points, m.cells


def test_write_argument_errors(tmp_path):
    with pytest.raises(InvalidArgumentError, match="`other_cells` must be 'keep' or 'drop'"):
        hexmap.write(tmp_path / "a.vtu", sample(), other_cells="maybe")
    with pytest.raises(InvalidArgumentError, match="`mesh` must be a hexmap.Mesh; got dict"):
        hexmap.write(tmp_path / "a.vtu", {})
    with pytest.raises(InvalidArgumentError, match="folder .*missing.* does not exist"):
        hexmap.write(tmp_path / "missing" / "a.vtu", sample())
    # -o in.vtu/a.vtu said "folder in.vtu does not exist; create it first": it is a file
    (tmp_path / "in.vtu").write_text("a file")
    with pytest.raises(InvalidArgumentError, match=r"in\.vtu is a file, not a folder"):
        hexmap.write(tmp_path / "in.vtu" / "a.vtu", sample())
    with pytest.raises(MeshFormatError, match=r"cell type 'banana' has no VTK equivalent"):
        hexmap.write(tmp_path / "a.vtu", Mesh(*_points_cells(), other_cells=[("banana", [[0]])]))


@pytest.mark.parametrize("ext, module", [(".e", "netCDF4"), (".exo", "netCDF4"),
                                         (".med", "h5py"), (".xdmf", "h5py")])
def test_missing_dependency(tmp_path, monkeypatch, ext, module):
    monkeypatch.setitem(sys.modules, module, None)       # makes `import <module>` fail
    with pytest.raises(MissingDependencyError, match=rf"m\{ext}: .*pip install {module}"):
        hexmap.write(tmp_path / f"m{ext}", sample())
    assert list(tmp_path.iterdir()) == []
    (tmp_path / f"m{ext}").write_text("x")
    with pytest.raises(MissingDependencyError, match=rf"m\{ext}: .*pip install {module}"):
        hexmap.read(tmp_path / f"m{ext}")


@pytest.mark.parametrize("ext", [".vtu", ".vtk", ".msh"])
def test_errors_print_nothing(tmp_path, capfd, ext):
    (tmp_path / f"bad{ext}").write_text("garbage")
    with pytest.raises(MeshFormatError):
        hexmap.read(tmp_path / f"bad{ext}")
    out, err = capfd.readouterr()
    assert (out, err) == ("", "")


# ----------------------------------------------------------------------------- atomic output

def test_never_overwrites_input(tmp_path):
    path = tmp_path / "in.vtu"
    hexmap.write(path, sample())
    before = path.read_bytes()
    mesh = hexmap.read(path)
    with pytest.raises(OutputExistsError, match=r"in\.vtu: this is an input file"):
        hexmap.write(path, mesh)
    with pytest.raises(OutputExistsError):
        hexmap.write(tmp_path / "." / "in.vtu", mesh)             # same file, other spelling
    other = tmp_path / "other.vtu"
    other.write_text("keep me")
    with pytest.raises(OutputExistsError):
        hexmap.write(other, mesh, overwrite_protect=[other])
    assert path.read_bytes() == before and other.read_text() == "keep me"
    hexmap.write(path, mesh, overwrite_protect=False)              # explicit opt-out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.vtu", "other.vtu"]


def test_atomic_output_cleans_up(tmp_path):
    target = tmp_path / "report.json"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with hio.atomic_output(target) as tmp:
            assert tmp.parent == tmp_path and tmp.suffix == ".json"
            tmp.write_text("half")
            raise RuntimeError("writer failed")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]
    with hio.atomic_output(target) as tmp:
        tmp.write_text("new")
    assert target.read_text() == "new"
    assert target.stat().st_mode & 0o077 == 0o666 & ~_umask() & 0o077   # not mkstemp's 0600
    with pytest.raises(OutputExistsError):
        with hio.atomic_output(target, protect=[str(target)]):
            pass
    with pytest.raises(InvalidArgumentError, match="is a folder"):
        with hio.atomic_output(tmp_path):
            pass


def test_unwritable_output_is_a_clear_error(tmp_path, monkeypatch, capsys):
    """A folder the user may not write to (or a replace that fails) is an OutputWriteError
    naming the file, and the CLI exits 2 with one line, not a traceback with exit 1."""
    from hexmap.cli.main import main
    from hexmap.errors import OutputWriteError
    src = tmp_path / "in.vtu"
    hexmap.write(src, sample())

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    with monkeypatch.context() as m:
        m.setattr(hio._atomic.tempfile, "mkstemp", denied)
        with pytest.raises(OutputWriteError, match=r"out\.vtu: cannot create a file in folder"):
            hexmap.write(tmp_path / "out.vtu", sample())
        assert main(["check", str(src), "-q", "-o", str(tmp_path / "out.vtu")]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Permission denied" in err and "Traceback" not in err
    with monkeypatch.context() as m:
        m.setattr(hio._atomic.os, "replace", denied)
        with pytest.raises(OutputWriteError, match=r"out\.vtu: cannot replace it"):
            hexmap.write(tmp_path / "out.vtu", sample())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.vtu"]   # no temporary left


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_failed_write_keeps_old_file(tmp_path, monkeypatch):
    path = tmp_path / "out.vtu"
    path.write_text("old")

    def broken(*args, **kwargs):
        raise MeshFormatError("boom")
    monkeypatch.setattr(hio._vtk, "write_vtk", broken)
    with pytest.raises(MeshFormatError, match="boom"):
        hexmap.write(path, sample())
    assert path.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


# ----------------------------------------------------------------------------- point clouds

PTS = np.random.default_rng(3).standard_normal((7, 3))


@pytest.mark.parametrize("text", [
    "{rows}",
    "x,y,z\n{rows}",
    "# comment\nX, Y, Z\n{rows}",
])
def test_read_points_csv(tmp_path, text):
    rows = "\n".join(",".join(repr(float(v)) for v in p) for p in PTS)
    (tmp_path / "p.csv").write_text(text.format(rows=rows))
    np.testing.assert_array_equal(hio.read_points(tmp_path / "p.csv"), PTS)


def test_read_points_csv_named_columns_and_spaces(tmp_path):
    rows = "\n".join(f"{i},{float(p[2])!r},{float(p[0])!r},{float(p[1])!r}"
                     for i, p in enumerate(PTS))
    (tmp_path / "p.csv").write_text("id,z,x,y\n" + rows)
    np.testing.assert_array_equal(hio.read_points(tmp_path / "p.csv"), PTS)
    (tmp_path / "s.csv").write_text("\n".join(" ".join(repr(float(v)) for v in p) for p in PTS))
    np.testing.assert_array_equal(hio.read_points(tmp_path / "s.csv"), PTS)


@pytest.mark.parametrize("header", ["x,x,y,z", "X,y,z,x", "x,y,z,f,f"])
def test_read_points_csv_refuses_a_column_named_twice(tmp_path, header):
    # "x,x,y,z" took the first x without a word: another point than the file may mean
    (tmp_path / "d.csv").write_text(header + "\n" + ",".join(["0.25"] * len(header.split(","))))
    with pytest.raises(hexmap.errors.MeshFormatError, match="more than once"):
        hio.read_points(tmp_path / "d.csv")
    (tmp_path / "e.csv").write_text("x,y,z,f,F\n1,2,3,4,5\n")     # other columns: as written
    np.testing.assert_array_equal(hio.read_points(tmp_path / "e.csv"), [[1.0, 2.0, 3.0]])


def test_read_points_csv_of_paraview(tmp_path):
    # ParaView's "Save Data" CSV of points: quoted names, the coordinates as Points:0..2
    # after a data array
    rows = "\n".join(f"{i * 0.5!r},{float(p[0])!r},{float(p[1])!r},{float(p[2])!r}"
                     for i, p in enumerate(PTS))
    (tmp_path / "pv.csv").write_text('"f","Points:0","Points:1","Points:2"\n' + rows + "\n")
    np.testing.assert_array_equal(hio.read_points(tmp_path / "pv.csv"), PTS)


def test_read_points_npy_vtk(tmp_path):
    np.save(tmp_path / "p.npy", PTS)
    np.testing.assert_array_equal(hio.read_points(tmp_path / "p.npy"), PTS)
    pv.PolyData(PTS).save(tmp_path / "p.vtp")
    np.testing.assert_array_equal(hio.read_points(tmp_path / "p.vtp"), PTS)
    mesh = sample()
    hexmap.write(tmp_path / "m.vtu", mesh)
    np.testing.assert_array_equal(hio.read_points(tmp_path / "m.vtu"), mesh.points)


@pytest.mark.parametrize("name, content, error, match", [
    ("p.csv", "1,2\n3,4\n", MeshFormatError, "expected 3 columns x, y, z; got 2"),
    ("p.csv", "a,b,c,d\n1,2,3,4\n", MeshFormatError, "header .* has no x, y, z columns"),
    ("p.csv", "1,2,3\n1,x,3\n", MeshFormatError, "not numeric"),
    ("p.csv", "1,2,3\nnan,2,3\n", InvalidMeshError, r"1 point\(s\) have NaN"),
    ("p.npy", np.zeros((4, 2)), MeshFormatError, r"\(k, 3\) numeric array; got shape \(4, 2\)"),
    ("p.npy", "not npy", MeshFormatError, "not a readable .npy"),
    ("p.txt", "1,2,3", MeshFormatError, r"unknown points format '\.txt'"),
])
def test_read_points_errors(tmp_path, name, content, error, match):
    path = tmp_path / name
    if isinstance(content, str):
        path.write_text(content)
    else:
        np.save(path, content)
    with pytest.raises(error, match=rf"p\.\w+: .*{match}"):
        hio.read_points(path)
    with pytest.raises(MeshFileNotFoundError, match="points file not found"):
        hio.read_points(tmp_path / "none.csv")


@pytest.mark.parametrize("ext", [".csv", ".npy", ".vtp"])
def test_write_points_round_trip(tmp_path, ext):
    arrays = {"cell_id": np.arange(7) - 1, "stu": PTS * 0.5, "inside": np.arange(7) % 2 == 0}
    path = tmp_path / f"out{ext}"
    hio.write_points(path, PTS, arrays)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]
    np.testing.assert_array_equal(hio.read_points(path), PTS)
    if ext == ".csv":
        table = np.genfromtxt(path, delimiter=",", names=True)
        assert table.dtype.names == ("x", "y", "z", "cell_id", "stu_0", "stu_1", "stu_2", "inside")
        got = {"cell_id": table["cell_id"], "stu": np.stack([table[f"stu_{i}"] for i in range(3)], 1),
               "inside": table["inside"]}
    elif ext == ".npy":
        rec = np.load(path)
        got = {"cell_id": rec["cell_id"], "stu": np.stack([rec[f"stu_{i}"] for i in range(3)], 1),
               "inside": rec["inside"]}
    else:
        cloud = pv.read(path)
        got = {k: np.asarray(cloud.point_data[k]) for k in arrays}
    for k, v in arrays.items():
        np.testing.assert_array_equal(got[k], v)
    with pytest.raises(InvalidArgumentError, match="array 'bad' has 3 rows; there are 7 points"):
        hio.write_points(path, PTS, {"bad": np.zeros(3)})
    with pytest.raises(OutputExistsError):
        hio.write_points(path, PTS, protect=[path])


@pytest.mark.parametrize("compression", ["zlib", "none", "lz4"])
def test_vtu_of_hexahedra_shares_cells_and_reads_back_everywhere(tmp_path, compression):
    """The plain .vtu writer hands VTK the mesh's own cell and offset buffers (no copy:
    io._vtk.hexahedra_grid, cells_to_grid(share_cells=True)); the file reads back the same
    with VTK's reader, meshio (not lz4, which meshio does not read) and hexmap.read, after
    the grid that held the buffers is gone, and the mesh's arrays are untouched."""
    import gc

    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader

    from hexmap.io import _vtk as hv
    from hexmap.meshing.samples import projective_grid
    mesh, _ = projective_grid((4, 3, 2), seed=5)
    rng = np.random.default_rng(0)
    mesh = mesh.copy(cell_data={"w": rng.uniform(size=(mesh.n_cells, 8)),
                                "flag": np.arange(mesh.n_cells) % 2 == 0})
    cells0 = mesh.cells.copy()
    ug = hv.hexahedra_grid(mesh)
    conn = ug.GetCells().GetConnectivityArray()
    assert conn.GetNumberOfTuples() == mesh.cells.size
    buffers = ug._hexmap_buffers
    assert np.shares_memory(buffers[1], mesh.cells)             # not a copy
    del ug, conn, buffers
    gc.collect()
    path = tmp_path / "m.vtu"
    hexmap.write(path, mesh, compression=compression)
    assert np.array_equal(mesh.cells, cells0)
    back = hexmap.read(path)
    assert np.array_equal(back.cells, mesh.cells) and np.array_equal(back.points, mesh.points)
    assert np.array_equal(back.cell_data["w"], mesh.cell_data["w"])
    assert np.array_equal(back.cell_data["flag"], mesh.cell_data["flag"].astype(np.uint8))
    reader = vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    grid = reader.GetOutput()
    assert np.array_equal(vtk_to_numpy(grid.GetCells().GetConnectivityArray()).reshape(-1, 8),
                          mesh.cells)
    assert np.array_equal(vtk_to_numpy(grid.GetCells().GetOffsetsArray()),
                          np.arange(0, 8 * mesh.n_cells + 1, 8))
    assert {grid.GetCellType(i) for i in range(grid.GetNumberOfCells())} == {12}
    if compression != "lz4":
        import meshio
        m = meshio.read(path)
        assert np.array_equal(m.cells_dict["hexahedron"], mesh.cells)
        assert np.array_equal(m.points, mesh.points)
        assert np.array_equal(m.cell_data_dict["w"]["hexahedron"], mesh.cell_data["w"])


@pytest.mark.parametrize("out", ["m.vts", "m.inp"])
def test_cli_user_is_not_told_to_pass_a_library_argument(tmp_path, capsys, out):
    # a CLI error said "pass other_cells='drop'": no verb has such an option; the fix a
    # command-line user can apply (write .vtu) comes first, the library's argument as such
    from hexmap.cli.main import main
    src = tmp_path / "mixed.vtu"
    hexmap.write(src, sample(other=True))
    assert main(["fix", str(src), "-o", str(tmp_path / out), "-q"]) == 2
    line = capsys.readouterr().err.strip()
    assert "write .vtu (from Python, other_cells='drop'" in line and "pass other" not in line
    assert not (tmp_path / out).exists()


def test_read_points_refuses_an_empty_csv_but_takes_a_header_alone(tmp_path):
    # A 0-byte points file was read as 0 points (exit 0, "located 0 of 0 points"): more
    # likely a failed write than an empty set, which a header line alone still says
    from hexmap.cli.main import main
    from hexmap.meshing.samples import box_grid
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(MeshFormatError, match=r"e\.csv: the file is empty \(0 bytes\)"):
        hio.read_points(tmp_path / "e.csv")
    (tmp_path / "h.csv").write_text("x,y,z\n")
    assert hio.read_points(tmp_path / "h.csv").shape == (0, 3)
    hexmap.write(tmp_path / "m.vtu", box_grid((2, 2, 2)))
    out = tmp_path / "o.csv"
    assert main(["locate", str(tmp_path / "m.vtu"), str(tmp_path / "e.csv"), "-o", str(out),
                 "-q"]) == 2
    assert not out.exists()

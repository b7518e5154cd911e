"""hexmap.paraview.filters with this Python's VTK (no ParaView needed), ``hexmap paraview``,
and the rule that the plugin's code path loads neither pyvista nor the pip ``vtk`` package."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPolyData
from vtkmodules.vtkFiltersSources import vtkLineSource

import hexmap
from hexmap.cli.main import main
from hexmap.io._vtk import read_dataset
from hexmap.io.bezier import VTK_BEZIER_HEXAHEDRON, grid_to_bezier
from hexmap.io.vtkgrid import dataset_points, grid_to_mesh, mesh_to_grid
from hexmap.paraview import PLUGIN_PATH, filters

DATA = Path(__file__).resolve().parents[1] / "data"
#: Same code on the same numbers: bitwise, up to summation order (O(1) values).
ROUND_OFF = 1e-14


def _point_arrays(data):
    pd = data.GetPointData()
    return {pd.GetArrayName(i): vtk_to_numpy(pd.GetArray(i)) for i in range(pd.GetNumberOfArrays())}


def _cell_arrays(data):
    cd = data.GetCellData()
    return {cd.GetArrayName(i): vtk_to_numpy(cd.GetArray(i)) for i in range(cd.GetNumberOfArrays())}


@pytest.fixture(scope="module")
def grid():
    return read_dataset(DATA / "projective_grid.vtu")


@pytest.fixture(scope="module")
def mesh():
    return hexmap.read(DATA / "projective_grid.vtu")


def test_grid_to_mesh_matches_read(grid, mesh):
    got, weights = grid_to_mesh(grid)
    assert weights is None
    assert np.array_equal(got.cells, mesh.cells)
    assert np.array_equal(got.points, mesh.points)
    assert set(got.point_data) == set(mesh.point_data)
    back, _ = grid_to_mesh(mesh_to_grid(mesh))
    assert np.array_equal(back.cells, mesh.cells)


def test_grid_to_mesh_refuses_a_grid_without_hexahedra():
    poly = vtkPolyData()
    line = vtkLineSource()
    line.Update()
    poly.ShallowCopy(line.GetOutput())
    with pytest.raises(hexmap.InvalidMeshError, match="no hexahedra found"):
        grid_to_mesh(poly, source="line")


def test_dataset_points_of_image_data_follow_vtk():
    image = vtkImageData()
    image.SetDimensions(3, 2, 4)
    image.SetOrigin(1.0, -2.0, 0.5)
    image.SetSpacing(0.5, 2.0, 0.25)
    expected = np.array([image.GetPoint(i) for i in range(image.GetNumberOfPoints())])
    assert np.array_equal(dataset_points(image), expected)


def test_dataset_points_of_a_rectilinear_grid_follow_vtk():
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkRectilinearGrid
    rect = vtkRectilinearGrid()
    rect.SetDimensions(3, 2, 2)
    for setter, values in ((rect.SetXCoordinates, [0.0, 0.5, 2.0]),
                           (rect.SetYCoordinates, [1.0, 3.0]), (rect.SetZCoordinates, [-1.0, 0.0])):
        setter(numpy_to_vtk(np.array(values), deep=True))
    expected = np.array([rect.GetPoint(i) for i in range(rect.GetNumberOfPoints())])
    assert np.array_equal(dataset_points(rect), expected)


def test_check_grid_keeps_other_cells_with_fill_values():
    mixed = read_dataset(DATA / "mixed.vtu")
    out = filters.check_grid(mixed, quality=False)
    mesh = hexmap.read(DATA / "mixed.vtu")
    ids = filters.hex_cell_ids(mixed)
    status = vtk_to_numpy(out.GetCellData().GetArray("status"))
    warp = vtk_to_numpy(out.GetCellData().GetArray("max_warp"))
    assert out.GetNumberOfCells() == mixed.GetNumberOfCells() > len(ids) == mesh.n_cells
    assert np.array_equal(status[ids], hexmap.check_mesh(mesh, quality=False).status)
    others = np.setdiff1d(np.arange(mixed.GetNumberOfCells()), ids)
    assert (status[others] == -1).all() and np.isnan(warp[others]).all()


def test_bezier_weights_of_a_mixed_grid_name_the_input_cells():
    # other cells before and between the hexahedra (tests/mixed.py): the Bézier grid holds
    # the hexahedra only, and hexmap_cell_id gives each one's cell id in the input
    from mixed import mixed_blocks, to_pyvista
    mixed = to_pyvista(*mixed_blocks())
    out = filters.weights_grid(mixed, bezier=True)
    ids = filters.hex_cell_ids(mixed)
    assert out.GetNumberOfCells() == len(ids) < mixed.GetNumberOfCells()
    assert not np.array_equal(ids, np.arange(len(ids)))
    np.testing.assert_array_equal(
        vtk_to_numpy(out.GetCellData().GetArray("hexmap_cell_id")), ids)


def test_patch_paraview_python_restores_getargspec(monkeypatch):
    import inspect

    from hexmap.paraview import patch_paraview_python
    monkeypatch.delattr(inspect, "getargspec", raising=False)
    patch_paraview_python()
    assert inspect.getargspec(lambda self, a, b=1: None).args == ["self", "a", "b"]
    sentinel = object()
    monkeypatch.setattr(inspect, "getargspec", sentinel, raising=False)
    patch_paraview_python()
    assert inspect.getargspec is sentinel                   # an existing one is kept


def test_check_grid_matches_check_mesh(grid, mesh):
    out = filters.check_grid(grid)
    report = hexmap.check_mesh(mesh)
    arrays = _cell_arrays(out)
    for name, values in report.cell_arrays().items():
        assert np.allclose(arrays[name], values, rtol=0, atol=ROUND_OFF, equal_nan=True), name
    assert (arrays["theorem"] == 2).all() == report.config1.all()
    fd = out.GetFieldData()
    assert vtk_to_numpy(fd.GetArray("n_config1_cells"))[0] == report.count(0)
    summary = json.loads(fd.GetAbstractArray(filters.REPORT_NAME).GetValue(0))
    assert summary["ok"] == report.ok


@pytest.mark.parametrize("strategy", filters.WEIGHT_STRATEGIES)
def test_weights_grid_matches_assign_weights(grid, mesh, strategy):
    res = hexmap.assign_weights(mesh, strategy=strategy)
    arrays = _cell_arrays(filters.weights_grid(grid, strategy=strategy))
    assert np.allclose(arrays["weights"], res.weights, rtol=0, atol=ROUND_OFF)
    assert np.array_equal(arrays["theorem"], res.theorem)
    bez = filters.weights_grid(grid, strategy=strategy, bezier=True)
    assert bez.GetCellType(0) == VTK_BEZIER_HEXAHEDRON
    back, weights = grid_to_bezier(bez)
    assert np.allclose(weights, res.weights, rtol=0, atol=ROUND_OFF)
    assert np.array_equal(back.points[back.cells], mesh.points[mesh.cells])


@pytest.mark.parametrize("kwargs, match", [
    ({"strategy": "explicit"}, "strategy"), ({"theorem": "3"}, "theorem")])
def test_weights_grid_refuses_bad_choices(grid, kwargs, match):
    with pytest.raises(hexmap.InvalidArgumentError, match=match):
        filters.weights_grid(grid, **kwargs)


def _line(mesh, n):
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    src = vtkLineSource()
    src.SetPoint1(*(lo - 0.02 * (hi - lo)))
    src.SetPoint2(*hi)
    src.SetResolution(n - 1)
    src.Update()
    return src.GetOutput()


@pytest.mark.parametrize("bezier", [False, True])
def test_probe_grid_matches_sample(grid, mesh, bezier):
    source = filters.weights_grid(grid, strategy="conforming", bezier=True) if bezier else grid
    line = _line(mesh, 41)
    out = filters.probe_grid(source, line)
    assert out.GetClassName() == line.GetClassName()
    pts = dataset_points(line)
    coords = "birational" if bezier else "trilinear"
    src_mesh, weights = grid_to_mesh(source)
    expected = hexmap.sample(src_mesh, pts, coords=coords, weights=weights)
    _, stu = hexmap.Locator(src_mesh, weights=weights).locate(pts, coords=coords)
    got = _point_arrays(out)
    assert 0 < expected["valid"].sum() < len(pts)          # the line starts outside
    for name in ("temperature", "valid", "cell_id"):
        assert np.allclose(got[name], expected[name], rtol=0, atol=ROUND_OFF, equal_nan=True)
    assert np.allclose(got[filters.STU_NAME], stu, rtol=0, atol=ROUND_OFF, equal_nan=True)


def test_probe_grid_skips_ghost_cells_and_leaves_out_the_ghost_array():
    # the source's vtkGhostType was sampled as a field: the probe's points got it as a point
    # array (marking them duplicate / hidden points), and points in duplicate or hidden
    # cells were given their values where VTK's probe finds no cell
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkFiltersCore import vtkProbeFilter

    from hexmap.io.vtkgrid import add_arrays, as_unstructured
    image = vtkImageData()
    image.SetDimensions(4, 2, 2)
    src = as_unstructured(image)
    add_arrays(src.GetPointData(), {"T": dataset_points(src)[:, 0].copy()})
    add_arrays(src.GetCellData(), {"vtkGhostType": np.array([0, 1, 32], dtype=np.uint8)})
    q = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [2.5, 0.5, 0.5], [1.0, 0.5, 0.5]])
    probe = vtkPolyData()
    pts = vtkPoints()
    pts.SetData(numpy_to_vtk(q, deep=True))
    probe.SetPoints(pts)
    out = _point_arrays(filters.probe_grid(src, probe))
    assert "vtkGhostType" not in out
    vtk_probe = vtkProbeFilter()
    vtk_probe.SetInputData(probe)
    vtk_probe.SetSourceData(src)
    vtk_probe.Update()
    mask = vtk_to_numpy(vtk_probe.GetOutput().GetPointData().GetArray("vtkValidPointMask"))
    # on the face of owned cell 0 and ghost cell 1, VTK's probe tries cell 1 only
    assert np.array_equal(out["valid"][:3], mask[:3]) and out["valid"].tolist() == [1, 0, 0, 1]
    assert out["T"][0] == 0.5 and out["T"][3] == 1.0 and np.isnan(out["T"][1:3]).all()
    assert out["cell_id"].tolist() == [0, -1, -1, 0]


def test_probe_grid_keeps_a_source_field_named_stu(mesh):
    # the probe's reference coordinates replaced a source point array named "stu" (one
    # that hexmap's own locate / sample output carries), which was lost without a word
    src = mesh.copy(point_data={"stu": mesh.points * 10.0})
    image = vtkImageData()
    image.SetDimensions(2, 2, 2)
    image.SetOrigin(*mesh.points.mean(axis=0))
    image.SetSpacing(0.01, 0.01, 0.01)
    out = _point_arrays(filters.probe_grid(mesh_to_grid(src), image))
    expected = hexmap.sample(src, dataset_points(image), coords="trilinear")
    assert np.allclose(out["source_stu"], expected["stu"], rtol=0, atol=1e-12)
    assert np.abs(out["stu"]).max() <= 1.0                  # the reference coordinates


def test_probe_grid_outside_error_names_the_point(grid, mesh):
    with pytest.raises(hexmap.InvalidArgumentError, match="point"):
        filters.probe_grid(grid, _line(mesh, 5), outside="error")


def test_plugin_imports_no_pip_vtk_or_pyvista():
    tree = ast.parse(PLUGIN_PATH.read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
             for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree)
              if isinstance(n, ast.ImportFrom) and n.module}
    assert names <= {"sys", "pathlib", "paraview", "vtkmodules", "hexmap"}


def test_filters_run_without_loading_pyvista_or_pip_vtk():
    code = ("import sys; from pathlib import Path\n"
            "from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader\n"
            "from hexmap.paraview import filters\n"
            "r = vtkXMLUnstructuredGridReader(); r.SetFileName(sys.argv[1]); r.Update()\n"
            "g = r.GetOutput()\n"
            "filters.check_grid(g); b = filters.weights_grid(g, bezier=True)\n"
            "filters.probe_grid(b, g)\n"
            "print(sorted(m for m in ('pyvista', 'vtk') if m in sys.modules))\n")
    proc = subprocess.run([sys.executable, "-c", code, str(DATA / "projective_grid.vtu")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_cli_paraview_prints_the_plugin(capsys):
    assert main(["paraview", "--path"]) == 0
    assert Path(capsys.readouterr().out.strip()) == PLUGIN_PATH
    assert main(["paraview", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert Path(info["startup"]).exists() and "load_plugin" in info["pvpython"]
    assert main(["paraview"]) == 0
    out = capsys.readouterr().out
    assert str(PLUGIN_PATH) in out
    # it listed three filters; the plugin has hexmap Deform too (hexmap.paraview.FILTERS)
    from hexmap.paraview import FILTERS
    assert all(f"hexmap {name[len('hexmap'):]}" in out for name in FILTERS)


def test_deform_grid_matches_the_library_and_inverts_exactly():
    from hexmap import PlaneLattice
    src = PlaneLattice.box((2, 2, 2), [-1, -1, -1], [1, 1, 1])
    dst = src.move_plane("k", 1, offset=0.2, tilt=(0.1, 0.0, 0.0))
    src_mesh, dst_mesh = src.to_mesh(), dst.to_mesh()
    obj = vtkLineSource()
    obj.SetPoint1(-0.8, -0.5, -0.7)
    obj.SetPoint2(0.9, 0.6, 0.8)
    obj.SetResolution(50)
    obj.Update()
    line = obj.GetOutput()
    pts = dataset_points(line)
    out = filters.deform_grid(line, mesh_to_grid(src_mesh), mesh_to_grid(dst_mesh))
    want = hexmap.deform(pts, src_mesh, dst_mesh)
    np.testing.assert_allclose(dataset_points(out), want, rtol=0, atol=1e-13)
    assert isinstance(out, vtkPolyData) and out.GetNumberOfLines() == 1
    assert (vtk_to_numpy(out.GetPointData().GetArray("hexmap_cell_id")) >= 0).all()
    back = filters.deform_grid(out, mesh_to_grid(src_mesh), mesh_to_grid(dst_mesh),
                               inverse=True)
    np.testing.assert_allclose(dataset_points(back), pts, rtol=0, atol=1e-12)
    with pytest.raises(hexmap.HexmapError, match="outside"):
        far = vtkLineSource()
        far.SetPoint1(5, 5, 5)
        far.SetPoint2(6, 6, 6)
        far.Update()
        filters.deform_grid(far.GetOutput(), mesh_to_grid(src_mesh), mesh_to_grid(dst_mesh),
                            outside="error")


def test_deform_grid_transforms_normals():
    # The filter copied a surface's point and cell normals unchanged (ParaView shades with
    # the point normals): up to ~20-30 degrees off the deformed surface. They are
    # transformed as hexmap deform does, and the inverse brings them back.
    from vtkmodules.vtkFiltersCore import vtkPolyDataNormals
    from vtkmodules.vtkFiltersSources import vtkSphereSource

    from hexmap import PlaneLattice
    src = PlaneLattice.box((3, 3, 3), [-0.6, -0.6, -0.6], [0.6, 0.6, 0.6])
    dst = src.move_plane("k", 2, offset=0.15, tilt=(0.2, 0.0, 0.0)).move_plane(
        "i", 1, offset=-0.1)
    sphere = vtkSphereSource()
    sphere.SetRadius(0.5)
    sphere.SetThetaResolution(24)
    sphere.SetPhiResolution(24)
    normals = vtkPolyDataNormals()
    normals.SetInputConnection(sphere.GetOutputPort())
    normals.ComputeCellNormalsOn()
    normals.SplittingOff()
    normals.Update()
    surf = normals.GetOutput()
    s, d = mesh_to_grid(src.to_mesh()), mesh_to_grid(dst.to_mesh())
    out = filters.deform_grid(surf, s, d)
    ffd = hexmap.Deformation(src, dst)
    pts = dataset_points(surf)
    n0 = vtk_to_numpy(surf.GetPointData().GetNormals())
    got = vtk_to_numpy(out.GetPointData().GetNormals())
    np.testing.assert_allclose(got, ffd.transform_normals(pts, n0), atol=1e-6)
    assert np.abs(got - n0).max() > 0.1
    fresh = vtkPolyDataNormals()
    fresh.SetInputData(out)
    fresh.ComputeCellNormalsOn()
    fresh.ComputePointNormalsOff()
    fresh.SplittingOff()
    fresh.ConsistencyOff()
    fresh.Update()
    want = vtk_to_numpy(fresh.GetOutput().GetCellData().GetNormals())
    cell = vtk_to_numpy(out.GetCellData().GetNormals())
    assert (cell * want).sum(axis=1).min() > 1 - 1e-6
    back = filters.deform_grid(out, s, d, inverse=True)
    np.testing.assert_allclose(vtk_to_numpy(back.GetPointData().GetNormals()), n0, atol=1e-6)
    np.testing.assert_allclose(vtk_to_numpy(back.GetCellData().GetNormals()),
                               vtk_to_numpy(surf.GetCellData().GetNormals()), atol=1e-6)

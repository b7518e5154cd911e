"""``dataset.hexmap`` (pyvista accessor) against the library functions it wraps."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

import hexmap
import hexmap.pyvista_accessor
from hexmap.io.bezier import read_bezier, write_bezier

DATA = Path(__file__).resolve().parents[1] / "data"
#: Same code on the same numbers: agreement to round-off of O(1) values.
ROUND_OFF = 1e-14


@pytest.fixture(scope="module")
def grid():
    return pv.read(DATA / "projective_grid.vtu")


@pytest.fixture(scope="module")
def mesh():
    return hexmap.read(DATA / "projective_grid.vtu")


@pytest.fixture(scope="module")
def points(mesh):
    rng = np.random.default_rng(7)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    return rng.uniform(lo - 0.05 * (hi - lo), hi, size=(200, 3))


def test_check_matches_check_mesh(grid, mesh):
    out = grid.hexmap.check()
    assert isinstance(out, pv.UnstructuredGrid)
    report = hexmap.check_mesh(mesh)
    for name, values in report.cell_arrays().items():
        assert np.allclose(out.cell_data[name], values, rtol=0, atol=ROUND_OFF,
                           equal_nan=True), name
    assert out.field_data["n_config1_cells"][0] == report.count(0)
    assert "status" not in grid.cell_data                   # the input is left unchanged


@pytest.mark.parametrize("strategy", ["closest", "unit", "conforming"])
def test_weights_match_assign_weights(grid, mesh, strategy):
    res = hexmap.assign_weights(mesh, strategy=strategy)
    out = grid.hexmap.weights(strategy=strategy)
    assert np.allclose(out.cell_data["weights"], res.weights, rtol=0, atol=ROUND_OFF)
    assert np.array_equal(out.cell_data["theorem"], res.theorem)
    bez = grid.hexmap.weights(strategy=strategy, bezier=True)
    assert (bez.celltypes == 79).all()
    _, weights = bez.hexmap.to_mesh()
    assert np.allclose(weights, res.weights, rtol=0, atol=ROUND_OFF)


def test_locate_matches_locator(grid, mesh, points):
    out = grid.hexmap.locate(points)
    cell_ids, stu = hexmap.Locator(mesh).locate(points, coords="trilinear")
    assert isinstance(out, pv.PolyData) and out.n_points == len(points)
    assert np.array_equal(out.point_data["cell_id"], cell_ids)
    assert np.allclose(out.point_data["stu"], stu, rtol=0, atol=ROUND_OFF, equal_nan=True)
    assert np.array_equal(out.point_data["valid"], cell_ids >= 0)
    near = grid.hexmap.locate(points, outside="nearest")
    assert (near.point_data["cell_id"] >= 0).all() and "distance" in near.point_data


@pytest.mark.parametrize("target_kind", ["line", "array", "grid"])
def test_sample_matches_sample(grid, mesh, points, target_kind):
    if target_kind == "line":
        target = pv.Line(mesh.points.min(axis=0), mesh.points.max(axis=0), resolution=30)
    elif target_kind == "array":
        target = points
    else:
        target = pv.ImageData(dimensions=(4, 3, 5), origin=mesh.points.min(axis=0),
                              spacing=(mesh.points.max(axis=0) - mesh.points.min(axis=0)) / 4)
    out = grid.hexmap.sample(target)
    pts = np.asarray(out.points)
    expected = hexmap.sample(mesh, pts, coords="trilinear")
    if target_kind == "grid":
        assert isinstance(out, pv.ImageData)
    assert expected["valid"].any()
    for name in ("temperature", "valid", "cell_id"):
        assert np.allclose(out.point_data[name], expected[name], rtol=0, atol=ROUND_OFF,
                           equal_nan=True), name


@pytest.mark.parametrize("kind", ["image", "rectilinear"])
def test_implicit_point_grids_keep_double_points(kind):
    # vtkAppendFilter made the points of image data / rectilinear grids float32: with
    # spacing 0.7 every point moved by ~1e-7 and an affine field was sampled 3e-7 off
    img = pv.ImageData(dimensions=(4, 3, 3), spacing=(0.5, 1, 0.7), origin=(1, 2, 3))
    ds = img if kind == "image" else img.cast_to_rectilinear_grid()
    ds.point_data["T"] = ds.points @ np.array([1.0, 2.0, 3.0])
    mesh, _ = ds.hexmap.to_mesh()
    assert np.array_equal(mesh.points, ds.points)
    pts = np.random.default_rng(0).uniform([1, 2, 3], [2.5, 4, 4.4], (100, 3))
    out = ds.hexmap.sample(pts)
    assert np.abs(out.point_data["T"] - pts @ [1.0, 2.0, 3.0]).max() < 1e-13
    checked = ds.hexmap.check(quality=False)
    assert checked.points.dtype == np.float64 and np.array_equal(checked.points, ds.points)


def test_sample_of_a_bezier_file_is_rational(tmp_path, mesh, points):
    weights = hexmap.assign_weights(mesh, strategy="explicit", free=(1.0, 2.0, 4.0, 8.0)).weights
    write_bezier(tmp_path / "b.vtu", mesh, weights)
    out = pv.read(tmp_path / "b.vtu").hexmap.sample(points)
    src, w = read_bezier(tmp_path / "b.vtu")
    expected = hexmap.sample(src, points, weights=w)
    assert np.allclose(out.point_data["temperature"], expected["temperature"], rtol=0,
                       atol=ROUND_OFF, equal_nan=True)


def test_sample_of_a_multiblock_samples_each_block(grid, mesh):
    # np.asarray(MultiBlock) failed with "setting an array element with a sequence"
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    line = pv.Line(lo, hi, resolution=20)
    cloud = pv.PolyData(np.random.default_rng(3).uniform(lo, hi, (30, 3)))
    blocks = pv.MultiBlock({"line": line, "nested": pv.MultiBlock({"cloud": cloud})})
    blocks.append(None, "empty")
    out = grid.hexmap.sample(blocks)
    assert isinstance(out, pv.MultiBlock) and out.keys() == ["line", "nested", "empty"]
    assert out["empty"] is None
    for got, block in ((out["line"], line), (out["nested"]["cloud"], cloud)):
        expected = grid.hexmap.sample(block)
        assert np.array_equal(got.point_data["temperature"], expected.point_data["temperature"],
                              equal_nan=True)
    with pytest.raises(hexmap.InvalidArgumentError, match="MultiBlock.*one block"):
        grid.hexmap.locate(blocks)
    # a pyvista_ndarray (a dataset's points) is points, not a VTK object
    assert grid.hexmap.locate(cloud.points).n_points == 30
    assert grid.hexmap.sample(cloud.points).n_points == 30
    with pytest.raises(hexmap.InvalidArgumentError, match="got a (vtk)?CellData"):
        grid.hexmap.locate(grid.GetCellData())


def test_explicit_structured_grid_with_hidden_cells():
    # vtkAppendFilter (as_unstructured) crashed the process with SIGSEGV on an
    # ExplicitStructuredGrid after hide_cells; run apart so that a crash fails one test
    code = """if True:
        import numpy as np, pyvista as pv, hexmap.pyvista_accessor
        s = pv.ImageData(dimensions=(4, 2, 2)).cast_to_structured_grid()
        s.point_data["T"] = s.points[:, 0].copy()
        s.cell_data["c"] = np.array([10.0, 11.0, 12.0])
        e = s.cast_to_explicit_structured_grid().hide_cells([0])
        q = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [2.5, 0.5, 0.5]])
        loc = e.hexmap.locate(q)["cell_id"]
        assert loc.tolist() == [e.find_containing_cell(p) for p in q] == [0, 1, 2], loc
        out = e.hexmap.sample(q)                 # the hidden cell skipped, as VTK's probe
        assert out["valid"].tolist() == pv.PolyData(q).sample(e)["vtkValidPointMask"].tolist()
        assert out["cell_id"].tolist() == [-1, 1, 2] and out["c"][1:].tolist() == [11, 12]
        assert np.allclose(out["T"][1:], q[1:, 0], rtol=0, atol=1e-14)
        assert e.hexmap.check(quality=False).n_cells == 3 == e.hexmap.weights().n_cells
        print("ok")
    """
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0 and proc.stdout.split() == ["ok"], proc.stderr[-2000:]


def test_sample_refuses_bad_points(grid):
    with pytest.raises(hexmap.InvalidArgumentError, match="target"):
        grid.hexmap.sample(np.zeros((4, 2)))


def test_entry_point_registers_without_importing_hexmap():
    from importlib.metadata import entry_points
    declared = {e.name: e.value for e in entry_points(group="pyvista.accessors")}
    assert declared.get("hexmap") == "hexmap.pyvista_accessor", (
        "hexmap's pyvista.accessors entry point is not installed: reinstall hexmap "
        "(pip install -e .) after pulling pyproject.toml")
    code = ("import sys, pyvista as pv\n"
            "g = pv.read(sys.argv[1])\n"
            "assert 'hexmap' not in sys.modules\n"
            "print(g.hexmap.check().cell_data['status'].size)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(DATA / "projective_grid.vtu")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout) == hexmap.read(DATA / "projective_grid.vtu").n_cells


def test_import_hexmap_loads_no_pyvista():
    code = "import sys, hexmap; print('pyvista' in sys.modules, 'vtkmodules' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code],
                          capture_output=True, text=True, timeout=60)
    assert proc.stdout.split() == ["False", "False"]

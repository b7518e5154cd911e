"""The ParaView plugin in a real ParaView (pvpython), against the library's own answers.

Skipped where there is no ``pvpython``, or where ParaView's Python cannot import hexmap
and numba (docs/paraview.md: a venv made with ``--system-site-packages`` from the Python
ParaView uses; its site-packages is found as ``HEXMAP_PARAVIEW_SITE`` or ``.pvenv/`` here).
The test writes the inputs with the library, runs ``tests/pvpython_filters.py`` in
pvpython, and compares every filter's arrays with check_mesh, assign_weights, sample and
Locator.locate; it also measures ParaView's own probes on the same rational Bézier file.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from vtkmodules.util.numpy_support import vtk_to_numpy

import hexmap
import hexmap.paraview
from hexmap.io.bezier import bezier_grid, read_bezier, write_bezier

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
SCRIPT = Path(__file__).resolve().parent / "pvpython_filters.py"
#: The plugin probe and hexmap.sample run the same code on the same input in two Pythons
#: (numpy 1.24 in ParaView's, the test's own here): agreement to round-off of O(1) values.
SAME_CODE = 1e-14
#: Check and weights arrays: the same, up to the last bits of a different numpy.
SAME_ARRAYS = 1e-12
#: Conforming weights come from a sparse solve (scipy's splu): scipy 1.10 in ParaView's
#: Python and the test's scipy pivot differently, measured 3e-11 apart on projective_grid.
SAME_SOLVE = 1e-10
#: An affine field through the rational map of a cell with exact weights: a few ulps.
AFFINE = 1e-13
#: Free weights (w000, w100, w010, w001) of the second Bézier file: corner weights 1..64.
FAR_WEIGHTS = (1.0, 2.0, 4.0, 8.0)
#: Probe points inside cells, and uniform in the padded bounding box.
N_INSIDE, N_AROUND = 240, 60
#: pvpython: start, load the plugin, warm numba cache; the first run compiles (minutes).
PV_TIMEOUT = 900


def _paraview_site():
    """ParaView's extra site-packages (numba, hexmap): HEXMAP_PARAVIEW_SITE or .pvenv."""
    if os.environ.get("HEXMAP_PARAVIEW_SITE"):
        return Path(os.environ["HEXMAP_PARAVIEW_SITE"])
    found = sorted((ROOT / ".pvenv").glob("lib/python3*/site-packages"))
    return found[0] if found else None


def _pv_env():
    env = dict(os.environ)
    site = _paraview_site()
    env["PYTHONPATH"] = os.pathsep.join(str(p) for p in (ROOT, site) if p is not None)
    env.pop("VIRTUAL_ENV", None)
    return env


@pytest.fixture(scope="module")
def pvpython():
    exe = shutil.which("pvpython")
    if exe is None:
        pytest.skip("pvpython not found: install ParaView (Debian: apt-get install paraview "
                    "python3-paraview) to test the plugin")
    probe = subprocess.run([exe, "-c", "import numba, hexmap.paraview.filters"], env=_pv_env(),
                           capture_output=True, text=True, timeout=PV_TIMEOUT)
    if probe.returncode != 0:
        pytest.skip("ParaView's Python cannot import numba and hexmap (see docs/paraview.md: "
                    "a --system-site-packages venv in .pvenv/ or HEXMAP_PARAVIEW_SITE): "
                    + (probe.stderr.strip().splitlines() or ["no output"])[-1])
    return exe


def _affine(points):
    return 0.5 + points @ np.array([1.0, -2.0, 0.75])


@pytest.fixture(scope="module")
def run(pvpython, tmp_path_factory):
    """Write the inputs, run the filters in pvpython, return (inputs, ParaView's arrays)."""
    import pyvista as pv

    folder = tmp_path_factory.mktemp("paraview")
    mesh = hexmap.read(DATA / "projective_grid.vtu")
    mesh.point_data["f"] = _affine(mesh.points)
    hexmap.write(folder / "linear.vtu", mesh)
    # Per-cell "closest" weights (near 1; points are split) and weights far from 1.
    write_bezier(folder / "bezier.vtu", mesh, hexmap.assign_weights(mesh).weights)
    write_bezier(folder / "bezier_far.vtu", mesh, hexmap.assign_weights(
        mesh, strategy="explicit", free=FAR_WEIGHTS).weights)
    rng = np.random.default_rng(14)
    # Inside points (convex combinations of a cell's corners) and points around the mesh.
    cells = rng.integers(0, mesh.n_cells, N_INSIDE)
    mix = rng.dirichlet(np.ones(8), N_INSIDE)
    inside = np.einsum("kc,kcx->kx", mix, mesh.corners[cells])
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pad = 0.05 * (hi - lo)
    points = np.concatenate([inside, rng.uniform(lo - pad, hi + pad, size=(N_AROUND, 3))])
    pv.PolyData(points).save(folder / "points.vtp")
    shutil.copy(DATA / "warped.vtu", folder / "warped.vtu")
    shutil.copy(DATA / "inverted.vtu", folder / "inverted.vtu")
    # The same cells with the points moved by a projective map: a lattice pair for Deform.
    from hexmap.meshing.samples import apply_homography, random_homography
    h = random_homography(np.random.default_rng(15), strength=0.1)
    moved = hexmap.Mesh(apply_homography(h, mesh.points), mesh.cells)
    hexmap.write(folder / "moved.vtu", moved)
    proc = subprocess.run([pvpython, str(SCRIPT), str(folder)], env=_pv_env(),
                          capture_output=True, text=True, timeout=PV_TIMEOUT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    with np.load(folder / "paraview.npz") as z:
        got = {k: z[k] for k in z.files}
    return {"mesh": mesh, "points": points, "folder": folder, "stderr": proc.stderr}, got


def _close(a, b, tol):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    assert a.shape == b.shape
    assert np.array_equal(np.isnan(a), np.isnan(b))
    ok = ~np.isnan(a)
    scale = max(1.0, float(np.abs(a[ok]).max(initial=0.0)))
    assert np.abs(a[ok] - b[ok]).max(initial=0.0) <= tol * scale


def test_runs_in_paraview_without_pip_vtk_or_pyvista(run):
    _, got = run
    assert sorted(got["loaded"]) == sorted(hexmap.paraview.FILTERS)
    modules = json.loads(str(got["modules"]))
    assert modules["pyvista"] is False
    assert ".venv" not in modules["vtkmodules"] and "site-packages" not in modules["vtkmodules"]


def test_probe_of_nonplanar_cells_uses_the_trilinear_fallback(run):
    # warped.vtu: 24 cells outside Configurations 1 and 2 take the trilinear map; the Probe
    # answers as hexmap.sample does, exact 0 at the points in those cells.
    inputs, got = run
    pts = np.asarray(inputs["points"], dtype=float)
    want = hexmap.sample(hexmap.read(DATA / "warped.vtu"), pts)
    assert int(got["warped_probe_points"]) == len(pts)
    np.testing.assert_array_equal(got["warped_probe/valid"], want["valid"])
    np.testing.assert_array_equal(got["warped_probe/exact"], want["exact"])


def test_probe_of_an_inverted_cell_fails_with_hexmap_message(run):
    inputs, got = run
    with pytest.raises(hexmap.HexmapError) as info:     # what the library says of this mesh
        hexmap.Locator(hexmap.read(DATA / "inverted.vtu"))
    assert f"hexmap Probe: {info.value}" in inputs["stderr"]
    assert "Traceback" not in inputs["stderr"]
    assert int(got["failed_probe_points"]) == 0


def test_check_filter_matches_check_mesh(run):
    inputs, got = run
    report = hexmap.check_mesh(inputs["mesh"])
    expected = report.cell_arrays()
    for name, values in expected.items():
        _close(got[f"check/{name}"], values, SAME_ARRAYS)
    theorem = np.where(report.config1, 2, np.where(report.config2_axis >= 0, 3, 0))
    assert np.array_equal(got["check/theorem"], theorem)
    summary = json.loads(str(got["check/report"][0]))
    assert summary["n_config1_cells"] == report.to_dict()["n_config1_cells"]
    assert summary["ok"] == report.ok


@pytest.mark.parametrize("strategy", ["closest", "conforming"])
def test_weights_filter_matches_assign_weights(run, strategy):
    inputs, got = run
    res = hexmap.assign_weights(inputs["mesh"], strategy=strategy)
    tol = SAME_SOLVE if strategy == "conforming" else SAME_ARRAYS
    _close(got[f"weights_{strategy}/weights"], res.weights, tol)
    _close(got[f"weights_{strategy}/alpha_beta_gamma"], res.alpha_beta_gamma, tol)
    assert np.array_equal(got[f"weights_{strategy}/theorem"], res.theorem)


def test_weights_filter_bezier_output(run):
    inputs, got = run
    assert (got["weights_bezier/types"] == 79).all()
    assert len(got["weights_bezier/types"]) == inputs["mesh"].n_cells
    res = hexmap.assign_weights(inputs["mesh"], strategy="conforming")
    grid, info = bezier_grid(inputs["mesh"], res.weights)
    assert info["n_duplicated"] == 0             # conforming: one copy of every point
    _close(got["weights_bezier/RationalWeights"],
           vtk_to_numpy(grid.GetPointData().GetRationalWeights()), SAME_SOLVE)


def test_probe_linear_matches_sample_trilinear(run):
    inputs, got = run
    mesh, points = inputs["mesh"], inputs["points"]
    expected = hexmap.sample(mesh, points, coords="trilinear")
    assert str(got["probe_linear/class"]) == "vtkPolyData"
    for name in ("f", "temperature"):
        _close(got[f"probe_linear/{name}"], expected[name], SAME_CODE)
    assert np.array_equal(got["probe_linear/valid"], expected["valid"])
    assert np.array_equal(got["probe_linear/cell_id"], expected["cell_id"])
    _, stu = hexmap.Locator(mesh).locate(points, coords="trilinear")
    _close(got["probe_linear/stu"], stu, SAME_CODE)


@pytest.mark.parametrize("name", ["bezier", "bezier_far"])
def test_probe_bezier_matches_sample_where_paraview_probe_does_not(run, name):
    inputs, got = run
    mesh, weights = read_bezier(inputs["folder"] / f"{name}.vtu")
    points = inputs["points"]
    expected = hexmap.sample(mesh, points, weights=weights)
    _close(got[f"probe_{name}/f"], expected["f"], SAME_CODE)
    assert np.array_equal(got[f"probe_{name}/valid"], expected["valid"])
    assert np.array_equal(got[f"probe_{name}/cell_id"], expected["cell_id"])
    _, stu = hexmap.Locator(mesh, weights=weights).locate(points)
    _close(got[f"probe_{name}/stu"], stu, SAME_CODE)
    inside = expected["valid"].astype(bool)
    assert inside[:N_INSIDE].all()
    exact = _affine(points[inside])
    hexmap_error = np.abs(got[f"probe_{name}/f"][inside] - exact).max()
    assert hexmap_error <= AFFINE * np.abs(exact).max()
    # ParaView's own probes of the same file, measured (VTK ignores the weights when it
    # inverts a Bézier cell, so these are the numbers the plugin exists to fix).
    pv_valid = got[f"resample_{name}/vtkValidPointMask"].astype(bool)
    both = inside & pv_valid
    pv_error = (np.abs(got[f"resample_{name}/f"][both] - _affine(points[both])).max()
                if both.any() else np.nan)
    single = got[f"probe_location_{name}"]
    single_inside = inside[:len(single)]
    single_ok = single[:, 1].astype(bool) & single_inside
    single_error = (np.abs(single[single_ok, 0] - _affine(points[:len(single)][single_ok])).max()
                    if single_ok.any() else np.nan)
    print(f"\n{name}.vtu, affine field at {inside.sum()} inside points: hexmap Probe max error "
          f"{hexmap_error:.2e}; ParaView Resample With Dataset: {pv_valid[inside].sum()} of "
          f"{inside.sum()} valid, max error {pv_error:.2e}; Probe Location: "
          f"{int(single_ok.sum())} of {int(single_inside.sum())} valid, max error "
          f"{single_error:.2e}", file=sys.stderr)


def test_docs_example_runs_in_pvpython(pvpython, tmp_path):
    example = ROOT / "docs" / "examples" / "paraview_probe.py"
    proc = subprocess.run([pvpython, str(example), str(tmp_path)], env=_pv_env(),
                          capture_output=True, text=True, timeout=PV_TIMEOUT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    result = json.loads((tmp_path / "paraview_probe.json").read_text())
    mesh = hexmap.read(DATA / "projective_grid.vtu")
    assert result["n_config1_cells"] == result["n_conforming_bezier_cells"] == mesh.n_cells
    scale = np.abs(mesh.point_data["temperature"]).max()
    assert 0 < result["hexmap_valid"] < result["n_line_points"]
    assert result["hexmap_max_error"] <= AFFINE * scale
    print(f"\ndocs example: hexmap Probe {result['hexmap_valid']} valid, max error "
          f"{result['hexmap_max_error']:.1e}; Resample With Dataset {result['paraview_valid']} "
          f"valid", file=sys.stderr)


def test_deform_filter_matches_hexmap_deform(run):
    inputs, got = run
    mesh = inputs["mesh"]
    moved = hexmap.read(inputs["folder"] / "moved.vtu")
    report = {}
    want = hexmap.deform(inputs["points"], mesh, moved, report=report)
    _close(got["deform/points"], want, 1e-12)
    np.testing.assert_array_equal(got["deform/cell_id"], report["cell_ids"])

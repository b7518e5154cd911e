"""Cells outside Configurations 1 and 2: the trilinear fallback of the locator (issue 10).

Cells of neither theorem (warped or non-convex faces, positive corner Jacobians) take the
trilinear map, located by Newton as VTK does; every other cell stays round-off exact; the
``exact`` flag says which; ``strict=True`` / ``--strict`` refuses such meshes as before.
Oracles: VTK's ``find_containing_cell`` and ``EvaluatePosition`` on the same cells, the
forward map (residual), and a strict locator on the exact cells alone.
"""

import json

import numpy as np
import pytest

import hexmap
from hexmap.cell.mapping import trilinear_inverse
from hexmap.errors import NotBirationalError
from hexmap.meshing.samples import box_grid


def warped_grid(shape=(6, 6, 6), scale=0.02, seed=0, half=True):
    """A unit box grid whose interior points (those with x < 0.5 when ``half``) are moved
    at random: the cells touching them are warped, the others stay Configuration 1."""
    m = box_grid(shape)
    pts = m.points.copy()
    rng = np.random.default_rng(seed)
    inner = (pts > 1e-9).all(axis=1) & (pts < 1 - 1e-9).all(axis=1)
    if half:
        inner &= pts[:, 0] < 0.5
    pts[inner] += rng.normal(scale=scale, size=pts[inner].shape)
    return hexmap.Mesh(pts, m.cells)


def vtk_grid(mesh):
    import pyvista as pv
    return pv.UnstructuredGrid({12: mesh.cells}, mesh.points)


@pytest.fixture(scope="module")
def case():
    mesh = warped_grid()
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.05, 1.05, (6000, 3))
    loc = hexmap.Locator(mesh)
    return mesh, pts, loc, loc.locate(pts)


def test_strict_refuses_default_falls_back(case):
    mesh, _, loc, res = case
    with pytest.raises(NotBirationalError, match="not usable"):
        hexmap.Locator(mesh, strict=True)
    assert 0 < (~loc.exact).sum() < mesh.n_cells
    assert set(np.unique(loc.maps.theorem)) == {1, 2}
    np.testing.assert_array_equal(loc.weights[~loc.exact], 1.0)
    s = res.summary()
    assert s["exact"] > 0 and s["approximate"] > 0
    assert s["exact"] + s["approximate"] + s["outside"] == s["points"]
    np.testing.assert_array_equal(res.exact, (res.cell_ids >= 0) & loc.exact[res.cell_ids])


def test_forward_map_returns_every_point(case):
    _, pts, loc, res = case
    f = res.cell_ids >= 0
    x = loc.maps.forward(res.stu[f], res.cell_ids[f])
    assert np.abs(x - pts[f]).max() < 1e-13
    tol = loc.tol.inside
    assert (res.stu[f] >= -tol).all() and (res.stu[f] <= 1 + tol).all()


def test_exact_cells_keep_their_exact_answers(case):
    # Points in Configuration 1 cells: bit for bit the answer of a strict locator built on
    # those cells alone.
    mesh, pts, loc, res = case
    keep = np.flatnonzero(loc.exact)
    sub = hexmap.Locator(mesh.corners[keep], strict=True)
    sres = sub.locate(pts)
    hit = sres.cell_ids >= 0
    in_exact = res.exact
    # every point found in an exact cell is found there by the strict locator too ...
    np.testing.assert_array_equal(keep[sres.cell_ids[in_exact]], res.cell_ids[in_exact])
    np.testing.assert_array_equal(sres.stu[in_exact], res.stu[in_exact])
    # ... and a point the strict locator finds is only taken by a lower-id fallback cell
    other = hit & ~in_exact
    assert (res.cell_ids[other] < keep[sres.cell_ids[other]]).all()


def test_same_cells_as_vtk(case):
    mesh, pts, loc, res = case
    vtk_ids = vtk_grid(mesh).find_containing_cell(pts)
    # away from faces (where the tie-break and tolerances differ) the cells must agree
    f = res.cell_ids >= 0
    margin = np.full(len(pts), -1.0)
    margin[f] = np.minimum(res.stu[f], 1 - res.stu[f]).min(axis=1)
    clear = (margin > 1e-6) | ((res.cell_ids < 0) & (np.abs(pts - 0.5).max(axis=1) > 0.5 + 1e-6))
    assert clear.sum() > 5000
    np.testing.assert_array_equal(res.cell_ids[clear], vtk_ids[clear])


def test_trilinear_coordinates_match_vtk_evaluate_position(case):
    import vtk
    mesh, pts, loc, res = case
    g = vtk_grid(mesh)
    rows = np.flatnonzero(~res.exact & (res.cell_ids >= 0))[:300]
    ours_res, vtk_res, diff = [], [], []
    for i in rows:
        cell = g.GetCell(int(res.cell_ids[i]))
        pc, w = [0.0] * 3, [0.0] * 8
        cell.EvaluatePosition(list(pts[i]), [0.0] * 3, vtk.reference(0), pc, vtk.reference(0.0),
                              w)
        diff.append(np.abs(np.array(pc) - res.stu[i]).max())
        c = np.array([res.cell_ids[i]])
        vtk_res.append(np.abs(loc.maps.forward(np.array([pc]), c)[0] - pts[i]).max())
        ours_res.append(np.abs(loc.maps.forward(res.stu[i:i + 1], c)[0] - pts[i]).max())
    # VTK stops Newton once a step is below 1e-3, so its coordinates carry up to ~1e-8;
    # ours are converged to round-off, and never further from the point than VTK's.
    assert np.median(diff) < 1e-12 and max(diff) < 1e-7
    assert max(ours_res) < 1e-13
    assert (np.array(ours_res) <= np.array(vtk_res) + 1e-15).all()


def test_numpy_engine_agrees(case):
    mesh, pts, _, res = case
    slow = hexmap.Locator(mesh, engine="numpy").locate(pts)
    np.testing.assert_array_equal(slow.cell_ids, res.cell_ids)
    np.testing.assert_allclose(slow.stu, res.stu, rtol=0, atol=1e-12, equal_nan=True)


def test_numpy_path_of_auto_has_the_kernels_bits(case):
    """A small mesh is indexed in numpy and its small jobs located in numpy (the CLI, a
    cold process, Dask chunks), larger jobs by the kernels: the same Locator must give the
    same bits either way.  In fallback cells the numpy path took stu from
    trilinear_inverse (LU solves; 1-2 ulps from the kernel's Cramer's rule), and once
    ``loc.maps`` had been asked for, every cell's stu from the maps' sums."""
    from hexmap.query import _kernels, _numpy_points
    mesh, pts, _, _ = case
    loc = hexmap.Locator(mesh)
    assert loc._numpy_build and (~loc.exact).sum() > 20
    want = loc.locate(pts)                      # kernels (loaded in this process)
    for ask_maps in (False, True):
        if ask_maps:
            loc.maps
        cell, stu = loc._inside_numpy(pts)
        np.testing.assert_array_equal(cell, want.cell_ids)
        np.testing.assert_array_equal(stu, want.stu)
    assert (want.cell_ids >= 0).sum() > 4000 and (~want.exact & (want.cell_ids >= 0)).any()
    assert (_numpy_points.TRI_MAX_ITER, _numpy_points.TRI_RESIDUAL, _numpy_points.TRI_STEP) \
        == (_kernels.TRI_MAX_ITER, _kernels.TRI_RESIDUAL, _kernels.TRI_STEP)


def test_trilinear_coords_option_and_nearest(case):
    mesh, pts, loc, res = case
    tri = loc.locate(pts, coords="trilinear")
    f = ~res.exact & (res.cell_ids >= 0)
    np.testing.assert_allclose(tri.stu[f], res.stu[f], rtol=0, atol=1e-13)
    assert tri.converged[res.cell_ids >= 0].all()
    far = np.array([[-0.3, 0.2, 0.3], [0.25, 1.4, 0.5]])
    near = loc.locate(far, outside="nearest")
    assert (near.cell_ids >= 0).all() and not near.inside.any()
    assert np.isfinite(near.stu).all() and (near.stu >= 0).all() and (near.stu <= 1).all()


def test_affine_field_reproduced_in_fallback_cells(case):
    mesh, pts, loc, res = case
    src = mesh.copy(point_data={"f": 1 + 2 * mesh.points[:, 0] - 3 * mesh.points[:, 2]})
    out = hexmap.sample(src, pts, locator=loc)
    v = out["valid"].astype(bool)
    np.testing.assert_allclose(out["f"][v], 1 + 2 * pts[v, 0] - 3 * pts[v, 2], atol=1e-12)
    np.testing.assert_array_equal(out["exact"], res.exact)


def test_inverted_cells_are_refused_all_the_same():
    mesh = warped_grid((2, 2, 2), half=False)
    cells = mesh.cells.copy()
    cells[3] = cells[3][[4, 5, 6, 7, 0, 1, 2, 3]]          # mirrored: inverted
    bad = hexmap.Mesh(mesh.points, cells)
    with pytest.raises(NotBirationalError, match="cells 3"):
        hexmap.Locator(bad)


def test_given_weights(case):
    mesh, pts, loc, res = case
    w = loc.weights.copy()
    w[~loc.exact] = np.nan                      # as `hexmap weights --skip-invalid` writes
    again = hexmap.Locator(mesh, weights=w).locate(pts)
    np.testing.assert_array_equal(again.cell_ids, res.cell_ids)
    # weights that are not birational in a Configuration 1 cell are still refused
    w2 = loc.weights.copy()
    c = int(np.flatnonzero(loc.exact)[0])
    w2[c] = [1, 2, 3, 4, 5, 6, 7, 8]
    with pytest.raises(NotBirationalError):
        hexmap.Locator(mesh, weights=w2)


def test_trilinear_inverse_function():
    mesh = warped_grid((3, 3, 3), scale=0.04, half=False)
    rng = np.random.default_rng(3)
    stu = rng.uniform(0, 1, (mesh.n_cells, 3))
    x = hexmap.forward(mesh.corners, np.ones((mesh.n_cells, 8)), stu)
    back, ok = trilinear_inverse(mesh.corners, x)
    assert ok.all()
    np.testing.assert_allclose(back, stu, atol=1e-12)
    far, ok = trilinear_inverse(mesh.corners[:1], np.array([[np.nan, 0, 0]]))
    assert not ok[0] and np.isnan(far).all()


def test_numpy_engine_warns_nothing_where_newton_diverges(case):
    # Newton from a seed far from the point diverges in some warped cells (overflow, 0/0,
    # singular Jacobians): those rows are stopped and tried from the next seed, and numpy's
    # RuntimeWarnings (divide by zero, invalid value in det) reached the user of
    # engine="numpy" (and the CI log) though nothing was wrong with the answer
    import warnings
    mesh, pts, _, res = case
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        slow = hexmap.Locator(mesh, engine="numpy").locate(pts)
    np.testing.assert_array_equal(slow.cell_ids, res.cell_ids)


class _Run:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def test_cli_exact_column_strict_and_relaxed_warning(tmp_path, case, capsys):
    from hexmap.cli.main import main

    def _cli(*args):
        rc = main(list(args))
        cap = capsys.readouterr()
        return _Run(rc, cap.out, cap.err)

    mesh, pts, _, res = case
    src = tmp_path / "warped.vtu"
    hexmap.write(src, mesh)
    pfile = tmp_path / "p.npy"
    np.save(pfile, pts[:2000])
    out = tmp_path / "l.csv"
    r = _cli("locate", str(src), str(pfile), "-o", str(out), "--json")
    assert r.returncode == 1, r.stderr          # some points are outside the grid
    rep = json.loads(r.stdout)
    assert rep["approximate"] > 0 and rep["fallback_cells"] == int((~case[2].exact).sum())
    assert "outside Configurations 1 and 2" in r.stderr
    cols = np.genfromtxt(out, delimiter=",", names=True)
    np.testing.assert_array_equal(cols["exact"], res.exact[:2000])
    np.testing.assert_array_equal(cols["cell_id"], res.cell_ids[:2000])
    r = _cli("locate", str(src), str(pfile), "-o", str(tmp_path / "s.csv"), "--strict")
    assert r.returncode == 2 and "Without --strict" in r.stderr
    assert not (tmp_path / "s.csv").exists()
    r = _cli("locate", str(src), str(pfile), "-o", str(tmp_path / "r.csv"),
             "--planarity-tol", "0.5")
    assert "warning: --planarity-tol 0.5 accepted" in r.stderr
    r = _cli("transfer", str(src), str(pfile), "-o", str(tmp_path / "t.npy"), "--json")
    rep = json.loads(r.stdout)
    assert rep["approximate"] == int(res.exact[:2000].size - res.exact[:2000].sum()
                                     - (res.cell_ids[:2000] < 0).sum())


def test_theorem3_and_fallback_cells_in_one_mesh():
    # A Theorem 3 shell and a warped block in one mesh: the Locator wrote the Theorem 3 rows
    # over every row of qrec, the fallback rows after them included, and raised numpy's
    # "could not broadcast input array" (any mesh with cells of both kinds).  Now each
    # kind's rows are those of its own mesh, and every point maps back to its cell.
    from hexmap.meshing.shell import cubed_sphere
    shell = cubed_sphere(3, 2, r_inner=0.5, r_outer=1.0)
    box = warped_grid((3, 3, 3), scale=0.03, half=False)
    box = hexmap.Mesh(box.points + [3.0, 0.0, 0.0], box.cells)
    mesh = hexmap.Mesh(np.vstack([shell.points, box.points]),
                       np.vstack([shell.cells, box.cells + shell.n_points]))
    loc = hexmap.Locator(mesh)
    theorem = loc.maps.theorem
    assert (theorem[:shell.n_cells] == 3).any() and (~loc.exact[shell.n_cells:]).any()
    alone = [hexmap.Locator(shell), hexmap.Locator(box)]
    n3 = int((theorem == 3).sum())
    np.testing.assert_array_equal(loc.qrec[:n3], alone[0].qrec)
    np.testing.assert_array_equal(loc.qrec[n3:], alone[1].qrec)
    rng = np.random.default_rng(5)
    stu = rng.uniform(0.1, 0.9, (mesh.n_cells, 3))
    x = loc.maps.forward(stu, np.arange(mesh.n_cells))
    res = loc.locate(x)
    np.testing.assert_array_equal(res.cell_ids, np.arange(mesh.n_cells))
    np.testing.assert_allclose(res.stu, stu, atol=1e-9)


def test_nan_weights_of_theorem3_cells_are_refused_as_such():
    # `hexmap weights --skip-invalid` without --theorem auto writes NaN weights for the
    # Configuration 2 cells too; locating with those weights refused them saying "those
    # cells are outside Configurations 1 and 2", which is false of a Theorem 3 shell (and
    # sent the user to planarize it).  The refusal now says which cells are Configuration 2
    # and how to get their weights; NaN rows of fallback cells are still accepted.
    from hexmap.meshing.shell import cubed_sphere
    shell = cubed_sphere(2, 1, r_inner=0.5, r_outer=1.0)
    box = warped_grid((2, 2, 2), scale=0.03, half=False)
    mesh = hexmap.Mesh(np.vstack([shell.points, box.points + [3.0, 0.0, 0.0]]),
                       np.vstack([shell.cells, box.cells + shell.n_points]))
    w = hexmap.assign_weights(mesh, theorem="auto").weights      # NaN on the fallback cells
    assert np.isnan(w[shell.n_cells:]).all() and np.isfinite(w[:shell.n_cells]).all()
    hexmap.Locator(mesh, weights=w)                              # accepted
    w2 = w.copy()
    w2[:shell.n_cells] = np.nan                                  # Theorem 2 only: none there
    with pytest.raises(NotBirationalError) as err:
        hexmap.Locator(mesh, weights=w2)
    msg = str(err.value)
    assert f"{shell.n_cells} of {mesh.n_cells} cell(s)" in msg
    assert "Configuration 2" in msg and "--theorem auto" in msg
    assert "those cells are outside Configurations 1 and 2" not in msg

"""Every compiled kernel against its numpy twin, at sizes that reach every branch.

The kernels of ``hexmap.cell._kernels`` and ``hexmap.query._kernels`` are loops over
documented numpy formulas.  Each case below builds inputs, runs the kernel and the numpy
formula written independently here (or the library's numpy path), and compares.  A test
(``test_every_kernel_has_a_twin``) fails when a kernel is added without a case.
"""

import inspect

import numpy as np
import pytest

import hexmap
from hexmap._validation import kernel_array  # read-only inputs, as the library passes
from hexmap.cell import _kernels as ck
from hexmap.cell import geometry
from hexmap.cell import reference as ref
from hexmap.cell import weights as hw
from hexmap.cell.deviation import trilinear_distances
from hexmap.cell.mapping import bernstein, bernstein_gradient
from hexmap.io import _kernels as ik
from hexmap.io import bezier as hb
from hexmap.meshing.samples import box_grid, projective_grid
from hexmap.meshing.shell import cubed_sphere
from hexmap.query import _kernels as qk
from hexmap.query import _near_kernels as nk
from hexmap.query import _numpy_points as npp
from hexmap.query import _order_kernels as qo
from hexmap.query import _pass_kernels as pk
from hexmap.query.locator import NEWTON_STEP_TOL, Locator

#: Kernel and numpy twin evaluate the same formula in another order: a few ulps of O(1)
#: values, amplified at most by the conditioning of thin cells in these inputs.
RTOL = 1e-11

import cells  # noqa: E402  (tests/cells.py, via conftest)


def _corners(n, seed=0):
    rng = np.random.default_rng(seed)
    fams = ("projective", "planar", "thin", "tetsplit")
    parts = [cells.family_corners(f, rng, max(1, n // len(fams))) for f in fams]
    c = np.concatenate(parts)[:n]
    # One warped, one inverted and one collapsed cell: the classify branches.
    c[0, 6] += 0.05 * (c[0, 6] - c[0, 0])
    c[1] = c[1][[4, 5, 6, 7, 0, 1, 2, 3]]
    c[2, 1] = c[2, 0]
    return c


def case_classify():
    corners = _corners(64)
    n = len(corners)
    fast, planes = geometry.classify_compiled(corners.reshape(-1, 3),
                                              np.arange(8 * n).reshape(n, 8), planes=True)
    slow = geometry.classify_cells(corners)
    assert set(fast.status.tolist()) >= {0, 1, 3, 4}
    np.testing.assert_array_equal(fast.status, slow.status)
    for name in ("warp_rel", "volume", "size", "min_margin", "min_edge"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=RTOL,
                                   atol=1e-14, err_msg=name)
    local = corners - corners[:, :1]
    want, ok = geometry.face_planes(local)
    np.testing.assert_allclose(planes[ok], want[ok], rtol=RTOL, atol=1e-14)


def case_corner_determinants(monkeypatch):
    corners = _corners(hw.COMPILED_MIN_CELLS + 5)
    monkeypatch.setattr(hw, "COMPILED_MIN_CELLS", 10 ** 12)
    numpy_path = hw.corner_determinants(corners)
    monkeypatch.setattr(hw, "COMPILED_MIN_CELLS", 1)
    compiled = hw.corner_determinants(corners)
    np.testing.assert_allclose(compiled, numpy_path, rtol=RTOL, atol=1e-15, equal_nan=True)


#: The one-pass weights kernel against numpy's log, einsum and exp of the same D bits: a few
#: ulps of log|D| (up to ~25 in magnitude for the thin cells here) become a relative error
#: of the weights of 25 * 2.2e-16 * a few; 1e-13 leaves a factor of ~5 over that.
WEIGHTS_RTOL = 1e-13


def case_theorem2_weights():
    corners = _corners(64)
    n = len(corners)
    points, cells_ = corners.reshape(-1, 3), np.arange(8 * n).reshape(n, 8)
    for mine, theirs in ((ck._DESIGN, hw.DESIGN), (ck._DESIGN_PINV, hw.DESIGN_PINV)):
        np.testing.assert_array_equal(mine, theirs)
    valid = geometry.classify_cells(corners).config1
    assert valid.sum() > n // 2 and (~valid).sum() >= 3
    for strategy in ("closest", "unit"):
        got = hw.compiled_weights(points, cells_, valid, strategy=strategy)
        # D of the determinants kernel (the same formula: the same bits), then numpy
        d = hw.corner_determinants(corners, compiled=True)
        want = hw.weights_from_determinants(d, valid, strategy=strategy)
        np.testing.assert_array_equal(got.valid, valid)
        assert np.isnan(got.weights[~valid]).all() and np.isnan(got.alpha[~valid]).all()
        np.testing.assert_allclose(got.weights[valid], want.weights[valid], rtol=WEIGHTS_RTOL,
                                   atol=0)
        for name in ("alpha", "beta", "gamma"):
            np.testing.assert_allclose(getattr(got, name)[valid], getattr(want, name)[valid],
                                       rtol=WEIGHTS_RTOL, atol=0, err_msg=name)
        # still Theorem 2 weights: the rank conditions hold to round-off
        assert (hw.interaction_from_determinants(d, valid, got.weights)[valid]
                <= hexmap.TOL.birational).all()
        if strategy == "unit":
            np.testing.assert_allclose(got.weights[valid][:, [0, 1, 3, 4]], 1.0,
                                       rtol=WEIGHTS_RTOL)
    # hexahedral_weights takes this path from COMPILED_MIN_CELLS cells on; a cell's bits do
    # not depend on the cells around it
    closest = hw.compiled_weights(points, cells_, valid)
    big = np.concatenate([corners] * (hw.COMPILED_MIN_CELLS // n + 1))
    res = hexmap.hexahedral_weights(big)
    np.testing.assert_array_equal(res.valid, np.tile(valid, len(big) // n))
    np.testing.assert_array_equal(res.weights, np.tile(closest.weights, (len(big) // n, 1)))
    np.testing.assert_array_equal(res.gamma, np.tile(closest.gamma, len(big) // n))


def case_share_points():
    # Bezier point sharing: the kernel against numpy's share_points, the same arrays.  Cells
    # of a grid whose weights agree on some points (conforming), differ on others (per-cell),
    # tie exactly, or sit within share_tol; one point of high valence (a fan of 12 cells).
    rng = np.random.default_rng(7)
    grid = box_grid((4, 3, 3))
    cells_ = np.concatenate([grid.cells, np.repeat(grid.cells[:1], 12, axis=0)])
    cells_[-12:, 0] = grid.n_points - 1             # 13+ corners on one point
    n = len(cells_)
    per_point = rng.uniform(0.5, 2.0, grid.n_points)
    w = per_point[cells_]                                           # shared everywhere
    w[::3] *= rng.uniform(0.9, 1.1, (len(w[::3]), 8))               # split here
    w[1::5, 2] = w[1::5, 2] * (1 + 1e-13)                           # within 1e-12
    w[2::7] = np.round(w[2::7], 1)                                  # exact ties
    for tol in (0.0, 1e-12, 1e-3):
        want = hb._share_numpy(cells_, cells_.ravel(), w.ravel(), tol)
        m = cells_.size
        got = np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m)
        none = kernel_array(np.zeros((0, 3)), np.float64), np.empty((0, 3))
        q = ik.share_points_kernel(kernel_array(cells_.ravel(), np.int64),
                                   kernel_array(w.ravel(), np.float64), grid.n_points,
                                   tol, hb.SMALL_VALENCE, *got, *none)
        assert grid.n_points < len(want[1]) < m          # some points split, some shared
        np.testing.assert_array_equal(got[0].reshape(n, 8), want[0])
        np.testing.assert_array_equal(got[1][:q], want[1])
        np.testing.assert_array_equal(got[2][:q], want[2])
        # int32 copy ids and points (bezier_layout's, the file's types): the same values
        # and the copies' coordinates gathered on the way: points[copy_point]
        got32 = np.empty(m, np.int32), np.empty(m, np.int32), np.empty(m)
        xyz = np.full((m, 3), np.nan)
        q32 = ik.share_points_kernel(kernel_array(cells_.ravel(), np.int64),
                                     kernel_array(w.ravel(), np.float64), grid.n_points,
                                     tol, hb.SMALL_VALENCE, *got32,
                                     kernel_array(grid.points, np.float64), xyz)
        assert q32 == q
        np.testing.assert_array_equal(xyz[:q], grid.points[want[1]])
        assert np.isnan(xyz[q:]).all()
        np.testing.assert_array_equal(got32[0], got[0])
        np.testing.assert_array_equal(got32[1][:q], got[1][:q])
        np.testing.assert_array_equal(got32[2][:q], got[2][:q])


def case_deviation():
    mesh, _ = projective_grid((3, 2, 2), seed=3)
    corners = mesh.corners
    w = hw.hexahedral_weights(corners).weights
    weights = w * np.exp(np.random.default_rng(1).uniform(-1, 1, w.shape))
    weights[0, 3] = np.nan                  # NaN sticks, whatever the other samples
    weights[1, 6] = np.inf                  # inf w p: inf - inf and 0 * inf samples, NaN
    fast = trilinear_distances(corners, weights, engine="numba")
    np.testing.assert_allclose(fast, trilinear_distances(corners, weights, engine="numpy"),
                               rtol=RTOL, atol=1e-15)
    assert np.isnan(fast[:2]).all() and np.isfinite(fast[2:]).all()
    # Cells side by side (LANES of them per vectorized loop): several chunks, a partial
    # group of lanes at the end, NaN in single lanes (it sticks there and nowhere else).
    mesh, _ = projective_grid((9, 7, 5), seed=4)
    n = mesh.n_cells
    assert n > ck.CHUNK + ck.LANES and n % ck.LANES and (n % ck.CHUNK) > ck.LANES
    w = hw.hexahedral_weights(mesh.corners).weights
    w = w * np.exp(np.random.default_rng(2).uniform(-1, 1, w.shape))
    bad = [ck.LANES + 1, ck.CHUNK - 1, n - 1]
    w[bad, 5] = np.nan
    fast = trilinear_distances(mesh, w, engine="numba")
    np.testing.assert_allclose(fast, trilinear_distances(mesh.corners, w, engine="numpy"),
                               rtol=RTOL, atol=1e-15)
    assert np.flatnonzero(np.isnan(fast)).tolist() == bad


def case_corner_growth():
    corners = _corners(32)[3:]
    planes, ok = geometry.face_planes(corners - corners[:, :1])
    planes = planes[ok.all(axis=1)]
    got = qk.corner_growth(np.ascontiguousarray(planes), ref.FACES_CONTAINING)
    normals = planes[:, ref.FACES_CONTAINING, 1:]                        # (n, 8, 3, 3)
    want = np.abs(np.linalg.solve(normals, np.ones(normals.shape[:3])[..., None])).max(axis=(1, 2, 3))
    np.testing.assert_allclose(got, want, rtol=1e-9)


def _locator_inputs(seed=0, k=3000):
    mesh, _ = projective_grid((6, 5, 4), seed=seed)
    rng = np.random.default_rng(seed)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), (k, 3))
    pts[:50] = mesh.points[rng.integers(0, mesh.n_points, 50)]     # shared vertices: ties
    pts[50, 1] = np.nan
    return mesh, pts


def case_locate_points():
    # locate_points, spatial_order, gather_rows, scatter_results: the numba engine against
    # the numpy engine of the same Locator (same index, numpy candidate tests).
    mesh, pts = _locator_inputs()
    fast = Locator(mesh, engine="numba").locate(pts)
    slow = Locator(mesh, engine="numpy").locate(pts)
    np.testing.assert_array_equal(fast.cell_ids, slow.cell_ids)
    assert (fast.cell_ids >= 0).sum() > 400 and (fast.cell_ids < 0).sum() > 100
    np.testing.assert_allclose(fast.stu, slow.stu, rtol=0, atol=1e-12, equal_nan=True)


def case_locate_points_serial():
    # The serial twin (same source, no parallel region) used for small chunks: the numpy
    # engine's answer, point by point in input order.
    mesh, pts = _locator_inputs()
    slow = Locator(mesh, engine="numpy").locate(pts)
    loc = Locator(mesh, engine="numba")
    k = len(pts)
    cell, stu, tested = np.empty(k, np.int64), np.empty((k, 3)), np.empty(k, np.int64)
    qk.locate_points_serial(np.ascontiguousarray(pts), *loc.index.kernel_args(), loc.rec,
                            loc.qrec, loc.deep, cell, stu, tested)
    np.testing.assert_array_equal(cell, slow.cell_ids)
    np.testing.assert_allclose(stu, slow.stu, rtol=0, atol=1e-12, equal_nan=True)
    few = loc.locate(pts[:5])                   # the Locator's small-input path
    np.testing.assert_array_equal(few.cell_ids, slow.cell_ids[:5])


def case_locate_points_public():
    # locate_points_public (and its serial twin): the kernel of rows in an internal order
    # (Locator(_order=True)) gives what locate_points gives on the rows in the mesh's
    # order (Locator(_order=False)), ties on shared vertices to the lowest public id;
    # with trilinear-fallback and Theorem 3 cells.
    for mesh in (box_grid((5, 4, 3)), cubed_sphere(2, 2), _warped_box()):
        pts = np.concatenate([mesh.points, np.random.default_rng(3).uniform(
            mesh.points.min(axis=0) - 0.1, mesh.points.max(axis=0) + 0.1, (1500, 3))])
        plain = Locator(mesh, engine="numba", _order=False)
        loc = Locator(mesh, engine="numba", _order=True)
        assert loc._perm is not None
        k = len(pts)
        want = np.empty(k, np.int64), np.empty((k, 3)), np.empty(k, np.int64)
        qk.locate_points(np.ascontiguousarray(pts), *plain.index.kernel_args(), plain.rec,
                         plain.qrec, plain.deep, *want)
        for kernel in (qk.locate_points_public, qk.locate_points_public_serial):
            got = np.empty(k, np.int64), np.empty((k, 3)), np.empty(k, np.int64)
            kernel(np.ascontiguousarray(pts), *loc.index.kernel_args(), loc.rec, loc.qrec,
                   loc.deep, loc._perm, *got)
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
        with np.errstate(divide="ignore", invalid="ignore"):   # the fallback cells' maps
            slow = Locator(mesh, engine="numpy").locate(pts)
        np.testing.assert_array_equal(want[0], slow.cell_ids)


def _warped_box():
    m = box_grid((4, 4, 4))
    pts = m.points.copy()
    inner = (pts > 1e-9).all(axis=1) & (pts < 1 - 1e-9).all(axis=1)
    pts[inner] += np.random.default_rng(8).normal(scale=0.03, size=pts[inner].shape)
    return hexmap.Mesh(pts, m.cells)


def case_locate_points_fallback():
    # locate_points with trilinear-fallback cells (Newton inside the kernel): the numba
    # engine, its serial twin and the numpy engine (Newton in numpy) agree.
    m = box_grid((4, 4, 4))
    pts = m.points.copy()
    rng = np.random.default_rng(8)
    inner = (pts > 1e-9).all(axis=1) & (pts < 1 - 1e-9).all(axis=1) & (pts[:, 1] < 0.6)
    pts[inner] += rng.normal(scale=0.03, size=pts[inner].shape)
    mesh = hexmap.Mesh(pts, m.cells)
    q = rng.uniform(-0.1, 1.1, (3000, 3))
    q[:40] = mesh.points[rng.integers(0, mesh.n_points, 40)]
    loc = Locator(mesh, engine="numba")
    assert 0 < (~loc.exact).sum() < mesh.n_cells
    fast = loc.locate(q)
    slow = Locator(mesh, engine="numpy").locate(q)
    np.testing.assert_array_equal(fast.cell_ids, slow.cell_ids)
    np.testing.assert_allclose(fast.stu, slow.stu, rtol=0, atol=1e-12, equal_nan=True)
    k = len(q)
    cell, stu, tested = np.empty(k, np.int64), np.empty((k, 3)), np.empty(k, np.int64)
    qk.locate_points_serial(np.ascontiguousarray(q), *loc.index.kernel_args(), loc.rec,
                            loc.qrec, loc.deep, cell, stu, tested)
    np.testing.assert_array_equal(cell, slow.cell_ids)
    assert (~fast.exact & (fast.cell_ids >= 0)).sum() > 500


def case_spatial_order():
    rng = np.random.default_rng(4)
    pts = rng.uniform(-1, 2, (500, 3))
    pts[7, 2] = np.inf
    lo, inv_h, dims = np.zeros(3), 4.0, np.array([4, 3, 5])
    order = qk.spatial_order(pts, lo, inv_h, dims, 2)
    idx = np.clip(np.floor((np.nan_to_num(pts, posinf=0) - lo) * inv_h).astype(int), 0, dims - 1)
    key = idx[:, 0] + dims[0] * (idx[:, 1] + dims[1] * idx[:, 2])
    key[~np.isfinite(pts).all(axis=1)] = dims.prod()
    np.testing.assert_array_equal(order, np.argsort(key, kind="stable"))
    out = np.empty_like(pts)
    qk.gather_rows(pts, order, out)
    np.testing.assert_array_equal(out, pts[order])
    cell_s, stu_s = np.arange(500) * 3, out * 2
    cell, stu = np.empty(500, np.int64), np.empty_like(pts)
    qk.scatter_results(order, cell_s, stu_s, cell, stu)
    np.testing.assert_array_equal(cell[order], cell_s)
    np.testing.assert_array_equal(stu[order], stu_s)
    rows = np.empty((500, 2))
    qk.scatter_rows(order, stu_s[:, :2].copy(), rows)
    np.testing.assert_array_equal(rows[order], stu_s[:, :2])
    twin = np.empty((500, 2))
    npp.scatter_rows(order, stu_s[:, :2].copy(), twin)
    np.testing.assert_array_equal(twin, rows)
    # enough points for the parallel counting sort's parts (SORT_PART_POINTS each): the
    # stable order, NaN points last, whatever the number of parts
    big = rng.uniform(-0.5, 1.5, (3 * qk.SORT_PART_POINTS + 17, 3))
    big[::1001, 1] = np.nan
    dims = np.array([7, 5, 6])
    idx = np.clip(np.floor(np.nan_to_num(big) * 3.0).astype(int), 0, dims - 1)
    key = idx[:, 0] + dims[0] * (idx[:, 1] + dims[1] * idx[:, 2])
    key[~np.isfinite(big).all(axis=1)] = dims.prod()
    for threads in (1, 2, 3, 64):
        np.testing.assert_array_equal(qk.spatial_order(big, np.zeros(3), 3.0, dims, threads),
                                      np.argsort(key, kind="stable"))


def case_chunk_flags():
    # chunk_flags: the flags _locate computed in numpy before, on inside, outside and
    # non-finite points mixed (and a mesh of no cells: exact_cells of one False).
    rng = np.random.default_rng(6)
    k = 700
    pts = rng.uniform(-1, 1, (k, 3))
    pts[3, 0], pts[4, 1], pts[5, 2] = np.nan, np.inf, -np.inf
    exact_cells = rng.uniform(size=50) < 0.7
    cell = np.where(rng.uniform(size=k) < 0.5, rng.integers(0, 50, k), -1)
    cell[3:6] = -1
    for ex, c in ((exact_cells, cell), (np.zeros(1, dtype=bool), np.full(k, -1))):
        inside, finite, conv, exact = (np.empty(k, dtype=bool) for _ in range(4))
        distance = np.empty(k)
        n = pk.chunk_flags(pts, c, ex, inside, finite, distance, conv, exact)
        ins = c >= 0
        assert n == ins.sum()
        np.testing.assert_array_equal(inside, ins)
        np.testing.assert_array_equal(conv, ins)
        np.testing.assert_array_equal(finite, ins | np.isfinite(pts).all(axis=1))
        np.testing.assert_array_equal(distance, np.where(ins, 0.0, np.nan))
        np.testing.assert_array_equal(exact, ins & np.take(ex, c, mode="clip"))
    assert not finite[3:6].any() and finite[6:].all()


def _morton_numpy(q):
    """Morton keys of integer coordinates ``q (n, 3)`` (< 2^21): bit ``b`` of axis ``a``
    goes to bit ``3 b + a``."""
    key = np.zeros(len(q), dtype=np.int64)
    for b in range(21):
        for a in range(3):
            key |= ((q[:, a] >> b) & 1) << (3 * b + a)
    return key


def case_cell_order():
    # cell_keys + cell_order: the Morton key of each cell's diagonal midpoint on the grid
    # (clipped, NaN to 0), then numpy's stable argsort of the keys; many equal keys (a
    # coarse grid), and keys of 21 bits per axis.
    rng = np.random.default_rng(9)
    mesh = projective_grid((9, 8, 7), seed=1)[0]
    pts = mesh.points.copy()
    pts[5, 0] = np.nan
    cells = mesh.cells[rng.permutation(mesh.n_cells)]
    lo = pts[~np.isnan(pts).any(axis=1)].min(axis=0) + 0.05
    for inv_h, bits in ((3.0, 2), (17.0, 5), (2.0 ** 20, 21)):
        keys = np.empty(len(cells), dtype=np.int64)
        qo.cell_keys(pts, cells, lo, inv_h, bits, keys)
        with np.errstate(invalid="ignore"):
            x = (0.5 * (pts[cells[:, 0]] + pts[cells[:, 6]]) - lo) * inv_h
        top = (1 << bits) - 1
        q = np.where(x >= top, top, np.where(x > 0, np.nan_to_num(x), 0)).astype(np.int64)
        np.testing.assert_array_equal(keys, _morton_numpy(q))
        order = qo.cell_order(keys, 3 * bits)
        np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
        out = np.empty_like(cells)
        qo.permute_cells(cells, order, out)
        np.testing.assert_array_equal(out, cells[order])
    bounds = np.empty(6)
    qo.point_bounds(pts, bounds)
    np.testing.assert_array_equal(bounds, np.concatenate([np.nanmin(pts, axis=0),
                                                          np.nanmax(pts, axis=0)]))


def case_index_build():
    # fill_bins + sort_bins: a counting sort by bin, then by decreasing priority, ties in
    # entry order -- numpy's stable lexsort of (bin, -priority).
    rng = np.random.default_rng(5)
    m, n_bins = 400, 37
    bins = rng.integers(0, n_bins, m)
    cell = rng.integers(0, 1000, m).astype(np.int32)
    prio = rng.integers(0, 5, m).astype(np.float32)         # many ties
    start = np.zeros(n_bins + 1, np.int64)
    np.cumsum(np.bincount(bins, minlength=n_bins), out=start[1:])
    cl, pr = np.empty(m, np.int32), np.empty(m, np.float32)
    qk.fill_bins(bins, cell, prio, start, cl, pr)
    qk.sort_bins(start, cl, pr)
    order = np.lexsort((-prio, bins))
    np.testing.assert_array_equal(cl, cell[order])
    np.testing.assert_array_equal(pr, prio[order])
    # bins beyond SORT_INSERTION_MAX cells take the merge sort: the same order
    m, n_bins = 3000, 7
    bins = np.sort(rng.integers(0, n_bins, m))
    cell = rng.permutation(m).astype(np.int32)
    prio = rng.integers(0, 9, m).astype(np.float32)
    start = np.zeros(n_bins + 1, np.int64)
    np.cumsum(np.bincount(bins, minlength=n_bins), out=start[1:])
    assert np.diff(start).min() > qk.SORT_INSERTION_MAX
    cl, pr = cell.copy(), prio.copy()
    qk.sort_bins(start, cl, pr)
    order = np.lexsort((-prio, bins))
    np.testing.assert_array_equal(cl, cell[order])
    np.testing.assert_array_equal(pr, prio[order])
    # bins of up to SORT_INSERTION_MAX cells (insertion, in place) with NaN priorities:
    # the order of the stable sort of -priority, NaN last, as the merge sort gives it
    sizes = np.r_[0, 1, 2, 17, 40, qk.SORT_INSERTION_MAX, qk.SORT_INSERTION_MAX + 1, 100]
    bins = np.repeat(np.arange(len(sizes)), sizes)
    m = len(bins)
    cell = rng.permutation(m).astype(np.int32)
    prio = rng.integers(0, 6, m).astype(np.float32)
    prio[rng.random(m) < 0.15] = np.nan
    start = np.zeros(len(sizes) + 1, np.int64)
    np.cumsum(sizes, out=start[1:])
    cl, pr = cell.copy(), prio.copy()
    qk.sort_bins(start, cl, pr)
    order = np.lexsort((-prio, bins))
    np.testing.assert_array_equal(cl, cell[order])
    np.testing.assert_array_equal(pr, prio[order])


def case_level_bins():
    # level_bins: level_entries counting-sorted by bin (fill_bins of its list), whatever
    # the number of runs; empty where the level is to be hashed.
    mesh, _ = projective_grid((6, 5, 4), seed=2)
    loc = Locator(mesh)
    h = 0.4 * float(np.median(np.ptp(mesh.corners, axis=1).max(axis=1)))
    go = mesh.points.min(axis=0) - 0.1
    box = np.concatenate([mesh.corners.min(axis=1), mesh.corners.max(axis=1)], axis=1)
    lo_box, hi_box = box[:, :3], box[:, 3:]          # strided, as the Locator passes them
    lvl_lo = np.floor((lo_box - go) / h).astype(np.int64).min(axis=0)
    dims = np.floor((hi_box - go) / h).astype(np.int64).max(axis=0) - lvl_lo + 1
    ids = np.arange(mesh.n_cells)
    key, cell, depth = qk.level_entries(ids, lo_box, hi_box, dims, go, h, lvl_lo, loc.rec)
    n_bins = int(dims.prod())
    want_start = np.zeros(n_bins + 1, np.int64)
    np.cumsum(np.bincount(key, minlength=n_bins), out=want_start[1:])
    order = np.argsort(key, kind="stable")
    for parts in (1, 3, 64):
        start, cl, pr = qk.level_bins(ids, lo_box, hi_box, dims, go, h, lvl_lo, loc.rec, parts)
        np.testing.assert_array_equal(start, want_start)
        np.testing.assert_array_equal(cl, cell[order])
        np.testing.assert_array_equal(pr, depth[order])
    # a subset of the cells (ids), as a level of several holds
    sub = np.ascontiguousarray(ids[::3])     # contiguous, as the library's flatnonzero ids
    key, cell, depth = qk.level_entries(sub, lo_box, hi_box, dims, go, h, lvl_lo, loc.rec)
    start, cl, pr = qk.level_bins(sub, lo_box, hi_box, dims, go, h, lvl_lo, loc.rec, 2)
    np.testing.assert_array_equal(np.diff(start), np.bincount(key, minlength=n_bins))
    np.testing.assert_array_equal(cl, cell[np.argsort(key, kind="stable")])
    # a level box far larger than its entries: hashed, nothing filled
    big = dims * 1000
    start, cl, pr = qk.level_bins(ids, lo_box, hi_box, big, go, h, lvl_lo, loc.rec, 2)
    assert len(start) == len(cl) == len(pr) == 0


def _level_inputs(shape):
    """A projective grid, its Locator, a bin size of 0.6 median cell extents, a grid origin
    below the mesh and the cells' boxes ``(n, 6)`` (lo, hi): one index level's inputs."""
    mesh, _ = projective_grid(shape, seed=2)
    h = 0.6 * float(np.median(np.ptp(mesh.corners, axis=1).max(axis=1)))
    box = np.concatenate([mesh.corners.min(axis=1), mesh.corners.max(axis=1)], axis=1)
    return mesh, Locator(mesh), h, mesh.points.min(axis=0) - 0.1, box


def case_entry_codes():
    # entry_codes: the numpy twin's entries bit for bit (dense and hashed levels, a NaN
    # box); and the filter it makes is safe: a point in a cell's box always passes
    # _entry_holds for that cell's entry in the point's bin (brute force over random
    # points), while most points outside the box are turned away.
    from hexmap.query import _layout
    from hexmap.query import _numpy_build as nb
    assert (qk.ENTRY_STEPS, qk.ENTRY_CELL, qk.ENTRY_WHOLE) == \
        (_layout.ENTRY_STEPS, _layout.ENTRY_CELL, _layout.ENTRY_WHOLE)
    mesh, loc, h, go, box = _level_inputs((6, 5, 4))
    lo_box, hi_box = box[:, :3], box[:, 3:]
    lvl_lo = np.floor((lo_box - go) / h).astype(np.int64).min(axis=0)
    dims = np.floor((hi_box - go) / h).astype(np.int64).max(axis=0) - lvl_lo + 1
    ids = np.arange(mesh.n_cells)
    start, cl, pr = qk.level_bins(ids, lo_box, hi_box, dims, go, h, lvl_lo, loc.rec, 2)
    box[5, 3:] = np.nan                  # a NaN side keeps the bin's side: the whole bin
    none = np.zeros(0, np.int64)
    got = np.empty(len(cl), np.int64)
    qk.entry_codes(start, cl, lo_box, hi_box, dims, none, go, h, lvl_lo, got)
    np.testing.assert_array_equal(got, nb.entry_codes(start, cl, lo_box, hi_box, dims, none,
                                                      go, h, lvl_lo))
    np.testing.assert_array_equal(got & qk.ENTRY_CELL, cl)
    # hashed: bin b has key keys[b] (every third bin of the dense level, as keys)
    keys = np.arange(0, int(dims.prod()), 3)
    hs = np.concatenate([[0], np.cumsum(np.diff(start)[keys])])
    hcl = np.concatenate([cl[start[k]:start[k + 1]] for k in keys])
    hgot = np.empty(len(hcl), np.int64)
    qk.entry_codes(hs, hcl, lo_box, hi_box, dims, keys, go, h, lvl_lo, hgot)
    np.testing.assert_array_equal(hgot, nb.entry_codes(hs, hcl, lo_box, hi_box, dims, keys,
                                                       go, h, lvl_lo))
    np.testing.assert_array_equal(hgot, np.concatenate([got[start[k]:start[k + 1]]
                                                        for k in keys]))
    # the filter: brute force over points, the entries of their bins
    rng = np.random.default_rng(11)
    pts = rng.uniform(go, go + dims * h, (3000, 3))
    n = mesh.n_cells
    top = np.where(np.isnan(hi_box), lo_box, hi_box)
    pts[:n] = rng.uniform(lo_box, top)                      # one in each cell's box
    pts[n:2 * n] = np.where(rng.random((n, 3)) < 0.5, lo_box, top)  # on their sides
    level = (np.array([h]), lvl_lo[None], dims[None], np.zeros(1, np.int64),
             np.zeros(2, np.int64), np.zeros(1, np.int64))
    held = turned = outside = 0
    for x in pts:
        b, pq = qk._find_bin(x[0], x[1], x[2], 0, go, *level)
        assert b >= 0
        for e in range(start[b], start[b + 1]):
            c = got[e] & qk.ENTRY_CELL
            ok = qk._entry_holds(got[e], pq)
            top = np.where(np.isnan(hi_box[c]), np.inf, hi_box[c])
            if (x >= lo_box[c]).all() and (x <= top).all():
                assert ok, (x, c)
                held += 1
            else:
                outside += 1
                turned += not ok
    assert held > 2000 and outside > 2000 and turned > 0.5 * outside


def case_grow_boxes():
    # grow_boxes: numpy's lo -= margin, hi += margin, (hi - lo).max(axis=1), lo.min(axis=0)
    # and hi.max(axis=0), bit for bit, NaN kept (over several chunks of cells).
    rng = np.random.default_rng(3)
    n = 3 * qk.BUILD_CHUNK + 17
    lo = rng.normal(size=(n, 3))
    box = np.hstack([lo, lo + rng.random((n, 3))])
    margin = rng.random(n) * 1e-3
    want = box.copy()
    want[:, :3] -= margin[:, None]
    want[:, 3:] += margin[:, None]
    got, extent, bounds = box.copy(), np.empty(n), np.empty(6)
    qk.grow_boxes(got, margin, extent, bounds)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(extent, (want[:, 3:] - want[:, :3]).max(axis=1))
    np.testing.assert_array_equal(bounds, np.r_[want[:, :3].min(axis=0), want[:, 3:].max(axis=0)])
    box[5, 4] = np.nan
    qk.grow_boxes(box, margin, extent, bounds)
    assert np.isnan(extent[5]) and np.isnan(bounds[4]) and not np.isnan(bounds[:4]).any()


def case_level_entries():
    # level_entries against its definition: keep bin (ix, iy, iz) of cell c unless the bin
    # box lies beyond a face plane by more than 2 eps; depth = min_f S_f(centre) / h.
    mesh, loc, h, go, box = _level_inputs((3, 3, 2))
    # strided views of one (n, 6) array, as the Locator passes its boxes: one signature
    lo_box, hi_box = box[:, :3], box[:, 3:]
    blo = np.floor((lo_box - go) / h).astype(np.int64)
    bhi = np.floor((hi_box - go) / h).astype(np.int64)
    lvl_lo = blo.min(axis=0)
    blo, bhi = blo - lvl_lo, bhi - lvl_lo
    dims = bhi.max(axis=0) + 1
    ids = np.arange(mesh.n_cells)
    key, cell, depth = qk.level_entries(ids, lo_box, hi_box, dims, go, h, lvl_lo, loc.rec)
    want = []
    for c in ids:
        for iz in range(blo[c, 2], bhi[c, 2] + 1):
            for iy in range(blo[c, 1], bhi[c, 1] + 1):
                for ix in range(blo[c, 0], bhi[c, 0] + 1):
                    centre = go + (np.array([ix, iy, iz]) + lvl_lo + 0.5) * h - loc.origin[c]
                    S = loc.planes[c, :, 0] + loc.planes[c, :, 1:] @ centre
                    reach = 0.5 * h * np.abs(loc.planes[c, :, 1:]).sum(axis=1)
                    if np.all(S + reach * (1 + 1e-12) >= -2 * loc.eps[c]):
                        want.append((ix + dims[0] * (iy + dims[1] * iz), c, S.min() / h))
    want = np.array(want)
    assert len(want) < (np.prod(bhi - blo + 1, axis=1)).sum()       # some were dropped
    np.testing.assert_array_equal(key, want[:, 0].astype(np.int64))
    np.testing.assert_array_equal(cell, want[:, 1].astype(np.int32))
    np.testing.assert_allclose(depth, want[:, 2], rtol=1e-6, atol=1e-7)


def case_cell_records():
    # The Locator's build pass against the numpy formulas: corner 0, eps, the local face
    # planes (face_planes), the classification (classify_cells), the boxes, corner_growth
    # of the planes (tolerance_margins' factor) and D (corner_determinants, numpy path).
    # Several chunks of RECORD_LANES cells and a partial one.
    corners = _corners(3 * qk.RECORD_LANES + 7)
    n = len(corners)
    points, cells_ = corners.reshape(-1, 3), np.arange(8 * n).reshape(n, 8)
    rec, status = np.zeros((n, 32)), np.empty(n, np.int8)
    box, growth, d = np.empty((n, 6)), np.empty(n), np.empty((n, 8))
    t2 = np.empty(n, bool)
    tol = hexmap.TOL
    qk.cell_records(kernel_array(points, float), kernel_array(cells_, np.int64),
                    tol.planarity, tol.convexity, tol.degenerate, tol.inside,
                    tol.birational, True, True, rec, status, t2, box, growth, d)
    slow = geometry.classify_cells(corners)
    np.testing.assert_array_equal(status, slow.status)
    np.testing.assert_array_equal(rec[:, :3], corners[:, 0])
    np.testing.assert_allclose(rec[:, 3], tol.inside * slow.size, rtol=RTOL)
    planes, ok = geometry.face_planes(corners - corners[:, :1])
    got = rec[:, 4:28].reshape(n, 6, 4)
    np.testing.assert_allclose(got[ok], planes[ok], rtol=RTOL, atol=1e-14)
    assert np.isnan(got[~ok]).all()
    np.testing.assert_array_equal(box[:, :3], corners.min(axis=1))
    np.testing.assert_array_equal(box[:, 3:], corners.max(axis=1))
    # growth: corner_growth of the same planes (itself checked against a solve above)
    good = ok.all(axis=1)
    np.testing.assert_array_equal(growth[good], qk.corner_growth(
        np.ascontiguousarray(got[good]), np.ascontiguousarray(ref.FACES_CONTAINING)))
    normals = planes[3:][good[3:]][:, ref.FACES_CONTAINING, 1:]
    want = np.abs(np.linalg.solve(normals, np.ones(normals.shape[:3])[..., None])).max(
        axis=(1, 2, 3))
    np.testing.assert_allclose(growth[3:][good[3:]], want, rtol=1e-6)   # thin cells: ~1e5
    np.testing.assert_allclose(d, hw.corner_determinants(corners, compiled=False), rtol=RTOL,
                               atol=1e-15, equal_nan=True)
    for mine, theirs in ((qk._DESIGN, hw.DESIGN), (qk._DESIGN_PINV, hw.DESIGN_PINV),
                         (qk._AFFINE_PROJECTOR, hw.AFFINE_PROJECTOR)):
        np.testing.assert_array_equal(mine, theirs)
    # want_w: the Theorem 2 weights from that D -- weights_from_determinants, their rank
    # test (interaction_from_determinants <= birational) and constants_from_weights
    config1 = status == ref.CONFIG1
    res = hw.weights_from_determinants(d, config1)
    ok = hw.interaction_from_determinants(d, config1, res.weights) <= tol.birational
    assert ok.sum() > n // 2 and (~ok).sum() >= 3
    np.testing.assert_array_equal(t2, ok)
    abg = np.stack([res.alpha, res.beta, res.gamma], axis=1)
    np.testing.assert_allclose(rec[ok, 28:31], abg[ok], rtol=1e-13)
    assert (rec[~ok, 28:31] == 0).all() and (rec[:, 31] == -1).all()
    # a tolerance below RANK_SAFE_TOL: the whole rank test in the kernel, the same answer
    tb = qk.RANK_SAFE_TOL / 10
    qk.cell_records(kernel_array(points, float), kernel_array(cells_, np.int64),
                    tol.planarity, tol.convexity, tol.degenerate, tol.inside,
                    tb, False, True, rec, status, t2, box, growth, d[:0])
    np.testing.assert_array_equal(
        t2, hw.interaction_from_determinants(d, config1, res.weights) <= tb)
    np.testing.assert_allclose(rec[t2, 28:31], abg[t2], rtol=1e-13)


def case_trilinear_newton():
    # Newton on the trilinear map against Newton written with mapping's numpy basis and
    # gradient (unit weights), from the same starting points, same stopping rule.
    mesh, _ = projective_grid((2, 2, 2), seed=6)
    rng = np.random.default_rng(6)
    k = 200
    cid = rng.integers(0, mesh.n_cells, k)
    cid[0] = -1
    target_stu = rng.uniform(0, 1, (k, 3))
    corners = mesh.corners
    x = np.einsum("kv,kvi->ki", bernstein(target_stu), corners[cid])
    stu0 = np.clip(target_stu + rng.uniform(-0.2, 0.2, (k, 3)), 0, 1)
    size = geometry.cell_sizes(corners)
    out, it, conv = np.empty((k, 3)), np.empty(k, np.int64), np.empty(k, bool)
    # a strided view, as the Locator passes its rows' origin: one compiled signature
    origin = np.ascontiguousarray(corners)[:, 0]
    qk.trilinear_newton(x, cid, stu0, np.ascontiguousarray(corners), origin, size, 20,
                        NEWTON_STEP_TOL, out, it, conv)
    assert np.isnan(out[0]).all() and not conv[0]
    s = stu0[1:].copy()
    for _ in range(20):
        q = corners[cid[1:]] - origin[cid[1:], None]
        r = (x[1:] - origin[cid[1:]]) - np.einsum("kv,kvi->ki", bernstein(s), q)
        J = np.einsum("kvi,kva->kia", q, bernstein_gradient(s))
        s = s + np.linalg.solve(J, r[..., None])[..., 0]
    assert conv[1:].all()
    np.testing.assert_allclose(out[1:], s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out[1:], target_stu[1:], rtol=0, atol=1e-10)
    # the numpy twin of small jobs (_numpy_points): the kernel's bits, iteration counts and
    # verdicts, also when iterations run out, on a degenerate cell (det J = 0 on a collapsed
    # corner's face) and from far starts
    flat = corners.copy()
    flat[1, 1] = flat[1, 0]                          # cell 1: corner 1 collapsed onto 0
    cid[1:11] = 1
    stu0[1:6] = 0.0                                  # at the collapsed corner: det J = 0
    stu0[6:11] = rng.uniform(-3, 4, (5, 3))
    verdicts = []
    for corners_, max_iter in ((corners, 20), (flat, 20), (corners, 2), (flat, 1)):
        c_ = np.ascontiguousarray(corners_)
        got = [np.empty((k, 3)), np.empty(k, np.int64), np.empty(k, bool)]
        want = [np.empty((k, 3)), np.empty(k, np.int64), np.empty(k, bool)]
        qk.trilinear_newton(x, cid, stu0, c_, c_[:, 0], size, max_iter, NEWTON_STEP_TOL, *want)
        npp.trilinear_newton(x, cid, stu0, c_, c_[:, 0], size, max_iter, NEWTON_STEP_TOL, *got)
        for g, w_ in zip(got, want):
            np.testing.assert_array_equal(g, w_)
        verdicts.append(want[2][1:11])
    verdicts = np.concatenate(verdicts)
    assert not verdicts.all() and verdicts.any()     # both verdicts were compared


@pytest.mark.parametrize("rational", [False, True])
def case_interpolate(rational):
    mesh, _ = projective_grid((3, 2, 2), seed=7)
    w = hw.hexahedral_weights(mesh.corners).weights
    rng = np.random.default_rng(7)
    k = 300
    cid = rng.integers(-1, mesh.n_cells, k)
    stu = rng.uniform(0, 1, (k, 3))
    values = rng.standard_normal((mesh.n_points, 2))
    out = np.empty((k, 2))
    qk.interpolate(cid, stu, kernel_array(w, float), rational,
                   kernel_array(mesh.cells, np.int64), kernel_array(values, float), np.nan, out)
    ok = cid >= 0
    b = bernstein(stu[ok]) * (w[cid[ok]] if rational else 1.0)
    want = np.einsum("kv,kvj->kj", b / b.sum(axis=1, keepdims=True), values[mesh.cells[cid[ok]]])
    np.testing.assert_allclose(out[ok], want, rtol=RTOL, atol=1e-14)
    assert np.isnan(out[~ok]).all()
    twin = np.empty((k, 2))                          # small jobs' numpy twin: the same bits
    npp.interpolate(cid, stu, w, rational, mesh.cells, values, np.nan, twin)
    np.testing.assert_array_equal(twin, out)
    cvals = rng.standard_normal((mesh.n_cells, 3))
    got = np.empty((k, 3))
    qk.gather_cells(cid, kernel_array(cvals, float), np.nan, got)
    np.testing.assert_array_equal(got[ok], cvals[cid[ok]])
    assert np.isnan(got[~ok]).all()
    twin = np.empty((k, 3))
    npp.gather_cells(cid, cvals, np.nan, twin)
    np.testing.assert_array_equal(twin, got)


def case_map_sorted():
    # The deformation kernel: the rational map of each row's cell at its stu, scattered by
    # order, against hexmap.forward; rows in no cell keep their point.
    mesh, _ = projective_grid((3, 2, 2), seed=8)
    w = hw.hexahedral_weights(mesh.corners).weights
    rng = np.random.default_rng(8)
    k = 200
    cid = rng.integers(-1, mesh.n_cells, k)
    stu = rng.uniform(0, 1, (k, 3))
    pts = rng.standard_normal((k, 3))
    order = rng.permutation(k)
    out, cell_out = np.empty((k, 3)), np.empty(k, np.int64)
    corners = np.ascontiguousarray(mesh.corners)
    qk.map_sorted(order, pts, cid, stu, corners, np.ascontiguousarray(corners[:, 0]), w, out,
                  cell_out)
    ok = cid >= 0
    want = pts.copy()
    want[ok] = hexmap.forward(corners[cid[ok]], w[cid[ok]], stu[ok])
    np.testing.assert_array_equal(cell_out[order], cid)
    np.testing.assert_allclose(out[order], want, rtol=RTOL, atol=1e-14)
    # its numpy twin (small jobs, first use): the kernel's bits
    twin, twin_cells = np.empty((k, 3)), np.empty(k, np.int64)
    npp.map_sorted(order, pts, cid, stu, corners, np.ascontiguousarray(corners[:, 0]), w, twin,
                   twin_cells)
    np.testing.assert_array_equal(twin_cells, cell_out)
    np.testing.assert_array_equal(twin, out)


def case_nearest_tree():
    # The box-tree search against the k-d tree reference
    # (Locator(engine="numpy")._nearest): same cells (ties: lowest id), distances, feet.
    mesh, _ = projective_grid((5, 4, 3), seed=4)
    rng = np.random.default_rng(4)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    span = hi - lo
    pts = rng.uniform(lo - span, hi + span, (400, 3))
    pts = np.vstack([pts, mesh.points[:20] + 0.3 * span])       # near vertices
    loc = Locator(mesh, engine="numba")
    miss = pts[loc.locate(pts).cell_ids < 0]
    assert len(miss) > 300
    got = loc._nearest(miss)
    want = Locator(mesh, engine="numpy")._nearest(miss)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_allclose(got[2], want[2], rtol=RTOL, atol=1e-14)
    np.testing.assert_allclose(got[1], want[1], rtol=1e-9, atol=1e-12)
    # the kernel on its own, with one run and with several: the same answer
    from hexmap.cell import reference as ref
    tree = loc._near_tree()
    out = []
    for runs in (1, 3):
        cell, dist, foot = np.empty(len(miss), np.int64), np.empty(len(miss)), np.empty((len(miss), 3))
        qk.nearest_tree(miss, tree.node_box, tree.leaf_size, tree.cells, tree.cell_box,
                        tree.slack, tree.cell_extent, loc.corners, loc.origin, loc.planes,
                        loc.eps, np.ascontiguousarray(ref.EDGES), runs, cell, dist, foot)
        out.append(cell)
    np.testing.assert_array_equal(out[0], want[0])
    np.testing.assert_array_equal(out[1], want[0])
    _nearest_pairs_twin()


def _nearest_pairs_twin():
    # Small jobs' numpy nearest search (every pair measured, _numpy_points.nearest_cells):
    # the box-tree kernel's cells, distances and stu bit for bit, ties on shared vertices
    # and faces included; on planar cells, warped (fallback) cells and Theorem 3 shells.
    from hexmap.meshing.samples import box_grid
    rng = np.random.default_rng(9)
    grid = box_grid((3, 3, 2))
    warped = hexmap.Mesh(grid.points + rng.normal(scale=0.04, size=grid.points.shape),
                         grid.cells)
    meshes = [projective_grid((4, 3, 3), seed=5)[0], grid, warped,
              cubed_sphere(3, 2, r_inner=0.5, r_outer=1.0)]
    for mesh in meshes:
        lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
        span = hi - lo
        pts = np.vstack([rng.uniform(lo - span, hi + span, (150, 3)),
                         mesh.points[:30] + [0.5 * span[0], 0, 0],      # beside vertices
                         mesh.points[:30] * 1.7])
        if mesh is grid:                             # equidistant from 2 and 4 cells
            pts = np.vstack([pts, [[1.0, 1.0, 3.0], [1.5, 1.0, 2.5], [-1.0, 1.5, 1.0]]])
        small = Locator(mesh)                        # "auto": the numpy build
        assert small._numpy_build and not small._numpy_for(1)   # this process has kernels
        miss = pts[small.locate(pts).cell_ids < 0]
        assert len(miss) > 100
        want = small._nearest(miss)                  # the box-tree kernel, on the same rows
        got = small._nearest_pairs(miss)
        for g, w_ in zip(got, want):
            np.testing.assert_array_equal(g, w_)


def case_near_cell_bounds():
    # NearTree's cell rows against their numpy formulas: corner boxes, the lowest face
    # value at the corners, the largest normal; warped cells (bounding planes, not through
    # their corners) and a plane that is not finite (NaN, so that the tree drops its plane bound)
    from hexmap.meshing.samples import box_grid
    rng = np.random.default_rng(6)
    grid = box_grid((4, 3, 2))
    mesh = hexmap.Mesh(grid.points + rng.normal(scale=0.03, size=grid.points.shape),
                       grid.cells)
    loc = Locator(mesh)
    rec = loc.rec.copy()
    rec[5, 4 + 2 * 4 + 3] = np.inf                  # face 2's a3 of cell 5
    # views of the rows, as the Locator passes them (one compiled signature)
    corners, origin, planes = loc.corners, rec[:, 0:3], rec[:, 4:28].reshape(-1, 6, 4)
    n = len(corners)
    lo, hi, lowest, norm2 = np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n)
    qk.near_cell_bounds(corners, origin, planes, lo, hi, lowest, norm2)
    np.testing.assert_array_equal(lo, corners.min(axis=1))
    np.testing.assert_array_equal(hi, corners.max(axis=1))
    with np.errstate(invalid="ignore"):
        s = planes[:, None, :, 0] + np.einsum("cfi,cvi->cvf", planes[:, :, 1:],
                                              corners - origin[:, None, :])
    want = s.min(axis=(1, 2))
    assert np.isnan(lowest[5]) and np.isnan(norm2[5])
    ok = np.arange(n) != 5
    assert not loc.exact.all()                      # warped: fallback cells' planes
    np.testing.assert_allclose(lowest[ok], want[ok], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(norm2[ok], (planes[ok, :, 1:] ** 2).sum(axis=2).max(axis=1),
                               rtol=1e-14)


def _morton_boxes_numpy(x):
    """Morton keys of box centres ``x (n, 3)``: 21 bits per axis over their box (the numpy
    form of :func:`hexmap.query._near_kernels.near_tree_keys`' keys)."""
    lo = x.min(axis=0)
    span = np.maximum(x.max(axis=0) - lo, np.finfo(float).tiny)
    q = np.clip((x - lo) / span * (1 << 21), 0, (1 << 21) - 1).astype(np.int64)
    return _morton_numpy(q)


def _near_tree_numpy(lo, hi, grow, leaf_size):
    """NearTree's order, cell boxes, node boxes and extent in numpy (its previous form)."""
    lo, hi = lo - grow[:, None], hi + grow[:, None]
    order = np.argsort(_morton_boxes_numpy(0.5 * (lo + hi)), kind="stable")
    cell_box = np.hstack([lo, hi])[order]
    n = len(lo)
    p = 1 << int(np.ceil(np.log2(max(1, -(-n // leaf_size)))))
    node = np.empty((2 * p - 1, 6))
    node[:, :3], node[:, 3:] = np.inf, -np.inf
    if n:
        cuts = np.arange(0, n, leaf_size)
        node[p - 1:p - 1 + len(cuts), :3] = np.minimum.reduceat(cell_box[:, :3], cuts)
        node[p - 1:p - 1 + len(cuts), 3:] = np.maximum.reduceat(cell_box[:, 3:], cuts)
    first = p - 1
    while first > 0:
        par = np.arange((first - 1) // 2, first)
        node[par, :3] = np.minimum(node[2 * par + 1, :3], node[2 * par + 2, :3])
        node[par, 3:] = np.maximum(node[2 * par + 1, 3:], node[2 * par + 2, 3:])
        first = (first - 1) // 2
    return order, cell_box, node, (hi - lo).max(axis=1)


def case_near_tree():
    # gather_corners, near_tree_keys + cell_order + near_tree_boxes (NearTree's build)
    # against numpy: points[cells], the Morton order of the grown boxes' centres, the boxes
    # in that order and every node's box, bit for bit; leaf sizes that leave a partial last
    # leaf and padding leaves; one cell; a box with a NaN corner (sorted last, boxes NaN
    # where numpy's minimum / maximum propagate it).
    rng = np.random.default_rng(12)
    mesh = projective_grid((7, 6, 5), seed=3)[0]
    corners = np.empty((mesh.n_cells, 8, 3))
    nk.gather_corners(kernel_array(mesh.points, np.float64), kernel_array(mesh.cells, np.int64),
                      corners)
    np.testing.assert_array_equal(corners, mesh.points[mesh.cells])
    lo0, hi0 = corners.min(axis=1), corners.max(axis=1)
    grow0 = rng.uniform(0, 1e-3, len(lo0))
    for n, leaf in ((len(lo0), 4), (len(lo0), 3), (37, 5), (1, 4)):
        lo, hi, grow = lo0[:n].copy(), hi0[:n].copy(), grow0[:n].copy()
        keys, ext = np.empty(n, dtype=np.int64), np.empty(n)
        nk.near_tree_keys(lo, hi, grow, keys, ext)
        order = qo.cell_order(keys, 63)
        p = 1 << int(np.ceil(np.log2(max(1, -(-n // leaf)))))
        cell_box, node = np.empty((n, 6)), np.empty((2 * p - 1, 6))
        nk.near_tree_boxes(lo, hi, order, leaf, cell_box, node)
        want = _near_tree_numpy(lo0[:n], hi0[:n], grow0[:n], leaf)
        for got, w in zip((order, cell_box, node, ext), want):
            np.testing.assert_array_equal(got, w)
    lo, hi, grow = lo0.copy(), hi0.copy(), grow0.copy()
    lo[3, 1] = np.nan
    keys, ext = np.empty(len(lo), dtype=np.int64), np.empty(len(lo))
    nk.near_tree_keys(lo, hi, grow, keys, ext)
    order = qo.cell_order(keys, 63)
    assert order[-1] == 3 and np.isnan(ext[3]) and np.isfinite(np.delete(ext, 3)).all()
    ok = np.arange(len(lo)) != 3
    np.testing.assert_array_equal(order[:-1], np.flatnonzero(ok)[np.argsort(
        _morton_boxes_numpy(0.5 * (lo[ok] + hi[ok])), kind="stable")])
    p = 1 << int(np.ceil(np.log2(-(-len(lo) // 4))))
    cell_box, node = np.empty((len(lo), 6)), np.empty((2 * p - 1, 6))
    nk.near_tree_boxes(lo, hi, order, 4, cell_box, node)
    assert np.isnan(node[0, 1]) and not np.isnan(node[0, [0, 2, 3, 4, 5]]).any()



def case_cell_sizes_local():
    # The Locator's sizes: the compiled classification's size bits (a longest main diagonal
    # relative to corner 0, squares summed in order), NaN and infinite corners included;
    # the numpy form Locator.size takes while the kernel is not ready gives the same bits.
    mesh = projective_grid((9, 8, 7), seed=4)[0]
    c = mesh.points[mesh.cells] * 7.3 + 1e3
    c[5, 3, 1] = np.nan
    c[9, 0, 0] = np.nan
    c[11, :, 2] = np.inf
    out = np.empty(len(c))
    nk.cell_sizes_local(kernel_array(c, np.float64), out)
    want = geometry.classify_compiled(c.reshape(-1, 3), np.arange(8 * len(c)).reshape(-1, 8))
    np.testing.assert_array_equal(out, want.size)
    with np.errstate(invalid="ignore"):
        local = c - c[:, :1, :]
        d = local[:, ref.MAIN_DIAGONALS[:, 1]] - local[:, ref.MAIN_DIAGONALS[:, 0]]
        s2 = (d[..., 0] ** 2 + d[..., 1] ** 2) + d[..., 2] ** 2
    np.testing.assert_array_equal(out, np.sqrt(np.where(np.isnan(s2), 0.0, s2).max(axis=1)))


#: kernel -> the case that checks it.
TWINS = {
    ck.classify_kernel: case_classify,
    ck.corner_determinants_kernel: case_corner_determinants,
    ck.deviation_kernel: case_deviation,
    ck.theorem2_weights_kernel: case_theorem2_weights,
    ik.share_points_kernel: case_share_points,
    qk.corner_growth: case_corner_growth,
    qk.locate_points: case_locate_points,
    qk.spatial_order: case_spatial_order,
    qk.gather_rows: case_spatial_order,
    qk.scatter_results: case_spatial_order,
    qk.scatter_rows: case_spatial_order,
    qk.fill_bins: case_index_build,
    qk.sort_bins: case_index_build,
    qk.level_entries: case_level_entries,
    qk.level_bins: case_level_bins,
    qk.entry_codes: case_entry_codes,
    qk.grow_boxes: case_grow_boxes,
    qk.cell_records: case_cell_records,
    qk.trilinear_newton: case_trilinear_newton,
    qk.interpolate: case_interpolate,
    qk.gather_cells: case_interpolate,
    qk.map_sorted: case_map_sorted,
    qk.nearest_tree: case_nearest_tree,
    qk.near_cell_bounds: case_near_cell_bounds,
    nk.gather_corners: case_near_tree,
    nk.cell_sizes_local: case_cell_sizes_local,
    nk.near_tree_keys: case_near_tree,
    nk.near_tree_boxes: case_near_tree,
    qk.locate_points_serial: case_locate_points_serial,
    qk.locate_points_public: case_locate_points_public,
    qk.locate_points_public_serial: case_locate_points_public,
    pk.chunk_flags: case_chunk_flags,
    qo.cell_keys: case_cell_order,
    qo.cell_order: case_cell_order,
    qo.permute_cells: case_cell_order,
    qo.point_bounds: case_cell_order,
}


def _public_kernels(module):
    return [f for name, f in vars(module).items()
            if hasattr(f, "py_func") and not name.startswith("_")]


def test_every_kernel_has_a_twin():
    kernels = (_public_kernels(ck) + _public_kernels(qk) + _public_kernels(pk)
               + _public_kernels(qo) + _public_kernels(ik) + _public_kernels(nk))
    missing = [k.__name__ for k in kernels if k not in TWINS]
    assert not missing, f"kernels without a numpy twin in this file: {missing}"


@pytest.mark.parametrize("case", sorted(set(TWINS.values()), key=lambda f: f.__name__),
                         ids=lambda f: f.__name__[5:])
def test_kernel_matches_numpy_twin(case, monkeypatch):
    marks = getattr(case, "pytestmark", [])
    params = [{}]
    if marks:
        (mark,) = marks
        params = [{mark.args[0]: v} for v in mark.args[1]]
    for kw in params:
        if "monkeypatch" in inspect.signature(case).parameters:
            kw = dict(kw, monkeypatch=monkeypatch)
        case(**kw)


def test_locate_points_with_fallback_cells():
    # locate_points' third branch (trilinear-fallback cells), beside its TWINS case.
    case_locate_points_fallback()


@pytest.mark.parametrize("kind", ["projective", "fallback", "theorem3", "hashed"])
def test_numpy_build_equals_compiled_build(kind):
    # hexmap.query._numpy_build (the build of engine="numpy", and of "auto" on small meshes)
    # against the kernels: the same classification and index, bit for bit, and the same
    # rows to round-off; so a small mesh indexed in numpy is then located by the kernels
    # (more points than SMALL_POINTS) exactly as if the kernels had built it.
    from hexmap.query import _numpy_build as nb
    if kind == "projective":
        mesh, _ = projective_grid((6, 5, 4), seed=3)
    elif kind == "fallback":
        m = box_grid((4, 4, 4))
        pts = m.points.copy()
        inner = (pts > 1e-9).all(axis=1) & (pts < 1 - 1e-9).all(axis=1) & (pts[:, 1] < 0.6)
        pts[inner] += np.random.default_rng(8).normal(scale=0.03, size=pts[inner].shape)
        mesh = hexmap.Mesh(pts, m.cells)
    elif kind == "theorem3":
        mesh = cubed_sphere(3, 2, r_inner=0.5, r_outer=1.0)
    else:                                # two grids far apart: a hashed index level
        g = box_grid((3, 3, 3))
        mesh = hexmap.Mesh(np.concatenate([g.points, g.points + 1e3]),
                           np.concatenate([g.cells, g.cells + g.n_points]))
    fast, slow = Locator(mesh, engine="numba"), Locator(mesh, engine="numpy")
    if kind == "hashed":
        assert fast.index.hashed.any()
    assert slow._numpy_build and not fast._numpy_build
    np.testing.assert_array_equal(fast.exact, slow.exact)
    for name, a, b in zip(("grid_origin", "bin_size", "lo", "dims", "hashed", "key_off",
                           "keys", "bin_off", "start", "cells"),
                          fast.index.kernel_args(), slow.index.kernel_args()):
        np.testing.assert_array_equal(a, b, err_msg=name)
    np.testing.assert_allclose(fast.rec, slow.rec, rtol=RTOL, atol=1e-14, equal_nan=True)
    n = mesh.n_cells
    box, growth = np.empty((n, 6)), np.empty(n)
    rec = np.empty((n, 32))
    status = nb.cell_records(mesh.points, mesh.cells, hexmap.TOL, rec, box, growth)
    np.testing.assert_array_equal(status, geometry.classify_cells(mesh.corners).status)
    good = np.isfinite(rec[:, 4:28]).all(axis=1)
    np.testing.assert_allclose(growth[good], qk.corner_growth(
        np.ascontiguousarray(rec[good, 4:28].reshape(-1, 6, 4)),
        np.ascontiguousarray(ref.FACES_CONTAINING)), rtol=RTOL)
    if kind == "hashed":                 # its index is compared above; no dense level here
        return
    # entries and bins: the same keys, cells and order as level_entries/fill/sort_bins
    h = 0.7 * float(np.median(np.ptp(mesh.corners, axis=1).max(axis=1)))
    go = mesh.points.min(axis=0) - 0.05
    lvl_lo = np.zeros(3, np.int64)
    dims = np.floor((mesh.points.max(axis=0) - go) / h).astype(np.int64) + 1
    ids = np.arange(n)
    args = (ids, box[:, :3], box[:, 3:], dims, go, h, lvl_lo, fast.rec)
    k1, c1, d1 = qk.level_entries(*args)
    k2, c2, d2 = nb.level_entries(*args)
    np.testing.assert_array_equal(k1, k2)
    np.testing.assert_array_equal(c1, c2)
    np.testing.assert_array_equal(d1, d2)
    start = np.zeros(int(dims.prod()) + 1, np.int64)
    np.cumsum(np.bincount(k1, minlength=int(dims.prod())), out=start[1:])
    cl, pr = np.empty(len(k1), np.int32), np.empty(len(k1), np.float32)
    qk.fill_bins(k1, c1, d1, start, cl, pr)
    qk.sort_bins(start, cl, pr)
    np.testing.assert_array_equal(cl, nb.sorted_bins(k1, c1, d1))


def test_auto_engine_small_mesh_many_points(monkeypatch):
    # engine="auto" on a small mesh: numpy up to SMALL_POINTS points (in a process that has
    # not loaded the kernels, until SMALL_SECONDS are spent), the kernels beyond, on the
    # same numpy-built index; every path gives the compiled engine's answer.
    from hexmap.query import locator as lm
    mesh, pts = _locator_inputs()
    assert mesh.n_cells <= lm.SMALL_CELLS
    pts = np.vstack([pts] * (lm.SMALL_POINTS // len(pts) + 1))
    want = Locator(mesh, engine="numba").locate(pts)
    auto = Locator(mesh)
    monkeypatch.setattr(lm, "_kernels_loaded", lambda: False)     # as in a fresh process
    monkeypatch.setattr(lm, "_numpy_spent", [0.0])
    assert auto._numpy_for(lm.SMALL_POINTS) and not auto._numpy_for(lm.SMALL_POINTS + 1)
    for q in (pts[:lm.SMALL_POINTS], pts):
        got = auto.locate(q)
        np.testing.assert_array_equal(got.cell_ids, want.cell_ids[:len(q)])
        np.testing.assert_allclose(got.stu, want.stu[:len(q)], rtol=0, atol=1e-12,
                                   equal_nan=True)
    assert lm._numpy_spent[0] > 0                    # the first call took the numpy path
    lm._numpy_spent[0] = lm.SMALL_SECONDS              # the budget spent: kernels from now
    assert not auto._numpy_for(1)


def _plane_bound_reference(x, c, origin, planes, slack):
    """The face-plane bound of :func:`hexmap.query._kernels._plane_beyond`, whole: the largest
    squared distance to the wedge of two planes ``S >= -slack``, one of them violated, over
    every such pair (and the most violated plane alone), in plain floats."""
    p = [x[i] - origin[c, i] for i in range(3)]
    v = [planes[c, f, 0] + planes[c, f, 1] * p[0] + planes[c, f, 2] * p[1]
         + planes[c, f, 3] * p[2] + slack for f in range(6)]
    best = max([s * s for s in v if s < 0.0], default=0.0)
    if best == 0.0:
        return 0.0
    for a in range(6):
        for g in range(6):
            if v[a] >= 0.0 or g == a or (v[g] < 0.0 and g < a):
                continue
            sa, sg = v[a], v[g]
            cs = planes[c, a, 1] * planes[c, g, 1] + planes[c, a, 2] * planes[c, g, 2] \
                + planes[c, a, 3] * planes[c, g, 3]
            sn = 1.0 - cs * cs
            if sn < 1e-6:
                continue
            d2 = (sa * sa + sg * sg - 2.0 * sa * sg * cs) / sn
            if sg - sa * cs >= 0.0:
                d2 = min(d2, sa * sa)
            if sg < 0.0 and sa - sg * cs >= 0.0:
                d2 = min(d2, sg * sg)
            best = max(best, d2)
    return float(np.sqrt(best))


@pytest.mark.parametrize("warped", [False, True])
def test_plane_beyond_decides_as_the_whole_bound(warped):
    # The nearest search's face-plane test stops at the first wedge beyond the threshold:
    # its decision must be that of the whole bound, at thresholds just below, at and above it
    # (1, 2 and 3 planes violated: points all around the cells, far and near).
    mesh, _ = projective_grid((3, 3, 2), seed=5)
    if warped:
        rng = np.random.default_rng(2)
        mesh = hexmap.Mesh(mesh.points + rng.normal(scale=0.02, size=mesh.points.shape),
                           mesh.cells)
    loc = Locator(mesh, engine="numba")
    origin, planes = loc.origin, loc.planes
    rng = np.random.default_rng(9)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = rng.uniform(lo - (hi - lo), hi + (hi - lo), (120, 3))
    v, vi = np.empty(6), np.empty(6, dtype=np.int64)
    seen = 0
    for x in pts:
        for c in range(mesh.n_cells):
            slack = float(rng.choice([0.0, 1e-3, 0.05]))
            b = _plane_bound_reference(x, c, origin, planes, slack)
            for thr in (np.nextafter(b, -np.inf), b, np.nextafter(b, np.inf), 0.5 * b, 2 * b):
                if thr < 0:
                    continue
                got = qk._plane_beyond(x[0], x[1], x[2], c, origin, planes, slack, thr, v, vi)
                assert got == (b > thr), (x, c, slack, b, thr)
            seen += b > 0
    assert seen > 1000


def _polytope_every_sqrt(x, c, corners, origin, planes, eps):
    """:func:`hexmap.query._kernels._polytope_distance` as it was, every candidate's square
    root taken and compared (the first smallest wins), in plain floats: the same operations
    in the same order, so the same bits."""
    import math
    o = origin[c]
    p = [x[i] - o[i] for i in range(3)]
    e = eps[c]

    def s_of(f, q):
        return planes[c, f, 0] + planes[c, f, 1] * q[0] + planes[c, f, 2] * q[1] \
            + planes[c, f, 3] * q[2]
    if all(not s_of(f, p) < -e for f in range(6)):
        return 0.0, x[0], x[1], x[2]
    best, foot = math.inf, (0.0, 0.0, 0.0)
    cand = []
    for k in range(8):
        cand.append(tuple(corners[c, k, i] - o[i] for i in range(3)))
    for a, b in ref.EDGES:
        A = [corners[c, a, i] - o[i] for i in range(3)]
        u = [corners[c, b, i] - o[i] - A[i] for i in range(3)]
        uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
        t = ((p[0] - A[0]) * u[0] + (p[1] - A[1]) * u[1] + (p[2] - A[2]) * u[2]) / uu \
            if uu > 0 else 0.0
        t = min(max(t, 0.0), 1.0)
        cand.append(tuple(A[i] + t * u[i] for i in range(3)))
    for f in range(6):
        s = s_of(f, p)
        q = [p[i] - s * planes[c, f, 1 + i] for i in range(3)]
        if all(g == f or not s_of(g, q) < -e for g in range(6)):
            cand.append(tuple(q))
        else:
            cand.append(None)
    for q in cand:
        if q is None:
            continue
        dx, dy, dz = q[0] - p[0], q[1] - p[1], q[2] - p[2]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        if d < best:
            best, foot = d, q
    return best, foot[0] + o[0], foot[1] + o[1], foot[2] + o[2]


def test_polytope_distance_bits():
    # The distance kernel takes a candidate's square root only where its squared distance is
    # below the best one's: the same distances and feet, bit for bit, as taking every one;
    # ties included (points equidistant from two vertices or edges of a box cell).
    grid = box_grid((2, 2, 1))
    mesh, _ = projective_grid((2, 2, 2), seed=3)
    rng = np.random.default_rng(4)
    for m in (grid, mesh):
        loc = Locator(m, engine="numba")
        corners, origin, planes, eps = loc.corners, loc.origin, loc.planes, loc.eps
        lo, hi = m.points.min(axis=0), m.points.max(axis=0)
        pts = np.vstack([rng.uniform(lo - (hi - lo), hi + (hi - lo), (150, 3)),
                         np.array([[0.5, -1.0, 0.5], [0.5, -1.0, -1.0], [1.0, 0.5, 2.0],
                                   [-1.0, -1.0, 0.5], [1.0, 1.0, -3.0]])])
        edges = np.ascontiguousarray(ref.EDGES)
        for x in pts:
            for c in range(m.n_cells):
                got = qk._polytope_distance(x[0], x[1], x[2], c, corners, origin, planes, eps,
                                            edges)
                want = _polytope_every_sqrt(x, c, corners, origin, planes, eps)
                assert got == want, (x, c, got, want)

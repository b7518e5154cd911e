"""Benchmark: hexmap point location vs pyvista ``find_containing_cell`` (VTK), same run.

Run by hand (not a test)::

    python bench/bench_locate.py                 # full: 1e6 points, ~100k-cell meshes
    python bench/bench_locate.py --points 200000 --repeats 3 --big 0   # quicker

Cases (same mesh, same points for both tools):

- ``projective``: a projective image of a 46^3 box grid (97,336 cells), points = images of
  uniform points of the unit cube.  Oracle: the cell is the floor of the preimage (the
  homography's exact inverse); with the exact weights (the projective denominators) the
  preimage's fractional part is also the exact ``stu``.
- ``sphere``: a unit ball tetrahedralized by fTetWild (pytetwild) and split into 4 hexes per
  tet (``tets_to_hexes``), ~100k cells; points uniform in the bounding box (about half
  outside).  fTetWild is not deterministic, so the tet mesh is cached in the temp folder.
  Oracle: an independent brute force on a subset: every cell whose centroid lies within
  the largest cell radius of the point is tested with the exact face-plane rule in numpy.
- ``graded``: a box grid whose cell sizes vary 200x along each axis, to measure the
  multi-level index against a single uniform bin grid (the plain approach), and against
  VTK on the same points (each point's own cell the oracle).
- ``big``: issue 13's locate goal (>= 20x VTK, <= 100 ns per point on 1e6-cell meshes): a
  projective grid of ``--big-n``^3 cells (100^3 = 1e6), located twice: points inside
  (images of uniform points of the unit cube) and points uniform in its bounding box
  (about half outside).  Oracle for both: the floor of the preimage under the exact
  inverse homography, -1 where the preimage leaves the unit cube.  Prints ns per point and
  the ratio against pyvista (VTK) in the same run, and the phases around the kernel.

Printed: medians over ``--repeats`` runs, ratios, misplaced counts, round-trip errors, the
numpy path's time (why numba), the 1e6-cell index build time and memory per cell.
"""

import argparse
import os
import statistics
import sys
import tempfile
import time

import numpy as np

import hexmap
from hexmap.cell.mapping import CellMaps
from hexmap.cell.weights import hexahedral_weights
from hexmap.io import to_pyvista
from hexmap.mesh import Mesh
from hexmap.mesh.grid import grid_points
from hexmap.meshing.samples import (
    apply_homography,
    box_grid,
    homography_denominators,
    projective_grid,
)
from hexmap.meshing.tetsplit import tets_to_hexes
from hexmap.query.locator import Locator


def timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), times, out


def sphere_mesh(edge_length_rel=0.038):
    path = os.path.join(tempfile.gettempdir(), f"hexmap_bench_sphere_{edge_length_rel}.npz")
    if not os.path.exists(path):
        import pyvista as pv

        from hexmap.meshing.tetmesh import tetrahedralize
        s = pv.Sphere(radius=1.0, theta_resolution=60, phi_resolution=60).triangulate()
        pts, tets, _ = tetrahedralize(np.asarray(s.points), s.faces.reshape(-1, 4)[:, 1:],
                                      edge_length_rel=edge_length_rel)
        np.savez(path, points=pts, tets=tets)
    data = np.load(path)
    p, c = tets_to_hexes(data["points"], data["tets"])
    return Mesh(p, c), path


def brute_force_subset(loc, points, cell_ids, tol):
    """Independent check: misplaced = reported cell differs from the lowest-id containing
    cell among all cells whose centroid is within the largest cell radius."""
    from scipy.spatial import cKDTree
    cent = loc.corners.mean(axis=1)
    radius = np.linalg.norm(loc.corners - cent[:, None], axis=2).max() * (1 + 1e-9)
    tree = cKDTree(cent)
    bad = 0
    want = np.full(len(points), -1)
    for a in range(0, len(points), 20000):
        pts = points[a:a + 20000]
        lists = tree.query_ball_point(pts, radius)
        lens = np.array([len(x) for x in lists])
        cand = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
        rows = np.repeat(np.arange(len(pts)), lens)
        x = pts[rows] - loc.maps.origin[cand]
        pl = loc.maps.planes[cand]
        S = pl[..., 0] + np.einsum("mfi,mi->mf", pl[..., 1:], x)
        ok = (S >= -tol * loc.maps.size[cand, None]).all(axis=1)
        w = np.full(len(pts), np.iinfo(np.int64).max)
        np.minimum.at(w, rows[ok], cand[ok])
        want[a:a + 20000] = np.where(w == np.iinfo(np.int64).max, -1, w)
    bad = int((want != cell_ids).sum())
    return bad, want


def vtk_counts(vtk_ids, oracle):
    inside = oracle >= 0
    return {"misplaced": int(((vtk_ids != oracle) & inside & (vtk_ids >= 0)).sum()),
            "misses": int((inside & (vtk_ids < 0)).sum()),
            "false_positives": int((~inside & (vtk_ids >= 0)).sum())}


def roundtrip(loc, points, cid, stu):
    f = cid >= 0
    back = loc.maps.forward(stu[f], cell_ids=cid[f])
    return float((np.linalg.norm(back - points[f], axis=1) / loc.maps.size[cid[f]]).max())


def run_case(name, mesh, points, oracle, args, exact=None, light=False):
    """One mesh and point set; ``light`` skips the trilinear and numpy-path runs."""
    print(f"\n== {name}: {mesh.n_cells} cells, {len(points)} points ==")
    # numba's import and cache load before the timed builds (a small Locator alone would
    # stay in numpy)
    Locator(box_grid((3, 3, 3)), engine="numba").locate(np.full((600, 3), 0.5))
    tb, tbs, loc = timed(lambda: Locator(mesh), args.repeats)
    st = loc.stats()
    print(f"Locator build (weights + maps + index): median {tb:.3f} s  runs "
          f"{[round(t, 3) for t in tbs]}")
    print(f"  index: {st['levels']} level(s), {st['entries_per_cell']:.1f} entries/cell, "
          f"{st['index_bytes_per_cell']:.0f} B/cell index, {st['total_bytes_per_cell']:.0f} "
          "B/cell all arrays")
    loc.locate(points[:1000])                                   # JIT warm-up (cached)
    th, ths, res = timed(lambda: loc.locate(points), args.repeats)
    cid, stu = res
    tests = loc.last_tests.mean()
    if oracle is None:
        sub = np.random.default_rng(9).choice(len(points), min(len(points), args.oracle),
                                              replace=False)
        bad, want = brute_force_subset(loc, points[sub], cid[sub], loc.tol.inside)
        where = f"brute force on {len(sub)} points"
    else:
        sub = slice(None)
        want = oracle
        bad = int((cid != oracle).sum())
        where = "exact homography oracle, all points"
    print(f"hexmap locate: median {th:.3f} s ({len(points) / th / 1e6:.2f} Mpts/s, "
          f"{th / len(points) * 1e9:.0f} ns/point) runs "
          f"{[round(t, 3) for t in ths]}; {tests:.2f} cells tested/point; found "
          f"{int((cid >= 0).sum())}; misplaced {bad} ({where})")
    print(f"  stu round trip max |phi(stu) - x| / size = {roundtrip(loc, points, cid, stu):.2e}")
    if exact is not None:
        weights, y_stu = exact
        c2, s2 = Locator(mesh, weights=weights).locate(points)
        print(f"  exact weights: max |stu - oracle stu| = {np.abs(s2 - y_stu).max():.2e}, "
              f"misplaced {int((c2 != oracle).sum())}")
    if light:
        return _vtk_part(mesh, points, sub, want, th, tb, args)
    tt, _, rt = timed(lambda: loc.locate(points, coords="trilinear"), 1)
    print(f"hexmap trilinear: {tt:.3f} s, Newton iterations max {rt.iterations.max()} mean "
          f"{rt.iterations[rt.cell_ids >= 0].mean():.2f}, unconverged "
          f"{int(((rt.cell_ids >= 0) & ~rt.converged).sum())}")
    k_np = min(len(points), 100000)
    lnp = Locator(mesh, engine="numpy")
    tn, _, rn = timed(lambda: lnp.locate(points[:k_np]), 1)
    tk, _, _ = timed(lambda: loc.locate(points[:k_np]), 3)
    print(f"numpy path on {k_np} points: {tn:.3f} s vs numba {tk:.3f} s: numba "
          f"{tn / tk:.1f}x faster (same cells: {bool((rn.cell_ids == cid[:k_np]).all())})")
    _vtk_part(mesh, points, sub, want, th, tb, args)


def _vtk_part(mesh, points, sub, want, th, tb, args):
    if args.skip_vtk:
        return
    # one-shot first: a fresh grid, so VTK builds its vtkStaticCellLocator inside the call
    t1, _, _ = timed(lambda: to_pyvista(mesh).find_containing_cell(points), 1)
    grid = to_pyvista(mesh)
    grid.find_containing_cell(points[:10])         # warm-up: pyvista caches the locator built
    tv, tvs, vid = timed(lambda: np.asarray(grid.find_containing_cell(points)), args.repeats)
    counts = vtk_counts(vid[sub], want)
    print(f"pyvista find_containing_cell: median {tv:.3f} s ({tv / len(points) * 1e9:.0f} "
          f"ns/point) runs {[round(t, 3) for t in tvs]}, locator built beforehand; one-shot "
          f"on a fresh grid (its build included, grid conversion too) {t1:.3f} s; "
          f"vs oracle: {counts}")
    print(f"RATIO locate throughput hexmap / VTK = {tv / th:.1f}x "
          f"(both builds included: {t1 / (th + tb):.1f}x)")


def graded_meshes():
    """Two meshes with cells of very different sizes.

    ``graded tet split``: Delaunay tets of points whose density grows toward a corner (edge
    lengths ~1e-3 .. 0.3), slivers dropped, split into hexes: near-isotropic cells, 300x
    size range.  ``graded box grid``: geometric spacing along each axis (200x), so most cells
    are anisotropic slabs and needles.
    """
    from scipy.spatial import Delaunay

    from hexmap.meshing.tetsplit import tet_volumes
    rng = np.random.default_rng(11)
    r = np.exp(rng.uniform(np.log(2e-3), np.log(1.0), 5000))
    d = rng.normal(size=(5000, 3))
    pts = np.abs(d / np.linalg.norm(d, axis=1)[:, None]) * r[:, None]
    pts = np.vstack([pts, np.eye(3), np.zeros((1, 3)), np.ones((1, 3)) / np.sqrt(3)])
    tets = Delaunay(pts).simplices.astype(np.int64)
    e = pts[tets[:, [1, 2, 3, 2, 3, 3]]] - pts[tets[:, [0, 0, 0, 1, 1, 2]]]
    lmax = np.linalg.norm(e, axis=2).max(axis=1)
    tets = tets[np.abs(tet_volumes(pts, tets)) > 0.02 * lmax ** 3]
    p, c = tets_to_hexes(pts, tets)
    tet_mesh = Mesh(p, c)
    n = 40
    xs = np.concatenate([[0.0], np.cumsum(1.145 ** np.arange(n))])
    xs /= xs[-1]
    return {"graded tet split": tet_mesh, "graded box grid": box_grid((n, n, n),
                                                                      spacing=[xs, xs, xs])}


def graded_case(args):
    rng = np.random.default_rng(3)
    for name, mesh in graded_meshes().items():
        sizes = np.linalg.norm(mesh.corners[:, 6] - mesh.corners[:, 0], axis=1)
        k = min(args.points, 400000)
        cells = rng.integers(0, mesh.n_cells, k)             # uniform over cells: small ones too
        stu = rng.uniform(0.001, 0.999, size=(k, 3))
        print(f"\n== {name}: {mesh.n_cells} cells, diagonals {sizes.min():.1e}..{sizes.max():.1e}"
              f" ({sizes.max() / sizes.min():.0f}x), {k} points (each in a random cell) ==")
        for single in (False, True):
            label = "single uniform grid" if single else "multi-level"
            tb, _, loc = timed(lambda: Locator(mesh, _single_level=single), 1)
            pts = loc.maps.forward(stu, cell_ids=cells)
            loc.locate(pts[:100])
            m = k
            if single:          # can be 100x slower: time a 50k-point subset once, scale up
                m = min(k, 50000)
                th, ths, res = timed(lambda: loc.locate(pts[:m]), 1)
                th *= k / m     # extrapolated to the k points (printed as such)
            else:
                th, ths, res = timed(lambda: loc.locate(pts), args.repeats)
            st = loc.stats()
            note = f" (extrapolated from {m} points)" if m < k else ""
            print(f"{label:>20}: build {tb:.3f} s, locate {th:.3f} s{note}, "
                  f"{loc.last_tests.mean():.1f} cells tested/point (max {loc.last_tests.max()}),"
                  f" {st['entries_per_cell']:.1f} entries/cell, {st['index_bytes_per_cell']:.0f} "
                  f"B/cell, misplaced {int((res.cell_ids != cells[:m]).sum())} of {m} points")
            if not single:      # VTK on the same points (each point's own cell the oracle)
                _vtk_part(mesh, pts, slice(None), cells, th, tb, args)


def big_case(args, rng):
    """Issue 13's goal case: 1e6 cells, inside-only and bounding-box points."""
    from hexmap.query import _kernels, _pass_kernels
    n = args.big_n
    shape = (n, n, n)
    mesh, h = projective_grid(shape, seed=1)
    if args.big_grid == "box":          # the same topology, cells of the unit box's grid
        mesh, h = box_grid(shape), np.eye(4)
    if args.big_grid == "shuffled":     # the projective grid, its cells in a random order
        order = np.random.default_rng(5).permutation(mesh.n_cells)
        mesh = Mesh(mesh.points, mesh.cells[order])
    hinv = np.linalg.inv(h)

    def oracle(x):
        y = apply_homography(hinv, x)
        ok = ((y >= 0) & (y <= 1)).all(axis=1)
        ijk = np.minimum(np.floor(np.clip(y, 0, 1) * shape).astype(np.int64),
                         np.array(shape) - 1)
        cid = np.where(ok, ijk[:, 0] + n * (ijk[:, 1] + n * ijk[:, 2]), -1)
        if args.big_grid == "shuffled":
            rank = np.empty_like(order)
            rank[order] = np.arange(len(order))
            cid = np.where(cid >= 0, rank[np.maximum(cid, 0)], -1)
        return cid

    inside = apply_homography(h, rng.uniform(size=(args.points, 3)))
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    box_pts = rng.uniform(lo, hi, (args.points, 3))
    if args.order_compare:
        order_compare(mesh, (("inside points", inside), ("bounding-box points", box_pts)),
                      args)
        return
    for label, pts in (("inside points", inside), ("bounding-box points", box_pts)):
        name = f"big {n}^3, {label}"
        run_case(name, mesh, pts, oracle(pts), args, light=True)
        # where a locate's time goes: the kernel and the passes around it
        loc = Locator(mesh)
        loc.locate(pts[:1000])
        spent = {}
        names = ("spatial_order", "gather_rows", "locate_points", "scatter_results",
                 "chunk_flags")
        mods = {k: _pass_kernels if k == "chunk_flags" else _kernels for k in names}
        saved = {k: getattr(mods[k], k) for k in names}

        def wrap(k, f):
            def g(*a):
                t = time.perf_counter()
                out = f(*a)
                spent[k] = spent.get(k, 0.0) + time.perf_counter() - t
                return out
            return g
        for k in names:
            setattr(mods[k], k, wrap(k, saved[k]))
        try:
            t = time.perf_counter()
            loc.locate(pts)
            t = time.perf_counter() - t
        finally:
            for k in names:
                setattr(mods[k], k, saved[k])
        rest = t - sum(spent.values())
        print(f"  phases of one locate ({t / len(pts) * 1e9:.0f} ns/point): " + ", ".join(
            f"{k} {v / len(pts) * 1e9:.0f}" for k, v in spent.items())
            + f", numpy glue {rest / len(pts) * 1e9:.0f} ns/point")


def order_compare(mesh, point_sets, args):
    """The Locator with its cells in the mesh's order (``_order=False``) against the
    Z-order it takes from ``ORDER_MIN_CELLS`` cells (``_order=True``), in one process,
    builds and locates alternated, medians of ``--repeats``; the results must be equal."""
    print(f"\n== cell order: {mesh.n_cells} cells, load {os.getloadavg()}; the default "
          f"reorders them: {Locator(mesh)._perm is not None} ==")
    Locator(box_grid((3, 3, 3)), engine="numba").locate(np.full((600, 3), 0.5))
    Locator(box_grid((3, 3, 3)), engine="numba", _order=True)       # its kernels loaded
    builds = {False: [], True: []}
    locs = {}
    for _ in range(args.repeats):
        for order in (False, True):
            locs.pop(order, None)
            t = time.perf_counter()
            locs[order] = Locator(mesh, engine="numba", _order=order)
            builds[order].append(time.perf_counter() - t)
    print("build: mesh order " + ", ".join(
        f"{'Z-order' if o else 'mesh order'} {statistics.median(v):.3f} s "
        f"{[round(t, 3) for t in v]}" for o, v in builds.items()))
    print("memory: " + ", ".join(f"{'Z-order' if o else 'mesh order'} "
                                 f"{sum(loc.memory().values()) / mesh.n_cells:.1f} B/cell"
                                 for o, loc in locs.items()))
    for label, pts in point_sets:
        times = {False: [], True: []}
        res = {}
        for o in (False, True):
            locs[o].locate(pts[:1000])
        for _ in range(args.repeats):
            for o in (False, True):
                t = time.perf_counter()
                res[o] = locs[o].locate(pts)
                times[o].append(time.perf_counter() - t)
        same = all(np.array_equal(getattr(res[False], f), getattr(res[True], f), equal_nan=True)
                   for f in ("cell_ids", "stu", "inside", "distance", "exact"))
        med = {o: statistics.median(v) / len(pts) * 1e9 for o, v in times.items()}
        print(f"{label}: mesh order {med[False]:.0f} ns/point "
              f"{[round(t / len(pts) * 1e9) for t in times[False]]}, Z-order {med[True]:.0f} "
              f"ns/point {[round(t / len(pts) * 1e9) for t in times[True]]}: "
              f"{med[False] / med[True]:.2f}x; same bits: {same}; load {os.getloadavg()}")


def build_1e6(args):
    n = 100
    mesh, _ = projective_grid((n, n, n), seed=1)
    print(f"\n== index build, {mesh.n_cells} cells ==")
    tw, _, wr = timed(lambda: hexahedral_weights(mesh.corners), 1)
    tm, _, _ = timed(lambda: CellMaps(mesh.corners, wr.weights), 1)
    tl, tls, loc = timed(lambda: Locator(mesh, weights=wr.weights), args.repeats)
    st = loc.stats()
    print(f"hexahedral_weights {tw:.2f} s; CellMaps {tm:.2f} s; Locator(weights given) median "
          f"{tl:.2f} s runs {[round(t, 2) for t in tls]} => hexmap.locate's own part (planes "
          f"packing, tolerance margins, bins) ~ {tl - tm:.2f} s")
    print(f"memory: index {st['index_bytes_per_cell']:.0f} B/cell "
          f"({st['entries_per_cell']:.1f} entries/cell), all locator arrays "
          f"{st['total_bytes_per_cell']:.0f} B/cell")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--oracle", type=int, default=200_000,
                    help="points checked by brute force on the sphere")
    ap.add_argument("--skip-vtk", action="store_true")
    ap.add_argument("--big", type=int, default=1, help="run the 1e6-cell build (1/0)")
    ap.add_argument("--cases", default="projective,sphere,graded,big")
    ap.add_argument("--big-n", type=int, default=100, help="big case: n^3 cells (100: 1e6)")
    ap.add_argument("--big-grid", default="projective",
                    choices=("projective", "box", "shuffled"),
                    help="big case: a projective image of the box grid (default), the box "
                         "grid itself, or the projective grid with its cells shuffled")
    ap.add_argument("--order-compare", action="store_true",
                    help="big case: only the Locator in the mesh's cell order against its "
                         "internal Z-order (builds and locates, alternated)")
    args = ap.parse_args(argv)
    import resource
    # The machine is shared: never take more than 10 GB of address space.
    resource.setrlimit(resource.RLIMIT_AS, (10 << 30, resource.getrlimit(resource.RLIMIT_AS)[1]))
    import numba
    print(f"{hexmap.__version__=}, numba threads {numba.get_num_threads()}, "
          f"cpus {os.cpu_count()}, load {os.getloadavg()}")
    rng = np.random.default_rng(0)
    cases = args.cases.split(",")
    if "projective" in cases:
        shape = (46, 46, 46)
        mesh, h = projective_grid(shape, seed=0)
        y = rng.uniform(size=(args.points, 3))
        ijk = np.minimum(np.floor(y * shape).astype(np.int64), np.array(shape) - 1)
        oracle = ijk[:, 0] + shape[0] * (ijk[:, 1] + shape[1] * ijk[:, 2])
        w = homography_denominators(h, grid_points(shape))[mesh.cells]
        run_case("projective", mesh, apply_homography(h, y), oracle, args,
                 exact=(w, y * shape - ijk))
    if "sphere" in cases:
        mesh, path = sphere_mesh()
        print(f"(sphere tets cached in {path})")
        pts = rng.uniform(-1.02, 1.02, size=(args.points, 3))
        run_case("sphere (tet split)", mesh, pts, None, args)
    if "graded" in cases:
        graded_case(args)
    if "big" in cases:
        big_case(args, rng)
    if args.big:
        build_1e6(args)
    print(f"\nload at end {os.getloadavg()}")


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark: meshes with warped cells — the trilinear fallback vs VTK and vs a relaxed tolerance.

Run by hand (not a test)::

    python bench/bench_fallback.py                         # 30^3 cells, 2e5 points
    python bench/bench_fallback.py --shape 20 --points 50000 --repeats 3

The mesh: a box grid whose interior points are moved at random by ``--warp`` of a cell
size (default 5 %), so almost every cell has warped faces.  The same points go to

- ``hexmap.Locator`` (default: cells outside Configurations 1 and 2 take the trilinear map,
  Newton in the kernel),
- pyvista/VTK ``find_containing_cell`` (trilinear cells, Newton from the centre),
- ``hexmap.Locator`` with a relaxed planarity tolerance (``--relaxed``, default 0.1), which
  accepts the warped faces as planar: what users did before the fallback.

Printed: medians of the locate time, the ratio to VTK, and, against VTK's cell ids (the
mesh's own trilinear cells), how many points change inside/outside or land in another
cell, counting only points farther than 1e-6 (reference units) from every face of their
cell so that tie-breaks on faces do not count (a point hexmap finds in no cell counts when it
lies farther than 1e-6 from the grid's boundary, inside or outside: the boundary is the unit
box, so a miss inside it is a flip); plus our residual ``|X(stu) - x|``.
"""

import argparse
import statistics
import time

import numpy as np

import hexmap
from hexmap.meshing.samples import box_grid
from hexmap.tolerances import Tolerances


def warped(shape, warp, seed=0):
    m = box_grid((shape,) * 3)
    pts = m.points.copy()
    rng = np.random.default_rng(seed)
    inner = (pts > 1e-9).all(axis=1) & (pts < 1 - 1e-9).all(axis=1)
    pts[inner] += rng.uniform(-1, 1, size=pts[inner].shape) * warp / shape
    return hexmap.Mesh(pts, m.cells)


def median_time(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shape", type=int, default=30)
    ap.add_argument("--points", type=int, default=200_000)
    ap.add_argument("--warp", type=float, default=0.05)
    ap.add_argument("--relaxed", type=float, default=0.1)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    import pyvista as pv

    mesh = warped(args.shape, args.warp)
    pts = np.random.default_rng(1).uniform(-0.02, 1.02, (args.points, 3))
    grid = pv.UnstructuredGrid({12: mesh.cells}, mesh.points)

    # numba's import and cache load before the timed build (a small Locator alone would
    # stay in numpy)
    hexmap.Locator(warped(2, args.warp), engine="numba").locate(pts[:10])
    t = time.perf_counter()
    loc = hexmap.Locator(mesh)
    build = time.perf_counter() - t
    loc.locate(pts[:1000])                                  # compile / warm
    t_ours, res = median_time(lambda: loc.locate(pts), args.repeats)
    grid.find_containing_cell(pts[:1000])
    t_vtk, vtk_ids = median_time(lambda: grid.find_containing_cell(pts), args.repeats)
    relaxed = hexmap.Locator(mesh, tol=Tolerances(planarity=args.relaxed), strict=True)
    t_rel, rel = median_time(lambda: relaxed.locate(pts), args.repeats)

    f = res.cell_ids >= 0
    margin = np.full(len(pts), np.inf)
    margin[f] = np.minimum(res.stu[f], 1 - res.stu[f]).min(axis=1)
    box_gap = np.abs(pts - 0.5).max(axis=1) - 0.5      # the grid's boundary is the unit box
    outside_clear = ~f & (box_gap > 1e-6)
    # a point hexmap finds in no cell but that lies inside the box by a margin is in some
    # cell (the boundary points are not moved): it counts, so a miss shows as a flip
    missed_clear = ~f & (box_gap < -1e-6)
    clear = (f & (margin > 1e-6)) | outside_clear | missed_clear
    resid = np.abs(loc.maps.forward(res.stu[f], res.cell_ids[f]) - pts[f]).max()

    def disagreements(ids):
        flip = clear & ((ids >= 0) != (vtk_ids >= 0))
        other = clear & (ids >= 0) & (vtk_ids >= 0) & (ids != vtk_ids)
        return int(flip.sum()), int(other.sum())

    n_tri = int((~loc.exact).sum())
    print(f"mesh: {mesh.n_cells} cells, {n_tri} outside Configurations 1 and 2 "
          f"(warp {args.warp:g} of a cell); {args.points} points, {int(clear.sum())} clear "
          "of faces; medians of", args.repeats)
    print(f"locator build (fallback): {build:.3f} s")
    print(f"{'':34s} {'time s':>8s} {'vs VTK':>7s} {'in/out flips':>13s} {'other cell':>11s}")
    print(f"{'VTK find_containing_cell':34s} {t_vtk:8.3f} {1.0:7.2f} {0:13d} {0:11d}")
    flips, other = disagreements(res.cell_ids)
    print(f"{'hexmap (trilinear fallback)':34s} {t_ours:8.3f} {t_vtk / t_ours:7.2f} "
          f"{flips:13d} {other:11d}")
    flips, other = disagreements(rel.cell_ids)
    print(f"{f'hexmap --planarity-tol {args.relaxed:g}':34s} {t_rel:8.3f} "
          f"{t_vtk / t_rel:7.2f} {flips:13d} {other:11d}")
    print(f"fallback residual |X(stu) - x|: {resid:.2e}; exact points {int(res.exact.sum())}, "
          f"approximate {int((f & ~res.exact).sum())}")


if __name__ == "__main__":
    main()

"""Benchmark: building a Locator against VTK's cell locators, memory, and one-shot use.

    python bench/bench_build.py [--cells 100000] [--points N] [--repeats 3]
                                [--meshes box projective] [--bin-scale S] [--no-cell-locator]

Per mesh (a box grid and a projective grid of about ``--cells`` cells), in the same run:

- build seconds (median of ``--repeats``) of ``hexmap.Locator`` and of VTK's
  ``vtkStaticCellLocator`` (and ``vtkCellLocator`` unless ``--no-cell-locator``) on the same
  cells (the ``vtkUnstructuredGrid`` is made beforehand, not timed), and their ratio;
- memory.  hexmap: what the Locator holds **beyond the mesh's own points and cells** (which
  it references, never copies), per array (``Locator.memory()``), in bytes per cell; the
  resident-size increase it leaves (``VmRSS`` after - before) and its peak during the build
  (``VmHWM`` after resetting it through ``/proc/self/clear_refs``), both per cell.  VTK
  locators have no size query: their resident-size increase and peak, measured the same way;
- one-shot: build + locate ``--points`` uniform points in the mesh's bounding box (default
  as many as cells) against pyvista ``find_containing_cell`` on a fresh grid (it builds a
  ``vtkStaticCellLocator`` and loops over the points), medians of ``--repeats``.

Numbers are for this machine and its load at the time: compare the ratios of one run.
"""

import argparse
import gc
import time

import numpy as np
from _procmem import reset_peak, status


def measured(fn):
    """``(seconds, result, retained bytes, peak bytes)`` of ``fn()`` (resident sizes)."""
    gc.collect()
    reset_peak()
    before = status("VmRSS")
    t0 = time.perf_counter()
    out = fn()
    seconds = time.perf_counter() - t0
    return seconds, out, status("VmRSS") - before, status("VmHWM") - before


def meshes(kinds, cells):
    from hexmap.meshing.samples import box_grid, projective_grid
    m = max(2, round(cells ** (1 / 3)))
    out = {}
    for kind in kinds:
        if kind == "box":
            out[f"box grid {m}^3"] = box_grid((m, m, m))
        else:
            out[f"projective grid {m}^3"] = projective_grid((m, m, m), seed=1)[0]
    return out


def vtk_build(grid, cls):
    def build():
        loc = cls()
        loc.SetDataSet(grid)
        loc.BuildLocator()
        return loc
    return build


def median_runs(fn, repeats):
    runs = []
    for _ in range(repeats):
        t, out, kept, peak = measured(fn)
        runs.append((t, kept, peak))
        del out
    t = float(np.median([r[0] for r in runs]))
    return t, [round(r[0], 3) for r in runs], runs[-1][1], max(r[2] for r in runs)


def one_mesh(name, mesh, args):
    import vtk

    import hexmap
    from hexmap.io import to_pyvista
    from hexmap.meshing.samples import box_grid
    n = mesh.n_cells
    kw = {} if args.bin_scale is None else {"bin_scale": args.bin_scale}
    # engine="numba": a 27-cell Locator alone stays in numpy and would leave numba's import
    # and cache load (~1.2 kB/cell of resident size at 1e5 cells) to the first measured build
    hexmap.Locator(box_grid((3, 3, 3)), engine="numba", **kw).locate(
        np.full((600, 3), 0.5))                                                  # compiled
    print(f"\n== {name}: {n} cells, {mesh.n_points} points "
          "(hexmap memory: beyond the mesh's own points and cells)")
    th, ths, kept, peak = median_runs(lambda: hexmap.Locator(mesh, **kw), args.repeats)
    loc = hexmap.Locator(mesh, **kw)
    mem = loc.memory()
    total = sum(mem.values())
    print(f"hexmap Locator build: median {th:.3f} s {ths} = {th / n * 1e6:.2f} s per 1e6 cells; "
          f"stats {loc.stats()}")
    print(f"  held: {total / n:.1f} B/cell = " + ", ".join(
        f"{k} {v / n:.1f}" for k, v in sorted(mem.items(), key=lambda kv: -kv[1])
        if v / n >= 0.05) + " (B/cell)")
    print(f"  resident increase {kept / n:.1f} B/cell, peak during build {peak / n:.1f} B/cell")
    del loc
    grid = to_pyvista(mesh)
    peers = [("vtkStaticCellLocator", vtk.vtkStaticCellLocator)]
    if not args.no_cell_locator:
        peers.append(("vtkCellLocator", vtk.vtkCellLocator))
    for pname, cls in peers:
        tv, tvs, vkept, vpeak = median_runs(vtk_build(grid, cls), args.repeats)
        print(f"{pname} build: median {tv:.3f} s {tvs} = {tv / n * 1e6:.2f} s per 1e6 cells; "
              f"resident increase {vkept / n:.1f} B/cell, peak {vpeak / n:.1f} B/cell")
        print(f"RATIO build hexmap / {pname} = {th / tv:.2f}x; memory: hexmap resident / "
              f"{pname} resident = {kept / max(vkept, 1):.2f}x (hexmap's arrays held / "
              f"{pname} resident = {total / max(vkept, 1):.2f}x)")
    # one-shot: build + locate k points, against pyvista on a fresh grid
    k = args.points or n
    rng = np.random.default_rng(0)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = rng.uniform(lo, hi, (k, 3))

    def ours():
        return hexmap.Locator(mesh, **kw).locate(pts).cell_ids

    def theirs():
        g = to_pyvista(mesh)
        t0 = time.perf_counter()
        ids = np.asarray(g.find_containing_cell(pts))
        return ids, time.perf_counter() - t0

    to, tos, _, opeak = median_runs(ours, args.repeats)
    runs = [theirs() for _ in range(args.repeats)]
    tp = float(np.median([r[1] for r in runs]))
    ids_h, ids_v = ours(), runs[-1][0]
    agree = float(np.mean(ids_h == ids_v))
    print(f"one-shot {k} points: hexmap build + locate median {to:.3f} s {tos} (peak "
          f"{opeak / n:.1f} B/cell); pyvista find_containing_cell (fresh grid) median "
          f"{tp:.3f} s {[round(r[1], 3) for r in runs]}; same cell for {agree:.4f} of points")
    print(f"RATIO one-shot pyvista / hexmap = {tp / to:.2f}x")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", type=int, default=100_000)
    ap.add_argument("--points", type=int, default=0, help="one-shot points (default: cells)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--meshes", nargs="+", default=["box", "projective"],
                    choices=["box", "projective"])
    ap.add_argument("--bin-scale", type=float, default=None)
    ap.add_argument("--no-cell-locator", action="store_true")
    args = ap.parse_args()
    for name, mesh in meshes(args.meshes, args.cells).items():
        one_mesh(name, mesh, args)


if __name__ == "__main__":
    main()

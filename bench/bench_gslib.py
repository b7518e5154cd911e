"""Benchmark: hexmap point location vs gslib ``findpts`` (and VTK), same meshes, same points,
same run.  Run by hand (not a test); gslib must be built first (``bench/peers/README.md``)::

    git clone https://github.com/Nek5000/gslib /path/to/gslib
    bash bench/peers/build_gslib.sh /path/to/gslib
    python bench/bench_gslib.py                              # 1e4, 1e5, 1e6 cells, 1e6 points
    python bench/bench_gslib.py --cells 10000 --points 200000 --skip-vtk   # quick

Meshes (``hexmap.meshing.samples``): ``box`` = ``box_grid`` of the unit cube, ``projective``
= ``projective_grid`` (seed 1), m^3 cells with m = round(cells^(1/3)).  Points: uniform in
the mesh's bounding box (all inside for ``box``, about half outside for ``projective``).

Peers, each timed as a median of ``--repeats`` runs, the repeats of the peers interleaved:

- gslib ``findpts`` (``bench/peers/gslib_findpts.py``, ctypes; serial, no MPI) with MFEM's
  ``FindPointsGSLIB::Setup`` for a Q1 mesh: nr = 2, mr = 4, bbox_tol 0.1, newt_tol 1e-12,
  npt_max 256, hash sizes = 8 n_cells.  "setup" includes building the lexicographic node
  array gslib points into (as MFEM's ``gsl_mesh``).  gslib sees each cell as the trilinear
  map of its corners; the cells here have planar faces, so that map's image is the same
  convex hexahedron and the containing cell is the same answer (``r`` differs except in
  affine cells: on a box grid ``r = 2 stu - 1``).
- hexmap ``Locator(mesh)`` (birational weights + maps + index) and ``Locator.locate``
  (numba's default thread count, and 1 thread as gslib runs).
- VTK (``--skip-vtk`` to leave out): ``vtkStaticCellLocator.BuildLocator`` and a
  ``vtkProbeFilter`` with a static cell locator probing a cell-id array (the C++ loop of
  ``FindCell``; its time includes its own locator build).

gslib's "found" is MFEM's rule (``FindPointsGSLIB::FindPoints``): code 0, or code 1 (border)
with ``dist2 <= 1e-8`` (``--bdr-tol``); the rest are not found.

Agreement: points found by both tools in different cells, counted among points whose
distance to every face of hexmap's cell (unit-normal face planes) is more than 1e-9 of the
cell size; each such disagreement is checked against the definition: the signed face
distances of the point in both cells, hexmap's round trip ``|phi_c(stu) - x|`` and gslib's
``|trilinear_c(r) - x|``.  Points one tool finds and the other does not are counted too.

Memory (``--memory``, on by default): each setup in a fresh interpreter, kernels and library
loaded first on a small mesh; ``/proc/self/clear_refs`` resets the peak, then ``VmHWM -
VmRSS`` before the setup is its peak and ``VmRSS`` after minus before what it keeps, per
cell.

Figures (``python bench/bench_gslib.py``, 2 cores shared with other jobs at load ~5, so
every process had about half a core: absolute times are several times a quiet machine's,
ratios are within one run; gslib 95acf5b, gcc 12.2 -O2; medians of 3, seconds)::

    mesh        cells    gslib   hexmap  VTK    | gslib    hexmap locate   VTK    | gslib/hexmap
                         setup   build   build  | findpts  2 thr / 1 thr   probe  | 2 thr / 1 thr
    box         10648    0.70    0.65    0.016  |  6.26    0.71 / 0.65     4.20   | 8.8x / 9.7x
    projective  10648    0.25    0.25    0.007  |  3.66    0.66 / 0.58     2.73   | 5.6x / 6.3x
    box         97336    3.88    2.90    0.073  |  6.14    0.72 / 0.65     5.95   | 8.5x / 9.5x
    projective  97336    3.20    2.05    0.092  |  4.71    0.55 / 0.51     2.54   | 8.6x / 9.3x
    box       1000000   35.4    31.8     1.12   |  6.80    1.11 / 0.95     7.61   | 6.1x / 7.1x
    projective 1000000  54.9    33.9     1.37   | 11.97    1.48 / 1.33     9.71   | 8.1x / 9.0x

Memory, peak / kept B/cell (fresh process): gslib 569-717 / 486-717 (its 192 B/cell node
array included; 300-525 without), hexmap 1443-2569 / 835-2498 (1e4 cells: ~13 MB fixed),
VTK 32-80.  Agreement, every case: 0 points in different cells, 0 points hexmap finds that
gslib does not; gslib (MFEM's rule) also accepts 66-296 points outside the mesh by up to
1e-3-5e-3 cell sizes (``dist2 <= 1e-8`` is absolute), none inside the cell it names; on box
grids ``max |r - (2 stu - 1)| <= 6.7e-14``.  VTK's probe puts 3425-5184 points clear of any
face in a neighbour cell, outside it by up to 1.0e-3-1.4e-3 of its size (the probe's
computed tolerance; ``find_containing_cell``, tolerance 0, agrees with hexmap there).
About 70% of gslib's setup is ``lob_bnd`` (polynomial bounds for the element boxes).

Earlier figures (issue 13): hexmap locate 3-29x gslib ``findpts``, 0 misplaced points;
gslib ~300-370 B/cell peak.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np
from _procmem import reset_peak, status

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "peers"))

CLEAR = 1e-9            # clearance from every face, relative to the cell size


def make_mesh(kind, cells):
    from hexmap.meshing.samples import box_grid, projective_grid
    m = max(1, round(cells ** (1 / 3)))
    if kind == "box":
        return box_grid((m, m, m))
    if kind == "projective":
        return projective_grid((m, m, m), seed=1)[0]
    raise SystemExit(f"unknown mesh kind {kind!r}")


# -- memory, in a fresh interpreter ------------------------------------------------------
def _memory_child(tool, kind, cells):
    mesh = make_mesh(kind, cells)
    small = make_mesh(kind, 27)
    if tool == "gslib":
        from gslib_findpts import FindPts
        FindPts(small.corners).close()

        def build():
            return FindPts(mesh.corners)
    elif tool == "hexmap":
        from hexmap.query.locator import Locator
        # engine="numba": a 27-cell Locator alone stays in numpy and would leave numba's
        # import and cache load to the measured build
        Locator(small, engine="numba").locate(np.full((4, 3), 0.5))

        def build():
            return Locator(mesh)
    elif tool == "vtk":
        import vtk

        from hexmap.io import to_pyvista
        grid = to_pyvista(mesh)

        def build():
            loc = vtk.vtkStaticCellLocator()
            loc.SetDataSet(grid)
            loc.BuildLocator()
            return loc
    corners = mesh.corners          # materialize what every tool reads before the baseline
    del corners
    reset_peak()
    before = status("VmRSS")
    t0 = time.perf_counter()
    obj = build()
    seconds = time.perf_counter() - t0
    peak, after = status("VmHWM") - before, status("VmRSS") - before
    n = mesh.n_cells
    extra = {}
    if tool == "hexmap":                # what its arrays hold, mesh.corners included
        extra["arrays_B_per_cell"] = obj.stats()["total_bytes_per_cell"]
    elif tool == "gslib":               # the node array gslib points into (a copy)
        extra["arrays_B_per_cell"] = obj.nodes.nbytes / n
    print(json.dumps({"tool": tool, "cells": n, "seconds": seconds,
                      "peak_B_per_cell": peak / n, "kept_B_per_cell": after / n, **extra}))
    del obj


def memory(tool, kind, cells):
    cmd = [sys.executable, os.path.abspath(__file__), "--_memory", tool, kind, str(cells)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


# -- geometry checks ---------------------------------------------------------------------
def face_distances(loc, points, cells):
    """Signed distances (inward positive) of ``points`` to the 6 face planes of ``cells``,
    over the cell size, ``(k, 6)``."""
    pl = loc.maps.planes[cells]
    x = points - loc.maps.origin[cells]
    s = pl[..., 0] + np.einsum("kfi,ki->kf", pl[..., 1:], x)
    return s / loc.maps.size[cells, None]


def trilinear(corners, r):
    """The Q1 map of VTK-ordered ``corners (k, 8, 3)`` at ``r (k, 3)`` in [-1, 1]^3."""
    s, t, u = (0.5 * (r[:, i] + 1.0) for i in range(3))
    w = np.stack([(1 - s) * (1 - t) * (1 - u), s * (1 - t) * (1 - u), s * t * (1 - u),
                  (1 - s) * t * (1 - u), (1 - s) * (1 - t) * u, s * (1 - t) * u, s * t * u,
                  (1 - s) * t * u], axis=1)
    return np.einsum("kc,kci->ki", w, corners)


def vtk_probe(grid, points):
    import pyvista as pv
    import vtk
    g = grid.copy(deep=False)
    g.cell_data["cid"] = np.arange(grid.n_cells, dtype=np.float64)
    probe = vtk.vtkProbeFilter()
    probe.SetInputData(pv.PolyData(points))
    probe.SetSourceData(g)
    if hasattr(probe, "SetCellLocator"):                        # VTK >= 9.7
        probe.SetCellLocator(vtk.vtkStaticCellLocator())
    else:
        probe.SetCellLocatorPrototype(vtk.vtkStaticCellLocator())
    probe.Update()
    out = pv.wrap(probe.GetOutput())
    mask = np.asarray(out.point_data["vtkValidPointMask"]).astype(bool)
    cid = np.asarray(out.point_data["cid"]).astype(np.int64)
    return np.where(mask, cid, -1)


def vtk_build(grid):
    import vtk
    loc = vtk.vtkStaticCellLocator()
    loc.SetDataSet(grid)
    loc.BuildLocator()
    return loc


# -- one case ----------------------------------------------------------------------------
def med(ts):
    return statistics.median(ts)


def fmt(ts):
    return f"median {med(ts):.3f} s  runs {[round(t, 3) for t in ts]}"


def run_case(kind, cells, args):
    import numba
    from gslib_findpts import FindPts, mfem_found

    from hexmap.query.locator import Locator

    mesh = make_mesh(kind, cells)
    n = mesh.n_cells
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    points = np.random.default_rng(7).uniform(lo, hi, (args.points, 3))
    print(f"\n== {kind} grid: {n} cells, {len(points)} points uniform in its bounding box ==")
    corners = mesh.corners
    threads = numba.get_num_threads()

    # setups, interleaved
    t_gs, t_hx, t_vb = [], [], []
    fp = loc = grid = None
    if not args.skip_vtk:
        from hexmap.io import to_pyvista
        grid = to_pyvista(mesh)
    small = make_mesh(kind, 27)
    Locator(small, engine="numba").locate(points[:100])        # kernels loaded (cached)
    if grid is not None:
        vtk_build(to_pyvista(small))                           # VTK's first-call costs
        vtk_probe(to_pyvista(small), points[:100])
    for _ in range(args.repeats):
        if fp is not None:
            fp.close()
        fp = loc = None
        t = time.perf_counter()
        fp = FindPts(corners, bbox_tol=args.bbox_tol)
        t_gs.append(time.perf_counter() - t)
        t = time.perf_counter()
        loc = Locator(mesh)
        t_hx.append(time.perf_counter() - t)
        if grid is not None:
            t = time.perf_counter()
            vtk_build(grid)
            t_vb.append(time.perf_counter() - t)
    print(f"gslib findpts_setup (incl. node array):  {fmt(t_gs)}")
    print(f"hexmap Locator(mesh):                    {fmt(t_hx)}")
    if t_vb:
        print(f"vtkStaticCellLocator.BuildLocator:       {fmt(t_vb)}")
    print(f"RATIO setup hexmap/gslib = {med(t_hx) / med(t_gs):.2f}")

    # queries, interleaved
    loc.locate(points[:1000])
    q_gs, q_hx, q_h1, q_vp = [], [], [], []
    for _ in range(args.repeats):
        t = time.perf_counter()
        code, el, r, dist2 = fp.find(points)
        q_gs.append(time.perf_counter() - t)
        t = time.perf_counter()
        res = loc.locate(points)
        q_hx.append(time.perf_counter() - t)
        numba.set_num_threads(1)
        try:
            t = time.perf_counter()
            loc.locate(points)
            q_h1.append(time.perf_counter() - t)
        finally:
            numba.set_num_threads(threads)
        if grid is not None:
            t = time.perf_counter()
            vid = vtk_probe(grid, points)
            q_vp.append(time.perf_counter() - t)
    cid, stu = res.cell_ids, res.stu
    found_g = mfem_found(code, dist2, args.bdr_tol)
    print(f"gslib findpts:                           {fmt(q_gs)}  "
          f"({med(q_gs) / len(points) * 1e9:.0f} ns/pt; code 0/1/2 = "
          f"{[int((code == c).sum()) for c in range(3)]}, found by MFEM's rule "
          f"{int(found_g.sum())})")
    print(f"hexmap locate ({threads} threads):               {fmt(q_hx)}  "
          f"({med(q_hx) / len(points) * 1e9:.0f} ns/pt; found {int((cid >= 0).sum())})")
    print(f"hexmap locate (1 thread):                {fmt(q_h1)}  "
          f"({med(q_h1) / len(points) * 1e9:.0f} ns/pt)")
    if q_vp:
        print(f"VTK vtkProbeFilter + static locator:     {fmt(q_vp)}  "
              f"(found {int((vid >= 0).sum())})")
    print(f"RATIO locate time hexmap/gslib = {med(q_hx) / med(q_gs):.3f} "
          f"(hexmap {med(q_gs) / med(q_hx):.1f}x faster); 1 thread: "
          f"{med(q_h1) / med(q_gs):.3f} ({med(q_gs) / med(q_h1):.1f}x)")
    print(f"RATIO one-shot (setup + locate) hexmap/gslib = "
          f"{(med(t_hx) + med(q_hx)) / (med(t_gs) + med(q_gs)):.2f}")
    if q_vp:
        print(f"RATIO locate time hexmap/VTK probe = {med(q_hx) / med(q_vp):.3f}")

    # agreement
    hx_in = cid >= 0
    fmin = np.full(len(points), np.nan)
    fmin[hx_in] = face_distances(loc, points[hx_in], cid[hx_in]).min(axis=1)
    clear = hx_in & (np.nan_to_num(fmin, nan=-1.0) > CLEAR)
    both = hx_in & found_g
    differ = both & (el.astype(np.int64) != cid)
    print(f"agreement: hexmap found {int(hx_in.sum())}, gslib found (MFEM's rule) "
          f"{int(found_g.sum())}, both {int(both.sum())}; clear of faces by > {CLEAR:g} size: "
          f"{int(clear.sum())}")
    print(f"  different cell, clear points: {int((differ & clear).sum())}; all points: "
          f"{int(differ.sum())}")
    print(f"  hexmap found, gslib not: {int((hx_in & ~found_g).sum())} (clear: "
          f"{int((clear & ~found_g).sum())}); gslib found, hexmap not: "
          f"{int((~hx_in & found_g).sum())}")
    # each disagreement checked against the definition, in both tools' cells
    g_el = el.astype(np.int64)
    for label, sel in (("different cell", differ), ("gslib found, hexmap not", ~hx_in & found_g),
                       ("hexmap found, gslib not", hx_in & ~found_g)):
        idx = np.flatnonzero(sel)
        if not len(idx):
            continue
        p = points[idx]
        line = f"  {label} ({len(idx)}):"
        if label != "hexmap found, gslib not":
            ge = g_el[idx]
            dg = face_distances(loc, p, ge).min(axis=1)
            rt_g = np.linalg.norm(trilinear(corners[ge], r[idx]) - p, axis=1) / loc.maps.size[ge]
            line += (f" in gslib's cell {int((dg >= -CLEAR).sum())}, outside it by up to "
                     f"{-dg.min():.2e} size (sqrt dist2 up to {np.sqrt(dist2[idx].max()):.1e}, "
                     f"trilinear round trip up to {rt_g.max():.1e} size);")
        if label != "gslib found, hexmap not":
            ce = cid[idx]
            dh = fmin[idx]
            back = loc.maps.forward(stu[idx], cell_ids=ce)
            rt_h = np.linalg.norm(back - p, axis=1) / loc.maps.size[ce]
            line += (f" in hexmap's cell {int((dh >= -CLEAR).sum())} (clear of its faces "
                     f"{int((dh > CLEAR).sum())}, depth up to {dh.max():.2e} size, round trip "
                     f"up to {rt_h.max():.1e} size)")
        print(line)
    same = both & ~differ
    if kind == "box":
        dr = np.abs(r[same] - (2 * stu[same] - 1)).max() if same.any() else float("nan")
        print(f"  reference coords, box grid: max |r_gslib - (2 stu - 1)| = {dr:.2e} "
              f"over {int(same.sum())} points")
    else:
        rt = (np.linalg.norm(trilinear(corners[el[same]], r[same]) - points[same], axis=1)
              / loc.maps.size[el[same]]).max() if same.any() else float("nan")
        print(f"  gslib trilinear round trip max |x(r) - p| / size = {rt:.2e} (its r is the "
              "trilinear preimage, not hexmap's birational stu)")
    if q_vp:
        vd = (vid != cid) & clear & (vid >= 0)
        out_v = (-face_distances(loc, points[vd], vid[vd]).min(axis=1)).max(initial=0.0)
        print(f"  VTK vs hexmap: different cell (clear points) {int(vd.sum())} (outside VTK's "
              f"cell by up to {out_v:.2e} size: the probe's tolerance), hexmap found VTK not "
              f"{int((hx_in & (vid < 0)).sum())}, VTK found hexmap not "
              f"{int((~hx_in & (vid >= 0)).sum())}")
    fp.close()
    del loc
    if args.memory:
        mem = {t: memory(t, kind, cells) for t in (["gslib", "hexmap"]
                                                    + ([] if args.skip_vtk else ["vtk"]))}
        for t, m in mem.items():
            if "error" in m:
                print(f"memory {t}: failed {m['error']}")
            else:
                note = {"gslib": " of which its node array (a reordered copy of the "
                                  "corners) {:.0f} B/cell",
                        "hexmap": " (its arrays, the mesh's corners included: {:.0f} B/cell; "
                                  "the corners existed before)"}.get(t, "")
                note = note.format(m.get("arrays_B_per_cell", 0.0))
                print(f"memory {t:6s} setup: peak {m['peak_B_per_cell']:.0f} B/cell, kept "
                      f"{m['kept_B_per_cell']:.0f} B/cell{note} ({m['seconds']:.2f} s, fresh "
                      "process)")
        if "error" not in mem["gslib"] and "error" not in mem["hexmap"]:
            print(f"RATIO memory hexmap/gslib: peak "
                  f"{mem['hexmap']['peak_B_per_cell'] / mem['gslib']['peak_B_per_cell']:.2f}, "
                  f"kept {mem['hexmap']['kept_B_per_cell'] / mem['gslib']['kept_B_per_cell']:.2f}")


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--_memory":
        _memory_child(sys.argv[2], sys.argv[3], int(sys.argv[4]))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[10000, 100000, 1000000])
    ap.add_argument("--kinds", nargs="+", default=["box", "projective"],
                    choices=["box", "projective"])
    ap.add_argument("--points", type=int, default=1000000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bbox-tol", type=float, default=0.1,
                    help="gslib bbox_tol (MFEM's default 0.1)")
    ap.add_argument("--bdr-tol", type=float, default=1e-8,
                    help="MFEM's rule: a code-1 point with dist2 above this is not found "
                         "(MFEM's default 1e-8, SetDistanceToleranceForPointsFoundOnBoundary)")
    ap.add_argument("--skip-vtk", action="store_true")
    ap.add_argument("--no-memory", dest="memory", action="store_false")
    args = ap.parse_args()
    from gslib_findpts import library_path, load
    try:
        load()
    except OSError as exc:
        raise SystemExit(str(exc))
    src = os.path.join(os.path.dirname(os.path.dirname(library_path())), "SOURCE")
    built = ""
    if os.path.exists(src):
        with open(src) as fh:
            built = f" ({' | '.join(fh.read().splitlines()[:3])})"
    import hexmap
    print(f"gslib: {library_path()}{built}")
    print(f"hexmap {hexmap.__version__}; cpus {os.cpu_count()}; load {os.getloadavg()}")
    for cells in args.cells:
        for kind in args.kinds:
            run_case(kind, cells, args)


if __name__ == "__main__":
    main()

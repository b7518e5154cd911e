"""Benchmark ``hexmap.planarize`` against libigl's ``planarize_quad_mesh`` on warped Gmsh meshes.

Five hex meshes are generated with the Gmsh API (``pip install hexmap[bench]``):

1. ``twisted_block``: a transfinite block whose top face is turned by 30 degrees;
2. ``twisted_extrusion``: a recombined square extruded with a 60 degree twist;
3. ``perturbed_grid``: a transfinite box with every point moved at random (seeded);
4. ``sphere``: an OCC sphere meshed with ``Mesh.SubdivisionAlgorithm = 2`` (all hexahedra);
5. ``curved_profile``: a spline-bounded quad profile extruded, bent and tapered.

For each, the same unique quadrilateral faces go to libigl (100 iterations, threshold 0 so
all of them run) and the whole mesh to :func:`hexmap.planarize` in the same run.  Printed
per mesh and method: largest relative face warp after, cells inverted / not convex after
(:func:`hexmap.classify_cells`; libigl's output is classified the same way), largest
boundary drift from the input boundary surface (each boundary point against the triangles
of its own input faces, both diagonal splits, :func:`_planarsolve.boundary_drift`) and
largest displacement (both relative to the bounding-box diagonal), wall time; then the
ratios hexmap / libigl.

    python bench/bench_planarize.py [--size N] [--json OUT.json] [--matched] [--no-libigl]

Also printed: ``f-drift``, the largest distance of a feature-edge point from its input
feature line and of a feature corner from its input position (sliding along the surface
can round a feature and still count as no drift), and VTK's smallest scaled Jacobian.
``--matched`` adds hexmap stopped at libigl's own warp (its ``target``), to compare the
drift of the two at the same planarity.
"""

import argparse
import json
import math
import sys
import time

import numpy as np

import hexmap
from hexmap.cell.geometry import DEGENERATE, INVERTED, NONCONVEX, quad_warps, signed_volumes
from hexmap.mesh.quality import cell_quality
from hexmap.meshing import _planarsolve as ps


def _gmsh():
    try:
        import gmsh
    except ImportError:
        sys.exit("this benchmark needs gmsh: pip install gmsh (or hexmap[bench])")
    return gmsh


def _hexes_from_gmsh(gmsh):
    tags, coords, _ = gmsh.model.mesh.getNodes()
    index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    index[tags.astype(np.int64)] = np.arange(len(tags))
    points = coords.reshape(-1, 3)
    types, _, nodes = gmsh.model.mesh.getElements(3)
    cells = [index[np.asarray(n, dtype=np.int64)].reshape(-1, 8)
             for t, n in zip(types, nodes) if t == 5]
    cells = np.concatenate(cells)
    used = np.unique(cells)
    remap = np.full(len(points), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    points, cells = points[used], remap[cells]
    vol = signed_volumes(points[cells])
    cells[vol < 0] = cells[vol < 0][:, [4, 5, 6, 7, 0, 1, 2, 3]]   # mirror-ordered input
    return hexmap.Mesh(points, cells)


def _block(gmsh, n, top_angle=0.0, height=1.0):
    geo = gmsh.model.geo
    c = [(0, 0), (1, 0), (1, 1), (0, 1)]
    a = math.radians(top_angle)
    rot = lambda x, y: (0.5 + math.cos(a) * (x - .5) - math.sin(a) * (y - .5),  # noqa: E731
                        0.5 + math.sin(a) * (x - .5) + math.cos(a) * (y - .5))
    bottom = [geo.addPoint(x, y, 0) for x, y in c]
    top = [geo.addPoint(*rot(x, y), height) for x, y in c]
    lb = [geo.addLine(bottom[i], bottom[(i + 1) % 4]) for i in range(4)]
    lt = [geo.addLine(top[i], top[(i + 1) % 4]) for i in range(4)]
    lv = [geo.addLine(bottom[i], top[i]) for i in range(4)]
    loops = [geo.addCurveLoop(lb), geo.addCurveLoop(lt)]
    loops += [geo.addCurveLoop([lb[i], lv[(i + 1) % 4], -lt[i], -lv[i]]) for i in range(4)]
    surfs = [geo.addSurfaceFilling([lp]) for lp in loops]
    vol = geo.addVolume([geo.addSurfaceLoop(surfs)])
    geo.synchronize()
    for line in lb + lt + lv:
        gmsh.model.mesh.setTransfiniteCurve(line, n + 1)
    for s in surfs:
        gmsh.model.mesh.setTransfiniteSurface(s)
        gmsh.model.mesh.setRecombine(2, s)
    gmsh.model.mesh.setTransfiniteVolume(vol)
    gmsh.model.mesh.generate(3)


def make_meshes(size=8, seed=0):
    gmsh = _gmsh()
    out = {}
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        gmsh.model.add("twisted_block")
        _block(gmsh, size, top_angle=30.0)
        out["twisted_block"] = _hexes_from_gmsh(gmsh)

        gmsh.clear()
        gmsh.model.add("twisted_extrusion")
        geo = gmsh.model.geo
        pts = [geo.addPoint(x, y, 0) for x, y in [(0, 0), (1, 0), (1, 1), (0, 1)]]
        lines = [geo.addLine(pts[i], pts[(i + 1) % 4]) for i in range(4)]
        s = geo.addPlaneSurface([geo.addCurveLoop(lines)])
        for line in lines:
            geo.mesh.setTransfiniteCurve(line, size + 1)
        geo.mesh.setTransfiniteSurface(s)
        geo.mesh.setRecombine(2, s)
        geo.twist([(2, s)], 0, 0, 0, 0, 0, 1.5, 0.5, 0.5, 0, math.radians(60),
                  numElements=[size], recombine=True)
        geo.synchronize()
        gmsh.model.mesh.generate(3)
        out["twisted_extrusion"] = _hexes_from_gmsh(gmsh)

        gmsh.clear()
        gmsh.model.add("perturbed_grid")
        _block(gmsh, size)
        m = _hexes_from_gmsh(gmsh)
        rng = np.random.default_rng(seed)
        h = 1.0 / size
        out["perturbed_grid"] = hexmap.Mesh(m.points + 0.04 * h * rng.standard_normal(
            m.points.shape), m.cells)

        gmsh.clear()
        gmsh.model.add("sphere")
        gmsh.model.occ.addSphere(0, 0, 0, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.SubdivisionAlgorithm", 2)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 6.4 / size)
        gmsh.model.mesh.generate(3)
        out["sphere"] = _hexes_from_gmsh(gmsh)

        gmsh.clear()
        gmsh.model.add("curved_profile")
        geo = gmsh.model.geo
        p = [geo.addPoint(x, y, 0) for x, y in [(0, 0), (1, 0), (1, 0.6), (0, 0.4)]]
        mid = [geo.addPoint(0.5, 0.75, 0), geo.addPoint(0.5, -0.15, 0)]
        c0 = geo.addSpline([p[0], mid[1], p[1]])
        c1 = geo.addLine(p[1], p[2])
        c2 = geo.addSpline([p[2], mid[0], p[3]])
        c3 = geo.addLine(p[3], p[0])
        s = geo.addPlaneSurface([geo.addCurveLoop([c0, c1, c2, c3])])
        for c in (c0, c1, c2, c3):
            geo.mesh.setTransfiniteCurve(c, size // 2 + 1)
        geo.mesh.setTransfiniteSurface(s)
        geo.mesh.setRecombine(2, s)
        geo.extrude([(2, s)], 0, 0, 1.0, numElements=[size // 2], recombine=True)
        geo.synchronize()
        gmsh.model.mesh.generate(3)
        m = _hexes_from_gmsh(gmsh)
        x, y, z = m.points.T
        radius, taper = 1.5, 1.0 - 0.4 * z
        bent = np.stack([(radius + x) * np.cos(z / radius) - radius, y * taper,
                         (radius + x) * np.sin(z / radius)], axis=1)
        out["curved_profile"] = hexmap.Mesh(bent, m.cells)
    finally:
        gmsh.finalize()
    return out


def _feature_surface(mesh, faces):
    """The input's boundary with feature lines (30 degrees) and corners, to measure how far
    feature-edge points left their feature lines and corners their input position."""
    fixed = np.zeros(mesh.n_points, dtype=bool)
    kind, _, _, _, fe = ps.vertex_frames(mesh.points, faces.faces, faces.boundary, 30.0, fixed,
                                        return_edges=True)
    return ps.BoundarySurface(mesh.points, faces.faces[faces.boundary], kind, fixed, fe,
                              features=True)


def metrics(mesh, points, faces, diag, seconds, features):
    """``drift``: largest distance of a boundary point from the input boundary surface (the
    triangles of the point's own input faces, both diagonal splits), ``feature_drift``: the
    same with feature-edge points measured from their input feature lines and corners from
    their input position; both over the bounding-box diagonal, the same for both methods."""
    warp = quad_warps(points[faces.faces])[1]
    cls = hexmap.classify_cells(points[mesh.cells])
    drift = ps.boundary_drift(mesh.points, points, faces.faces[faces.boundary])
    e, _ = features.residuals(points)
    sj = cell_quality(hexmap.Mesh(points, mesh.cells), ("scaled_jacobian",))["scaled_jacobian"]
    return {"max_warp": float(np.nanmax(warp)), "faces_above_1e-10": int((~(warp <= 1e-10)).sum()),
            "inverted": int(((cls.status == INVERTED) | (cls.status == DEGENERATE)).sum()),
            "nonconvex": int(((cls.status == NONCONVEX) | (cls.min_margin <= 0)).sum()),
            "drift": float(np.nanmax(drift) / diag),
            "mean_drift": float(np.nanmean(drift) / diag),
            "feature_drift": float(np.linalg.norm(e[features.points], axis=1).max(initial=0)
                                   / diag),
            "displacement": float(np.linalg.norm(points - mesh.points, axis=1).max() / diag),
            "min_scaled_jacobian": float(np.nanmin(sj)), "seconds": seconds}


def bench(name, mesh, iters=100, libigl=True, matched=False, **kw):
    faces = hexmap.unique_faces(mesh.cells)
    diag = float(np.linalg.norm(np.ptp(mesh.points, axis=0)))
    features = _feature_surface(mesh, faces)
    sj0 = cell_quality(mesh, ("scaled_jacobian",))["scaled_jacobian"]
    before = float(np.nanmax(quad_warps(mesh.points[faces.faces])[1]))
    row = {"mesh": name, "n_cells": mesh.n_cells, "n_faces": faces.n_faces,
           "max_warp_before": before, "min_scaled_jacobian_before": float(np.nanmin(sj0))}
    if libigl:
        import igl
        t = time.perf_counter()
        v = igl.planarize_quad_mesh(mesh.points, faces.faces.astype(np.int64), iters, 0.0)
        row["libigl"] = metrics(mesh, np.asarray(v), faces, diag, time.perf_counter() - t,
                                features)
    runs = [("hexmap", kw)]
    if matched and libigl:
        # Stopped at libigl's warp: the drift that partial planarity costs, compared alike.
        runs.append(("hexmap@libigl", {**kw, "target": max(row["libigl"]["max_warp"], 1e-12)}))
    for label, args in runs:
        t = time.perf_counter()
        res = hexmap.planarize(mesh, **args)
        row[label] = metrics(mesh, res.mesh.points, faces, diag, time.perf_counter() - t,
                             features)
        row[label].update(ok=bool(res.ok), iterations=len(res.history),
                          held_points=int(res.held_points.size), stop=res.stop_reason,
                          timings=res.timings,
                          quality_failed_cells=len(res.quality_failed_cells))
    return row


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=8, help="cells per block edge (default 8)")
    parser.add_argument("--json", metavar="OUT.json")
    parser.add_argument("--only", nargs="*", help="mesh names to run")
    parser.add_argument("--no-libigl", action="store_true",
                        help="hexmap only (large meshes: libigl takes minutes)")
    parser.add_argument("--matched", action="store_true",
                        help="also run hexmap stopped at libigl's warp (target = libigl's)")
    parser.add_argument("--drift", type=int, default=None,
                        help="hexmap's drift iterations (default: the library's)")
    parser.add_argument("--drift-metric", default=None, choices=("surface", "features"))
    parser.add_argument("--min-quality", default=None,
                        help="hexmap's min_quality: auto (default), off or a number")
    args = parser.parse_args(argv)
    kw = {}
    if args.drift is not None:
        kw["drift"] = args.drift
    if args.drift_metric:
        kw["drift_metric"] = args.drift_metric
    if args.min_quality:
        kw["min_quality"] = {"auto": "auto", "off": None}.get(args.min_quality) \
            if args.min_quality in ("auto", "off") else float(args.min_quality)
    hexmap.planarize(hexmap.Mesh(np.eye(8, 3), np.arange(8)[None]), max_iter=1)   # JIT warm-up
    meshes = make_meshes(args.size)
    rows = []
    head = (f"{'mesh':<18} {'cells':>6} {'warp in':>8} {'sj in':>6} | {'method':<13} "
            f"{'warp out':>9} {'>1e-10':>6} {'inv':>4} {'ncvx':>4} {'drift':>8} {'f-drift':>8} "
            f"{'moved':>8} {'sj out':>6} {'time s':>7}")
    print(head)
    print("-" * len(head))
    for name, mesh in meshes.items():
        if args.only and name not in args.only:
            continue
        row = bench(name, mesh, libigl=not args.no_libigl, matched=args.matched, **kw)
        rows.append(row)
        methods = [m for m in ("libigl", "hexmap", "hexmap@libigl") if m in row]
        for i, method in enumerate(methods):
            r = row[method]
            first = (f"{name:<18} {row['n_cells']:>6} {row['max_warp_before']:>8.1e} "
                     f"{row['min_scaled_jacobian_before']:>6.3f}") if i == 0 else " " * 41
            print(f"{first} | {method:<13} {r['max_warp']:>9.1e} {r['faces_above_1e-10']:>6} "
                  f"{r['inverted']:>4} {r['nonconvex']:>4} {r['drift']:>8.1e} "
                  f"{r['feature_drift']:>8.1e} {r['displacement']:>8.1e} "
                  f"{r['min_scaled_jacobian']:>6.3f} {r['seconds']:>7.2f}")
        h = row["hexmap"]
        line = f"{'':<41} | hexmap stop: {h['stop']}; phases " + ", ".join(
            f"{k} {v:.2f}s" for k, v in h["timings"].items() if k != "total")
        if "libigl" in row:
            g = row["libigl"]
            line += (f"; hexmap/libigl: time {h['seconds'] / g['seconds']:.2f}, drift "
                     f"{h['drift'] / max(g['drift'], 1e-300):.2f}, feature drift "
                     f"{h['feature_drift'] / max(g['feature_drift'], 1e-300):.2f}")
        print(line, flush=True)
    n_ok = sum(r["hexmap"]["max_warp"] <= 1e-10 for r in rows)
    print(f"\nhexmap reached relative warp <= 1e-10 on every face of {n_ok}/{len(rows)} meshes")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()

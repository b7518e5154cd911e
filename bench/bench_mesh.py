"""Benchmark (run by hand, not a test): surface -> fTetWild tets -> hexahedra, hexmap vs gmsh.

For 3 closed surfaces of 1k-10k triangles at two target edge lengths, tetrahedralize once
with fTetWild, then split the *same* tet mesh into hexahedra twice:

- hexmap: :func:`hexmap.meshing.tetsplit.tets_to_hexes` (4 hexahedra per tet, shared points);
- gmsh: the tet mesh loaded as a discrete volume, ``Mesh.SubdivisionAlgorithm = 2`` and
  ``gmsh.model.mesh.refine()`` (gmsh's own tet -> hex subdivision).

Side by side: cell and point counts, split time, max relative face warp, cells in
Configuration 1, VTK scaled Jacobian (min, p5, median), and ratios gmsh / hexmap.

    python bench/bench_mesh.py [--quick]

Needs ``gmsh`` (pip install gmsh).  fTetWild is not deterministic, so tet counts vary by
a few percent from run to run; both splitters always get the same tets.
"""

import argparse
import sys
import time
import warnings

import numpy as np


def surfaces(quick=False):
    import pyvista as pv
    res = 20 if quick else 1
    out = {
        "sphere": pv.Sphere(theta_resolution=50 // res + 8, phi_resolution=50 // res + 8),
        "torus": pv.ParametricTorus(u_res=80 // res + 8, v_res=40 // res + 8),
        "superquadric": pv.Superquadric(theta_resolution=64 // res + 8,
                                        phi_resolution=64 // res + 8,
                                        theta_roundness=0.3, phi_roundness=0.3),
    }
    for name, s in out.items():
        s = s.triangulate().clean()
        out[name] = (np.asarray(s.points, float), np.asarray(s.regular_faces, int))
    return out


def metrics(points, cells):
    from hexmap import Mesh
    from hexmap.cell import geometry
    from hexmap.mesh.quality import cell_quality
    corners = points[cells]
    cls = geometry.classify_cells(corners)
    sj = cell_quality(Mesh(points, cells), ("scaled_jacobian",))["scaled_jacobian"]
    return {"cells": len(cells), "points": len(points),
            "max_warp": float(np.nanmax(cls.warp_rel)),
            "config1": int(cls.config1.sum()),
            "sj_min": float(sj.min()), "sj_p5": float(np.percentile(sj, 5)),
            "sj_p50": float(np.median(sj))}


def gmsh_split(points, tets):
    """gmsh's tet -> hex subdivision of the given tets; returns (points, hexes, seconds)."""
    import gmsh
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("bench")
        tag = gmsh.model.addDiscreteEntity(3)
        gmsh.model.mesh.addNodes(3, tag, np.arange(1, len(points) + 1), points.ravel())
        gmsh.model.mesh.addElementsByType(tag, 4, [], (tets + 1).ravel())
        gmsh.option.setNumber("Mesh.SubdivisionAlgorithm", 2)
        t0 = time.perf_counter()
        gmsh.model.mesh.refine()
        seconds = time.perf_counter() - t0
        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        _, hex_nodes = gmsh.model.mesh.getElementsByType(5)   # 8-node hexahedra, VTK order
        lut = np.zeros(int(node_tags.max()) + 1, dtype=np.int64)
        lut[node_tags.astype(np.int64)] = np.arange(len(node_tags))
        hexes = lut[hex_nodes.astype(np.int64)].reshape(-1, 8)
        return coords.reshape(-1, 3), hexes, seconds
    finally:
        gmsh.finalize()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny surfaces (smoke test)")
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.08, 0.04],
                    help="fTetWild edge lengths relative to the bounding-box diagonal")
    ap.add_argument("--threads", type=int, default=0)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    from hexmap.meshing import tetmesh, tetsplit
    try:
        import gmsh  # noqa: F401
        have_gmsh = True
    except ImportError:
        have_gmsh = False
        print("gmsh not installed: hexmap only", file=sys.stderr)

    rows = []
    for name, (pts, faces) in surfaces(args.quick).items():
        for size in args.sizes:
            t0 = time.perf_counter()
            tp, tets, _ = tetmesh.tetrahedralize(pts, faces, edge_length_rel=size,
                                                 threads=args.threads)
            t_tet = time.perf_counter() - t0
            t0 = time.perf_counter()
            hp, hc = tetsplit.tets_to_hexes(tp, tets)
            t_hex = time.perf_counter() - t0
            row = {"surface": name, "tris": len(faces), "size": size, "tets": len(tets),
                   "t_ftetwild": t_tet, "hexmap": {**metrics(hp, hc), "t_split": t_hex}}
            if have_gmsh:
                gp, gc, t_g = gmsh_split(tp, tets)
                row["gmsh"] = {**metrics(gp, gc), "t_split": t_g}
            rows.append(row)
            print(f"done {name} {size}", file=sys.stderr)

    head = (f"{'surface':<13}{'tris':>6}{'size':>6}{'tets':>7}{'fTetWild':>9} | "
            f"{'who':<7}{'cells':>8}{'points':>8}{'split s':>9}{'max warp':>10}"
            f"{'config1':>9}{'SJ min':>8}{'SJ p5':>7}{'SJ p50':>7}")
    print(head)
    print("-" * len(head))
    for r in rows:
        for who in ("hexmap", "gmsh"):
            if who not in r:
                continue
            m = r[who]
            lead = (f"{r['surface']:<13}{r['tris']:>6}{r['size']:>6.2f}{r['tets']:>7}"
                    f"{r['t_ftetwild']:>8.1f}s" if who == "hexmap" else " " * 41)
            print(f"{lead} | {who:<7}{m['cells']:>8}{m['points']:>8}{m['t_split']:>9.4f}"
                  f"{m['max_warp']:>10.1e}{m['config1']:>9}{m['sj_min']:>8.3f}"
                  f"{m['sj_p5']:>7.3f}{m['sj_p50']:>7.3f}")
        if "gmsh" in r:
            h, g = r["hexmap"], r["gmsh"]
            print(f"{'':41} | ratio gmsh/hexmap: time {g['t_split'] / h['t_split']:.1f}x, "
                  f"cells {g['cells'] / h['cells']:.2f}, points {g['points'] / h['points']:.2f}, "
                  f"SJ min {g['sj_min'] / h['sj_min']:.2f}, SJ p50 {g['sj_p50'] / h['sj_p50']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark: hexmap.sample vs pyvista ``sample`` (vtkProbeFilter), same mesh, same points.

Run by hand (not a test)::

    python bench/bench_transfer.py                  # 1e6 points, ~100k-cell meshes
    python bench/bench_transfer.py --points 200000 --repeats 3

A point field ``f = affine(x)`` (2 components) plus a cell field is transferred to 1e6
points.  ``projective``: a projective image of a 46^3 grid, points = images of uniform points
of ``[-0.1, 1.1]^3`` (about 25% outside); the oracle is the exact preimage.  ``sphere``:
tet-split ball (cached fTetWild mesh, see bench_locate.py), points uniform in the box;
oracle: brute force over nearby cells on a subset.  Printed: medians, ratio, false
positives / misses of both tools against the oracle, largest value error where found.
"""

import argparse
import os
import resource
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bench_locate import brute_force_subset, sphere_mesh, timed  # noqa: E402

from hexmap import sample  # noqa: E402
from hexmap.io import to_pyvista  # noqa: E402
from hexmap.meshing.samples import apply_homography, projective_grid  # noqa: E402
from hexmap.query.locator import Locator  # noqa: E402

A = np.array([[1.0, -2.0, 3.0], [0.5, 4.0, -1.0]])
B = np.array([2.0, -7.0])


def counts(found, oracle_inside):
    return {"false_positives": int((found & ~oracle_inside).sum()),
            "misses": int((~found & oracle_inside).sum())}


def run_case(name, mesh, pts, oracle_inside, args):
    """``oracle_inside (k,) bool`` or None (then a brute force on a subset decides)."""
    mesh = mesh.copy(point_data={"f": mesh.points @ A.T + B},
                     cell_data={"cell": np.arange(mesh.n_cells, dtype=np.float64)})
    exact = pts @ A.T + B
    print(f"\n== {name}: {mesh.n_cells} cells, {len(pts)} points ==")
    tb, _, loc = timed(lambda: Locator(mesh), 1)
    sample(mesh, pts[:1000], locator=loc)                       # JIT warm-up (cached)
    th, ths, out = timed(lambda: sample(mesh, pts, locator=loc), args.repeats)
    found = out["valid"].astype(bool)
    if oracle_inside is None:
        sub = np.random.default_rng(9).choice(len(pts), min(len(pts), args.oracle),
                                              replace=False)
        _, want = brute_force_subset(loc, pts[sub], out["cell_id"][sub], loc.tol.inside)
        inside = want >= 0
        where = f"brute force on {len(sub)} points"
    else:
        sub, inside = np.arange(len(pts)), oracle_inside
        where = "exact homography oracle, all points"
    ok = sub[inside & found[sub]]
    err = np.abs(out["f"][ok] - exact[ok]).max()
    print(f"hexmap sample (prebuilt Locator): median {th:.3f} s runs "
          f"{[round(t, 3) for t in ths]}; Locator build {tb:.2f} s; vs oracle ({where}): "
          f"{counts(found[sub], inside)}; inside points {int(inside.sum())}; "
          f"max |f - exact| {err:.1e}")
    tt, _, out_t = timed(lambda: sample(mesh, pts, locator=loc, coords="trilinear"), 1)
    err_t = np.abs(out_t["f"][ok] - exact[ok]).max()
    print(f"hexmap sample coords=trilinear: {tt:.3f} s; max |f - exact| {err_t:.1e}")
    if args.skip_vtk:
        return
    import pyvista as pv
    grid = to_pyvista(mesh)
    probe = pv.PolyData(pts)
    tv, tvs, res = timed(lambda: probe.sample(grid), args.repeats)
    vfound = np.asarray(res["vtkValidPointMask"]).astype(bool)
    vok = sub[inside & vfound[sub]]
    verr = np.abs(np.asarray(res["f"])[vok] - exact[vok]).max()
    wrong_cell = int((np.asarray(res["cell"])[vok] != out["cell_id"][vok]).sum())
    print(f"pyvista sample: median {tv:.3f} s runs {[round(t, 3) for t in tvs]}; vs oracle: "
          f"{counts(vfound[sub], inside)}; max |f - exact| on inside points {verr:.1e}; "
          f"cell data from another cell than hexmap's: {wrong_cell}")
    print(f"RATIO transfer throughput hexmap / VTK = {tv / th:.1f}x "
          f"(including hexmap's Locator build: {tv / (th + tb):.2f}x)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--oracle", type=int, default=200_000)
    ap.add_argument("--skip-vtk", action="store_true")
    ap.add_argument("--cases", default="projective,sphere")
    args = ap.parse_args(argv)
    resource.setrlimit(resource.RLIMIT_AS, (10 << 30, resource.getrlimit(resource.RLIMIT_AS)[1]))
    import numba
    print(f"numba threads {numba.get_num_threads()}, load {os.getloadavg()}")
    rng = np.random.default_rng(0)
    if "projective" in args.cases:
        shape = (46, 46, 46)
        mesh, h = projective_grid(shape, seed=0)
        y = rng.uniform(-0.1, 1.1, size=(args.points, 3))
        inside = ((y >= 0) & (y <= 1)).all(axis=1)
        run_case("projective", mesh, apply_homography(h, y), inside, args)
    if "sphere" in args.cases:
        mesh, _ = sphere_mesh()
        run_case("sphere (tet split)", mesh, rng.uniform(-1.02, 1.02, size=(args.points, 3)),
                 None, args)
    print(f"\nload at end {os.getloadavg()}")


if __name__ == "__main__":
    sys.exit(main())

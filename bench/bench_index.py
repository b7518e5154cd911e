"""Benchmark: the index's effect on locating, this checkout against another, same points.

Run by hand (not a test)::

    python bench/bench_index.py                                  # this checkout only
    python bench/bench_index.py --baseline-checkout OLD          # OLD: e.g. a worktree of
                                                                 # 81f50ba (before entry boxes)
    python bench/bench_index.py --cases proj,box --bin-scales auto,1.0,1.5

For each mesh, ``Locator(mesh, bin_scale=...)`` is built and ``Locator.locate`` of the
same random points is timed as a whole call (sort, kernel, scatter, flags; median of
``--repeats``), with the cells tested per point, the index levels, the bytes held per cell
and the build time.  Each checkout runs in its own subprocess (``PYTHONPATH`` set to it),
alternately, ``--rounds`` times, so that both see the same load; the cells found must be
the same in every variant and checkout (checked on a hash of the cell ids).

Meshes: ``proj`` a 100^3 projective grid (1e6 cells) with points inside it and points
uniform in its bounding box; ``box`` the 100^3 unit box grid; ``sphere`` the tet-split
ball of ``bench_locate.py`` (~94k cells, points in its bounding box); ``graded`` its two
graded meshes (cell sizes 200x apart: a tet split and a box grid of slabs and needles).
"""

import argparse
import hashlib
import os
import statistics
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def cases(which, k):
    sys.path.insert(0, HERE)
    from bench_locate import graded_meshes, sphere_mesh

    from hexmap.meshing.samples import apply_homography, box_grid, projective_grid
    rng = np.random.default_rng(0)
    out = []
    if "proj" in which:
        mesh, h = projective_grid((100,) * 3, seed=1)
        lo, hi = mesh.points.min(0), mesh.points.max(0)
        out += [("projective 1e6, inside", mesh, apply_homography(h, rng.uniform(size=(k, 3)))),
                ("projective 1e6, bounding box", mesh, rng.uniform(lo, hi, (k, 3)))]
    if "box" in which:
        out.append(("box grid 1e6", box_grid((100,) * 3), rng.uniform(0, 1, (k, 3))))
    if "sphere" in which:
        mesh, _ = sphere_mesh()
        out.append(("tet-split ball, bounding box", mesh, rng.uniform(-1.02, 1.02, (k, 3))))
    if "graded" in which:
        for name, mesh in graded_meshes().items():
            lo, hi = mesh.points.min(0), mesh.points.max(0)
            out.append((name, mesh, rng.uniform(lo, hi, (k // 2, 3))))
    return out


def child(args):
    """One checkout: every case at every bin_scale, one line each."""
    from hexmap.query.locator import Locator
    scales = [None if v == "auto" else float(v) for v in args.bin_scales.split(",")]
    for name, mesh, pts in cases(args.cases.split(","), args.points):
        for bs in scales:
            kw = {} if bs is None else {"bin_scale": bs}
            t = time.perf_counter()
            loc = Locator(mesh, **kw)
            build = time.perf_counter() - t
            loc.locate(pts[:2000])
            times = []
            for _ in range(args.repeats):
                t = time.perf_counter()
                res = loc.locate(pts)
                times.append(time.perf_counter() - t)
            mem = loc.memory()
            held = sum(mem.values()) - mem.get("workspace", 0)
            digest = hashlib.sha1(res.cell_ids.tobytes()).hexdigest()[:10]
            print(f"{name:30s} bin_scale {str(bs or 'default'):7s} "
                  f"{statistics.median(times) * 1e9 / len(pts):6.1f} ns/point  "
                  f"{loc.last_tests.mean():5.2f} tested/point  {len(loc.index.bin_size):2d} "
                  f"levels  {held / mesh.n_cells:4.0f} B/cell  build {build:.2f} s  "
                  f"cells {digest}", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default="proj,box,sphere,graded")
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--bin-scales", default="auto",
                    help="comma-separated: auto (the default bins) or numbers")
    ap.add_argument("--baseline-checkout", help="another checkout of hexmap to compare")
    ap.add_argument("--baseline-bin-scales", default="1.0",
                    help="bin scales for the baseline (1.0: its default before entry boxes)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return child(args)
    this = os.path.dirname(HERE)
    runs = [("this", this, args.bin_scales)]
    if args.baseline_checkout:
        runs.insert(0, ("baseline", os.path.abspath(args.baseline_checkout),
                        args.baseline_bin_scales))
    digests = {}
    for r in range(args.rounds):
        print(f"-- round {r + 1}, load {os.getloadavg()[0]:.2f}", flush=True)
        for label, path, scales in runs:
            env = dict(os.environ, PYTHONPATH=path)
            cmd = [sys.executable, os.path.abspath(__file__), "--child", "--cases", args.cases,
                   "--points", str(args.points), "--repeats", str(args.repeats),
                   "--bin-scales", scales]
            out = subprocess.run(cmd, env=env, cwd=HERE, capture_output=True, text=True)
            if out.returncode:
                sys.exit(f"{label} ({path}) failed:\n{out.stderr[-3000:]}")
            for line in out.stdout.splitlines():
                print(f"{label:8s} {line}", flush=True)
                case, digest = line[:30].strip(), line.rsplit("cells ", 1)[1]
                if digests.setdefault(case, digest) != digest:
                    sys.exit(f"{case}: the cells found differ between runs ({label})")
    print("the same cells in every run and checkout")


if __name__ == "__main__":
    sys.exit(main())

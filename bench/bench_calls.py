"""Benchmark: per-call costs of the locator (kernel-only, in one process; run by hand).

    python bench/bench_calls.py                 # nearest cell, 1-point locate, both layers

- ``--outside nearest``: seconds per outside point, the distance-bounded index search
  (``Locator._nearest``) against the previous k-d tree search (``_nearest_numpy``, kept as
  the reference), same points, same run; points uniform in the mesh's box (``near``) and in
  a box twice its size (``far``).
- 1-point / 10-point / 1e3-point ``locate``: median milliseconds per call, each in a
  subprocess per numba threading layer (workqueue, the default hexmap sets, and omp).
Medians of ``--repeats``; ratios printed in the same run.
"""

import argparse
import os
import statistics
import subprocess
import sys
import time

import numpy as np


def nearest(args):
    import hexmap
    from hexmap.meshing.samples import projective_grid
    mesh, _ = projective_grid((args.shape,) * 3)
    loc = hexmap.Locator(mesh)
    rng = np.random.default_rng(0)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    span = hi - lo
    for label, far in (("near", 0.0), ("far", 0.5)):
        pts = rng.uniform(lo - far * span, hi + far * span, (args.points, 3))
        miss = pts[loc.locate(pts).cell_ids < 0]
        loc._nearest(miss[:10])                                    # compiled / loaded
        new, old = [], []
        sub = miss[:args.reference]
        for _ in range(args.repeats):
            t = time.perf_counter()
            got = loc._nearest(miss)
            new.append((time.perf_counter() - t) / len(miss))
            t = time.perf_counter()
            want = loc._nearest_numpy(sub)
            old.append((time.perf_counter() - t) / len(sub))
        same = bool((got[0][:len(sub)] == want[0]).all())
        n, o = statistics.median(new), statistics.median(old)
        print(f"nearest, {label}: {len(miss)} outside points of {mesh.n_cells} cells: index "
              f"search {n * 1e6:.1f} us/point, k-d tree {o * 1e6:.1f} us/point "
              f"({len(sub)} points): {o / n:.0f}x; same cells: {same}")


SMALL = """
import time, numpy as np, hexmap, numba
from hexmap.meshing.samples import projective_grid
mesh, _ = projective_grid((10, 10, 10))
loc = hexmap.Locator(mesh)
p = 0.5 * (mesh.points[:1] + mesh.points[500:501])
for k in (1, 10, 1000):
    pts = np.repeat(p, k, axis=0)
    loc.locate(pts)
    ts = []
    for _ in range(200):
        t = time.perf_counter(); loc.locate(pts); ts.append(time.perf_counter() - t)
    print(k, np.median(ts) * 1e3, numba.threading_layer())
"""


def small(args):
    for layer in ("workqueue", "omp"):
        runs = {}
        for _ in range(args.repeats):
            env = dict(os.environ, NUMBA_THREADING_LAYER=layer)
            out = subprocess.run([sys.executable, "-c", SMALL], env=env, capture_output=True,
                                 text=True, check=True).stdout
            for line in out.split("\n"):
                if line:
                    k, ms, _ = line.split()
                    runs.setdefault(int(k), []).append(float(ms))
        print(f"locate per call, {layer}: " + ", ".join(
            f"{k} point(s) {statistics.median(v):.3f} ms" for k, v in runs.items()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shape", type=int, default=20)
    ap.add_argument("--points", type=int, default=300_000)
    ap.add_argument("--reference", type=int, default=500,
                    help="outside points timed with the k-d tree reference")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    nearest(args)
    small(args)


if __name__ == "__main__":
    main()

"""Benchmark: per-call costs of the locator (kernel-only, in one process; run by hand).

    python bench/bench_calls.py                 # nearest cell, 1-point locate, both layers

- ``--outside nearest``: seconds per outside point of ``Locator._nearest`` (the box-tree
  search) in this checkout ("after") and, given ``--before CHECKOUT`` (another source tree,
  e.g. a clone of an older commit), in that one too,
  each in a subprocess on the same points, alternately, and the k-d tree search
  (``_nearest_numpy``, the original method, kept as the reference) on ``--reference`` of
  them; points uniform in the mesh's box (``near``), in a box twice its size (``far``) and
  in one 2001 times its size (``1e3``, a tenth of the points).  Also whether the cells and
  distances equal the "before" ones.
- 1-point / 10-point / 1e3-point ``locate``: median milliseconds per call, each in a
  subprocess per numba threading layer (workqueue, the default hexmap sets, and omp) with
  the compiled kernels (``engine="numba"``), and with ``engine="auto"`` (what a user's
  1000-cell mesh gets: numpy for few points).
Medians of ``--repeats``; ratios printed in the same run.
"""

import argparse
import os
import statistics
import subprocess
import sys

import numpy as np

NEAREST = """
import sys, time, statistics, numpy as np, hexmap
from hexmap.meshing.samples import projective_grid
shape, n_pts, n_ref, repeats, far, out = sys.argv[1:7]
mesh, _ = projective_grid((int(shape),) * 3)
loc = hexmap.Locator(mesh)
rng = np.random.default_rng(0)
lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
span = hi - lo
pts = rng.uniform(lo - float(far) * span, hi + float(far) * span, (int(n_pts), 3))
miss = pts[loc.locate(pts).cell_ids < 0]
loc._nearest(miss[:10])                                        # compiled / loaded
if int(n_ref):
    loc._nearest_numpy(miss[:10])          # its k-d tree and the lazy arrays, not timed
new, old = [], []
sub = miss[:int(n_ref)]
for _ in range(int(repeats)):
    t = time.perf_counter()
    got = loc._nearest(miss)
    new.append((time.perf_counter() - t) / len(miss))
    if int(n_ref):
        t = time.perf_counter()
        want = loc._nearest_numpy(sub)
        old.append((time.perf_counter() - t) / len(sub))
np.savez(out, cell=got[0], dist=got[2], stu=got[1])
print(len(miss), mesh.n_cells, statistics.median(new), statistics.median(old) if old else 0,
      bool((got[0][:len(sub)] == want[0]).all()) if int(n_ref) else True)
"""


def nearest(args):
    """``Locator._nearest`` of this checkout and of ``--before`` (another checkout, e.g. main),
    each in a subprocess on the same points, alternately; the k-d tree reference in this
    checkout's process."""
    import tempfile
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    cases = (("near", 0.0), ("far", 0.5), ("1e3", 1e3))
    with tempfile.TemporaryDirectory() as tmp:
        for label, far in cases:
            runs = {"after": [], "before": []}
            kd, same, n_miss = [], True, 0
            n_pts = args.points if far < 10 else args.points // 10
            for _ in range(args.repeats):
                for who, root in (("after", here), ("before", args.before)):
                    if not root:
                        continue
                    env = dict(os.environ, PYTHONPATH=root)
                    out = os.path.join(tmp, who + ".npz")
                    line = subprocess.run(
                        [sys.executable, "-c", NEAREST, str(args.shape), str(n_pts),
                         str(args.reference if who == "after" else 0), "1", str(far), out],
                        env=env, capture_output=True, text=True, check=True, cwd=tmp).stdout
                    m, _, t_new, t_kd, ok = line.split()
                    n_miss = int(m)
                    runs[who].append(float(t_new))
                    if who == "after":
                        kd.append(float(t_kd))
                        same &= ok == "True"
                if args.before:
                    a, b = np.load(os.path.join(tmp, "after.npz")), \
                        np.load(os.path.join(tmp, "before.npz"))
                    same_before = bool((a["cell"] == b["cell"]).all()) and \
                        bool(np.allclose(a["dist"], b["dist"], rtol=1e-13, atol=0))
            n, k = statistics.median(runs["after"]), statistics.median(kd)
            line = (f"nearest, {label}: {n_miss} outside points of {args.shape ** 3} cells: "
                    f"after {n * 1e6:.2f} us/point; k-d tree {k * 1e6:.1f} us/point "
                    f"({args.reference} points): {k / n:.0f}x, same cells: {same}")
            if args.before:
                o = statistics.median(runs["before"])
                line += (f"; before {o * 1e6:.2f} us/point: {o / n:.2f}x, same cells and "
                         f"distances as before: {same_before}")
            print(line, flush=True)


SMALL = """
import sys, time, numpy as np, hexmap, numba
from hexmap.meshing.samples import projective_grid
mesh, _ = projective_grid((10, 10, 10))
# engine="numba": the kernels whose threading layer this compares (a 1000-cell mesh with
# few points would otherwise stay in numpy, engine="auto", timed apart as "auto")
loc = hexmap.Locator(mesh, engine=sys.argv[1])
p = 0.5 * (mesh.points[:1] + mesh.points[500:501])
for k in (1, 10, 1000):
    pts = np.repeat(p, k, axis=0)
    loc.locate(pts)
    ts = []
    for _ in range(200):
        t = time.perf_counter(); loc.locate(pts); ts.append(time.perf_counter() - t)
    try:
        layer = numba.threading_layer()
    except ValueError:                  # no parallel region ran: serial kernels or numpy
        layer = "none"
    print(k, np.median(ts) * 1e3, layer)
"""


def small(args):
    for engine, layer in (("numba", "workqueue"), ("numba", "omp"), ("auto", "workqueue")):
        runs, used = {}, set()
        for _ in range(args.repeats):
            env = dict(os.environ, NUMBA_THREADING_LAYER=layer)
            out = subprocess.run([sys.executable, "-c", SMALL, engine], env=env,
                                 capture_output=True, text=True, check=True).stdout
            for line in out.split("\n"):
                if line:
                    k, ms, ran = line.split()
                    runs.setdefault(int(k), []).append(float(ms))
                    used.add(ran)
        print(f"locate per call, engine {engine}, {layer} (parallel regions ran on: "
              f"{', '.join(sorted(used))}): " + ", ".join(
                  f"{k} point(s) {statistics.median(v):.3f} ms" for k, v in runs.items()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shape", type=int, default=20)
    ap.add_argument("--points", type=int, default=300_000)
    ap.add_argument("--reference", type=int, default=500,
                    help="outside points timed with the k-d tree reference")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--before", default="",
                    help="another checkout timed as 'before' (the PYTHONPATH of its subprocess; "
                         "default: none)")
    ap.add_argument("--only", choices=("nearest", "small"), default=None)
    args = ap.parse_args(argv)
    if args.only != "small":
        nearest(args)
    if args.only != "nearest":
        small(args)


if __name__ == "__main__":
    main()

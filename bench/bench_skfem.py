"""Benchmark: evaluate a scikit-fem Q1 solution at 1e4 points, hexmap vs skfem's probes.

Run by hand (not a test)::

    python bench/bench_skfem.py                 # 16^3 = 4096 hexes, 1e4 points
    python bench/bench_skfem.py --n 12 --points 2000

The Poisson problem and mesh are those of ``docs/examples/skfem_poisson.py`` (projective
image of a box grid).  scikit-fem: ``basis.probes(points) @ u`` (its MeshHex element finder
and Newton), timed once (it is slow).  hexmap: ``hexmap.sample(mesh, points,
coords="trilinear")`` including the Locator build, median of ``--repeats`` after a warm-up
call (numba's on-disk cache load).  Printed: both times, the ratio and the largest
difference of the values.
"""

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "docs", "examples"))
from skfem_poisson import solve_poisson  # noqa: E402

import hexmap  # noqa: E402
from hexmap.meshing.samples import apply_homography, random_homography  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--points", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"load {os.getloadavg()}")
    rng = np.random.default_rng(0)
    h = random_homography(rng, strength=0.3)
    t0 = time.perf_counter()
    sk_mesh, basis, u = solve_poisson(args.n, h)
    print(f"skfem solve on {sk_mesh.t.shape[1]} hexes: {time.perf_counter() - t0:.2f} s")
    mesh = hexmap.io.from_skfem(sk_mesh, point_data={"u": u[basis.nodal_dofs[0]]})
    points = apply_homography(h, rng.uniform(size=(args.points, 3)))

    # warm-up on all the points: 10 points on this mesh would stay in numpy (engine="auto")
    # and leave numba's import and cache load to the first timed run
    hexmap.sample(mesh, points, coords="trilinear")
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        values = hexmap.sample(mesh, points, coords="trilinear")["u"]
        times.append(time.perf_counter() - t0)
    th = statistics.median(times)
    loc = hexmap.Locator(mesh)
    t0 = time.perf_counter()
    res = loc.locate(points, coords="trilinear")
    tl = time.perf_counter() - t0
    print(f"hexmap sample(coords='trilinear') incl. Locator build: median {th:.4f} s runs "
          f"{[round(t, 4) for t in times]}; locate alone {tl:.4f} s; Newton iterations max "
          f"{res.iterations.max()}, unconverged {int((~res.converged).sum())}")
    t0 = time.perf_counter()
    reference = basis.probes(points.T) @ u
    ts = time.perf_counter() - t0
    print(f"skfem basis.probes(points) @ u: {ts:.2f} s (once)")
    print(f"max |hexmap - skfem| = {np.abs(values - reference).max():.2e}")
    print(f"RATIO skfem / hexmap = {ts / th:.0f}x")
    print(f"load at end {os.getloadavg()}")


if __name__ == "__main__":
    sys.exit(main())

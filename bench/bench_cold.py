"""Benchmark: what the first run after an install costs, per verb (run by hand).

    python bench/bench_cold.py [--compile-all] [--no-precompile]

Each case runs ``hexmap VERB`` as a whole subprocess with ``NUMBA_CACHE_DIR`` set to a new
empty folder (**cold**: a fresh install), and again with a cache that ``python -m
hexmap.precompile`` filled once (**warm**; the precompile's own time is printed).  The
meshes: an 8000-cell projective grid (above the 4096 cells up to which a small job stays in
numpy) and a 97,336-cell one (below ``COLD_CELLS``), a 1000-cell grid for the small path.
Cases: 50 points (the serial kernels) and 1e5 points (the parallel ones), ``locate`` and
``transfer``, ``locate --outside nearest``.

On a cold cache ``engine="auto"`` takes numpy for these meshes (the first-use rule of
:mod:`hexmap.query.locator`, ``COLD_CELLS``); the peer is the path it replaces, the same
cold run made to compile its kernels (``_HEXMAP_KERNELS_READY=1``: every kernel taken as
ready, so compiled at its first call): for the first case, or every case with
``--compile-all`` (1.5-3 minutes each).  It prints each run's seconds and which first-use
line it printed (``numpy``: the numpy-path notice; ``compiling``: the compile notice).
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _run(cmd, cache, tmp, force=None):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    env.pop("_HEXMAP_KERNELS_READY", None)
    if force is not None:
        env["_HEXMAP_KERNELS_READY"] = force
    t = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tmp)
    wall = time.perf_counter() - t
    note = ("numpy" if "not compiled yet" in proc.stderr else
            "compiling" if "compiling" in proc.stderr else "none")
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return wall, note


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--compile-all", action="store_true",
                        help="time the compiling path for every case, not only the first")
    parser.add_argument("--no-precompile", action="store_true",
                        help="skip the warm runs (and the ~5 minute precompile)")
    opts = parser.parse_args()
    import hexmap
    from hexmap.meshing.samples import projective_grid
    with tempfile.TemporaryDirectory() as tmp:
        paths, rng = {}, np.random.default_rng(0)
        for m in (10, 20, 46):
            mesh, _ = projective_grid((m, m, m))
            mesh = mesh.copy(point_data={"f": mesh.points[:, 0].copy()})
            paths[m] = os.path.join(tmp, f"m{m}.vtu")
            hexmap.write(paths[m], mesh)
            lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
            for k in (50, 100_000):
                np.save(os.path.join(tmp, f"p{m}_{k}.npy"), rng.uniform(lo, hi, (k, 3)))
        cases = [("locate", 50, [], 20), ("transfer", 50, [], 20),
                 ("locate", 100_000, [], 20), ("transfer", 100_000, [], 20),
                 ("locate", 50, ["--outside", "nearest"], 20),
                 ("locate", 100_000, [], 46), ("transfer", 100_000, [], 46),
                 ("locate", 50, [], 10)]

        def command(verb, k, extra, m):
            return [sys.executable, "-m", "hexmap.cli.main", verb, paths[m],
                    os.path.join(tmp, f"p{m}_{k}.npy"), "-o", os.path.join(tmp, "o.npy")] + extra

        warm_cache = tempfile.mkdtemp(dir=tmp)
        if not opts.no_precompile:
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hexmap.precompile", "-q"], cwd=tmp,
                           env=dict(os.environ, NUMBA_CACHE_DIR=warm_cache), check=True)
            print("python -m hexmap.precompile from an empty cache: "
                  f"{time.perf_counter() - t:.0f} s")
        print("whole-process seconds: cold (empty numba cache: numpy on first use) / compiling "
              "(the same cold run made to compile, the path it replaces) / warm (precompiled)")
        for i, (verb, k, extra, m) in enumerate(cases):
            cmd = command(verb, k, extra, m)
            cold, note = _run(cmd, tempfile.mkdtemp(dir=tmp), tmp)
            line = (f"  {verb} {' '.join(extra)} {k} points, {m ** 3} cells: "
                    f"cold {cold:.2f} s ({note})")
            if i == 0 or opts.compile_all:
                comp, cnote = _run(cmd, tempfile.mkdtemp(dir=tmp), tmp, force="1")
                line += f", compiling {comp:.1f} s ({cnote}; {comp / cold:.0f}x the cold run)"
            if not opts.no_precompile:
                warm, wnote = _run(cmd, warm_cache, tmp)
                line += f", warm {warm:.2f} s ({wnote})"
            print(line, flush=True)


if __name__ == "__main__":
    main()

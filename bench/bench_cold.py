"""Benchmark: what the first run after an install costs, per verb (run by hand).

    python bench/bench_cold.py

Each case runs ``hexmap VERB`` as a subprocess twice with ``NUMBA_CACHE_DIR`` set to a new
empty folder: the first run compiles the kernels it needs (cold), the second loads them
(warm).  Whole-process seconds, and whether the first-use notice was printed.  The mesh is
an 8000-cell projective grid (above the 4096 cells up to which a small job stays in numpy
and compiles nothing).  Cases: a small input (50 points: the serial kernels) and a large
one (1e5 points: the parallel kernels), ``locate`` and ``transfer``, and ``locate --outside
nearest``; then the same small ``locate`` on a 1000-cell grid, which stays in numpy.
"""

import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def main():
    import hexmap
    from hexmap.meshing.samples import projective_grid
    with tempfile.TemporaryDirectory() as tmp:
        small_path = os.path.join(tmp, "small.vtu")
        hexmap.write(small_path, projective_grid((10, 10, 10))[0])
        mesh, _ = projective_grid((20, 20, 20))
        mesh = mesh.copy(point_data={"f": mesh.points[:, 0].copy()})
        mesh_path = os.path.join(tmp, "m.vtu")
        hexmap.write(mesh_path, mesh)
        lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
        rng = np.random.default_rng(0)
        for k in (50, 100_000):
            np.save(os.path.join(tmp, f"p{k}.npy"), rng.uniform(lo, hi, (k, 3)))
        cases = [("locate", 50, [], mesh_path), ("transfer", 50, [], mesh_path),
                 ("locate", 100_000, [], mesh_path), ("transfer", 100_000, [], mesh_path),
                 ("locate", 50, ["--outside", "nearest"], mesh_path),
                 ("locate", 50, [], small_path)]
        print("whole-process seconds: cold (empty numba cache) / warm (same cache, next run); "
              f"{mesh.n_cells} cells unless marked")
        for verb, k, extra, path in cases:
            cache = tempfile.mkdtemp(dir=tmp)
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            cmd = [sys.executable, "-m", "hexmap.cli.main", verb, path,
                   os.path.join(tmp, f"p{k}.npy"), "-o", os.path.join(tmp, "o.npy")] + extra
            walls, notes = [], []
            for _ in range(2):
                t = time.perf_counter()
                proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tmp)
                walls.append(time.perf_counter() - t)
                notes.append("compiling" in proc.stderr)
            label = " (1000 cells)" if path == small_path else ""
            print(f"  {verb} {' '.join(extra)} {k} points{label}: cold {walls[0]:.1f} s "
                  f"(notice {notes[0]}), warm {walls[1]:.2f} s (notice {notes[1]})")


if __name__ == "__main__":
    main()

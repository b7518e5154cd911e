"""Benchmark of ``check_mesh`` on a 1e6-cell projective grid, against VTK's quality filter.

    python bench/bench_check.py [--n 100] [--repeat 3]

Builds the (n, n, n) projective grid with hexmap.meshing.samples, then times (median of --repeat
runs, each on a new ``Mesh`` of the same arrays so that none reuses the face topology an
earlier run cached, after one warm-up that also compiles the numba kernel):

- ``check_mesh`` (faces, Configuration 1, VTK quality, duplicate points): the target
  is under 10 s for 1e6 cells;
- ``check_mesh(engine="numpy")``, the same without the compiled kernel;
- the peer: VTK's ``vtkMeshQuality`` alone (scaled Jacobian and volume, the two measures
  the check also reports) on the same grid, grid conversion included.

and prints the ratios check / VTK.
"""

import argparse
import statistics
import time

from hexmap.mesh.check import check_mesh
from hexmap.mesh.mesh import Mesh
from hexmap.mesh.quality import cell_quality
from hexmap.meshing import samples

#: The target for 1e6 cells, seconds.
TARGET_S = 10


def timed(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), times


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="cells per axis (default 100: 1e6)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-numpy", action="store_true", help="skip the numpy engine")
    args = ap.parse_args(argv)
    mesh, _ = samples.projective_grid((args.n,) * 3, seed=0)
    print(f"projective grid {args.n}^3: {mesh.n_cells} cells, {mesh.n_points} points")
    # engine="numba": an 8-cell mesh alone would stay in numpy (engine="auto" below 20000
    # cells) and leave the kernel's compile or cache load to the first timed run
    check_mesh(samples.projective_grid((2, 2, 2))[0], engine="numba")   # warm-up / compile

    def fresh():
        # a new Mesh per run: the face topology (unique_faces) is cached on a Mesh, and
        # `hexmap check` always pays it
        return Mesh(mesh.points, mesh.cells)

    rows = []
    med, ts = timed(lambda: check_mesh(fresh()), args.repeat)
    rows.append(("check_mesh (numba)", med, ts))
    if not args.skip_numpy:
        med, ts = timed(lambda: check_mesh(fresh(), engine="numpy"), args.repeat)
        rows.append(("check_mesh (numpy)", med, ts))
    med, ts = timed(lambda: check_mesh(fresh(), quality=False), args.repeat)
    rows.append(("check_mesh --no-quality", med, ts))
    med, ts = timed(lambda: cell_quality(mesh), args.repeat)
    rows.append(("VTK vtkMeshQuality (SJ + volume)", med, ts))
    vtk_time = rows[-1][1]
    print(f"{'':34} {'median s':>9} {'ratio to VTK':>13}   runs")
    for name, med, ts in rows:
        print(f"{name:34} {med:9.2f} {med / vtk_time:13.1f}   "
              + " ".join(f"{t:.2f}" for t in ts))
    target = rows[0][1]
    verdict = "meets" if target < TARGET_S else "misses"
    verdict = f"{verdict} the {TARGET_S:g} s target"
    if mesh.n_cells < 10 ** 6:       # the target is for 1e6 cells: no verdict on smaller grids
        verdict = f"no verdict: the {TARGET_S:g} s target is for 1e6 cells, run with --n 100"
    print(f"check_mesh median {target:.2f} s for {mesh.n_cells} cells ({verdict})")


if __name__ == "__main__":
    main()

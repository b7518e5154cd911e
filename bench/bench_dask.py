"""Benchmark: hexmap.dask.locate on a LocalCluster, 1 and 2 worker processes (run by hand).

    python bench/bench_dask.py                      # 43k hexes, 4e6 points, chunks of 5e5
    python bench/bench_dask.py --points 20000000 --chunk 1000000
    python bench/bench_dask.py --shape 60 --points 2000000 --blocks 8   # partitioned mesh

Prints, per number of workers: seconds for the whole compute (medians of ``--repeats``;
the first run, which builds each worker's Locator, is reported apart), points per second,
and each worker's peak resident memory (``ru_maxrss``) against the chunk and Locator sizes.
The in-memory ``Locator.locate`` on the same points in this process is the reference, and
the results are checked equal bit for bit.  With ``--blocks K`` each setting runs twice: the
whole mesh per worker, then the mesh partitioned into K spatial blocks with halos
(``hexmap.dask.locate(..., blocks=K)``), whose workers hold at most two blocks' locators.
"""

import argparse
import resource
import statistics
import time

import numpy as np


def _peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shape", type=int, default=35)
    ap.add_argument("--points", type=int, default=4_000_000)
    ap.add_argument("--chunk", type=int, default=500_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--blocks", type=int, default=None)
    args = ap.parse_args(argv)
    import dask.array as da
    import distributed

    import hexmap
    import hexmap.dask
    from hexmap.meshing.samples import projective_grid

    mesh, _ = projective_grid((args.shape,) * 3)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = np.random.default_rng(0).uniform(lo, hi, (args.points, 3))
    loc = hexmap.Locator(mesh)
    loc.locate(pts[:1000])
    t = time.perf_counter()
    want = loc.locate(pts)
    t_mem = time.perf_counter() - t
    st = loc.stats()
    print(f"{mesh.n_cells} cells, {args.points} points in chunks of {args.chunk} "
          f"({args.chunk * 24 / 1e6:.0f} MB of points a chunk); Locator "
          f"{st['total_bytes_per_cell'] * mesh.n_cells / 1e6:.0f} MB; in-memory locate "
          f"{t_mem:.2f} s ({args.points / t_mem / 1e6:.2f} M points/s, this process)")
    if args.blocks:
        from hexmap.query.partition import MeshPartition
        print("partition:", MeshPartition(mesh, args.blocks).stats())
    settings = [(w, b) for w in (1, 2) for b in ((None, args.blocks) if args.blocks else (None,))]
    for workers, blocks in settings:
        with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster, \
                distributed.Client(cluster) as client:
            dpts = da.from_array(pts, chunks=(args.chunk, 3))
            times = []
            for _ in range(args.repeats + 1):
                cell_ids, stu = hexmap.dask.locate(mesh, dpts, blocks=blocks)
                t = time.perf_counter()
                got_c, got_s = client.compute([cell_ids, stu], sync=True)
                times.append(time.perf_counter() - t)
            same = bool(np.array_equal(got_c, want.cell_ids)
                        and np.array_equal(got_s, want.stu, equal_nan=True))
            peaks = client.run(_peak_mb)
            med = statistics.median(times[1:])
            label = f"{blocks} blocks" if blocks else "whole mesh"
            print(f"{workers} worker(s), {label}: first run {times[0]:.2f} s (builds the Locator), then "
                  f"{med:.2f} s ({args.points / med / 1e6:.2f} M points/s); peak memory per "
                  f"worker {', '.join(f'{v:.0f} MB' for v in peaks.values())}; equal to "
                  f"in-memory: {same}")


if __name__ == "__main__":
    main()

"""Benchmark of Theorem 2 weights and the per-cell precomputation, against VTK's quality filter.

    python bench/bench_weights.py [--n 100] [--repeat 3] [--conforming 10 20 30]

On the (n, n, n) projective grid of hexmap.meshing.samples (1e6 cells by default), times (median of
--repeat runs, after a small warm-up):

- ``hexahedral_weights(corners)`` (closest) followed by ``CellMaps(corners, weights)``: the
  target is under 2 s for 1e6 cells; each part is also timed alone, and
  ``CellMaps(corners)`` (weights computed in the same pass) where the library offers it;
- ``trilinear_distances(corners, weights)`` (what ``hexmap weights`` adds per cell);
- the peer: pyvista's ``cell_quality("scaled_jacobian")`` (vtkCellQuality) on the same grid,
  the grid built once beforehand;

and prints the ratios to the peer.  Then times ``conforming_weights`` (one run each) on the
grids given by --conforming.
"""

import argparse
import inspect
import statistics
import time

import numpy as np

import hexmap
from hexmap.cell.deviation import trilinear_distances
from hexmap.meshing import samples

#: The target for 1e6 cells, seconds (docs/weights.md).
TARGET_S = 2


def timed(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), times, out


def weights_and_maps(corners):
    res = hexmap.hexahedral_weights(corners)
    return hexmap.CellMaps(corners, res.weights)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="cells per axis (default 100: 1e6)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--conforming", type=int, nargs="*", default=[10, 20, 30],
                    metavar="N", help="grid sizes N (N^3 cells) for conforming_weights")
    args = ap.parse_args(argv)

    small = samples.projective_grid((2, 2, 2))[0]
    weights_and_maps(small.corners)                                 # warm-up / compile
    mesh, _ = samples.projective_grid((args.n,) * 3, seed=0)
    corners = mesh.corners
    print(f"projective grid {args.n}^3: {mesh.n_cells} cells, {mesh.n_points} points")
    w = hexmap.hexahedral_weights(corners).weights
    rows = []
    med, ts, _ = timed(lambda: weights_and_maps(corners), args.repeat)
    rows.append(("hexahedral_weights + CellMaps", med, ts))
    med, ts, _ = timed(lambda: hexmap.hexahedral_weights(corners), args.repeat)
    rows.append(("  hexahedral_weights alone", med, ts))
    med, ts, _ = timed(lambda: hexmap.CellMaps(corners, w), args.repeat)
    rows.append(("  CellMaps(corners, weights) alone", med, ts))
    if "weights" in inspect.signature(hexmap.CellMaps).parameters and \
            inspect.signature(hexmap.CellMaps).parameters["weights"].default is None:
        med, ts, _ = timed(lambda: hexmap.CellMaps(corners), args.repeat)
        rows.append(("CellMaps(corners): weights in one pass", med, ts))
    med, ts, _ = timed(lambda: trilinear_distances(corners, w), args.repeat)
    rows.append(("trilinear_distances (5^3)", med, ts))
    grid = hexmap.io.to_pyvista(mesh, other_cells="drop")
    grid.cell_data.clear()
    quality = getattr(grid, "cell_quality", None) or grid.compute_cell_quality
    med, ts, _ = timed(lambda: quality("scaled_jacobian"), args.repeat)
    rows.append(("pyvista cell_quality (scaled Jacobian)", med, ts))
    peer = rows[-1][1]
    print(f"{'':40} {'median s':>9} {'ratio to VTK':>13}   runs")
    for name, m, t in rows:
        print(f"{name:40} {m:9.2f} {m / peer:13.2f}   " + " ".join(f"{x:.2f}" for x in t))
    target = rows[0][1]
    verdict = "meets" if target < TARGET_S else "misses"
    verdict = f"{verdict} the {TARGET_S:g} s target"
    if mesh.n_cells < 10 ** 6:       # the target is for 1e6 cells: no verdict on smaller grids
        verdict = f"no verdict: the {TARGET_S:g} s target is for 1e6 cells, run with --n 100"
    print(f"weights + precomputation median {target:.2f} s for {mesh.n_cells} cells "
          f"({verdict})")

    if args.conforming:
        print(f"\n{'conforming_weights':18} {'cells':>8} {'points':>8} {'s':>8} "
              f"{'max face mismatch':>18} {'iterations':>10}")
    for n in args.conforming:
        m, _ = samples.projective_grid((n,) * 3, seed=0)
        t = time.perf_counter()
        res = hexmap.conforming_weights(m.points, m.cells)
        dt = time.perf_counter() - t
        print(f"{f'{n}^3':18} {m.n_cells:>8} {m.n_points:>8} {dt:8.2f} "
              f"{np.nanmax(res.face_mismatch):18.1e} {res.iterations:>10}")


if __name__ == "__main__":
    main()

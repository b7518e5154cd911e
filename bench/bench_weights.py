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

``--process`` times instead the whole ``hexmap weights`` process (a fresh interpreter per run:
imports, kernel cache loads, read, weights, distances, write) on the same grid written once
to a temporary .vtu, without and with ``--bezier``, beside the library call
(``assign_weights`` + ``trilinear_distances`` in this process, warm) and the two writers on
the output mesh in this process: ``hexmap.write`` (the peer) and ``write_bezier``; it prints
the ratio Bézier write / plain write and the whole-process verdict against the 5 s target.
``--baseline CHECKOUT`` first times the process of another checkout's hexmap and this one's
in turn, run by run, with the load average before each run (a shared machine):

    python bench/bench_weights.py --process [--n 100] [--repeat 3] [--baseline ../base]

``--writers`` times only the two writers on OUT (``hexmap weights`` run once), each round
a fresh interpreter per checkout (this one, and ``--baseline``'s first when given, in
turn) that reads OUT and times ``hexmap.write`` then ``write_bezier`` (lz4) ``--repeat``
times: medians of wall and CPU seconds (CPU is steadier on a shared machine), the ratio
and the ratio per megabyte:

    python bench/bench_weights.py --writers [--n 100] [--repeat 3] [--rounds 4] [--baseline ../base]
"""

import argparse
import inspect
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import hexmap
from hexmap.cell.deviation import trilinear_distances
from hexmap.meshing import samples

#: The target for 1e6 cells, seconds (docs/weights.md).
TARGET_S = 2
#: The whole ``hexmap weights`` process on 1e6 cells without --bezier, seconds (issue 13).
PROCESS_TARGET_S = 5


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


def _cli(args, root=None):
    """Wall seconds of ``hexmap weights ARGS`` in a fresh interpreter (fails loudly); with
    ``root``, the hexmap of that checkout (PYTHONPATH)."""
    cmd = [sys.executable, "-m", "hexmap.cli.main", "weights", *args, "-q"]
    env = dict(os.environ)
    if root is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    t = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, cwd=tempfile.gettempdir())
    return time.perf_counter() - t


def _load():
    """The 1-minute load average (the machine is shared: quoted beside each figure)."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def alternate(src, out, repeat, baseline, extra=()):
    """``hexmap weights`` of this checkout and of ``baseline``, run by run in turn: the
    medians and each run's wall seconds with the load average before it."""
    runs = {"baseline": [], "this": []}
    for _ in range(repeat):
        for name, root in (("baseline", baseline), ("this", None)):
            load = _load()
            runs[name].append((_cli([src, "-o", out, *extra], root), load))
    for name, r in runs.items():
        print(f"  {name:9} median {statistics.median(t for t, _ in r):6.2f} s   runs "
              + ", ".join(f"{t:.2f} (load {ld:.1f})" for t, ld in r))


_WRITERS_CHILD = """
import json, os, sys, time
import hexmap
from hexmap.io.bezier import bezier_layout, write_bezier
src, d, repeat = sys.argv[1], sys.argv[2], int(sys.argv[3])
m = hexmap.read(src)
w = m.cell_data["weights"].reshape(-1, 8)
bezier_layout(m, w, skip_invalid=True)                  # warm: the sharing kernel's load
from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridWriter  # noqa: F401 (VTK's import)
out = {"plain": [], "bezier": [], "cpu_plain": [], "cpu_bezier": []}
for _ in range(repeat):
    for key, fn in (("plain", lambda: hexmap.write(d + "/p.vtu", m, compression="lz4")),
                    ("bezier", lambda: write_bezier(d + "/b.vtu", m, w, skip_invalid=True,
                                                    compression="lz4"))):
        t, c = time.perf_counter(), time.process_time()
        fn()
        out[key].append(time.perf_counter() - t)
        out["cpu_" + key].append(time.process_time() - c)
out["mb_plain"], out["mb_bezier"] = (os.path.getsize(d + f) / 1e6 for f in ("/p.vtu", "/b.vtu"))
out["load"] = os.getloadavg()[0]
out["hexmap"] = hexmap.__file__
print(json.dumps(out))
"""


def writers(n, repeat, rounds, baseline=None):
    """The ``--writers`` table (module docstring)."""
    import json
    mesh, _ = samples.projective_grid((n,) * 3, seed=0)
    roots = ([("baseline", baseline)] if baseline else []) + [("this", None)]
    runs = {name: [] for name, _ in roots}
    with tempfile.TemporaryDirectory() as tmp:
        src, out = str(Path(tmp) / "in.vtu"), str(Path(tmp) / "out.vtu")
        hexmap.write(src, mesh)
        _cli([src, "-o", out])
        for _ in range(rounds):
            for name, root in roots:
                env = dict(os.environ)
                if root is not None:
                    env["PYTHONPATH"] = os.pathsep.join(
                        [str(root), *filter(None, [env.get("PYTHONPATH")])])
                res = subprocess.run([sys.executable, "-c", _WRITERS_CHILD, out, tmp,
                                      str(repeat)], check=True, env=env, capture_output=True,
                                     text=True, cwd=tmp)     # (not this checkout's hexmap)
                runs[name].append(json.loads(res.stdout.splitlines()[-1]))
    print(f"projective grid {n}^3, OUT's two writers, {rounds} rounds x {repeat} calls (lz4)")
    for name, r in runs.items():
        med = {k: statistics.median(x for one in r for x in one[k])
               for k in ("plain", "bezier", "cpu_plain", "cpu_bezier")}
        mb_p, mb_b = r[0]["mb_plain"], r[0]["mb_bezier"]
        ratio = med["bezier"] / med["plain"]
        print(f"  {name:9} hexmap.write {med['plain']:.2f} s ({med['cpu_plain']:.2f} CPU), "
              f"write_bezier {med['bezier']:.2f} s ({med['cpu_bezier']:.2f} CPU); ratio "
              f"{ratio:.2f}, per MB {ratio * mb_p / mb_b:.2f} (files {mb_b:.0f} / {mb_p:.0f} "
              "MB); load " + ", ".join(f"{one['load']:.1f}" for one in r)
              + f"; {Path(r[0]['hexmap']).parent.parent}")


def process(n, repeat, baseline=None):
    """The ``--process`` table (module docstring)."""
    from hexmap.io.bezier import write_bezier
    from hexmap.mesh.assign import assign_weights
    mesh, _ = samples.projective_grid((n,) * 3, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        src, out, bez, again = (str(Path(tmp) / f) for f in ("in.vtu", "out.vtu", "bez.vtu",
                                                             "again.vtu"))
        hexmap.write(src, mesh)
        print(f"projective grid {n}^3: {mesh.n_cells} cells, {mesh.n_points} points "
              f"({Path(src).stat().st_size / 1e6:.0f} MB .vtu)")
        _cli([src, "-o", out])                      # warm: kernel caches, page cache
        if baseline is not None:
            _cli([src, "-o", out], baseline)
            for extra in ((), ("--bezier", bez)):
                print(f"hexmap weights{' --bezier' if extra else ''}: {baseline} against "
                      "this checkout, alternating")
                alternate(src, out, repeat, baseline, extra)
        rows = []
        med, ts, _ = timed(lambda: _cli([src, "-o", out]), repeat)
        rows.append(("hexmap weights (process)", med, ts))
        med, ts, _ = timed(lambda: _cli([src, "-o", out, "--bezier", bez]), repeat)
        rows.append(("hexmap weights --bezier (process)", med, ts))
        m = hexmap.read(src)

        def library():
            res = assign_weights(m, theorem="2")
            return res, trilinear_distances(m, res.weights)
        library()
        med, ts, (res, _) = timed(library, repeat)
        rows.append(("assign_weights + distances (library)", med, ts))
        result = hexmap.read(out)
        w = result.cell_data["weights"].reshape(-1, 8)
        med, ts, _ = timed(lambda: hexmap.write(again, result, compression="lz4"), repeat)
        rows.append(("hexmap.write of OUT, lz4 (peer)", med, ts))
        plain = med
        med, ts, _ = timed(lambda: write_bezier(bez, result, w, skip_invalid=True,
                                                compression="lz4"), repeat)
        rows.append(("write_bezier of OUT, lz4", med, ts))
        sizes = {k: Path(p).stat().st_size / 1e6 for k, p in (("out", again), ("bez", bez))}
    print(f"{'':40} {'median s':>9} {'ratio to write':>15}   runs")
    for name, t, r in rows:
        print(f"{name:40} {t:9.2f} {t / plain:15.2f}   " + " ".join(f"{x:.2f}" for x in r))
    ratio = rows[-1][1] / plain
    print(f"Bézier write / plain write: {ratio:.2f} (files {sizes['bez']:.0f} MB / "
          f"{sizes['out']:.0f} MB: {ratio * sizes['out'] / sizes['bez']:.2f} in time per MB)")
    whole = rows[0][1]
    verdict = "meets" if whole <= PROCESS_TARGET_S else "misses"
    if mesh.n_cells < 10 ** 6:
        verdict = "no verdict (the target is for 1e6 cells)"
    print(f"hexmap weights whole process median {whole:.2f} s for {mesh.n_cells} cells "
          f"({verdict} the {PROCESS_TARGET_S} s target)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="cells per axis (default 100: 1e6)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--conforming", type=int, nargs="*", default=[10, 20, 30],
                    metavar="N", help="grid sizes N (N^3 cells) for conforming_weights")
    ap.add_argument("--process", action="store_true",
                    help="time the whole hexmap weights process instead (module docstring)")
    ap.add_argument("--writers", action="store_true",
                    help="time only the two writers on OUT, a process per checkout and round")
    ap.add_argument("--rounds", type=int, default=4, help="--writers: rounds (default 4)")
    ap.add_argument("--baseline", metavar="CHECKOUT",
                    help="--process, --writers: also run the hexmap of this checkout, "
                         "alternating with this one run by run (the machine's load moves "
                         "between runs)")
    args = ap.parse_args(argv)
    if args.process:
        return process(args.n, args.repeat, args.baseline)
    if args.writers:
        return writers(args.n, args.repeat, args.rounds, args.baseline)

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

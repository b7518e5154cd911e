"""Benchmark: hexmap free-form deformation vs PyGeM's ``FFD``, same points, same run.

Run by hand (not a test)::

    python bench/bench_deform.py                       # 1e6 points, 4^3 and 8^3 lattices
    python bench/bench_deform.py --points 200000 --shapes 4 --repeats 3 --no-cli

PyGeM (https://github.com/mathLab/PyGeM, MIT) is not the package of that name on PyPI;
install it from a checkout of its repository (``pip install path/to/PyGeM``).  Without it
the hexmap figures are still printed.

Both tools deform 1e6 points uniform in the unit cube.  hexmap: a plane lattice of
``N x N x N`` cells around the cube with random plane offsets and tilts (every cell stays
in Configuration 1); the forward map locates each point (closed-form inverse of the source
lattice) and evaluates the deformed lattice's rational map; the inverse goes back through
the deformed lattice's closed-form inverse.  PyGeM: ``FFD([N, N, N])`` (N control points
per axis, Bernstein degree N - 1) with random displacements; it has no inverse.  Printed:
medians of ``--repeats`` runs, the ratios, hexmap's round-trip error relative to the object
size (its bounding-box diagonal), and the whole ``hexmap deform`` process on .npy files
(start-up, reading, lattices, writing) next to a PyGeM script doing the same work.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import hexmap
from hexmap import Deformation, PlaneLattice


def timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def lattices(n, seed=0, pad=0.05):
    """A box lattice of n^3 cells around the unit cube and a random plane edit of it."""
    rng = np.random.default_rng(seed)
    src = PlaneLattice.box((n, n, n), [-pad] * 3, [1 + pad] * 3)
    dst = src
    h = (1 + 2 * pad) / n
    for f in range(3):
        for i in range(1, n):
            dst = dst.move_plane(f, i, offset=rng.uniform(-0.2, 0.2) * h,
                                 tilt=rng.uniform(-0.1, 0.1, 3))
    dst.check()
    return src, dst


def pygem_ffd(n, seed=0, pad=0.05):
    from pygem import FFD
    ffd = FFD([n, n, n])
    ffd.box_origin = np.array([-pad] * 3)
    ffd.box_length = np.array([1 + 2 * pad] * 3)
    rng = np.random.default_rng(seed)
    for mu in (ffd.array_mu_x, ffd.array_mu_y, ffd.array_mu_z):
        mu[1:-1, 1:-1, 1:-1] = rng.uniform(-0.03, 0.03, mu[1:-1, 1:-1, 1:-1].shape)
    return ffd


def process_seconds(cmd, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


PYGEM_SCRIPT = """
import sys, numpy as np
from pygem import FFD
n, src, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
ffd = FFD([n, n, n]); ffd.box_origin = np.array([-0.05] * 3); ffd.box_length = np.array([1.1] * 3)
rng = np.random.default_rng(0)
for mu in (ffd.array_mu_x, ffd.array_mu_y, ffd.array_mu_z):
    mu[1:-1, 1:-1, 1:-1] = rng.uniform(-0.03, 0.03, mu[1:-1, 1:-1, 1:-1].shape)
np.save(out, ffd(np.load(src)))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--shapes", type=int, nargs="+", default=[4, 8])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-cli", action="store_true", help="skip the whole-process timings")
    args = ap.parse_args()
    try:
        import pygem  # noqa: F401
        have_pygem = True
    except ImportError:
        have_pygem = False
        print("PyGeM not installed: hexmap figures only (see the module docstring)")
    pts = np.random.default_rng(1).uniform(0.0, 1.0, (args.points, 3))
    size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    print(f"{args.points} points in the unit cube (object size {size:.3f}); medians of "
          f"{args.repeats}; {os.cpu_count()} CPUs; hexmap {hexmap.__version__}")
    tmp = tempfile.mkdtemp(prefix="hexmap_bench_deform_")
    np.save(os.path.join(tmp, "pts.npy"), pts)
    rows = []
    for n in args.shapes:
        src, dst = lattices(n)
        t_build, d = timed(lambda: Deformation(src, dst), 1)
        d.forward(pts[:1000])                         # JIT warm-up (cached kernels)
        d.inverse(pts[:1000])
        t_fwd, y = timed(lambda: d.forward(pts), args.repeats)
        t_inv, back = timed(lambda: d.inverse(y), args.repeats)
        err = float(np.abs(back - pts).max()) / size
        moved = float(np.abs(y - pts).max())
        print(f"\n== lattice {n}x{n}x{n} ==")
        print(f"hexmap  build {t_build:.3f} s | forward {t_fwd:.3f} s | inverse {t_inv:.3f} s | "
              f"largest displacement {moved:.3g} | round trip error {err:.2e} of object size")
        row = {"n": n, "forward": t_fwd, "inverse": t_inv, "err": err}
        if have_pygem:
            ffd = pygem_ffd(n)
            t_pg, _ = timed(lambda: ffd(pts), args.repeats)
            row["pygem"] = t_pg
            print(f"PyGeM   FFD([{n}, {n}, {n}]) forward {t_pg:.3f} s (no inverse)")
            print(f"ratio   forward {t_pg / t_fwd:.1f}x, inverse {t_pg / t_inv:.1f}x faster "
                  "than PyGeM's forward")
        if not args.no_cli:
            src_path, dst_path = os.path.join(tmp, f"src{n}.vtu"), os.path.join(tmp, f"dst{n}.vtu")
            hexmap.write(src_path, src.to_mesh())
            hexmap.write(dst_path, dst.to_mesh())
            exe = os.path.join(os.path.dirname(sys.executable), "hexmap")
            cmd = [exe, "deform", os.path.join(tmp, "pts.npy"), "--lattice", src_path, "--to",
                   dst_path, "-o", os.path.join(tmp, "out.npy"), "-q"]
            t_cli = process_seconds(cmd, args.repeats)
            t_cli_inv = process_seconds([exe, "deform", os.path.join(tmp, "out.npy"),
                                         "--lattice", src_path, "--to", dst_path, "-o",
                                         os.path.join(tmp, "back.npy"), "--inverse", "-q"],
                                        args.repeats)
            back = np.load(os.path.join(tmp, "back.npy"))
            row.update(cli=t_cli, cli_inv=t_cli_inv)
            line = (f"process hexmap deform {t_cli:.2f} s, --inverse {t_cli_inv:.2f} s (round "
                    f"trip through files {np.abs(back - pts).max() / size:.1e})")
            if have_pygem:
                t_pg_cli = process_seconds([sys.executable, "-c", PYGEM_SCRIPT, str(n),
                                            os.path.join(tmp, "pts.npy"),
                                            os.path.join(tmp, "pg.npy")], args.repeats)
                row["pygem_cli"] = t_pg_cli
                line += f"; PyGeM script {t_pg_cli:.2f} s ({t_pg_cli / t_cli:.1f}x)"
            print(line)
        rows.append(row)
    print("\nsummary (s): " + "; ".join(
        f"{r['n']}^3: hexmap fwd {r['forward']:.3f} inv {r['inverse']:.3f}"
        + (f", PyGeM {r['pygem']:.3f} ({r['pygem'] / r['forward']:.1f}x)" if "pygem" in r else "")
        for r in rows))


if __name__ == "__main__":
    main()

"""Peak memory of the searches that must stay linear: ``outside="nearest"`` and the
duplicate-point check of ``hexmap check``.

    python bench/bench_memory.py [--cells 40000] [--points 100000 1000000]

Each measurement runs in a fresh interpreter: the inputs are built, the kernels compiled on
a small batch, the peak resident size reset (``/proc/self/clear_refs``), then the call is
made and ``VmHWM - VmRSS before`` is its peak.  Nearest: ``Locator.locate`` of N points
all outside the mesh (a shell around it, 0.1 to 1 box size away) minus the same call with N
points all inside, divided by N (bytes per outside point).  Duplicates:
``Mesh.duplicate_points`` of N equal points, and of N points within the distance of each
other but not equal (every pair is a pair), with time; peak over N should be flat.
"""

import argparse
import json
import subprocess
import sys
import time

import numpy as np
from _procmem import reset_peak, status


def _measure(fn):
    reset_peak()
    before = status("VmRSS")
    t0 = time.perf_counter()
    fn()
    seconds = time.perf_counter() - t0
    return status("VmHWM") - before, seconds


def _points(kind, n, rng):
    if kind == "inside":
        return rng.uniform(0.01, 0.99, (n, 3))
    d = rng.standard_normal((n, 3))
    d /= np.abs(d).max(axis=1, keepdims=True)          # on the unit cube's surface
    return 0.5 + d * (0.5 + rng.uniform(0.1, 1.0, (n, 1)))


def one(kind, n, cells):
    rng = np.random.default_rng(0)
    if kind in ("inside", "outside"):
        import hexmap
        from hexmap.meshing.samples import box_grid
        m = round(cells ** (1 / 3))
        mesh = box_grid((m, m, m))                 # the unit cube
        loc = hexmap.Locator(mesh)
        pts = _points(kind, n, rng)
        loc.locate(_points("outside", 1000, rng), outside="nearest")     # compile, index
        peak, sec = _measure(lambda: loc.locate(pts, outside="nearest"))
        found = int((loc.locate(pts).cell_ids >= 0).sum())
        if found != (n if kind == "inside" else 0):      # the measurement would be void
            raise SystemExit(f"{kind}: {found} of {n} points found in a cell")
    else:
        from hexmap.mesh import Mesh
        from hexmap.meshing.samples import box_grid
        g = box_grid((1, 1, 1))
        pts = np.zeros((n, 3)) + 0.5
        if kind == "near":
            pts += rng.uniform(-1e-13, 1e-13, (n, 3))
        mesh = Mesh(np.vstack([g.points, pts]), g.cells)
        Mesh(np.r_[g.points, g.points[:1] + 1e-12], g.cells).duplicate_points(1e-9)  # compile
        peak, sec = _measure(lambda: mesh.duplicate_points(distance=1e-9))
    print(json.dumps({"peak": peak, "seconds": sec}))


def cli(n, cells, tmp):
    """Peak RSS (``/usr/bin/time -v``) of ``hexmap locate --outside nearest`` of N points
    inside and N outside: (inside bytes, outside bytes)."""
    import os

    import hexmap
    from hexmap.meshing.samples import box_grid
    m = round(cells ** (1 / 3))
    mesh = box_grid((m, m, m))
    hexmap.write(os.path.join(tmp, "mesh.vtu"), mesh, overwrite_protect=False)
    peaks = []
    for kind in ("inside", "outside"):
        pts = os.path.join(tmp, f"{kind}.npy")
        np.save(pts, _points(kind, n, np.random.default_rng(0)))
        out = os.path.join(tmp, f"{kind}_out.npy")
        if os.path.exists(out):
            os.remove(out)
        run = subprocess.run(["/usr/bin/time", "-v", sys.executable, "-m", "hexmap.cli.main",
                              "locate", os.path.join(tmp, "mesh.vtu"), pts, "-o", out,
                              "--outside", "nearest", "-q"], capture_output=True, text=True)
        line = [ln for ln in run.stderr.splitlines() if "Maximum resident" in ln][0]
        peaks.append(int(line.split()[-1]) * 1024)
    return peaks


def run(kind, n, cells):
    out = subprocess.run([sys.executable, __file__, "--one", kind, str(n), "--cells",
                          str(cells)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=40_000)
    ap.add_argument("--points", type=int, nargs="+", default=[100_000, 1_000_000])
    ap.add_argument("--dup-points", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    ap.add_argument("--one", nargs=2, metavar=("KIND", "N"))
    args = ap.parse_args()
    if args.one:
        return one(args.one[0], int(args.one[1]), args.cells)
    print(f"nearest: box of {round(args.cells ** (1 / 3)) ** 3:,} cells, Locator.locate("
          "outside='nearest'), peak over the call")
    for n in args.points:
        a, b = run("inside", n, args.cells), run("outside", n, args.cells)
        print(f"  {n:>9,} points: inside {a['peak'] / 1e6:7.1f} MB ({a['seconds']:.2f} s), "
              f"outside {b['peak'] / 1e6:7.1f} MB ({b['seconds']:.2f} s): "
              f"{(b['peak'] - a['peak']) / n:6.0f} B per outside point")
    import os
    import tempfile
    if os.path.exists("/usr/bin/time"):
        print("nearest: hexmap locate MESH.vtu POINTS.npy -o OUT.npy --outside nearest, peak RSS")
        with tempfile.TemporaryDirectory() as tmp:
            for n in args.points:
                a, b = cli(n, args.cells, tmp)
                print(f"  {n:>9,} points: inside {a / 1e6:7.1f} MB, outside {b / 1e6:7.1f} MB: "
                      f"{(b - a) / n:6.0f} B per outside point")
    print("duplicate points: Mesh.duplicate_points(distance=1e-9)")
    for kind in ("equal", "near"):
        for n in args.dup_points:
            r = run(kind, n, args.cells)
            print(f"  {kind:>5} {n:>9,} points: peak {r['peak'] / 1e6:7.1f} MB "
                  f"({r['peak'] / n:5.0f} B per point), {r['seconds']:.2f} s")


if __name__ == "__main__":
    main()

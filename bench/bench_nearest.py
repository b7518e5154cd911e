"""Benchmark: the cost per outside point of ``locate --outside nearest`` (run by hand).

    python bench/bench_nearest.py --baseline-checkout OLD     # OLD: a checkout of aa156c0
    python bench/bench_nearest.py --baseline-checkout OLD --before-checkout PREV --no-kdtree

Issue 13 measured ~2 ms per outside point (2465 outside points of a mesh of tens of
thousands of hexes: 5.1-5.8 s, against 0.08 s for 33k inside points) on the code of commit
aa156c0.  This script times, in one run, on one mesh and the same points:

- ``baseline``: the code of ``--baseline-checkout`` (its own ``hexmap``, run in
  subprocesses with ``PYTHONPATH`` set to that checkout; the issue's figure is of aa156c0),
- ``before`` (with ``--before-checkout``): another checkout, e.g. the commit before a change,
- ``current``: this checkout (the box-tree search, ``Locator._nearest``),
- ``kdtree``: this checkout with ``Locator._nearest`` replaced by ``_nearest_numpy``, the
  k-d tree of centroids and numpy distances kept as the reference,

each ``--repeats`` times, alternately, in two ways: the library call in a process that has
read the mesh and built the Locator (``kernel``: ``Locator.locate(points,
outside="nearest")``, after one untimed call that builds the search's lazy structures
and loads the compiled kernels), and the whole ``hexmap locate MESH POINTS -o OUT.npy
--outside nearest`` process (``cli wall``: wall time, start-up, read, index and write
included; ``cli locate phase``: the ``seconds.locate`` of its ``--json`` report, the same
run without start-up, read, index and write, whose noise of a second or so hides a few
hundred milliseconds of search).  The point sets: ``inside`` (only points inside the mesh), ``near`` (the same
plus points just outside, like the issue's mix: in the mesh's box grown by 8% of its span,
a median ~5 cells from the mesh), ``far`` (the same inside points plus points up to ``1e3``
mesh spans away) and ``surface`` (the same plus as many points as ``near`` within a third of
a cell of the boundary: mesh vertices moved at random).  Cost per outside point = (median time of a set -
median time of ``inside``) / its outside count; ratios against ``current`` printed.
The cell ids (and the CLI's output files) of every variant are checked against
``current``'s: the same cell, or the same distance within 1e-12 relative (a tie).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Run with PYTHONPATH=<checkout>: the old checkouts keep the CLI package in ``cli/``
#: (installed as ``hexmap.cli`` by their pyproject's package-dir), so it is mapped by hand.
PRELUDE = """
import importlib.util, os, sys
root = os.environ["PYTHONPATH"].split(os.pathsep)[0]
if not os.path.isdir(os.path.join(root, "hexmap", "cli")) and \\
        os.path.isfile(os.path.join(root, "cli", "__init__.py")):
    import hexmap
    spec = importlib.util.spec_from_file_location(
        "hexmap.cli", os.path.join(root, "cli", "__init__.py"),
        submodule_search_locations=[os.path.join(root, "cli")])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["hexmap.cli"] = mod
    spec.loader.exec_module(mod)
    hexmap.cli = mod
def use_kdtree():
    from hexmap.query import locator
    locator.Locator._nearest = locator.Locator._nearest_numpy
"""

KERNEL = PRELUDE + """
import time, numpy as np, hexmap
mesh_path, kd, inner, out, *sets = sys.argv[1:]
if kd == "1":
    use_kdtree()
loc = hexmap.Locator(hexmap.read(mesh_path))
pts = {s: np.load(s + ".npy") for s in sets}
for s in sets:
    loc.locate(pts[s], outside="nearest")      # lazy trees, kernels loaded: not timed
times = {s: [] for s in sets}
for _ in range(int(inner)):                     # the sets alternately
    for s in sets:
        t = time.perf_counter()
        res = loc.locate(pts[s], outside="nearest")
        times[s].append(time.perf_counter() - t)
        np.savez(out + "_" + os.path.basename(s) + ".npz", cell=res.cell_ids,
                 dist=res.distance)
print(" ".join(f"{s}={sorted(times[s])[len(times[s]) // 2]!r}" for s in sets))
"""

CLI = PRELUDE + """
kd, *argv = sys.argv[1:]
if kd == "1":
    use_kdtree()
from hexmap.cli.main import main
sys.exit(main(argv))
"""


def make_inputs(tmp, shape, n_in, n_out, n_far, seed):
    """The mesh file and the three point sets (``.npy``), written with this checkout."""
    import hexmap
    from hexmap.meshing.samples import projective_grid
    mesh, _ = projective_grid((shape,) * 3, seed=seed)
    mesh_path = os.path.join(tmp, "mesh.vtu")
    hexmap.write(mesh_path, mesh)
    loc = hexmap.Locator(mesh)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    span = hi - lo
    rng = np.random.default_rng(seed)
    inside, outside = [], []
    while sum(map(len, inside)) < n_in or sum(map(len, outside)) < n_out:
        p = rng.uniform(lo - 0.08 * span, hi + 0.08 * span, (4 * (n_in + n_out), 3))
        ok = loc.locate(p).cell_ids >= 0
        inside.append(p[ok])
        outside.append(p[~ok])
    inside = np.concatenate(inside)[:n_in]
    outside = np.concatenate(outside)[:n_out]
    # points within ~a third of a cell of the boundary: mesh vertices moved at random,
    # those that left the mesh
    ext = np.median(np.ptp(mesh.corners, axis=1).max(axis=1))
    surface = []
    while sum(map(len, surface)) < n_out:
        p = mesh.points[rng.integers(0, mesh.n_points, 4 * n_out)] \
            + rng.uniform(-ext / 3, ext / 3, (4 * n_out, 3))
        surface.append(p[loc.locate(p).cell_ids < 0])
    surface = np.concatenate(surface)[:n_out]
    d = rng.normal(size=(n_far, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    centre = 0.5 * (lo + hi)
    far = centre + d * np.linalg.norm(span) * rng.uniform(1.0, 1e3, (n_far, 1))
    sets = {"inside": inside,
            "near": rng.permutation(np.vstack([inside, outside])),
            "far": rng.permutation(np.vstack([inside, far])),
            "surface": rng.permutation(np.vstack([inside, surface]))}
    for name, p in sets.items():
        np.save(os.path.join(tmp, name + ".npy"), p)
    return mesh_path, mesh.n_cells, {k: len(v) - n_in for k, v in sets.items()}


def agree(a_cell, a_dist, b_cell, b_dist):
    """Same cells, or the same distance within 1e-12 relative where they differ (ties)."""
    diff = a_cell != b_cell
    if not diff.any():
        return True, 0
    da, db = a_dist[diff], b_dist[diff]
    tie = np.abs(da - db) <= 1e-12 * np.maximum(np.abs(da), np.abs(db))
    return bool(tie.all()), int(diff.sum())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-checkout", default="", metavar="PATH",
                    help="a source tree timed as 'baseline' (e.g. `git worktree add OLD "
                         "aa156c0`); default: none")
    ap.add_argument("--before-checkout", default="", metavar="PATH",
                    help="another source tree timed as 'before' (e.g. the commit before a "
                         "change); default: none")
    ap.add_argument("--no-kdtree", action="store_true",
                    help="leave out the k-d tree reference (~1 ms a point)")
    ap.add_argument("--shape", type=int, default=30, help="cells per axis (default 30: 27,000)")
    ap.add_argument("--inside", type=int, default=33_000)
    ap.add_argument("--outside", type=int, default=2_500, help="points just outside ('near')")
    ap.add_argument("--far", type=int, default=250, help="points up to 1e3 spans away")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--inner", type=int, default=3,
                    help="timed calls per set in each kernel process (their median)")
    ap.add_argument("--only", choices=("kernel", "cli"), default=None)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    who = {"current": (HERE, "0")} if args.no_kdtree else \
        {"current": (HERE, "0"), "kdtree": (HERE, "1")}
    for name, path in (("before", args.before_checkout), ("baseline", args.baseline_checkout)):
        if not path:
            continue
        root = os.path.abspath(path)
        if not os.path.isfile(os.path.join(root, "hexmap", "__init__.py")):
            sys.exit(f"--{name}-checkout {path}: no hexmap/__init__.py there; give a checkout "
                     f"of the repository (git worktree add PATH REV).")
        who = {name: (root, "0"), **who}
    with tempfile.TemporaryDirectory() as tmp:
        mesh_path, n_cells, n_outside = make_inputs(tmp, args.shape, args.inside,
                                                    args.outside, args.far, args.seed)
        print(f"{n_cells} cells; {args.inside} inside points; near: +{n_outside['near']} "
              f"just outside; far: +{n_outside['far']} up to 1e3 spans away; surface: "
              f"+{n_outside['surface']} within a third of a cell of the boundary; "
              f"{args.repeats} alternating runs, medians", flush=True)
        sets = ("inside", "near", "far", "surface")
        paths = [os.path.join(tmp, s) for s in sets]

        def env(root):
            return dict(os.environ, PYTHONPATH=root)

        def report(kind, times, answers):
            cost = {}
            for w in times:
                med = {s: statistics.median(times[w][s]) for s in sets}
                cost[w] = {s: (med[s] - med["inside"]) / n_outside[s] for s in sets[1:]}
                print(f"{kind} {w:>8}: " + ", ".join(f"{s} {med[s]:.3f} s" for s in sets)
                      + "; per outside point: " + ", ".join(
                          f"{s} {cost[w][s] * 1e6:.1f} us" for s in sets[1:]), flush=True)
            for w in times:
                if w != "current":
                    print(f"{kind} {w}/current per outside point: " + ", ".join(
                        f"{s} {cost[w][s] / cost['current'][s]:.1f}x" for s in sets[1:]))
            for w, (ok, n) in answers.items():
                print(f"{kind} {w}: same nearest cells as current: {ok}"
                      + (f" ({n} differ, all ties within 1e-12)" if n and ok else ""))

        if args.only != "cli":
            times = {w: {s: [] for s in sets} for w in who}
            for _ in range(args.repeats):
                for w, (root, kd) in who.items():
                    line = subprocess.run(
                        [sys.executable, "-c", KERNEL, mesh_path, kd, str(args.inner),
                         os.path.join(tmp, w),
                         *paths], env=env(root), capture_output=True, text=True, cwd=tmp)
                    if line.returncode:
                        sys.exit(f"{w}: the kernel run failed:\n{line.stderr}")
                    for item in line.stdout.split():
                        s, t = item.split("=")
                        times[w][os.path.basename(s)].append(float(t))
            report("kernel", times, _answers(who, sets, os.path.join(tmp, "{w}_{s}.npz"),
                                             "cell", "dist"))

        if args.only != "kernel":
            times = {w: {s: [] for s in sets} for w in who}
            phase = {w: {s: [] for s in sets} for w in who}
            for w, (root, kd) in who.items():      # one untimed run each: numba caches
                subprocess.run([sys.executable, "-c", CLI, kd, "locate", mesh_path,
                                paths[0] + ".npy", "-o", os.path.join(tmp, "warm.npy"),
                                "--outside", "nearest", "-q"], env=env(root),
                               capture_output=True, cwd=tmp)
                os.remove(os.path.join(tmp, "warm.npy"))
            for r in range(args.repeats):
                for w, (root, kd) in who.items():
                    for s, p in zip(sets, paths):
                        out = os.path.join(tmp, f"cli_{w}_{s}.npy")
                        if os.path.exists(out):
                            os.remove(out)
                        t = time.perf_counter()
                        run = subprocess.run([sys.executable, "-c", CLI, kd, "locate",
                                              mesh_path, p + ".npy", "-o", out, "--outside",
                                              "nearest", "-q", "--json"], env=env(root),
                                             capture_output=True, text=True, cwd=tmp)
                        times[w][s].append(time.perf_counter() - t)
                        if not run.returncode:
                            phase[w][s].append(json.loads(run.stdout)["seconds"]["locate"])
                        if run.returncode:
                            sys.exit(f"{w}: hexmap locate failed ({run.returncode}):\n"
                                     f"{run.stderr}")
            report("cli wall", times, _answers(who, sets, os.path.join(tmp, "cli_{w}_{s}.npy"),
                                               "cell_id", "distance"))
            report("cli locate phase", phase, {})


def _answers(who, sets, pattern, cell, dist):
    """Per variant other than ``current``: (all agree, ties) against ``current``'s answers,
    over the point sets with outside points (files ``pattern.format(w=..., s=...)``)."""
    answers = {}
    for w in who:
        if w == "current":
            continue
        res = [True, 0]
        for s in sets[1:]:
            a = np.load(pattern.format(w=w, s=s))
            b = np.load(pattern.format(w="current", s=s))
            ok, n = agree(a[cell], a[dist], b[cell], b[dist])
            res = [res[0] and ok, res[1] + n]
        answers[w] = tuple(res)
    return answers


if __name__ == "__main__":
    main()

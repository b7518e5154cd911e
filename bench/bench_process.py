"""Benchmark: ``hexmap transfer`` / ``hexmap locate`` as whole processes vs pyvista scripts.

Run by hand (not a test)::

    python bench/bench_process.py                       # 43k hexes, 1e6 points, 3 repeats
    python bench/bench_process.py --points 200000 --verbs transfer --formats .vtp

Everything is a subprocess timed from start to exit (imports, reading, index build, the
kernel, writing): these are *whole-process* figures.  The peers are the equivalent pyvista
scripts (``PEERS`` below): ``transfer`` = read both files, ``points.sample(mesh)`` (VTK's
probe filter), save; ``locate`` = read both files, ``mesh.find_containing_cell(points)``
(``vtkStaticCellLocator``), save the ids.  Medians of ``--repeats`` runs, the ratio peer/hexmap printed
in the same run (>1: hexmap faster).  The hexmap runs also print their own phase times
(``--json`` seconds), so the split between read+index, kernel and write is visible.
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

PEERS = {
    "transfer": """
import sys, pyvista as pv
mesh = pv.read(sys.argv[1]); pts = pv.read(sys.argv[2])
pts.sample(mesh).save(sys.argv[3])
""",
    "locate": """
import sys, pyvista as pv
mesh = pv.read(sys.argv[1]); pts = pv.read(sys.argv[2])
pts.point_data["cell_id"] = mesh.find_containing_cell(pts.points)
pts.save(sys.argv[3])
""",
}


def make_inputs(folder, shape, n_points, seed=0):
    """A projective grid with an affine point field and a cell field (.vtu), and points
    uniform in its bounding box (.vtp and .npy)."""
    import pyvista as pv

    import hexmap
    from hexmap.meshing.samples import projective_grid

    mesh, _ = projective_grid(shape)
    mesh = mesh.copy(point_data={"f": mesh.points @ np.array([[1.0, -2.0, 3.0]]).T[:, 0]},
                     cell_data={"c": np.arange(mesh.n_cells, dtype=np.float64)})
    mesh_path = os.path.join(folder, "mesh.vtu")
    hexmap.write(mesh_path, mesh)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = np.random.default_rng(seed).uniform(lo, hi, (n_points, 3))
    pv.PolyData(pts).save(os.path.join(folder, "points.vtp"))
    np.save(os.path.join(folder, "points.npy"), pts)
    return mesh_path, mesh.n_cells


def timed_run(cmd, env, cwd):
    t = time.perf_counter()
    # cwd: a folder with no hexmap in it (``python -m`` puts the cwd first on sys.path)
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    wall = time.perf_counter() - t
    if proc.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    return wall, proc.stdout


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shape", type=int, default=35, help="grid cells per side (35: 42875)")
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--verbs", default="transfer,locate")
    ap.add_argument("--formats", default=".vtp,.npy", help="output formats of the hexmap runs")
    ap.add_argument("--extra", default="", help="extra hexmap options, e.g. '--compression lz4'")
    ap.add_argument("--old", metavar="CHECKOUT",
                    help="also time the hexmap of another checkout (e.g. the main branch) "
                         "on .vtp, with its default options: old vs new in the same run")
    args = ap.parse_args(argv)
    env = dict(os.environ)
    hexmap_exe = [sys.executable, "-m", "hexmap.cli.main"]
    with tempfile.TemporaryDirectory() as tmp:
        mesh_path, n_cells = make_inputs(tmp, (args.shape,) * 3, args.points)
        pts_vtp = os.path.join(tmp, "points.vtp")
        print(f"{n_cells} hexahedra, {args.points} points; whole-process seconds, medians of "
              f"{args.repeats} (peer/hexmap > 1: hexmap faster)")
        for verb in args.verbs.split(","):
            script = os.path.join(tmp, f"peer_{verb}.py")
            with open(script, "w") as fh:
                fh.write(PEERS[verb])
            runs = {}
            cmds = {"pyvista": [sys.executable, script, mesh_path, pts_vtp,
                                os.path.join(tmp, "peer.vtp")]}
            for fmt in args.formats.split(","):
                inp = pts_vtp if fmt == ".vtp" else os.path.join(tmp, "points.npy")
                cmds[f"hexmap {fmt}"] = hexmap_exe + [verb, mesh_path, inp, "-o",
                                                      os.path.join(tmp, "out" + fmt),
                                                      "--json", "-q"] + args.extra.split()
            envs = {}
            if args.old:
                cmds["old hexmap .vtp"] = hexmap_exe + [verb, mesh_path, pts_vtp, "-o",
                                                        os.path.join(tmp, "old.vtp"), "--json",
                                                        "-q"]
                envs["old hexmap .vtp"] = dict(env, PYTHONPATH=os.path.abspath(args.old))
            for _ in range(args.repeats):          # interleaved: same load for each tool
                for name, cmd in cmds.items():
                    wall, out = timed_run(cmd, envs.get(name, env), tmp)
                    runs.setdefault(name, []).append(wall)
                    if name != "pyvista":
                        runs.setdefault(name + " phases", []).append(json.loads(out)["seconds"])
            peer = statistics.median(runs["pyvista"])
            print(f"\n{verb}: pyvista script {peer:.2f} s")
            for name in cmds:
                if name == "pyvista":
                    continue
                med = statistics.median(runs[name])
                phases = runs[name + " phases"]
                split = ", ".join(f"{k} {statistics.median(p[k] for p in phases):.2f}"
                                  for k in phases[0])
                print(f"  {name}: {med:.2f} s  ratio {peer / med:.2f}x  ({split}; "
                      f"runs {', '.join(f'{w:.2f}' for w in runs[name])})")


if __name__ == "__main__":
    main()

"""Benchmark: the warm first call, ``Locator`` + ``locate`` in a new process (run by hand).

    python bench/bench_first_call.py [--repeat 5] [--points 50]

Each run is a fresh interpreter (numba's cache already warm, as after any earlier run)
that times, in itself: ``import hexmap`` (with numpy), building the mesh in memory, the
``Locator`` build and one ``locate`` of ``--points`` random points; and whether numba was
imported.  Engines: ``auto`` (the default: numpy below ``SMALL_CELLS`` cells and
``SMALL_POINTS`` points) and ``numba`` (the kernels; their first call pays numba's import
and the cache load).  The peer, in the same run: VTK's ``vtkStaticCellLocator`` build and
``FindCell`` of the same points, imports timed apart.  Meshes: a 64-cell box grid and a
1000-cell projective grid.  Medians over ``--repeat`` runs, the runs of the engines
alternating.  The goal (issue 13): Locator + locate <= 0.2 s.

``--cli`` times whole ``hexmap locate`` processes instead (``/usr/bin/time``'s view: start,
imports, reading the ``.vtu`` and ``.csv``, locating, writing the ``.csv``) on a
1000-cell projective grid and ``--points`` points, without and with ``--outside nearest``,
beside the same command in a process that has loaded the kernels first (what every run
paid before small CLI jobs ran in numpy) and the peer, a pyvista script (``pv.read``,
``find_containing_cell``, ``np.savetxt``); medians of ``--repeat``, wall and CPU:

    python bench/bench_first_call.py --cli [--repeat 5] [--points 50]
"""

import argparse
import json
import statistics
import subprocess
import sys

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import hexmap
t1 = time.perf_counter()
from hexmap.meshing.samples import box_grid, projective_grid
kind, engine, k = sys.argv[1], sys.argv[2], int(sys.argv[3])
mesh = box_grid((4, 4, 4)) if kind == "box" else projective_grid((10, 10, 10))[0]
lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
pts = np.random.default_rng(0).uniform(lo, hi, (k, 3))
t2 = time.perf_counter()
loc = hexmap.Locator(mesh, engine=engine)
t3 = time.perf_counter()
res = loc.locate(pts)
t4 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "build": t3 - t2, "locate": t4 - t3,
                  "numba": "numba" in sys.modules, "found": int((res.cell_ids >= 0).sum())}))
"""

VTK_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
from vtkmodules.vtkCommonCore import vtkPoints
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkStaticCellLocator, vtkUnstructuredGrid, VTK_HEXAHEDRON
from vtkmodules.vtkCommonCore import vtkIdList
from hexmap.meshing.samples import box_grid, projective_grid
t1 = time.perf_counter()
kind, k = sys.argv[1], int(sys.argv[2])
mesh = box_grid((4, 4, 4)) if kind == "box" else projective_grid((10, 10, 10))[0]
lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
pts = np.random.default_rng(0).uniform(lo, hi, (k, 3))
grid = vtkUnstructuredGrid()
vp = vtkPoints()
vp.SetData(numpy_to_vtk(mesh.points, deep=True))
grid.SetPoints(vp)
ca = vtkCellArray()
conn = np.hstack([np.full((mesh.n_cells, 1), 8), mesh.cells]).ravel()
ca.SetCells(mesh.n_cells, numpy_to_vtkIdTypeArray(conn.astype(np.int64), deep=True))
grid.SetCells(VTK_HEXAHEDRON, ca)
t2 = time.perf_counter()        # the build alone: hexmap's Mesh is made before its clock too
loc = vtkStaticCellLocator()
loc.SetDataSet(grid)
loc.BuildLocator()
t3 = time.perf_counter()
found = [loc.FindCell(p) for p in pts]
t4 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "build": t3 - t2, "locate": t4 - t3, "numba": False,
                  "found": sum(c >= 0 for c in found)}))
"""


def _run(code, args):
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


PV_SCRIPT = r"""
import sys
import numpy as np
import pyvista as pv
grid = pv.read(sys.argv[1])
pts = np.loadtxt(sys.argv[2], delimiter=",", skiprows=1)
np.savetxt(sys.argv[3], grid.find_containing_cell(pts), fmt="%d")
"""

CLI_KERNELS = ("import sys\nimport hexmap.query._kernels\nfrom hexmap.cli.main import main\n"
               "sys.exit(main(sys.argv[1:]))\n")


def _timed(cmd, cwd):
    """``(wall, cpu)`` seconds of one process (its children's CPU included)."""
    import os
    import time
    before = os.times()
    t = time.perf_counter()
    run = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = os.times()
    if run.returncode not in (0, 1):
        raise SystemExit(f"{cmd}: exit {run.returncode}\n{run.stderr[-2000:]}")
    return wall, (after.children_user - before.children_user
                  + after.children_system - before.children_system)


def cli(args):
    import shutil
    import tempfile
    from pathlib import Path

    import numpy as np

    import hexmap
    from hexmap.meshing.samples import projective_grid
    tmp = Path(tempfile.mkdtemp())
    try:
        mesh, _ = projective_grid((10, 10, 10))
        hexmap.write(tmp / "m.vtu", mesh)
        lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
        span = hi - lo
        pts = np.random.default_rng(0).uniform(lo - 0.05 * span, hi + 0.05 * span,
                                               (args.points, 3))
        np.savetxt(tmp / "p.csv", pts, delimiter=",", header="x,y,z", comments="")
        exe = shutil.which("hexmap") or "hexmap"
        base = ["m.vtu", "p.csv", "-o", "o.csv", "-q"]
        cases = {
            "hexmap locate": [exe, "locate", *base],
            "  (kernels loaded)": [sys.executable, "-c", CLI_KERNELS, "locate", *base],
            "hexmap locate --outside nearest": [exe, "locate", *base, "--outside", "nearest"],
            "  (kernels loaded) ": [sys.executable, "-c", CLI_KERNELS, "locate", *base,
                                    "--outside", "nearest"],
            "pyvista script": [sys.executable, "-c", PV_SCRIPT, "m.vtu", "p.csv", "pv.csv"],
        }
        for cmd in cases.values():                   # caches warm (numba, the OS's files)
            _timed(cmd, tmp)
        times = {name: [] for name in cases}
        for _ in range(args.repeat):
            for name, cmd in cases.items():
                times[name].append(_timed(cmd, tmp))
        print(f"whole processes, 1000-cell projective grid (.vtu), {args.points} points "
              f"(.csv), medians of {args.repeat}:")
        med = {name: (statistics.median(w for w, _ in ts), statistics.median(c for _, c in ts))
               for name, ts in times.items()}
        for name, (w, c) in med.items():
            print(f"  {name:>34}: wall {w:.3f} s, CPU {c:.3f} s")
        pv_wall = med["pyvista script"][0]
        for name in ("hexmap locate", "hexmap locate --outside nearest"):
            print(f"  {name}: {pv_wall / med[name][0]:.2f}x the pyvista script's speed (wall)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--points", type=int, default=50)
    ap.add_argument("--cli", action="store_true", help="whole hexmap locate processes")
    args = ap.parse_args()
    if args.cli:
        return cli(args)
    k = str(args.points)
    for kind in ("box", "projective"):
        _run(CHILD, [kind, "numba", k])                 # the numba cache warm, as promised
        runs = {"auto": [], "numba": [], "vtk": []}
        for _ in range(args.repeat):
            runs["auto"].append(_run(CHILD, [kind, "auto", k]))
            runs["numba"].append(_run(CHILD, [kind, "numba", k]))
            runs["vtk"].append(_run(VTK_CHILD, [kind, k]))
        print(f"{kind} grid ({64 if kind == 'box' else 1000} cells), {k} points, medians of "
              f"{args.repeat} new processes:")
        first = {}
        for name, rs in runs.items():
            med = {key: statistics.median(r[key] for r in rs)
                   for key in ("import", "build", "locate")}
            first[name] = statistics.median(r["build"] + r["locate"] for r in rs)
            label = "vtkStaticCellLocator" if name == "vtk" else f"hexmap engine={name}"
            print(f"  {label:>22}: import {med['import']:.3f} s, build {med['build']:.4f} s, "
                  f"locate {med['locate']:.4f} s; first call {first[name]:.4f} s"
                  + (f" (numba imported: {rs[0]['numba']})" if name != "vtk" else ""))
        found = {name: {r["found"] for r in rs} for name, rs in runs.items()}
        assert len(set().union(*found.values())) == 1, f"engines disagree: {found}"
        print(f"  first call: numba / auto {first['numba'] / first['auto']:.1f}x, "
              f"vtk / auto {first['vtk'] / first['auto']:.2f}x; goal auto <= 0.2 s: "
              f"{'met' if first['auto'] <= 0.2 else 'missed'}")


if __name__ == "__main__":
    main()

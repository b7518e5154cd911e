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
t2 = time.perf_counter()
grid = vtkUnstructuredGrid()
vp = vtkPoints()
vp.SetData(numpy_to_vtk(mesh.points, deep=True))
grid.SetPoints(vp)
ca = vtkCellArray()
conn = np.hstack([np.full((mesh.n_cells, 1), 8), mesh.cells]).ravel()
ca.SetCells(mesh.n_cells, numpy_to_vtkIdTypeArray(conn.astype(np.int64), deep=True))
grid.SetCells(VTK_HEXAHEDRON, ca)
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


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--points", type=int, default=50)
    args = ap.parse_args()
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

"""Run by tests/test_paraview.py in ParaView's own Python: ``pvpython pvpython_filters.py DIR``.

Loads the hexmap plugin, runs each filter through ``paraview.simple`` on the files in DIR
(written by the test: ``linear.vtu``, ``bezier.vtu``, ``bezier_far.vtu``, ``points.vtp``,
``warped.vtu``) and ParaView's own
probes (Resample With Dataset over all points, Probe Location at single points) on the
same inputs, and saves every result array to ``DIR/paraview.npz`` for the test to compare
with the library.  Records which modules were loaded (no pip vtk or pyvista allowed).
"""

import json
import sys
from pathlib import Path

import numpy as np
from paraview import servermanager as sm
from paraview import simple
from vtkmodules.util.numpy_support import vtk_to_numpy

import hexmap.paraview

#: Points probed one at a time with ParaView's Probe Location (it takes one point source).
N_PROBE_LOCATION = 12


def arrays(data, kind):
    """name -> numpy copy of the named numeric arrays of a fetched dataset's point or cell data."""
    attrs = data.GetPointData() if kind == "point" else data.GetCellData()
    out = {}
    for i in range(attrs.GetNumberOfArrays()):
        arr = attrs.GetArray(i)
        if arr is not None:
            out[arr.GetName()] = np.array(vtk_to_numpy(arr))
    return out


def field_strings(data, name):
    arr = data.GetFieldData().GetAbstractArray(name)
    return [arr.GetValue(i) for i in range(arr.GetNumberOfValues())]


def main(folder):
    folder = Path(folder)
    ns = {}
    hexmap.paraview.load_plugin(ns)      # the filters: paraview.simple functions, and in ns
    out = {"loaded": np.array(sorted(ns))}
    linear = simple.XMLUnstructuredGridReader(FileName=[str(folder / "linear.vtu")])
    bezier = simple.XMLUnstructuredGridReader(FileName=[str(folder / "bezier.vtu")])
    bezier_far = simple.XMLUnstructuredGridReader(FileName=[str(folder / "bezier_far.vtu")])
    points = simple.XMLPolyDataReader(FileName=[str(folder / "points.vtp")])

    check = simple.hexmapCheck(Input=linear, Quality=1)
    data = sm.Fetch(check)
    for name, values in arrays(data, "cell").items():
        out[f"check/{name}"] = values
    out["check/report"] = np.array(field_strings(data, "hexmap_report"))

    for strategy in ("closest", "conforming"):
        weights = simple.hexmapWeights(Input=linear, Strategy=strategy, BezierOutput=0)
        for name, values in arrays(sm.Fetch(weights), "cell").items():
            out[f"weights_{strategy}/{name}"] = values
    bez_out = sm.Fetch(simple.hexmapWeights(Input=linear, Strategy="conforming", BezierOutput=1))
    out["weights_bezier/types"] = np.array([bez_out.GetCellType(i)
                                            for i in range(bez_out.GetNumberOfCells())])
    out["weights_bezier/RationalWeights"] = np.array(
        vtk_to_numpy(bez_out.GetPointData().GetRationalWeights()))

    for name, source in (("linear", linear), ("bezier", bezier), ("bezier_far", bezier_far)):
        probe = sm.Fetch(simple.hexmapProbe(Input=source, Probe=points))
        out[f"probe_{name}/class"] = np.array(probe.GetClassName())
        for key, values in arrays(probe, "point").items():
            out[f"probe_{name}/{key}"] = values
        resampled = sm.Fetch(simple.ResampleWithDataset(SourceDataArrays=source,
                                                         DestinationMesh=points))
        for key, values in arrays(resampled, "point").items():
            out[f"resample_{name}/{key}"] = values
        pts = vtk_to_numpy(sm.Fetch(points).GetPoints().GetData())
        single = []
        for p in pts[:N_PROBE_LOCATION]:
            loc = simple.ProbeLocation(Input=source, ProbeType="Fixed Radius Point Source")
            loc.ProbeType.Center = [float(x) for x in p]
            loc.ProbeType.NumberOfPoints = 1
            loc.ProbeType.Radius = 0.0
            got = arrays(sm.Fetch(loc), "point")
            single.append([got["f"][0], got["vtkValidPointMask"][0]])
            simple.Delete(loc)
        out[f"probe_location_{name}"] = np.array(single, dtype=np.float64)

    # The lattice pair linear -> linear moved: the points move as hexmap.deform moves them.
    moved = simple.XMLUnstructuredGridReader(FileName=[str(folder / "moved.vtu")])
    deformed = sm.Fetch(simple.hexmapDeform(Input=points, Source=linear, Target=moved))
    out["deform/points"] = np.array(vtk_to_numpy(deformed.GetPoints().GetData()))
    out["deform/cell_id"] = arrays(deformed, "point")["hexmap_cell_id"]

    # A mesh with nonplanar cells: probed (those cells take the trilinear map).
    warped = simple.XMLUnstructuredGridReader(FileName=[str(folder / "warped.vtu")])
    probed = sm.Fetch(simple.hexmapProbe(Input=warped, Probe=points))
    out["warped_probe_points"] = np.array(probed.GetNumberOfPoints())
    got = arrays(probed, "point")
    out["warped_probe/valid"] = got["valid"]
    out["warped_probe/exact"] = got["exact"]
    # A mesh with an inverted cell: the Probe fails with hexmap's message, not a traceback.
    inverted = simple.XMLUnstructuredGridReader(FileName=[str(folder / "inverted.vtu")])
    failed = simple.hexmapProbe(Input=inverted, Probe=points)
    failed.UpdatePipeline()
    out["failed_probe_points"] = np.array(sm.Fetch(failed).GetNumberOfPoints())

    loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("vtk", "pyvista", "vtkmodules"))
    out["modules"] = np.array(json.dumps({
        "pyvista": "pyvista" in sys.modules,
        "vtkmodules": sys.modules["vtkmodules"].__file__,
        "paraview": str(simple.GetParaViewVersion()),
        "n_vtk_modules": len(loaded)}))
    np.savez(folder / "paraview.npz", **out)


if __name__ == "__main__":
    main(sys.argv[1])

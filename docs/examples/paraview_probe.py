"""hexmap in ParaView: weights, rational Bézier cells and an exact probe (run with pvpython).

    pvpython docs/examples/paraview_probe.py OUT_DIR [--screenshot docs/images/paraview_probe.png]

Loads the hexmap plugin, reads ``data/projective_grid.vtu`` (120 planar-faced hexahedra,
point field ``temperature = 20 + 5x - 3y + 2z``), runs **hexmap Check** and **hexmap
Weights** (conforming weights, rational Bézier output), writes the grid with weights far
from 1 as a rational Bézier file, and probes its rational cells along a line and on a plane
with **hexmap Probe** and, for comparison, with ParaView's own **Resample With Dataset**.  The field is affine, so the exact value at every inside point is known:
the script writes ``OUT_DIR/paraview_probe.json`` with both probes' errors and valid counts
(``tests/test_paraview.py`` runs it and checks them) and, with ``--screenshot``, renders the
plane probe and a plot of both probes along the line.
"""

import argparse
import json
from pathlib import Path

import numpy as np
from paraview import servermanager as sm
from paraview import simple
from vtkmodules.util.numpy_support import vtk_to_numpy

import hexmap.paraview
from hexmap import assign_weights
from hexmap.io.bezier import write_bezier
from hexmap.io.vtkgrid import grid_to_mesh

DATA = Path(__file__).resolve().parents[2] / "data"


def temperature(points):
    """The file's field, an affine function: its exact value anywhere."""
    return 20 + 5 * points[:, 0] - 3 * points[:, 1] + 2 * points[:, 2]


def fetch(proxy, name, mask):
    data = sm.Fetch(proxy)
    pts = vtk_to_numpy(data.GetPoints().GetData()).astype(np.float64)   # the Line is float32
    pd = data.GetPointData()
    return pts, vtk_to_numpy(pd.GetArray(name)), vtk_to_numpy(pd.GetArray(mask)).astype(bool)


def main(out_dir, screenshot=None):
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    hexmap.paraview.load_plugin()           # adds simple.hexmapCheck, hexmapWeights, hexmapProbe
    mesh = simple.XMLUnstructuredGridReader(FileName=[str(DATA / "projective_grid.vtu")])
    check = simple.hexmapCheck(Input=mesh)
    n_config1 = int(vtk_to_numpy(sm.Fetch(check).GetFieldData().GetArray("n_config1_cells"))[0])
    # hexmap Weights: conforming weights (one per point), one connected rational volume.
    conforming = sm.Fetch(simple.hexmapWeights(Input=mesh, Strategy="conforming",
                                               BezierOutput=1))
    # A rational Bézier file whose weights are far from 1 (corner weights 1 .. 64), written
    # with the library, which runs in ParaView's Python too.
    hex_mesh, _ = grid_to_mesh(sm.Fetch(mesh), source="projective_grid.vtu")
    weights = assign_weights(hex_mesh, strategy="explicit", free=(1.0, 2.0, 4.0, 8.0)).weights
    path = out_dir / "rational.vtu"
    path.unlink(missing_ok=True)
    write_bezier(path, hex_mesh, weights)
    rational = simple.XMLUnstructuredGridReader(FileName=[str(path)])
    bounds = sm.Fetch(rational).GetBounds()
    lo, hi = np.array(bounds[0::2]), np.array(bounds[1::2])
    line = simple.Line(Point1=list(lo + 0.02 * (hi - lo)), Point2=list(hi - 0.02 * (hi - lo)),
                       Resolution=400)
    exact_probe = simple.hexmapProbe(Input=rational, Probe=line)
    vtk_probe = simple.ResampleWithDataset(SourceDataArrays=rational, DestinationMesh=line)
    pts, got, valid = fetch(exact_probe, "temperature", "valid")
    _, vtk_got, vtk_valid = fetch(vtk_probe, "temperature", "vtkValidPointMask")
    both = valid & vtk_valid
    result = {
        "n_config1_cells": n_config1,
        "n_conforming_bezier_cells": int(conforming.GetNumberOfCells()),
        "weights_range": [float(weights.min()), float(weights.max())],
        "n_line_points": int(len(pts)),
        "hexmap_valid": int(valid.sum()),
        "hexmap_max_error": float(np.abs(got[valid] - temperature(pts[valid])).max()),
        "paraview_valid": int(vtk_valid.sum()),
        "paraview_max_error": (float(np.abs(vtk_got[both] - temperature(pts[both])).max())
                               if both.any() else None),
    }
    (out_dir / "paraview_probe.json").write_text(json.dumps(result, indent=2))
    if screenshot:
        render(mesh, rational, exact_probe, lo, hi, result, screenshot)
    return result


def render(mesh, rational, exact_probe, lo, hi, result, path):
    """The plane probe in 3-D beside the line probe plotted against arc length."""
    centre = (lo + hi) / 2
    plane = simple.Plane(Origin=[lo[0], lo[1], centre[2]], Point1=[hi[0], lo[1], centre[2]],
                         Point2=[lo[0], hi[1], centre[2]], XResolution=120, YResolution=120)
    plane_probe = simple.hexmapProbe(Input=rational, Probe=plane)
    inside = simple.Threshold(Input=plane_probe, Scalars=["POINTS", "valid"],
                              LowerThreshold=0.5, UpperThreshold=1.5)
    view = simple.CreateView("RenderView")
    view.ViewSize = [900, 800]
    view.Background = [1, 1, 1]
    view.OrientationAxesVisibility = 0
    try:
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
    shell = simple.Show(mesh, view)          # the cells' edges (straight in both maps)
    shell.SetRepresentationType("Wireframe")
    simple.ColorBy(shell, None)
    shell.AmbientColor = shell.DiffuseColor = [0.3, 0.3, 0.3]
    shown = simple.Show(inside, view)
    simple.ColorBy(shown, ("POINTS", "temperature"))
    shown.SetScalarBarVisibility(view, True)
    bar = simple.GetScalarBar(simple.GetColorTransferFunction("temperature"), view)
    bar.Title, bar.ComponentTitle = "temperature (hexmap Probe)", ""
    bar.TitleColor = bar.LabelColor = [0, 0, 0]
    line_shown = simple.Show(exact_probe, view)
    line_shown.LineWidth = 4
    line_shown.AmbientColor = line_shown.DiffuseColor = [0.8, 0.1, 0.1]
    simple.ColorBy(line_shown, None)
    view.CameraPosition = list(centre + np.array([1.6, -2.4, 2.0]))
    view.CameraFocalPoint = list(centre)
    view.CameraViewUp = [0, 0, 1]
    view.ResetCamera()

    chart = simple.CreateView("XYChartView")
    chart.ViewSize = [900, 800]
    error = result["hexmap_max_error"]
    chart.ChartTitle = (f"along the red line: hexmap Probe {result['hexmap_valid']} of "
                        f"{result['n_line_points']} points inside, max error {error:.0e}; "
                        f"Resample With Dataset {result['paraview_valid']} valid")
    chart.ChartTitleFontSize = 14
    chart.LeftAxisTitle = "temperature"
    chart.BottomAxisTitle = "arc length"
    plot = simple.PlotData(Input=simple.AppendArcLength(Input=exact_probe))
    plot_shown = simple.Show(plot, chart)
    plot_shown.UseIndexForXAxis = 0
    plot_shown.XArrayName = "arc_length"
    plot_shown.SeriesVisibility = ["temperature"]
    plot_shown.SeriesLabel = ["temperature", "temperature, hexmap Probe"]
    plot_shown.SeriesLineThickness = ["temperature", "3"]
    layout = simple.CreateLayout("hexmap probe")
    layout.SplitHorizontal(0, 0.5)
    layout.AssignView(1, view)
    layout.AssignView(2, chart)
    layout.SetSize(1800, 800)
    simple.SaveScreenshot(str(path), layout, SaveAllViews=1, ImageResolution=[1800, 800])


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir")
    parser.add_argument("--screenshot")
    args = parser.parse_args()
    print(json.dumps(main(args.out_dir, args.screenshot), indent=2))

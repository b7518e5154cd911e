"""ParaView plugin: the filters hexmap Check, hexmap Weights, hexmap Probe and hexmap Deform.

Load it in ParaView with Tools > Manage Plugins > Load New (this file), or in pvpython with
``LoadPlugin(path, ns=globals())``; ``hexmap paraview`` prints the path.  The filters
appear under Filters > hexmap.  The plugin runs in ParaView's own Python and VTK: hexmap
and numba must be importable there (``docs/paraview.md``); it imports ParaView's
``vtkmodules``, never the pip ``vtk`` or ``pyvista`` packages.  What each filter computes is
in :mod:`hexmap.paraview.filters`.
"""

import sys
from pathlib import Path

from paraview.util.vtkAlgorithm import VTKPythonAlgorithmBase, smdomain, smhint, smproperty, smproxy
from vtkmodules.vtkCommonCore import vtkOutputWindow
from vtkmodules.vtkCommonDataModel import vtkDataObject, vtkDataSet, vtkUnstructuredGrid

try:
    import hexmap
except ImportError:      # loaded from a source checkout that ParaView's Python does not see
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from hexmap.errors import HexmapError
from hexmap.paraview import filters

_MENU = '<ShowInMenu category="hexmap" />'


def _set(algorithm, name, value):
    """A property setter's body: store ``value`` and mark the filter modified if it changed."""
    if getattr(algorithm, name) != value:
        setattr(algorithm, name, value)
        algorithm.Modified()


def _run(label, compute, output):
    """Run ``compute()`` and shallow-copy its dataset into ``output``; a HexmapError goes to
    ParaView's Output Messages as one line (no traceback) and fails the update."""
    try:
        result = compute()
    except HexmapError as exc:
        vtkOutputWindow.GetInstance().DisplayErrorText(f"{label}: {exc}\n")
        return 0
    output.ShallowCopy(result)
    return 1


@smproxy.filter(name="hexmapCheck", label="hexmap Check")
@smhint.xml(_MENU)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkDataSet"], composite_data_supported=False)
class HexmapCheck(VTKPythonAlgorithmBase):
    """Per-cell status (Configuration 1 or why not), face warp, vertex-plane margin and the
    theorem that gives birational weights; the summary as field data."""

    def __init__(self):
        super().__init__(nInputPorts=1, nOutputPorts=1, outputType="vtkUnstructuredGrid")
        self._quality = 1

    @smproperty.intvector(name="Quality", default_values=1)
    @smdomain.xml('<BooleanDomain name="bool"/>')
    @smhint.xml('<Documentation>Also VTK\'s scaled Jacobian and volume per cell.'
                '</Documentation>')
    def SetQuality(self, value):
        _set(self, "_quality", int(value))

    def RequestData(self, request, in_info, out_info):
        data = vtkDataSet.GetData(in_info[0], 0)
        return _run("hexmap Check",
                    lambda: filters.check_grid(data, quality=bool(self._quality),
                                               source="the Input"),
                    vtkUnstructuredGrid.GetData(out_info, 0))


@smproxy.filter(name="hexmapWeights", label="hexmap Weights")
@smhint.xml(_MENU)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkDataSet"], composite_data_supported=False)
class HexmapWeights(VTKPythonAlgorithmBase):
    """Birational weights per cell (Theorem 2, and Theorem 3 where it applies), as cell
    arrays or as rational Bézier hexahedra."""

    def __init__(self):
        super().__init__(nInputPorts=1, nOutputPorts=1, outputType="vtkUnstructuredGrid")
        self._strategy, self._theorem, self._bezier = "closest", "auto", 0

    @smproperty.xml("""
        <StringVectorProperty name="Strategy" command="SetStrategy" number_of_elements="1"
                              default_values="closest">
          <StringListDomain name="list">
            <String value="closest"/><String value="unit"/><String value="conforming"/>
          </StringListDomain>
          <Documentation>How the four free weights of each cell are chosen: closest to 1,
            unit, or conforming across shared faces.</Documentation>
        </StringVectorProperty>""")
    def SetStrategy(self, value):
        _set(self, "_strategy", value)

    @smproperty.xml("""
        <StringVectorProperty name="Theorem" command="SetTheorem" number_of_elements="1"
                              default_values="auto">
          <StringListDomain name="list"><String value="auto"/><String value="2"/>
          </StringListDomain>
          <Documentation>auto: Theorem 2, and Theorem 3 for Configuration 2 cells;
            2: Theorem 2 only.</Documentation>
        </StringVectorProperty>""")
    def SetTheorem(self, value):
        _set(self, "_theorem", value)

    @smproperty.intvector(name="BezierOutput", label="Bezier Output", default_values=0)
    @smdomain.xml('<BooleanDomain name="bool"/>')
    def SetBezierOutput(self, value):
        _set(self, "_bezier", int(value))

    def RequestData(self, request, in_info, out_info):
        data = vtkDataSet.GetData(in_info[0], 0)
        return _run("hexmap Weights",
                    lambda: filters.weights_grid(data, strategy=self._strategy,
                                                 theorem=self._theorem,
                                                 bezier=bool(self._bezier),
                                                 source="the Input"),
                    vtkUnstructuredGrid.GetData(out_info, 0))


@smproxy.filter(name="hexmapProbe", label="hexmap Probe")
@smhint.xml(_MENU)
@smproperty.input(name="Probe", port_index=1)
@smdomain.datatype(dataTypes=["vtkDataSet"], composite_data_supported=False)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkDataSet"], composite_data_supported=False)
class HexmapProbe(VTKPythonAlgorithmBase):
    """Exact probe of a hex mesh (linear or rational Bézier) at the points of the Probe
    input: the source's fields by its own interpolation, valid, cell_id and stu."""

    def __init__(self):
        super().__init__(nInputPorts=2, nOutputPorts=1, outputType="vtkDataSet")
        self._outside = "none"

    @smproperty.xml("""
        <StringVectorProperty name="Outside" command="SetOutside" number_of_elements="1"
                              default_values="none">
          <StringListDomain name="list">
            <String value="none"/><String value="nearest"/><String value="error"/>
          </StringListDomain>
          <Documentation>Points inside no cell: NaN (valid = 0), the nearest cell's clamped
            values, or an error.</Documentation>
        </StringVectorProperty>""")
    def SetOutside(self, value):
        _set(self, "_outside", value)

    def RequestDataObject(self, request, in_info, out_info):
        probe = vtkDataObject.GetData(in_info[1], 0)
        if probe is None:
            return 0
        out = vtkDataObject.GetData(out_info, 0)
        if out is None or out.GetClassName() != probe.GetClassName():
            out_info.GetInformationObject(0).Set(vtkDataObject.DATA_OBJECT(),
                                                 probe.NewInstance())
        return 1

    def RequestData(self, request, in_info, out_info):
        source = vtkDataSet.GetData(in_info[0], 0)
        probe = vtkDataSet.GetData(in_info[1], 0)
        return _run("hexmap Probe",
                    lambda: filters.probe_grid(source, probe, outside=self._outside,
                                               source="the Input"),
                    vtkDataSet.GetData(out_info, 0))


@smproxy.filter(name="hexmapDeform", label="hexmap Deform")
@smhint.xml(_MENU)
@smproperty.input(name="Target", port_index=2)
@smdomain.datatype(dataTypes=["vtkDataSet"], composite_data_supported=False)
@smproperty.input(name="Source", port_index=1)
@smdomain.datatype(dataTypes=["vtkDataSet"], composite_data_supported=False)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkDataSet"], composite_data_supported=False)
class HexmapDeform(VTKPythonAlgorithmBase):
    """Free-form deformation of the Input through the lattice pair Source -> Target (same
    cells, moved points), with the exact inverse (Inverse: Target -> Source)."""

    def __init__(self):
        super().__init__(nInputPorts=3, nOutputPorts=1, outputType="vtkDataSet")
        self._inverse = 0
        self._outside = "keep"

    @smproperty.intvector(name="Inverse", default_values=0)
    @smdomain.xml('<BooleanDomain name="bool"/>')
    @smhint.xml('<Documentation>Map a deformed Input back exactly (Target to Source).'
                '</Documentation>')
    def SetInverse(self, value):
        _set(self, "_inverse", int(value))

    @smproperty.xml("""
        <StringVectorProperty name="Outside" command="SetOutside" number_of_elements="1"
                              default_values="keep">
          <StringListDomain name="list"><String value="keep"/><String value="error"/>
          </StringListDomain>
          <Documentation>Points outside the lattice: left where they are, or an
            error.</Documentation>
        </StringVectorProperty>""")
    def SetOutside(self, value):
        _set(self, "_outside", value)

    def RequestDataObject(self, request, in_info, out_info):
        obj = vtkDataObject.GetData(in_info[0], 0)
        if obj is None:
            return 0
        kind = obj if obj.IsA("vtkPointSet") else vtkUnstructuredGrid()
        out = vtkDataObject.GetData(out_info, 0)
        if out is None or out.GetClassName() != kind.GetClassName():
            out_info.GetInformationObject(0).Set(vtkDataObject.DATA_OBJECT(), kind.NewInstance())
        return 1

    def RequestData(self, request, in_info, out_info):
        obj = vtkDataSet.GetData(in_info[0], 0)
        src = vtkDataSet.GetData(in_info[1], 0)
        dst = vtkDataSet.GetData(in_info[2], 0)
        return _run("hexmap Deform",
                    lambda: filters.deform_grid(obj, src, dst, inverse=bool(self._inverse),
                                                outside=self._outside),
                    vtkDataSet.GetData(out_info, 0))

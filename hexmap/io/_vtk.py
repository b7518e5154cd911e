"""VTK files and VTK/pyvista datasets <-> :class:`~hexmap.Mesh`.

Reading uses VTK's own readers (never meshio: meshio 5.3.5 calls ``sys.exit`` on some VTU
versions).  VTK reports errors through its output window, not exceptions, so every read
and write runs inside :func:`_vtk_errors`, which captures that text and raises
:class:`~hexmap.errors.MeshFormatError` naming the file.

Cell order conventions (the only place they are applied, with ``hexmap.cell.reference``):
VTK_HEXAHEDRON (12) is hexmap's order; VTK_VOXEL (11) is reordered with
``reference.VOXEL_TO_HEX``; VTK_PIXEL (8) becomes a ``quad``.
"""

import contextlib

import numpy as np

from hexmap.cell.reference import VOXEL_TO_HEX
from hexmap.errors import InvalidMeshError, MeshFormatError
from hexmap.mesh.grid import grid_cells
from hexmap.mesh.mesh import Mesh

#: VTK cell type id -> meshio cell type name (the names used in ``Mesh.other_cells``).
VTK_TO_NAME = {
    1: "vertex", 3: "line", 5: "triangle", 7: "polygon", 9: "quad", 10: "tetra",
    12: "hexahedron", 13: "wedge", 14: "pyramid", 15: "wedge12", 16: "hexagonal_prism",
    21: "line3", 22: "triangle6", 23: "quad8", 24: "tetra10", 25: "hexahedron20",
    26: "wedge15", 27: "pyramid13", 28: "quad9", 29: "hexahedron27", 30: "quad6",
    31: "wedge12", 32: "wedge18", 33: "hexahedron24", 34: "triangle7", 35: "line4",
}
#: meshio cell type name -> VTK cell type id (``"vtk_<id>"`` names are also accepted).
NAME_TO_VTK = {name: t for t, name in VTK_TO_NAME.items() if t != 31}
PIXEL_TO_QUAD = np.array([0, 1, 3, 2])
#: Field-data array that records ``Mesh.structured_shape`` in .vtu / .vtk files.
SHAPE_FIELD = "hexmap_structured_shape"


def type_name(vtk_type):
    """Meshio name of a VTK cell type id (``"vtk_<id>"`` when meshio has none)."""
    return VTK_TO_NAME.get(int(vtk_type), f"vtk_{int(vtk_type)}")


def type_id(name):
    """VTK cell type id of a meshio cell type name; raises for names VTK does not know."""
    if name in NAME_TO_VTK:
        return NAME_TO_VTK[name]
    if name.startswith("vtk_") and name[4:].isdigit():
        return int(name[4:])
    raise MeshFormatError(f"cell type {name!r} has no VTK equivalent; write with "
                          "other_cells='drop' or use a meshio format.")


#: VTK class -> the ``vtkmodules`` module that defines it.  ``import vtk`` loads every VTK
#: module (1.5-2 s); these few load in ~0.2 s.
_VTK_MODULES = {
    "vtkStringOutputWindow": "vtkCommonCore", "vtkOutputWindow": "vtkCommonCore",
    "vtkLogger": "vtkCommonCore", "vtkPoints": "vtkCommonCore",
    "vtkPolyData": "vtkCommonDataModel", "vtkCellArray": "vtkCommonDataModel",
    "vtkUnstructuredGrid": "vtkCommonDataModel",
    "vtkXMLUnstructuredGridReader": "vtkIOXML", "vtkXMLStructuredGridReader": "vtkIOXML",
    "vtkXMLImageDataReader": "vtkIOXML", "vtkXMLRectilinearGridReader": "vtkIOXML",
    "vtkXMLPolyDataReader": "vtkIOXML", "vtkXMLPolyDataWriter": "vtkIOXML",
    "vtkXMLUnstructuredGridWriter": "vtkIOXML", "vtkXMLStructuredGridWriter": "vtkIOXML",
    "vtkDataSetReader": "vtkIOLegacy", "vtkUnstructuredGridWriter": "vtkIOLegacy",
}


def vtk_class(name):
    """The VTK class ``name``, imported from its own ``vtkmodules`` module only."""
    import importlib
    return getattr(importlib.import_module("vtkmodules." + _VTK_MODULES[name]), name)


#: ``compression`` of the XML writers -> VTK's compressor.  Measured on 1e6 points with five
#: arrays (``bench/bench_process.py``, docs/cli.md): none 0.20 s write / 0.15 s read, lz4
#: 0.32 / 0.27 s (18% smaller), zlib 4.5 / 0.7 s (29% smaller).
COMPRESSIONS = ("none", "lz4", "zlib")


@contextlib.contextmanager
def _vtk_errors(path, action="read"):
    """Capture VTK's error text while the block runs; raise MeshFormatError if any."""
    window_cls, logger = vtk_class("vtkOutputWindow"), vtk_class("vtkLogger")
    window = vtk_class("vtkStringOutputWindow")()
    previous = window_cls.GetInstance()
    window_cls.SetInstance(window)
    verbosity = logger.GetCurrentVerbosityCutoff()
    logger.SetStderrVerbosity(logger.VERBOSITY_OFF)
    try:
        yield
    finally:
        window_cls.SetInstance(previous)
        logger.SetStderrVerbosity(verbosity)
    text = window.GetOutput()
    if "ERROR" in text:
        lines = [ln.strip() for ln in text.splitlines() if ln.strip() and "ERROR" not in ln]
        detail = lines[0].split("): ", 1)[-1] if lines else "VTK reported an error"
        hint = ("the file is corrupt, truncated or not a VTK file of this kind" if action == "read"
                else "check the folder is writable and has space")
        raise MeshFormatError(f"{path}: VTK could not {action} it ({detail}); {hint}.")


_READERS = {
    ".vtu": "vtkXMLUnstructuredGridReader",
    ".vts": "vtkXMLStructuredGridReader",
    ".vti": "vtkXMLImageDataReader",
    ".vtr": "vtkXMLRectilinearGridReader",
    ".vtp": "vtkXMLPolyDataReader",
    ".vtk": "vtkDataSetReader",
}


def read_dataset(path):
    """The VTK dataset in a ``.vtu/.vts/.vti/.vtr/.vtp/.vtk`` file (format by extension)."""
    suffix = path.suffix.lower()
    reader = vtk_class(_READERS[suffix])()
    if suffix != ".vtk" and not reader.CanReadFile(str(path)):
        raise MeshFormatError(f"{path}: not a readable VTK XML {suffix} file (wrong content "
                              "for its extension, or corrupt); check how it was written.")
    with _vtk_errors(path):
        reader.SetFileName(str(path))
        if suffix == ".vtk":
            reader.ReadAllScalarsOn()
            reader.ReadAllVectorsOn()
            reader.ReadAllTensorsOn()
            reader.ReadAllFieldsOn()
        reader.Update()
    data = reader.GetOutput()
    if data is None:
        raise MeshFormatError(f"{path}: VTK found no dataset in it; the file is corrupt or "
                              "not a VTK file.")
    return data


def _arrays(attributes):
    """Named numeric arrays of a pyvista DataSetAttributes, as plain numpy copies."""
    out = {}
    for i, name in enumerate(attributes.keys()):
        arr = np.array(attributes[name])
        if arr.dtype.kind in "biuf":
            out[name or f"array_{i}"] = arr
    return out


def cell_blocks(ds, where="", keep_other=True):
    """The cells of an unstructured pyvista grid, by type.

    Returns ``hex_ids (n,)`` (the dataset's ids of its hexahedra and voxels), ``cells (n, 8)``
    (their connectivity in VTK_HEXAHEDRON order, voxels reordered) and ``other``, a list of
    ``(meshio type name, (m, k) int64)`` blocks of the other cells (pixels as quads;
    polyhedra skipped), empty unless ``keep_other``.
    """
    return _cell_blocks(ds, np.asarray(ds.celltypes, dtype=np.int64), ds.n_points, where,
                        keep_other)


def _cell_blocks(ds, types, n_pts, where, keep_other):
    """:func:`cell_blocks` of the VTK grid ``ds`` with cell ``types (m,)`` and ``n_pts``
    points."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    if types.size == 0:
        raise InvalidMeshError(f"{where}the file holds no cells; hexmap needs hexahedral cells "
                               "(VTK_HEXAHEDRON 12 or VTK_VOXEL 11).")
    vcells = ds.GetCells()
    offsets = vtk_to_numpy(vcells.GetOffsetsArray()).astype(np.int64)
    conn = vtk_to_numpy(vcells.GetConnectivityArray()).astype(np.int64)
    sizes = np.diff(offsets)
    is_hex = ((types == 12) | (types == 11)) & (sizes == 8)
    hex_ids = np.flatnonzero(is_hex)
    cells = conn[offsets[hex_ids][:, None] + np.arange(8)]
    voxel = types[hex_ids] == 11
    cells[voxel] = cells[voxel][:, VOXEL_TO_HEX]
    other = []
    if keep_other:
        rest = np.flatnonzero(~is_hex)
        keys = np.stack([types[rest], sizes[rest]], axis=1)
        for t, k in (np.unique(keys, axis=0) if rest.size else []):
            if t == 42:      # polyhedra: connectivity is a face stream; not representable
                continue
            ids = rest[(keys[:, 0] == t) & (keys[:, 1] == k)]
            block = conn[offsets[ids][:, None] + np.arange(k)]
            if t == 8:
                block, t = block[:, PIXEL_TO_QUAD], 9
            other.append((type_name(t), block))
        for name, block in other:
            if block.size and (block.min() < 0 or block.max() >= n_pts):
                raise InvalidMeshError(f"{where}{name} cells reference point indices outside "
                                       f"0..{n_pts - 1}; the connectivity is corrupt.")
    return hex_ids, cells, other


def dataset_to_mesh(dataset, source=None, keep_other=True):
    """A :class:`Mesh` from any VTK or pyvista dataset.

    Structured datasets (``vtkStructuredGrid``, ``vtkImageData``, ``vtkRectilinearGrid``)
    keep their grid as ``structured_shape``; other datasets become unstructured meshes whose
    hexahedra (and voxels, reordered) are the cells and whose other cells go to
    ``other_cells`` (their cell data is dropped).
    """
    if _is_plain_grid(dataset):
        return _plain_to_mesh(dataset, source, keep_other)
    import pyvista as pv
    ds = dataset if isinstance(dataset, pv.DataSet) else pv.wrap(dataset)
    where = f"{source}: " if source else ""
    if isinstance(ds, (pv.StructuredGrid, pv.ImageData, pv.RectilinearGrid)):
        dims = tuple(int(d) for d in ds.dimensions)
        shape = tuple(d - 1 for d in dims)
        if min(shape) < 1:
            raise InvalidMeshError(f"{where}the structured grid has {dims} points, so no "
                                   "hexahedral cells (it is 1-D or 2-D); hexmap needs a 3-D grid "
                                   "with at least 2 points along each axis.")
        return Mesh(np.array(ds.points, dtype=np.float64), grid_cells(shape),
                    point_data=_arrays(ds.point_data), cell_data=_arrays(ds.cell_data),
                    structured_shape=shape, source=source)
    if not isinstance(ds, pv.UnstructuredGrid):
        ds = ds.cast_to_unstructured_grid()
    hex_ids, cells, other = cell_blocks(ds, where, keep_other=keep_other)
    if hex_ids.size == 0:
        types = np.asarray(ds.celltypes, dtype=np.int64)
        found = ", ".join(f"{n} {type_name(t)}" for t, n in zip(*np.unique(types, return_counts=True)))
        raise InvalidMeshError(f"{where}no hexahedra found (cells: {found}); hexmap needs "
                               "hexahedral cells (VTK_HEXAHEDRON 12 or VTK_VOXEL 11).")
    cell_data = {k: v[hex_ids] for k, v in _arrays(ds.cell_data).items()}
    mesh = Mesh(np.array(ds.points, dtype=np.float64).reshape(-1, 3), cells,
                point_data=_arrays(ds.point_data), cell_data=cell_data, other_cells=other,
                source=source)
    if SHAPE_FIELD in ds.field_data.keys():
        shape = np.asarray(ds.field_data[SHAPE_FIELD]).ravel()
        if _is_structured(mesh, shape):
            mesh.structured_shape = tuple(int(x) for x in shape)
    return mesh


def _is_plain_grid(dataset):
    """A bare (not pyvista-wrapped) ``vtkUnstructuredGrid`` or ``vtkStructuredGrid``: read
    with VTK's own arrays, without importing pyvista (~0.5-0.8 s)."""
    return (type(dataset).__module__.startswith("vtkmodules")
            and hasattr(dataset, "GetClassName")
            and dataset.GetClassName() in ("vtkUnstructuredGrid", "vtkStructuredGrid"))


def _plain_arrays(attributes):
    """Named numeric arrays of VTK point / cell / field data, as numpy copies (the names
    and shapes pyvista gives: ``(n,)`` for one component, ``(n, c)`` else)."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    out = {}
    for i in range(attributes.GetNumberOfArrays()):
        arr = attributes.GetArray(i)
        if arr is None:                   # string / abstract arrays are skipped
            continue
        values = np.array(vtk_to_numpy(arr))
        if values.dtype.kind in "biuf":
            out[attributes.GetArrayName(i) or f"array_{i}"] = values
    return out


def _cell_types_array(ds):
    """The cell-type array of a vtkUnstructuredGrid (``GetCellTypes()`` from VTK 9.6,
    ``GetCellTypesArray()`` before)."""
    try:
        types = ds.GetCellTypes()
        if hasattr(types, "GetNumberOfTuples"):
            return types
    except TypeError:
        pass
    return ds.GetCellTypesArray()


def _plain_to_mesh(ds, source, keep_other):
    """:func:`dataset_to_mesh` of a bare unstructured or structured VTK grid."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    where = f"{source}: " if source else ""
    points = np.array(dataset_points(ds), dtype=np.float64).reshape(-1, 3)
    point_data, cell_data = _plain_arrays(ds.GetPointData()), _plain_arrays(ds.GetCellData())
    if ds.GetClassName() == "vtkStructuredGrid":
        dims = [0, 0, 0]
        ds.GetDimensions(dims)
        dims = tuple(int(d) for d in dims)
        shape = tuple(d - 1 for d in dims)
        if min(shape) < 1:
            raise InvalidMeshError(f"{where}the structured grid has {dims} points, so no "
                                   "hexahedral cells (it is 1-D or 2-D); hexmap needs a 3-D grid "
                                   "with at least 2 points along each axis.")
        return Mesh(points, grid_cells(shape), point_data=point_data, cell_data=cell_data,
                    structured_shape=shape, source=source)
    types = _cell_types_array(ds)
    types = (np.zeros(0, dtype=np.int64) if types is None
             else vtk_to_numpy(types).astype(np.int64))
    hex_ids, cells, other = _cell_blocks(ds, types, len(points), where, keep_other)
    if hex_ids.size == 0:
        found = ", ".join(f"{n} {type_name(t)}" for t, n in zip(*np.unique(types, return_counts=True)))
        raise InvalidMeshError(f"{where}no hexahedra found (cells: {found}); hexmap needs "
                               "hexahedral cells (VTK_HEXAHEDRON 12 or VTK_VOXEL 11).")
    cell_data = {k: v[hex_ids] for k, v in cell_data.items()}
    mesh = Mesh(points, cells, point_data=point_data, cell_data=cell_data, other_cells=other,
                source=source)
    shape = ds.GetFieldData().GetArray(SHAPE_FIELD)
    if shape is not None:
        shape = vtk_to_numpy(shape).ravel()
        if _is_structured(mesh, shape):
            mesh.structured_shape = tuple(int(x) for x in shape)
    return mesh


def _is_structured(mesh, shape):
    """Whether ``mesh``'s hexahedra and points are numbered as the grid ``shape``."""
    if len(shape) != 3 or min(shape) < 1 or np.prod(shape) != mesh.n_cells:
        return False
    if np.prod(np.asarray(shape) + 1) != mesh.n_points:
        return False
    return bool(np.array_equal(grid_cells(tuple(int(x) for x in shape)), mesh.cells))


def configure_xml_writer(writer, binary, compression="zlib"):
    """64-bit headers; binary: appended raw data compressed with ``compression`` (one of
    :data:`COMPRESSIONS`), else ASCII."""
    writer.SetHeaderTypeToUInt64()
    if binary:
        writer.SetDataModeToAppended()
        writer.EncodeAppendedDataOff()
        {"none": writer.SetCompressorTypeToNone, "lz4": writer.SetCompressorTypeToLZ4,
         "zlib": writer.SetCompressorTypeToZLib}[compression]()
    else:
        writer.SetDataModeToAscii()


def _vtk_array_ready(arr):
    arr = np.asarray(arr)
    if arr.dtype == bool:
        arr = arr.astype(np.uint8)
    if arr.ndim > 2:
        arr = arr.reshape(len(arr), -1)
    return np.ascontiguousarray(arr)


def _padded(arr, n_extra):
    """``arr`` (n, ...) followed by ``n_extra`` fill rows (NaN for floats, 0 otherwise)."""
    if n_extra == 0:
        return arr
    fill = np.full((n_extra,) + arr.shape[1:], np.nan if arr.dtype.kind == "f" else 0,
                   dtype=arr.dtype)
    return np.concatenate([arr, fill])


def mesh_to_ugrid(mesh, other_cells="keep"):
    """A ``pyvista.UnstructuredGrid`` of ``mesh``: hexahedra first (ids 0..n-1), then the
    other cells (``other_cells="keep"``) whose cell-data rows are NaN (floats) or 0.

    A structured mesh records its ``structured_shape`` in field data ``hexmap_structured_shape``.
    """
    import pyvista as pv
    blocks = [(12, mesh.cells)]
    if other_cells == "keep":
        blocks += [(type_id(name), conn) for name, conn in mesh.other_cells if len(conn)]
    flat = np.concatenate([np.hstack([np.full((len(c), 1), c.shape[1], np.int64), c]).ravel()
                           for _, c in blocks])
    types = np.concatenate([np.full(len(c), t, np.uint8) for t, c in blocks])
    grid = pv.UnstructuredGrid(flat, types, mesh.points)
    n_extra = len(types) - mesh.n_cells
    for name, arr in mesh.point_data.items():
        grid.point_data[name] = _vtk_array_ready(arr)
    for name, arr in mesh.cell_data.items():
        grid.cell_data[name] = _padded(_vtk_array_ready(arr), n_extra)
    if mesh.structured_shape is not None:
        grid.field_data[SHAPE_FIELD] = np.asarray(mesh.structured_shape, dtype=np.int64)
    return grid


def mesh_to_sgrid(mesh, path=None):
    """A ``pyvista.StructuredGrid`` of a structured ``mesh`` (raises if it is not one)."""
    import pyvista as pv
    where = f"{path}: " if path else ""
    shape = mesh.structured_shape
    if shape is None or not _is_structured(mesh, shape):
        raise MeshFormatError(f"{where}a .vts file needs a structured mesh (structured_shape set "
                              "and points/cells in grid order); this mesh is unstructured, so "
                              "write .vtu or .vtk instead.")
    dims = tuple(s + 1 for s in shape)
    grid = pv.StructuredGrid()
    grid.dimensions = dims
    grid.points = mesh.points
    for name, arr in mesh.point_data.items():
        grid.point_data[name] = _vtk_array_ready(arr)
    for name, arr in mesh.cell_data.items():
        grid.cell_data[name] = _vtk_array_ready(arr)
    return grid


def write_vtk(tmp, mesh, suffix, other_cells="keep", binary=True, path=None,
              compression="zlib"):
    """Write ``mesh`` to ``tmp`` as ``suffix`` in ``{.vtu, .vtk, .vts}`` with VTK's writers.

    .vtu: XML, appended raw binary data compressed with ``compression`` (``binary=False``:
    ASCII).
    .vtk: legacy file version 4.2 (readable by VTK, ParaView and meshio), binary or ASCII.
    .vts: XML structured grid; only for structured meshes (``other_cells`` cannot be kept).
    """
    path = path or tmp
    if suffix == ".vts":
        data = mesh_to_sgrid(mesh, path)
        writer = vtk_class("vtkXMLStructuredGridWriter")()
    else:
        data = mesh_to_ugrid(mesh, other_cells)
        writer = vtk_class("vtkXMLUnstructuredGridWriter" if suffix == ".vtu"
                           else "vtkUnstructuredGridWriter")()
    if suffix in (".vtu", ".vts"):
        configure_xml_writer(writer, binary, compression)
    else:
        writer.SetFileVersion(42)
        if binary:
            writer.SetFileTypeToBinary()
        else:
            writer.SetFileTypeToASCII()
    run_writer(writer, data, tmp, path)


def run_writer(writer, data, tmp, path):
    """Write ``data`` with the VTK ``writer`` to the temporary ``tmp``; VTK's errors and a
    failed write become a :class:`MeshFormatError` naming the final ``path``."""
    with _vtk_errors(path, "write"):
        writer.SetFileName(str(tmp))
        writer.SetInputData(data)
        ok = writer.Write()
    if not ok:
        raise MeshFormatError(f"{path}: VTK could not write it; check the folder is writable "
                              "and has space.")


def dataset_points(data):
    """The points of a VTK dataset as a ``(k, 3)`` array (no pyvista)."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    if hasattr(data, "GetPoints"):
        pts = data.GetPoints()
        if pts is None:
            return np.zeros((0, 3))
        return vtk_to_numpy(pts.GetData())
    return np.array([data.GetPoint(i) for i in range(data.GetNumberOfPoints())])


def write_point_cloud(tmp, points, arrays, compression="none", path=None):
    """Write ``points (k, 3)`` with vertex cells and the point ``arrays`` (name ->
    ``(k,)`` / ``(k, c)``) as a .vtp to ``tmp`` with VTK's XML writer, appended binary data
    compressed with ``compression`` (:data:`COMPRESSIONS`).  The numpy buffers are shared
    with VTK, not copied."""
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    k = len(points)
    cloud = vtk_class("vtkPolyData")()
    vpts = vtk_class("vtkPoints")()
    keep = [np.ascontiguousarray(points, dtype=np.float64)]
    vpts.SetData(numpy_to_vtk(keep[0]))
    cloud.SetPoints(vpts)
    verts = vtk_class("vtkCellArray")()
    keep += [np.arange(k + 1, dtype=np.int64), np.arange(k, dtype=np.int64)]
    verts.SetData(numpy_to_vtkIdTypeArray(keep[1]), numpy_to_vtkIdTypeArray(keep[2]))
    cloud.SetVerts(verts)
    for name, arr in arrays.items():
        keep.append(_vtk_array_ready(arr))
        varr = numpy_to_vtk(keep[-1])
        varr.SetName(name)
        cloud.GetPointData().AddArray(varr)
    writer = vtk_class("vtkXMLPolyDataWriter")()
    configure_xml_writer(writer, True, compression)
    run_writer(writer, cloud, tmp, path or tmp)

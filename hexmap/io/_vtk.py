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
import os
from pathlib import Path

import numpy as np

from hexmap.cell.reference import VOXEL_TO_HEX
from hexmap.errors import HexmapError, InvalidMeshError, MeshFormatError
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
    raise MeshFormatError(f"cell type {name!r} has no VTK equivalent; use a meshio format "
                          "(from Python, other_cells='drop' leaves such cells out).")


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
    "vtkStructuredGrid": "vtkCommonDataModel", "vtkImageData": "vtkCommonDataModel",
    "vtkRectilinearGrid": "vtkCommonDataModel",
    "vtkXMLImageDataWriter": "vtkIOXML", "vtkXMLRectilinearGridWriter": "vtkIOXML",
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
def _vtk_errors(path, action="read", warnings=False):
    """Capture VTK's error text while the block runs; raise MeshFormatError if any (and on
    any warning too with ``warnings=True``: a reader that warns has read garbage)."""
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
    if "ERROR" in text or (warnings and "Warning" in text):
        lines = [ln.strip() for ln in text.splitlines()
                 if ln.strip() and "ERROR" not in ln and not ln.startswith("Warning")]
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
    """The VTK dataset in a ``.vtu/.vts/.vti/.vtr/.vtp/.vtk`` file (format by extension).

    The file is checked first (:func:`hexmap.io._guard.precheck_xml`) and read by VTK in an
    isolated child process (:func:`hexmap.io._guard.isolated`): a file that crashes VTK's
    C++ reader, or makes it warn (a reader that warns has read garbage), raises
    :class:`MeshFormatError`.  The arrays come back and are assembled into a new dataset.
    """
    return _from_parts(_guarded_parts(path))


#: VTK_BEZIER_HEXAHEDRON (read by :mod:`hexmap.io.bezier`).
VTK_BEZIER_HEXAHEDRON = 79


def has_bezier(parts):
    """Whether the arrays :func:`_read_parts` sent back hold rational Bézier hexahedra."""
    if parts["kind"] != "vtkUnstructuredGrid":
        return False
    if parts.get("types") is None and parts.get("uniform"):
        return parts["uniform"][0] == VTK_BEZIER_HEXAHEDRON
    return bool((np.asarray(parts["types"]) == VTK_BEZIER_HEXAHEDRON).any())


def read_mesh(path, keep_other=True):
    """:func:`dataset_to_mesh` of :func:`read_dataset`, for unstructured and structured
    grids straight from the arrays the isolated reader sent back (no VTK dataset is rebuilt
    only to be taken apart again: ~50 ms and a copy of every array for 1e6 cells).  A file
    with rational Bézier hexahedra comes back as its VTK dataset, for
    :func:`hexmap.io.bezier.grid_to_bezier` (which imports this module, not the reverse)."""
    from ._guard import shared_reply
    parts = _guarded_parts(path, compact=True)
    if has_bezier(parts):
        return _from_parts(expand_uniform(parts))   # the caller reads it as Bézier cells
    if parts["kind"] in ("vtkUnstructuredGrid", "vtkStructuredGrid"):
        return _parts_to_mesh(parts, str(path), keep_other,
                              views=shared_reply())
    return dataset_to_mesh(_from_parts(parts), source=str(path), keep_other=keep_other)


def _guarded_parts(path, compact=False):
    """:func:`_read_parts` of ``path`` after the pre-checks, in the isolated child (or what
    :func:`prefetch` started for it); ``compact``: the cell types and offsets of a grid of
    one cell type and size left out (:func:`expand_uniform`)."""
    parts = _take(path) or _start_parts(path).result()
    return parts if compact else expand_uniform(parts)


def _start_parts(path, any_format=False):
    """The pre-checks of ``path``, then its isolated :func:`_read_parts` started."""
    from ._guard import precheck_xml, shared_reply, start
    suffix = path.suffix.lower()
    if not any_format:
        if suffix != ".vtk":
            precheck_xml(path)
        if suffix == ".vtr":
            _check_ascii_coordinates(path)
    # ids narrowed to int32 only when the reply is copied (one shared file): with arrays in
    # files of their own the parent keeps them as they come, int64 as the Mesh holds them
    return start(_read_parts, path, any_format, shared_reply(), path=path)


#: Surface formats read through pyvista in the isolated child (``.vtp`` is in _READERS).
_SURFACE_READS = (".stl", ".ply", ".obj")

#: Reads started ahead by :func:`prefetch`: resolved path -> (file identity, Pending or
#: the error its pre-check raised).
_AHEAD = {}


def _identity(path):
    """What says a file is still the one a prefetch started on (None: cannot be read)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return os.path.realpath(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def prefetch(path):
    """Start reading ``path`` now, in its isolated child, when hexmap reads its format with
    VTK (:data:`_READERS`, and the surfaces .stl/.ply/.obj); the later :func:`hexmap.read` or
    surface read of the same unchanged file takes the result, so the read runs while this
    process does other work (loading compiled kernels).  Anything else: nothing is done.
    Reads not taken are stopped at exit (:func:`cancel_prefetched`)."""
    from ._guard import enabled
    path = Path(path)
    suffix = path.suffix.lower()
    any_format = suffix in _SURFACE_READS
    key = _identity(path)
    if not enabled() or key is None or not (suffix in _READERS or any_format) or \
            key[0] in _AHEAD:
        return
    if not _AHEAD:
        import atexit
        atexit.register(cancel_prefetched)
    try:
        _AHEAD[key[0]] = (key, _start_parts(path, any_format))
    except HexmapError as exc:                 # the pre-check's verdict, raised when read
        _AHEAD[key[0]] = (key, exc)


def _take(path):
    """The parts :func:`prefetch` read for ``path`` (None: none, or the file changed)."""
    if not _AHEAD:
        return None
    key = _identity(path)
    if key is None or key[0] not in _AHEAD:
        return None
    started, pending = _AHEAD.pop(key[0])
    if started != key:
        if not isinstance(pending, Exception):
            pending.cancel()
        return None
    if isinstance(pending, Exception):
        raise pending
    return pending.result()


def cancel_prefetched():
    """Stop every read :func:`prefetch` started and nobody took."""
    while _AHEAD:
        _, pending = _AHEAD.popitem()[1]
        if not isinstance(pending, Exception):
            pending.cancel()


#: ASCII rectilinear grids up to this size have their coordinate counts checked as text.
_ASCII_CHECK_BYTES = 64 << 20


def _check_ascii_coordinates(path):
    """An ASCII ``.vtr`` must list one value per grid line along each axis: VTK pads a short
    coordinate array with whatever memory holds (so a check of what was read cannot be
    sure to see it)."""
    import re
    if path.stat().st_size > _ASCII_CHECK_BYTES:
        return
    text = path.read_bytes()
    extent = re.search(rb'WholeExtent="([^"]*)"', text)
    block = re.search(rb"<Coordinates>(.*?)</Coordinates>", text, re.S)
    if extent is None or block is None:
        return
    try:
        lo_hi = [int(v) for v in extent.group(1).split()]
    except ValueError:
        return
    arrays = re.findall(rb"<DataArray([^>]*)>(.*?)</DataArray>", block.group(1), re.S)
    for axis, (attrs, body) in enumerate(arrays[:3]):
        if b'format="ascii"' not in attrs or len(lo_hi) != 6:
            continue
        want = lo_hi[2 * axis + 1] - lo_hi[2 * axis] + 1
        have = len(body.split())
        if have != want:
            raise MeshFormatError(f"{path}: the rectilinear grid declares {want} "
                                  f"{'xyz'[axis]} coordinates but lists {have}; the file is "
                                  "corrupt or truncated.")


def _read_in_process(path):
    suffix = path.suffix.lower()
    reader = vtk_class(_READERS[suffix])()
    if suffix != ".vtk" and not reader.CanReadFile(str(path)):
        raise MeshFormatError(f"{path}: not a readable VTK XML {suffix} file (wrong content "
                              "for its extension, or corrupt); check how it was written.")
    with _vtk_errors(path, warnings=True):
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


def _np(vtk_array):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    return None if vtk_array is None else vtk_to_numpy(vtk_array)


def _narrow(ids):
    """int64 ids as int32 when they fit: half the bytes to send back from the child."""
    if ids is not None and ids.dtype == np.int64 and len(ids) and \
            -2**31 <= ids.min() and ids.max() < 2**31:
        return ids.astype(np.int32)
    return ids


def _attribute_parts(attributes):
    out = []
    role = getattr(attributes, "IsArrayAnAttribute", lambda i: -1)
    for i in range(attributes.GetNumberOfArrays()):
        arr = attributes.GetArray(i)          # None for string / variant arrays: dropped
        if arr is not None:
            out.append((arr.GetName(), _np(arr), role(i)))
    return out


def read_vtk(path):
    """A pyvista dataset of any file VTK or pyvista reads (by extension), read in isolation
    like :func:`read_dataset`: for objects and templates that are not hex meshes."""
    import pyvista as pv
    return pv.wrap(_from_parts(read_parts(path)))


def read_parts(path):
    """The arrays of any file VTK or pyvista reads (:func:`_read_parts`: ``kind``,
    ``points``, the cell arrays, ``point_data`` ...), read in isolation, with no VTK dataset
    rebuilt and no pyvista in this process (for callers that want numpy arrays).  They are
    views of the isolated child's reply: copy what is kept."""
    if path.suffix.lower() in _READERS:
        return _guarded_parts(path)
    return expand_uniform(_take(path) or _start_parts(path, any_format=True).result())


def _read_with_pyvista(path):
    import pyvista as pv
    try:
        with _vtk_errors(path, warnings=True):
            ds = pv.read(str(path))
    except MeshFormatError:
        raise
    except Exception as exc:    # pyvista/meshio raise assorted builtins on bad files
        raise MeshFormatError(f"{path}: could not read it ({type(exc).__name__}: "
                              f"{' '.join(str(exc).split())[:200]}).") from None
    if isinstance(ds, pv.MultiBlock):
        raise MeshFormatError(f"{path}: holds {len(ds)} blocks; give one dataset (merge or "
                              "extract the block first).")
    return ds


def _read_parts(path, any_format=False, narrow=False):
    """Run in the isolated child: read ``path`` and take the dataset apart into arrays;
    ``narrow``: int64 ids that fit sent as int32 (half the bytes to copy out of the child
    when the parent copies them again; otherwise it would only add two conversions)."""
    ds = _read_with_pyvista(path) if any_format else _read_in_process(path)
    kind = ds.GetClassName()
    if kind == "vtkStructuredPoints":   # a legacy .vtk image (DATASET STRUCTURED_POINTS)
        kind = "vtkImageData"
    parts = {"kind": kind, "point_data": _attribute_parts(ds.GetPointData()),
             "cell_data": _attribute_parts(ds.GetCellData()),
             "field_data": _attribute_parts(ds.GetFieldData())}
    if kind in ("vtkUnstructuredGrid", "vtkStructuredGrid", "vtkPolyData"):
        pts = ds.GetPoints()
        parts["points"] = (_np(pts.GetData()) if pts is not None
                           else np.zeros((0, 3), np.float64))
    if kind == "vtkUnstructuredGrid":
        cells = ds.GetCells()
        parts["uniform"] = _uniform(ds, cells)
        # one cell type: no per-cell types (VTK >= 9.6 would build the array only for us)
        parts["types"] = None if parts["uniform"] else _np(ds.GetCellTypesArray()) \
            if ds.GetNumberOfCells() else np.zeros(0, np.uint8)
        parts["offsets"] = _np(cells.GetOffsetsArray())
        parts["connectivity"] = _np(cells.GetConnectivityArray())
        if narrow:
            parts["offsets"], parts["connectivity"] = map(
                _narrow, (parts["offsets"], parts["connectivity"]))
    elif kind == "vtkPolyData":
        for name in ("Verts", "Lines", "Polys", "Strips"):
            ca = getattr(ds, f"Get{name}")()
            parts[name] = (_np(ca.GetOffsetsArray()), _np(ca.GetConnectivityArray()))
    elif kind == "vtkStructuredGrid":
        parts["extent"] = ds.GetExtent()
    elif kind == "vtkImageData":
        parts["extent"] = ds.GetExtent()
        parts["origin"] = ds.GetOrigin()
        parts["spacing"] = ds.GetSpacing()
        m = ds.GetDirectionMatrix()
        parts["direction"] = [m.GetElement(i, j) for i in range(3) for j in range(3)]
    elif kind == "vtkRectilinearGrid":
        parts["extent"] = ds.GetExtent()
        parts["coordinates"] = [_np(ds.GetXCoordinates()), _np(ds.GetYCoordinates()),
                                _np(ds.GetZCoordinates())]
    else:
        raise MeshFormatError(f"{path}: holds a {kind}, which hexmap does not read.")
    if "extent" in parts:
        e = parts["extent"]
        parts["dimensions"] = tuple(max(e[2 * i + 1] - e[2 * i] + 1, 0) for i in range(3))
    _check_declared(path, parts)
    if parts.get("uniform"):
        parts["offsets"] = None                    # rebuilt by expand_uniform if needed
    return parts


def _uniform(ds, cells):
    """``(type, size, n)`` when all ``n`` cells of the grid ``ds`` have one type and one
    number of points (VTK's own loops say so), else None: its type and offset arrays are then
    not sent back from the isolated child (9 MB of 98 for 1e6 hexahedra) nor taken apart."""
    n = ds.GetNumberOfCells()
    if not n or not hasattr(cells, "IsHomogeneous"):
        return None
    size = cells.IsHomogeneous()
    distinct = ds.GetDistinctCellTypesArray()
    if size <= 0 or distinct is None or distinct.GetNumberOfTuples() != 1:
        return None
    return int(distinct.GetValue(0)), int(size), int(n)


def expand_uniform(parts):
    """``parts`` with the ``types`` and ``offsets`` arrays that :func:`_read_parts` left out
    of a grid of one cell type and size (:func:`_uniform`) rebuilt (in place)."""
    if parts.get("uniform") and parts.get("types") is None:
        t, size, n = parts["uniform"]
        parts["types"] = np.full(n, t, dtype=np.uint8)
        parts["offsets"] = np.arange(0, size * n + 1, size, dtype=np.int64)
    return parts


def _check_declared(path, parts):
    """What was read must agree with itself: array lengths against point and cell counts."""
    n_pts = len(parts["points"]) if "points" in parts else None
    if "dimensions" in parts:
        n_grid = int(np.prod(parts["dimensions"]))
        n_pts = n_grid if n_pts is None else n_pts
        if n_pts != n_grid:
            raise MeshFormatError(f"{path}: the grid declares {n_grid} points but holds "
                                  f"{n_pts}; the file is corrupt.")
    if "coordinates" in parts:
        for axis, (c, d) in enumerate(zip(parts["coordinates"], parts["dimensions"])):
            if c is None or len(c) != d:
                raise MeshFormatError(f"{path}: the rectilinear grid declares {d} "
                                      f"{'xyz'[axis]} coordinates but holds "
                                      f"{0 if c is None else len(c)}; the file is corrupt.")
            if c.dtype.kind == "f" and not np.isfinite(c).all():
                raise MeshFormatError(f"{path}: {'xyz'[axis]} coordinates hold NaN or "
                                      "infinity; the file is corrupt.")
            step = np.diff(np.asarray(c, dtype=np.float64))
            if len(step) and not ((step > 0).all() or (step < 0).all()):
                # VTK pads a short coordinate array silently; what it pads with repeats
                raise MeshFormatError(f"{path}: the {'xyz'[axis]} coordinates {c[:8].tolist()}"
                                      " are not strictly monotonic (too few values in the "
                                      "file, or corrupt); a rectilinear grid needs one "
                                      "increasing value per grid line.")
    if "spacing" in parts:
        values = np.array([*parts["spacing"], *parts["origin"], *parts["direction"]])
        if not np.isfinite(values).all() or min(parts["spacing"]) <= 0:
            raise MeshFormatError(f"{path}: the image's origin {parts['origin']}, spacing "
                                  f"{parts['spacing']} or direction is not finite and "
                                  "positive; the file is corrupt.")
    if "offsets" in parts:
        off, conn = parts["offsets"], parts["connectivity"]
        n_cells = _cell_count(parts)
        # one cell size (VTK checked every cell: _uniform) means increasing offsets
        if n_cells and (off is None or len(off) != n_cells + 1 or off[0] != 0
                        or off[-1] != len(conn)
                        or not parts.get("uniform") and np.any(np.diff(off) < 0)):
            raise MeshFormatError(f"{path}: the cell offsets do not match the {n_cells} "
                                  "cells and their connectivity; the file is corrupt.")
    if n_pts is not None:
        n_cells = _cell_count(parts)
        for where, rows, arrays in (("point", n_pts, parts["point_data"]),
                                    ("cell", n_cells, parts["cell_data"])):
            for name, arr, _ in arrays:
                if rows is not None and len(arr) != rows:
                    raise MeshFormatError(f"{path}: {where} array {name!r} has {len(arr)} "
                                          f"rows for {rows} {where}s; the file is corrupt.")


def _cell_count(parts):
    if parts.get("uniform"):
        return parts["uniform"][2]
    if "types" in parts:
        return len(parts["types"])
    if "dimensions" in parts:
        return int(np.prod([max(d - 1, 1) for d in parts["dimensions"]]))
    if "Verts" in parts:
        return sum(max(len(parts[k][0]) - 1, 0) for k in ("Verts", "Lines", "Polys", "Strips")
                   if parts[k][0] is not None)
    return None


def _cell_array(offsets, connectivity):
    from vtkmodules.util.numpy_support import numpy_to_vtkIdTypeArray
    ca = vtk_class("vtkCellArray")()
    if offsets is None or len(offsets) == 0:
        return ca
    ca.SetData(numpy_to_vtkIdTypeArray(np.ascontiguousarray(offsets, dtype=np.int64), deep=0),
               numpy_to_vtkIdTypeArray(np.ascontiguousarray(connectivity, dtype=np.int64),
                                       deep=0))
    return ca


def _vtk_array(name, arr):
    from vtkmodules.util.numpy_support import numpy_to_vtk
    out = numpy_to_vtk(np.ascontiguousarray(arr), deep=0)
    out.SetName(name)
    return out


def _from_parts(parts):
    """The VTK dataset that :func:`_read_parts` took apart."""
    from vtkmodules.vtkCommonCore import VTK_UNSIGNED_CHAR
    kind = parts["kind"]
    ds = vtk_class(kind)()
    if "points" in parts:
        pts = vtk_class("vtkPoints")()
        pts.SetData(_vtk_array("Points", parts["points"].reshape(-1, 3)))
        ds.SetPoints(pts)
    if kind == "vtkUnstructuredGrid":
        from vtkmodules.util.numpy_support import numpy_to_vtk
        types = numpy_to_vtk(np.ascontiguousarray(parts["types"], dtype=np.uint8), deep=1,
                             array_type=VTK_UNSIGNED_CHAR)
        ds.SetCells(types, _cell_array(parts["offsets"], parts["connectivity"]))
    elif kind == "vtkPolyData":
        for name in ("Verts", "Lines", "Polys", "Strips"):
            getattr(ds, f"Set{name}")(_cell_array(*parts[name]))
    elif kind == "vtkStructuredGrid":
        ds.SetExtent(*parts["extent"])
    elif kind == "vtkImageData":
        ds.SetExtent(*parts["extent"])
        ds.SetOrigin(*parts["origin"])
        ds.SetSpacing(*parts["spacing"])
        ds.SetDirectionMatrix(*parts["direction"])
    elif kind == "vtkRectilinearGrid":
        ds.SetExtent(*parts["extent"])
        for axis, c in zip("XYZ", parts["coordinates"]):
            getattr(ds, f"Set{axis}Coordinates")(_vtk_array(axis, c))
    for key, attributes in (("point_data", ds.GetPointData()), ("cell_data", ds.GetCellData()),
                            ("field_data", ds.GetFieldData())):
        for name, arr, role in parts[key]:
            attributes.AddArray(_vtk_array(name, arr))
            if role >= 0 and name:             # active scalars, rational weights, ...
                attributes.SetActiveAttribute(name, role)
    return ds


def _arrays(attributes):
    """Named numeric arrays of a pyvista DataSetAttributes, as plain numpy copies."""
    out = {}
    for i, name in enumerate(attributes.keys()):
        arr = np.array(attributes[name])
        if arr.dtype.kind in "biuf":
            out[name or f"array_{i}"] = arr
    return out


def cell_types(ds):
    """``(n,) int64``: the VTK cell type of every cell of an unstructured grid.

    The same on VTK 9.2 (ParaView 5.11) and VTK >= 9.6, where a grid of one cell type
    keeps no per-cell type array and ``GetCellTypesArray`` (deprecated) returns None.
    """
    import warnings

    from vtkmodules.util.numpy_support import vtk_to_numpy
    n = ds.GetNumberOfCells()
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    distinct = ds.GetDistinctCellTypesArray()
    if distinct is not None and distinct.GetNumberOfTuples() == 1:
        return np.full(n, int(distinct.GetValue(0)), dtype=np.int64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        arr = ds.GetCellTypesArray()
    if arr is not None:
        return vtk_to_numpy(arr).astype(np.int64)
    return np.array([ds.GetCellType(i) for i in range(n)], dtype=np.int64)


def cell_blocks(ds, where="", keep_other=True, ids=False):
    """The cells of an unstructured grid (VTK or pyvista), by type.

    Returns ``hex_ids (n,)`` (the dataset's ids of its hexahedra and voxels), ``cells (n, 8)``
    (their connectivity in VTK_HEXAHEDRON order, voxels reordered) and ``other``, a list of
    ``(meshio type name, (m, k) int64)`` blocks of the other cells (pixels as quads;
    polyhedra skipped), empty unless ``keep_other``.  With ``ids=True`` a fourth item, the
    dataset's cell ids of each ``other`` block, follows.
    """
    out = _cell_blocks(ds, cell_types(ds), ds.GetNumberOfPoints(), where, keep_other)
    return out if ids else out[:3]


def _cell_blocks(ds, types, n_pts, where, keep_other):
    """:func:`cell_blocks` of the VTK grid ``ds`` with cell ``types (m,)`` and ``n_pts``
    points, with the ids of the other blocks."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    if types.size == 0:
        raise InvalidMeshError(f"{where}the file holds no cells; hexmap needs hexahedral cells "
                               "(VTK_HEXAHEDRON 12 or VTK_VOXEL 11).")
    vcells = ds.GetCells()
    return _blocks(types, vtk_to_numpy(vcells.GetOffsetsArray()),
                   vtk_to_numpy(vcells.GetConnectivityArray()), n_pts, where, keep_other)


def _blocks(types, offsets, conn, n_pts, where, keep_other, owned=False):
    """:func:`_cell_blocks` of the arrays ``types (m,)``, ``offsets (m + 1,)`` and ``conn``;
    ``owned``: ``conn`` is the caller's to keep (no copy when it is int64 already; never
    for a user's dataset, whose connectivity the voxel reordering would change)."""
    if types.size == 0:
        raise InvalidMeshError(f"{where}the file holds no cells; hexmap needs hexahedral cells "
                               "(VTK_HEXAHEDRON 12 or VTK_VOXEL 11).")
    offsets = np.asarray(offsets).astype(np.int64)
    sizes = np.diff(offsets)
    is_hex = ((types == 12) | (types == 11)) & (sizes == 8)
    if is_hex.all() and offsets[0] == 0 and len(conn) == 8 * len(types):
        # only hexahedra (sizes 8 from offset 0): the connectivity is the (n, 8) table
        # itself, no gather through an (n, 8) index array (~0.15 s for 1e6 cells)
        hex_ids = np.arange(len(types))
        cells = np.asarray(conn).astype(np.int64, copy=not owned).reshape(-1, 8)
        voxel = types == 11
        if voxel.any():
            cells[voxel] = cells[voxel][:, VOXEL_TO_HEX]
        return hex_ids, cells, [], []
    conn = np.asarray(conn).astype(np.int64)
    hex_ids = np.flatnonzero(is_hex)
    cells = conn[offsets[hex_ids][:, None] + np.arange(8)]
    voxel = types[hex_ids] == 11
    cells[voxel] = cells[voxel][:, VOXEL_TO_HEX]
    other, other_ids = [], []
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
            other_ids.append(ids)
        for name, block in other:
            if block.size and (block.min() < 0 or block.max() >= n_pts):
                raise InvalidMeshError(f"{where}{name} cells reference point indices outside "
                                       f"0..{n_pts - 1}; the connectivity is corrupt.")
    return hex_ids, cells, other, other_ids


def skipped_cells(types):
    """``{"polyhedron": m}`` when the VTK cell ``types`` hold ``m`` VTK_POLYHEDRON cells
    (:func:`_blocks` cannot keep them), else ``{}``."""
    n = int(np.count_nonzero(np.asarray(types) == 42)) if len(types) else 0
    return {"polyhedron": n} if n else {}


#: Higher-order hexahedra (meshio / VTK names), which are hexahedra but not hexmap's cells.
CURVED_HEXAHEDRA = ("hexahedron20", "hexahedron24", "hexahedron27", "vtk_72", "bezier_hexahedron",
                    "lagrange_hexahedron")


def higher_order_hint(names):
    """The sentence for a mesh whose only hexahedra are of higher order (``names``: its
    cell type names), or ``""``: "no hexahedra found" read as if it had none."""
    found = sorted({n for n in names if n in CURVED_HEXAHEDRA or n.startswith("hexahedron")
                    and n != "hexahedron"})
    if not found:
        return ""
    return (f" Its {', '.join(found)} cells are higher-order hexahedra and hexmap's are "
            "linear (8 corners): mesh with first-order elements (Gmsh: -order 1), or, where "
            "their edges are straight, keep each cell's first 8 nodes (its corners, in VTK "
            "order).")


def dataset_to_mesh(dataset, source=None, keep_other=True):
    """A :class:`Mesh` from any VTK or pyvista dataset.

    Structured datasets (``vtkStructuredGrid``, ``vtkImageData``, ``vtkRectilinearGrid``)
    keep their grid as ``structured_shape``; other datasets become unstructured meshes whose
    hexahedra (and voxels, reordered) are the cells and whose other cells go to
    ``other_cells`` (their rows of the cell arrays in ``other_cell_data``).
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
        with np.errstate(invalid="ignore", over="ignore"):    # NaN/inf: Mesh refuses them
            points = np.array(ds.points, dtype=np.float64)
        return Mesh(points, grid_cells(shape),
                    point_data=_arrays(ds.point_data), cell_data=_arrays(ds.cell_data),
                    structured_shape=shape, source=source)
    if isinstance(ds, pv.ExplicitStructuredGrid):
        # its cast_to_unstructured_grid adds cell arrays BLOCK_I, BLOCK_J, BLOCK_K that the
        # dataset does not have (written out with the mesh then)
        ds = pv.wrap(_explicit_to_unstructured(ds))
    elif not isinstance(ds, pv.UnstructuredGrid):
        ds = ds.cast_to_unstructured_grid()
    hex_ids, cells, other, other_ids = cell_blocks(ds, where, keep_other=keep_other, ids=True)
    if hex_ids.size == 0:
        types = np.asarray(ds.celltypes, dtype=np.int64)
        found = ", ".join(f"{n} {type_name(t)}" for t, n in zip(*np.unique(types, return_counts=True)))
        raise InvalidMeshError(f"{where}no hexahedra found (cells: {found}); hexmap needs "
                               "hexahedral cells (VTK_HEXAHEDRON 12 or VTK_VOXEL 11)."
                               + higher_order_hint([type_name(t) for t in np.unique(types)]))
    every = _arrays(ds.cell_data)
    cell_data = {k: v[hex_ids] for k, v in every.items()}
    with np.errstate(invalid="ignore", over="ignore"):        # NaN/inf: Mesh refuses them
        points = np.array(ds.points, dtype=np.float64).reshape(-1, 3)
    mesh = Mesh(points, cells,
                point_data=_arrays(ds.point_data), cell_data=cell_data, other_cells=other,
                source=source, file_ids=hex_ids, other_file_ids=other_ids,
                other_cell_data=[{k: v[ids] for k, v in every.items()} for ids in other_ids])
    mesh.skipped_cells = skipped_cells(np.asarray(ds.celltypes))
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
        return _grid_mesh(points, dims, point_data, cell_data, source)
    types = _cell_types_array(ds)
    types = (np.zeros(0, dtype=np.int64) if types is None
             else vtk_to_numpy(types).astype(np.int64))
    blocks = _cell_blocks(ds, types, len(points), where, keep_other)
    shape = ds.GetFieldData().GetArray(SHAPE_FIELD)
    shape = None if shape is None else vtk_to_numpy(shape)
    return _cells_mesh(points, types, blocks, point_data, cell_data, shape, source)


def _grid_mesh(points, dims, point_data, cell_data, source):
    """The Mesh of a structured grid of ``dims`` points (refused unless 3-D)."""
    dims = tuple(int(d) for d in dims)
    shape = tuple(d - 1 for d in dims)
    if min(shape) < 1:
        where = f"{source}: " if source else ""
        raise InvalidMeshError(f"{where}the structured grid has {dims} points, so no "
                               "hexahedral cells (it is 1-D or 2-D); hexmap needs a 3-D grid "
                               "with at least 2 points along each axis.")
    return Mesh(points, grid_cells(shape), point_data=point_data, cell_data=cell_data,
                structured_shape=shape, source=source)


def _cells_mesh(points, types, blocks, point_data, cell_data, shape, source):
    """The Mesh of an unstructured grid's cells ``blocks`` (:func:`_blocks`) of ``types``;
    ``shape`` the grid shape hexmap recorded in the file, kept when the cells match it."""
    hex_ids, cells, other, other_ids = blocks
    if hex_ids.size == 0:                       # (``types`` is None only when all are hexahedra)
        where = f"{source}: " if source else ""
        found = ", ".join(f"{n} {type_name(t)}" for t, n in zip(*np.unique(types, return_counts=True)))
        raise InvalidMeshError(f"{where}no hexahedra found (cells: {found}); hexmap needs "
                               "hexahedral cells (VTK_HEXAHEDRON 12 or VTK_VOXEL 11)."
                               + higher_order_hint([type_name(t) for t in np.unique(types)]))
    other_data = None
    if types is not None and hex_ids.size < len(types):
        # the other cells' rows too (boundary ids of quads, ...), written back with them
        other_data = [{k: v[ids] for k, v in cell_data.items()} for ids in other_ids]
        cell_data = {k: v[hex_ids] for k, v in cell_data.items()}
    mesh = Mesh(points, cells, point_data=point_data, cell_data=cell_data, other_cells=other,
                source=source, file_ids=hex_ids, other_file_ids=other_ids,
                other_cell_data=other_data)
    if types is not None:
        mesh.skipped_cells = skipped_cells(types)
    if shape is not None:
        shape = np.asarray(shape).ravel()
        if _is_structured(mesh, shape):
            mesh.structured_shape = tuple(int(x) for x in shape)
    return mesh


def _parts_to_mesh(parts, source, keep_other, views=True):
    """:func:`_plain_to_mesh` of the arrays of an unstructured or structured grid that
    :func:`_read_parts` sent back.  ``views``: the arrays are views of the isolated child's
    whole reply, which would stay in memory as long as any of them, so what the mesh keeps
    is copied once; otherwise (read in-process, or large arrays each in a file of its own:
    :func:`hexmap.io._guard.own_files`) they are kept as they are."""
    where = f"{source}: " if source else ""
    keep = np.array if views else np.asarray

    def arrays(items):
        return {name or f"array_{i}": keep(arr) for i, (name, arr, _) in enumerate(items)
                if arr.dtype.kind in "biuf"}
    points = keep(parts["points"], dtype=np.float64).reshape(-1, 3)
    point_data, cell_data = arrays(parts["point_data"]), arrays(parts["cell_data"])
    if parts["kind"] == "vtkStructuredGrid":
        return _grid_mesh(points, parts["dimensions"], point_data, cell_data, source)
    shape = next((arr for name, arr, _ in parts["field_data"] if name == SHAPE_FIELD), None)
    uniform = parts.get("uniform")
    if uniform and uniform[:2] in ((12, 8), (11, 8)) and parts.get("types") is None:
        # hexahedra (or voxels) only: the connectivity is the (n, 8) table, as in _blocks
        cells = np.asarray(parts["connectivity"]).astype(np.int64, copy=views).reshape(-1, 8)
        if uniform[0] == 11:
            cells = cells[:, VOXEL_TO_HEX]
        n = uniform[2]
        blocks = np.arange(n), cells, [], []
        return _cells_mesh(points, None, blocks, point_data, cell_data, shape, source)
    expand_uniform(parts)
    types = np.asarray(parts["types"]).astype(np.int64)
    blocks = _blocks(types, parts["offsets"], parts["connectivity"], len(points), where,
                     keep_other, owned=not views)
    return _cells_mesh(points, types, blocks, point_data, cell_data, shape, source)


#: Cells compared per step in :func:`_is_structured` (temporaries of a few MB).
STRUCTURE_BLOCK = 1 << 16


def _is_structured(mesh, shape):
    """Whether ``mesh``'s hexahedra and points are numbered as the grid ``shape``: whether
    ``mesh.cells`` equals ``grid_cells(shape)``, tested without building it.

    ``grid_cells`` gives cell ``c = i + NI (j + NJ k)`` the base point ``i + (NI+1) (j +
    (NJ+1) k)`` as corner 0 and ``base + offset[v]`` as corner ``v`` (``offset`` the same for
    every cell), so the cells match exactly when their corner 0 is the base and each corner
    minus corner 0 is its offset; checked block by block, stopping at the first block that
    differs."""
    if len(shape) != 3 or min(shape) < 1 or np.prod(shape) != mesh.n_cells:
        return False
    if np.prod(np.asarray(shape) + 1) != mesh.n_points:
        return False
    ni, nj, nk = (int(x) for x in shape)
    offset = grid_cells((1, 1, 1))[0]                       # of the unit grid ...
    unit = np.array([offset % 2, offset // 2 % 2, offset // 4], dtype=np.int64)   # (i, j, k)
    offset = unit[0] + (ni + 1) * (unit[1] + (nj + 1) * unit[2])                # ... here
    cells = mesh.cells
    n = len(cells)
    for lo in range(0, n, STRUCTURE_BLOCK):
        rows = cells[lo:lo + STRUCTURE_BLOCK]
        c = np.arange(lo, lo + len(rows), dtype=np.int64)
        base = c + c // ni + (ni + 1) * (c // (ni * nj))    # = i + (NI+1) (j + (NJ+1) k)
        if not np.array_equal(rows[:, 0], base):
            return False
        # corner 0 is the base (exactly): corner v - corner 0 == offset[v] is corner v == its
        # grid point, without overflow in int64 for any stored value
        if not np.array_equal(np.subtract(rows[:, 1:], rows[:, :1], dtype=np.int64),
                              np.broadcast_to(offset[1:], (len(rows), 7))):
            return False
    return True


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


def mesh_to_ugrid(mesh, other_cells="keep", copy=False):
    """A ``pyvista.UnstructuredGrid`` of ``mesh``: its hexahedra and (``other_cells="keep"``)
    other cells in the file's order (``Mesh.file_ids``; hexahedra first for a mesh hexmap
    made), other cells' cell-data rows from ``Mesh.other_cell_data``, else NaN (floats) or
    0.  ``copy``: the grid gets its own
    points and point data (otherwise it shares the mesh's arrays, for writing at once).

    A structured mesh records its ``structured_shape`` in field data ``hexmap_structured_shape``.
    """
    import pyvista as pv

    from ._order import block_cell_data, written_blocks
    blocks = written_blocks(mesh, other_cells, sources=True)
    flat = np.concatenate([np.hstack([np.full((len(c), 1), c.shape[1], np.int64), c]).ravel()
                           for _, c, _, _ in blocks])
    types = np.concatenate([np.full(len(c), 12 if rows is not None else type_id(t), np.uint8)
                            for t, c, rows, _ in blocks])
    own = np.array if copy else (lambda a: a)
    grid = pv.UnstructuredGrid(flat, types, own(mesh.points))
    for name, arr in mesh.point_data.items():
        grid.point_data[name] = own(_vtk_array_ready(arr))
    for name, arr in mesh.cell_data.items():
        grid.cell_data[name] = np.concatenate(block_cell_data(
            _vtk_array_ready(arr), blocks, name, mesh.other_cell_data))
    if mesh.structured_shape is not None:
        grid.field_data[SHAPE_FIELD] = np.asarray(mesh.structured_shape, dtype=np.int64)
    return grid


def hexahedra_grid(mesh):
    """The ``vtkUnstructuredGrid`` that :func:`mesh_to_ugrid` gives for a mesh of hexahedra
    only, in file order, or None for any other mesh; built from ``vtkmodules`` alone (no
    pyvista import, ~0.5 s of a process) and without copies: VTK reads the mesh's own
    arrays (for writing them at once).  The first point and cell array are the active
    scalars, as pyvista makes them, so the file is byte for byte the same."""
    from vtkmodules.util.numpy_support import numpy_to_vtk

    from ._order import written_blocks
    blocks = written_blocks(mesh, "drop")
    if mesh.other_cells and any(len(c) for _, c in mesh.other_cells):
        return None
    if len(blocks) != 1 or not np.array_equal(blocks[0][2], np.arange(mesh.n_cells)):
        return None
    ug = cells_to_grid(mesh.points, mesh.cells, 12, share=True, share_cells=True)
    for attributes, arrays in ((ug.GetPointData(), mesh.point_data),
                               (ug.GetCellData(), mesh.cell_data)):
        for i, (name, arr) in enumerate(arrays.items()):
            a = numpy_to_vtk(_vtk_array_ready(arr), deep=False)
            a.SetName(name)
            attributes.AddArray(a)
            if i == 0:
                attributes.SetActiveScalars(name)
    if mesh.structured_shape is not None:
        ug.GetFieldData().AddArray(to_vtk_array(
            SHAPE_FIELD, np.asarray(mesh.structured_shape, dtype=np.int64)))
    return ug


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
        data = hexahedra_grid(mesh) if suffix == ".vtu" else None
        if data is None:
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


def preload_writer(path):
    """Import now the VTK modules :func:`write_vtk` will use for ``path`` (by extension;
    nothing for other formats): ~0.3 s of a process that a caller with idle time (waiting
    for a read ahead) takes off its write."""
    import importlib
    suffix = Path(path).suffix.lower()
    if suffix not in (".vtu", ".vts", ".vtk"):
        return
    for name in ("vtkmodules.util.numpy_support", "vtkmodules.vtkCommonCore",
                 "vtkmodules.vtkCommonDataModel",
                 "vtkmodules.vtkIOLegacy" if suffix == ".vtk" else "vtkmodules.vtkIOXML"):
        importlib.import_module(name)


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


#: VTK XML writer of each dataset class (:func:`save_xml`).
_XML_WRITERS = {"vtkImageData": "vtkXMLImageDataWriter",
                "vtkRectilinearGrid": "vtkXMLRectilinearGridWriter",
                "vtkStructuredGrid": "vtkXMLStructuredGridWriter",
                "vtkUnstructuredGrid": "vtkXMLUnstructuredGridWriter",
                "vtkPolyData": "vtkXMLPolyDataWriter"}


def save_xml(tmp, dataset, path, compression="zlib"):
    """Write a VTK / pyvista ``dataset`` to ``tmp`` as VTK XML (its own type) with appended
    binary data, as :func:`write_vtk` does.  Not pyvista's ``save``: its inline binary mode
    writes each vector array's L2_NORM_RANGE as an InformationKey, ``-nan`` for an array
    that is NaN everywhere (a field sampled at points that are all outside), which VTK's and
    ParaView's readers then refuse ("Error reading InformationKey element")."""
    name = _XML_WRITERS[dataset.GetClassName()]
    writer = vtk_class(name)()
    configure_xml_writer(writer, True, compression)
    run_writer(writer, dataset, tmp, path)


# ---- plain VTK objects <-> numpy (vtkmodules only: no pyvista, no pip ``vtk``) ----------

def vtk_arrays(attributes):
    """Named numeric arrays of a ``vtkDataSetAttributes`` / ``vtkFieldData`` as numpy copies
    (string and other non-numeric arrays are left out; unnamed arrays become ``array_<i>``)."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    out = {}
    for i in range(attributes.GetNumberOfArrays()):
        arr = attributes.GetArray(i)          # None for vtkStringArray and friends
        if arr is None:
            continue
        values = np.array(vtk_to_numpy(arr))
        if values.dtype.kind in "biuf":
            out[arr.GetName() or f"array_{i}"] = values
    return out


def to_vtk_array(name, values):
    """A named VTK data array holding a copy of ``values`` ((k,) or (k, m); bool as uint8)."""
    from vtkmodules.util.numpy_support import numpy_to_vtk
    arr = numpy_to_vtk(_vtk_array_ready(values), deep=True)
    arr.SetName(name)
    return arr


def add_arrays(attributes, arrays):
    """Add every ``name -> (k, ...) array`` of ``arrays`` to a vtkPointData / vtkCellData /
    vtkFieldData, replacing arrays of the same name."""
    for name, values in arrays.items():
        attributes.AddArray(to_vtk_array(name, values))


def as_unstructured(dataset):
    """``dataset`` itself if it is a ``vtkUnstructuredGrid``, else a copy as one
    (``vtkAppendFilter``: structured grids, image data (voxels), rectilinear grids, ...).

    Datasets whose points are implicit (image data, rectilinear grids) get double points:
    vtkAppendFilter's default precision made them float32, which moved every point of an
    ImageData with spacing 0.7 by up to 1e-7 and so every located / sampled value too."""
    from vtkmodules.vtkCommonDataModel import (
        vtkExplicitStructuredGrid,
        vtkPointSet,
        vtkUnstructuredGrid,
    )
    if isinstance(dataset, vtkUnstructuredGrid):
        return dataset
    if isinstance(dataset, vtkExplicitStructuredGrid):
        return _explicit_to_unstructured(dataset)
    from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm
    from vtkmodules.vtkFiltersCore import vtkAppendFilter
    app = vtkAppendFilter()
    if not isinstance(dataset, vtkPointSet):    # point sets keep their own points' type
        app.SetOutputPointsPrecision(vtkAlgorithm.DOUBLE_PRECISION)
    app.AddInputData(dataset)
    app.Update()
    out = vtkUnstructuredGrid()
    out.ShallowCopy(app.GetOutput())
    return out


def _explicit_to_unstructured(dataset):
    """A ``vtkUnstructuredGrid`` of a ``vtkExplicitStructuredGrid``'s hexahedra, sharing its
    points, cells and arrays, cell ``i`` being its cell ``i``.  vtkAppendFilter crashed the
    process (SIGSEGV) on one with hidden cells (``hide_cells``), and VTK's own conversion
    leaves hidden cells out, renumbering the rest."""
    from vtkmodules.vtkCommonDataModel import vtkUnstructuredGrid
    out = vtkUnstructuredGrid()
    out.SetPoints(dataset.GetPoints())
    cells = dataset.GetCells()
    if cells is not None and cells.GetNumberOfCells():
        out.SetCells(12, cells)                 # VTK_HEXAHEDRON: every cell of the grid
    out.GetPointData().ShallowCopy(dataset.GetPointData())
    out.GetCellData().ShallowCopy(dataset.GetCellData())
    out.GetFieldData().ShallowCopy(dataset.GetFieldData())
    return out


def dataset_points(dataset):
    """``(k, 3) float64``: the points of any VTK dataset, in its point order."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonDataModel import vtkImageData, vtkPointSet, vtkRectilinearGrid
    if isinstance(dataset, vtkPointSet):
        pts = dataset.GetPoints()
        if pts is None:
            return np.zeros((0, 3))
        return np.array(vtk_to_numpy(pts.GetData()), dtype=np.float64).reshape(-1, 3)
    if isinstance(dataset, vtkRectilinearGrid):
        xyz = [np.asarray(vtk_to_numpy(c), dtype=np.float64) for c in
               (dataset.GetXCoordinates(), dataset.GetYCoordinates(), dataset.GetZCoordinates())]
        z, y, x = np.meshgrid(xyz[2], xyz[1], xyz[0], indexing="ij")   # x fastest
        return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    if isinstance(dataset, vtkImageData):
        ext = dataset.GetExtent()
        ijk = [np.arange(ext[2 * a], ext[2 * a + 1] + 1, dtype=np.float64) for a in range(3)]
        k, j, i = np.meshgrid(ijk[2], ijk[1], ijk[0], indexing="ij")
        index = np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1)
        spacing = np.asarray(dataset.GetSpacing(), dtype=np.float64)
        direction = np.eye(3)
        if hasattr(dataset, "GetDirectionMatrix"):
            m = dataset.GetDirectionMatrix()
            direction = np.array([[m.GetElement(r, c) for c in range(3)] for r in range(3)])
        return np.asarray(dataset.GetOrigin(), dtype=np.float64) + (index * spacing) @ direction.T
    n = dataset.GetNumberOfPoints()
    return np.array([dataset.GetPoint(i) for i in range(n)], dtype=np.float64).reshape(-1, 3)


def cells_to_grid(points, cells, cell_type, point_data=None, cell_data=None, share=False,
                  share_cells=False):
    """A ``vtkUnstructuredGrid`` of ``cells (n, k)`` of one ``cell_type`` over ``points``.

    ``share=True``: VTK uses the numpy buffer of ``points`` (when already float64 and
    contiguous) instead of a copy; for arrays the caller made for the grid and does not
    change afterwards (numpy_to_vtk keeps them alive with the vtkPoints' array).  The cell
    array is copied: ``vtkCellArray.SetData`` may take the buffer into arrays of its
    own, and the numpy reference dies with the array passed (ParaView 5.11's VTK then read
    freed connectivity: indices like 9e13).  ``share_cells=True`` (a grid written at once,
    :func:`hexahedra_grid`): VTK uses the buffer of ``cells`` too (int64, contiguous) and
    the offsets' (vtkIdType arrays, which the cell array takes as they are), both kept
    alive by the returned grid's Python object (``_hexmap_buffers``), so nothing is
    freed while the caller holds it: 72 MB not copied for 1e6 hexahedra (0.13 s).  With
    ``share_cells``, int32 ``cells`` stay int32 (the offsets too: the caller checks that
    ``k * n`` fits), a 32-bit cell array that VTK writes as Int32 arrays; any other
    dtype becomes int64."""
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkUnstructuredGrid
    cells = np.asarray(cells)
    if not (share_cells and cells.dtype == np.int32):
        cells = cells.astype(np.int64, copy=False)
    deep = not share
    ug = vtkUnstructuredGrid()
    pts = vtkPoints()
    pts.SetData(numpy_to_vtk(np.ascontiguousarray(points, dtype=np.float64), deep=deep))
    ug.SetPoints(pts)
    offsets = np.arange(0, cells.shape[1] * len(cells) + 1, cells.shape[1], dtype=cells.dtype)
    if share_cells:
        buffers = (offsets, np.ascontiguousarray(cells).reshape(-1))
        ug._hexmap_buffers = buffers
        # int64: vtkIdType arrays; int32: vtkTypeInt32Array, which the cell array keeps
        to_vtk = numpy_to_vtkIdTypeArray if cells.dtype == np.int64 else numpy_to_vtk
        offsets, conn = (to_vtk(b) for b in buffers)
    else:
        offsets = numpy_to_vtk(offsets, deep=True)
        conn = numpy_to_vtk(np.ascontiguousarray(cells.ravel()), deep=True)
    cell_array = vtkCellArray()
    cell_array.SetData(offsets, conn)
    ug.SetCells(int(cell_type), cell_array)
    add_arrays(ug.GetPointData(), point_data or {})
    add_arrays(ug.GetCellData(), cell_data or {})
    return ug


def write_point_cloud(tmp, points, arrays, compression="none", path=None, polygons=None,
                      grid=False):
    """Write ``points (k, 3)`` with vertex cells (or ``polygons``: ``(offsets,
    connectivity)`` in VTK's cell-array layout) and the point ``arrays`` (name -> ``(k,)`` /
    ``(k, c)``) as a .vtp (``grid=True``: a .vtu, polygons as triangles, quads or polygons)
    to ``tmp`` with VTK's XML writer, appended binary data compressed with ``compression``
    (:data:`COMPRESSIONS`).  The numpy buffers are shared with VTK, not copied."""
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    k = len(points)
    cloud = vtk_class("vtkUnstructuredGrid" if grid else "vtkPolyData")()
    vpts = vtk_class("vtkPoints")()
    keep = [np.ascontiguousarray(points, dtype=np.float64)]
    vpts.SetData(numpy_to_vtk(keep[0]))
    cloud.SetPoints(vpts)
    cells = vtk_class("vtkCellArray")()
    if polygons is not None and len(polygons.offsets) > 1:
        keep += [np.ascontiguousarray(polygons.offsets, dtype=np.int64),
                 np.ascontiguousarray(polygons.connectivity, dtype=np.int64)]
        sizes = np.diff(keep[1])
        types = np.where(sizes == 3, 5, np.where(sizes == 4, 9, 7)).astype(np.uint8)
    else:
        keep += [np.arange(k + 1, dtype=np.int64), np.arange(k, dtype=np.int64)]
        types = np.ones(k, dtype=np.uint8)                      # VTK_VERTEX
        polygons = None
    cells.SetData(numpy_to_vtkIdTypeArray(keep[1]), numpy_to_vtkIdTypeArray(keep[2]))
    if grid:
        keep.append(types)
        cloud.SetCells(numpy_to_vtk(types), cells)              # uint8: vtkUnsignedCharArray
    elif polygons is not None:
        cloud.SetPolys(cells)
    else:
        cloud.SetVerts(cells)
    for name, arr in arrays.items():
        keep.append(_vtk_array_ready(arr))
        varr = numpy_to_vtk(keep[-1])
        varr.SetName(name)
        cloud.GetPointData().AddArray(varr)
    writer = vtk_class("vtkXMLUnstructuredGridWriter" if grid else "vtkXMLPolyDataWriter")()
    configure_xml_writer(writer, True, compression)
    run_writer(writer, cloud, tmp, path or tmp)

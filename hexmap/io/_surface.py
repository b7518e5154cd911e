"""Triangle surfaces and tetrahedral meshes (what ``hexmap mesh`` reads and writes besides
hexahedral meshes), and polygon surfaces as point sets (what ``locate`` / ``transfer`` read
and keep), through pyvista/VTK."""

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from hexmap.errors import InvalidArgumentError, InvalidMeshError, MeshFormatError

from ._atomic import atomic_output
from ._paths import existing_file

#: File suffixes read as triangle surfaces; everything else is read as a volume mesh.
SURFACE_SUFFIXES = (".stl", ".ply", ".obj", ".vtp", ".off", ".g", ".byu")


def is_surface_file(path):
    """True when ``path``'s suffix is one of :data:`SURFACE_SUFFIXES`."""
    return os.fspath(path).lower().endswith(SURFACE_SUFFIXES)


def _read_quietly(pv, path):
    """``pv.read(path)`` without VTK's multi-line error dumps on stderr (pyvista logs them and
    warns); returns the dataset and VTK's first error line ('' if none)."""
    import logging
    import warnings

    import vtk
    window = vtk.vtkStringOutputWindow()
    previous = vtk.vtkOutputWindow.GetInstance()
    vtk.vtkOutputWindow.SetInstance(window)
    logging.disable(logging.ERROR)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            data = pv.read(path)
    finally:
        logging.disable(logging.NOTSET)
        vtk.vtkOutputWindow.SetInstance(previous)
    text = window.GetOutput() + "\n".join(str(w.message) for w in caught)
    lines = [ln.strip() for ln in text.splitlines() if "error" in ln.lower()]
    said = next((ln for ln in lines if not any(noise in ln for noise in (
        "pyvista reader", "vtkInformation", "returned failure", "Aborting"))),
        lines[0] if lines else "")
    return data, said[:200]


def read_surface(path):
    """Read a triangle surface (STL, PLY, OBJ, VTP, ...) with pyvista.

    Polygons are triangulated; duplicate points are merged.

    Returns
    -------
    points : (p, 3) float
    faces : (f, 3) int
    """
    from ._guard import isolated
    path = existing_file(path, "surface")
    return isolated(_read_surface_here, path, path=path)


def _read_surface_here(path):
    import pyvista as pv
    try:
        data, vtk_said = _read_quietly(pv, path)
    except Exception as exc:   # pyvista raises bare ValueError/IOError on unknown content
        raise MeshFormatError(f"{path}: could not read it as a surface ({exc}).") from exc
    if not isinstance(data, pv.PolyData):
        try:
            data = data.extract_surface(algorithm="dataset_surface")
        except TypeError:        # pyvista < 0.47 has no `algorithm`
            data = data.extract_surface()
    data = data.triangulate().clean()
    if data.n_cells == 0 or data.n_points == 0:
        why = f" (VTK: {vtk_said})" if vtk_said else ""
        raise InvalidMeshError(f"{path}: the surface has no triangles{why}; hexmap mesh needs "
                               "a closed triangle surface.")
    faces = data.regular_faces if data.is_all_triangles else None
    if faces is None:
        raise InvalidMeshError(f"{path}: the surface has lines or points besides triangles; "
                               "remove them or give a pure triangle surface.")
    return np.asarray(data.points, dtype=np.float64), np.asarray(faces, dtype=np.int64)


#: Surface files whose vertices ``locate`` / ``transfer`` read as points, polygons kept.
POLYGON_SUFFIXES = (".vtp", ".stl", ".ply", ".obj")


class Polygons(NamedTuple):
    """Polygons over a point set in VTK's cell-array layout: polygon ``i`` is
    ``connectivity[offsets[i]:offsets[i + 1]]`` (point ids)."""
    offsets: np.ndarray
    connectivity: np.ndarray

    def __len__(self):
        return len(self.offsets) - 1


def read_polygons(path):
    """Read a surface file (.vtp, .stl, .ply, .obj) as it is: its points in file order (VTK's
    readers; STL's repeated corners merged, as ParaView shows them) and its polygons (lines
    and vertex cells are not kept), in an isolated child (:func:`hexmap.io.read_vtk`).

    Returns
    -------
    points : (p, 3) float64
    polygons : Polygons or None
        None when the file has no polygons (a point cloud).
    """
    from ._vtk import read_parts
    path = existing_file(path, "points")
    parts = read_parts(path)
    if parts["kind"] != "vtkPolyData":
        kind = parts["kind"].replace("vtk", "", 1)
        raise MeshFormatError(f"{path}: holds a {kind}, not a surface; give "
                              "the points of a .vtp/.stl/.ply/.obj surface or a point file.")
    points = np.array(parts["points"], dtype=np.float64).reshape(-1, 3)
    offsets, conn = parts["Polys"]
    if offsets is None or len(offsets) < 2:
        return points, None
    return points, Polygons(np.array(offsets, dtype=np.int64), np.array(conn, dtype=np.int64))


def write_tets(path, points, tets, protect=()):
    """Write a tetrahedral mesh ``tets (m, 4)`` over ``points (p, 3)`` as VTK (atomic)."""
    import pyvista as pv
    if Path(path).suffix.lower() not in (".vtu", ".vtk"):
        raise InvalidArgumentError(f"{path}: the tetrahedra are written as VTK; give a .vtu "
                                   "or .vtk file name.")
    grid = pv.UnstructuredGrid({pv.CellType.TETRA: np.asarray(tets)}, np.asarray(points))
    with atomic_output(path, protect=protect) as tmp:
        grid.save(str(tmp))

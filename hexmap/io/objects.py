"""Objects of any kind pyvista/meshio read (surfaces, volume meshes, images) for free-form
deformation: read, write in the same format, their volume cells, and the before/after
picture of ``hexmap deform --plot``."""

from pathlib import Path

import numpy as np

#: Object formats pyvista writes itself; other extensions go through meshio.
_PYVISTA_WRITE = (".vtu", ".vtk", ".vtp", ".vts", ".stl", ".ply", ".obj", ".vtm")
#: Largest number of cloud points drawn by --plot (every k-th point beyond it).
PLOT_POINTS = 200_000
#: VTK cell type -> meshio name for the inverted-cell check (voxels are reordered; 8-point
#: Bézier hexahedra, VTK type 79 of degree 1 as ``hexmap weights --bezier`` writes them,
#: have their control points in VTK_HEXAHEDRON order).
_VOLUME_TYPES = {10: "tetra", 12: "hexahedron", 13: "wedge", 14: "pyramid", 11: "hexahedron",
                 79: "hexahedron"}


def read_object(path):
    """A pyvista dataset of any object file (image and rectilinear grids as structured
    grids, since their points will move)."""
    import pyvista as pv

    from hexmap.errors import MeshFileNotFoundError, MeshFormatError
    if not Path(path).exists():
        raise MeshFileNotFoundError(f"{path}: object file not found; check the path.")
    from . import read_vtk
    ds = read_vtk(path)
    if isinstance(ds, (pv.ImageData, pv.RectilinearGrid)):
        ds = ds.cast_to_structured_grid()
    if ds.n_points == 0:
        raise MeshFormatError(f"{path}: has no points to deform.")
    return ds


def object_format_known(path):
    """True where :func:`write_object` has a writer for ``path``'s extension (pyvista's own,
    :data:`hexmap.io.WRITE_FORMATS`, or one meshio knows)."""
    import meshio

    from . import WRITE_FORMATS
    name = str(path).lower()
    return any(name.endswith(ext) for ext in (*_PYVISTA_WRITE, *WRITE_FORMATS,
                                              *meshio.extension_to_filetypes))


def check_object_output(path, ds, what=None):
    """Refuse an object output ``path`` whose format cannot hold the dataset ``ds``: an
    unknown extension, a .vts for a dataset that is no structured grid, a surface format
    for one that is no surface.  ``what`` (a CLI flag) starts the message."""
    import pyvista as pv

    from hexmap.errors import MeshFormatError
    name = f"{what} {path}" if what else str(path)
    suffix = Path(path).suffix.lower()
    if not object_format_known(path):
        raise MeshFormatError(f"{name}: unknown output format {suffix or '(no extension)'!r}; "
                              "use .vtu, .vtk (any object) or .vtp (surfaces).")
    if suffix == ".vts" and not isinstance(ds, pv.StructuredGrid):
        raise MeshFormatError(f"{name}: a .vts file holds structured grids only; the object is "
                              f"a {type(ds).__name__}: write .vtu or .vtk.")
    if suffix in (".stl", ".ply", ".obj", ".vtp") and not isinstance(ds, pv.PolyData):
        raise MeshFormatError(f"{name}: {suffix} holds surfaces; the object is a "
                              f"{type(ds).__name__}: write .vtu or .vtk.")


def write_object(path, ds, protect):
    """Write a pyvista dataset atomically in the format of ``path``'s extension
    (:func:`check_object_output` first)."""
    import pyvista as pv

    from hexmap.errors import MeshFormatError

    from . import atomic_output
    check_object_output(path, ds)
    suffix = Path(path).suffix.lower()
    if suffix == ".vtu" and not isinstance(ds, pv.UnstructuredGrid):
        ds = ds.cast_to_unstructured_grid()   # a .vtu holds any object's cells and data
    with atomic_output(path, protect=protect) as tmp:
        try:
            if suffix in _PYVISTA_WRITE:
                ds.save(str(tmp), binary=True)
            else:
                _save_meshio(tmp, ds, suffix)
        except Exception as exc:     # pyvista/meshio raise assorted types for formats
            raise MeshFormatError(f"{path}: could not write a {type(ds).__name__} in this "
                                  f"format ({type(exc).__name__}: {str(exc).replace(str(tmp), str(path))}); "
                                  "use .vtu, .vtk "
                                  "(any object) or .vtp (surfaces).") from None


def _save_meshio(tmp, ds, suffix):
    """``pyvista.save_meshio`` in the format hexmap gives ``suffix`` (``.msh`` is Gmsh
    MSH 2.2, binary, as :func:`hexmap.write`: meshio alone takes ANSYS Fluent, its first
    writer for ``.msh``), meshio's notes on stderr kept out of the command's output."""
    import contextlib
    import io

    import pyvista as pv

    from ._meshio import FORMATS
    fmt = FORMATS.get(suffix, (None,))[0]
    kwargs = {"file_format": "gmsh22", "binary": True} if fmt == "gmsh" else \
        {"file_format": fmt} if fmt else {}
    sink = io.StringIO()
    with contextlib.redirect_stderr(sink), contextlib.redirect_stdout(sink):
        pv.save_meshio(str(tmp), ds, **kwargs)


def volume_blocks(ds):
    """``[(meshio name, (m, k) int)]`` volume cells of a pyvista dataset, with their
    positions among the dataset's cells (for reporting ids)."""
    import pyvista as pv

    from hexmap.cell.reference import VOXEL_TO_HEX
    if isinstance(ds, pv.PolyData):
        return []
    grid = ds if isinstance(ds, pv.UnstructuredGrid) else ds.cast_to_unstructured_grid()
    types = np.asarray(grid.celltypes)
    blocks = []
    for vtk_type, conn in grid.cells_dict.items():
        name = _VOLUME_TYPES.get(int(vtk_type))
        if name is None:
            continue
        if int(vtk_type) == 79:
            # the 8-point (degree 1) Bézier hexahedra only, from VTK's own arrays: with
            # cells of higher degree among them cells_dict's rows are ragged (numpy's
            # "inhomogeneous shape" ValueError), and those are not checked
            blocks += _linear_bezier_block(grid, types, name)
            continue
        conn = np.asarray(conn, dtype=np.int64)
        if int(vtk_type) == 11:
            conn = conn[:, VOXEL_TO_HEX]
        blocks.append((name, conn, np.flatnonzero(types == vtk_type)))
    return blocks


def _linear_bezier_block(grid, types, name):
    """``[(name, (m, 8) int, ids)]`` of the 8-point Bézier hexahedra (VTK type 79) of
    ``grid``, or ``[]``."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    cells = grid.GetCells()
    offsets = vtk_to_numpy(cells.GetOffsetsArray()).astype(np.int64)
    ids = np.flatnonzero((types == 79) & (np.diff(offsets) == 8))
    if not ids.size:
        return []
    flat = vtk_to_numpy(cells.GetConnectivityArray()).astype(np.int64)
    return [(name, flat[offsets[ids, None] + np.arange(8)], ids)]


def plot_deformation(path, before, after, src, dst, inverse=False, protect=(),
                     window_size=(1600, 800)):
    """Render the object and the lattice before (left) and after (right), off-screen."""
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkLogger

    from . import atomic_output, to_pyvista

    pv.OFF_SCREEN = True
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
    if inverse:
        src, dst = dst, src
    pl = pv.Plotter(off_screen=True, shape=(1, 2), window_size=list(window_size))

    def draw(ds, lattice, title):
        pl.set_background("white")
        grid = to_pyvista(lattice, other_cells="drop")
        grid.point_data.clear()
        grid.cell_data.clear()
        pl.add_mesh(grid.extract_all_edges(), color="steelblue", line_width=1.5)
        pl.add_mesh(pv.PolyData(grid.points), color="navy", point_size=7,
                    render_points_as_spheres=True)
        shown = ds.copy(deep=False)
        shown.point_data.clear()
        shown.cell_data.clear()
        if ds.n_cells == 0 or isinstance(ds, pv.PolyData) and ds.faces.size == 0:
            pts = np.asarray(ds.points)
            step = max(1, len(pts) // PLOT_POINTS)        # the same subset before and after
            pl.add_mesh(pv.PolyData(pts[::step]), color="darkorange", point_size=3)
        else:
            if not isinstance(shown, pv.PolyData):
                shown = shown.extract_surface(algorithm="dataset_surface")
            coarse = not isinstance(ds, pv.PolyData) and ds.n_cells < 20_000  # volume cells
            pl.add_mesh(shown, color="orange", smooth_shading=not coarse, show_edges=coarse,
                        edge_color="saddlebrown", line_width=0.5)
        pl.add_text(title, position="upper_left", font_size=12, color="black")
        pl.view_isometric()

    pl.subplot(0, 0)
    draw(before, src, "before")
    pl.subplot(0, 1)
    draw(after, dst, "after" + (" (inverse)" if inverse else ""))
    pl.link_views()
    with atomic_output(path, protect=protect) as tmp:
        pl.screenshot(str(tmp))
    pl.close()


def normals_names(data, count):
    """Arrays of a VTK point or cell data ``data`` (of ``count`` tuples) holding surface
    normals: the active normals and arrays named ``Normals``/``normals``, 3 components."""
    names = set()
    active = data.GetNormals()
    if active is not None and active.GetName():
        names.add(active.GetName())
    for i in range(data.GetNumberOfArrays()):
        name = data.GetArrayName(i)
        if name and name.lower() == "normals":
            names.add(name)
    return sorted(n for n in names if data.GetArray(n) is not None and
                  data.GetArray(n).GetNumberOfComponents() == 3 and
                  data.GetArray(n).GetNumberOfTuples() == count)


def _cell_centres(ds):
    """``(n_cells, 3)`` parametric centres of the cells of a VTK dataset."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    try:
        from vtkmodules.vtkFiltersCore import vtkCellCenters
    except ImportError:                                 # VTK < 9.1
        from vtkmodules.vtkFiltersGeneral import vtkCellCenters
    f = vtkCellCenters()
    f.SetInputData(ds)
    f.VertexCellsOff()
    f.CopyArraysOff()
    f.Update()
    pts = f.GetOutput().GetPoints()
    if pts is None:
        return np.zeros((0, 3))
    return vtk_to_numpy(pts.GetData()).astype(np.float64)


def polygon_normals(ds, points):
    """``(n_cells, 3)`` unit normals of the polygon cells of a VTK dataset (triangles,
    quads, polygons of a poly data or unstructured grid) with its points moved to
    ``points`` (Newell's formula, in the winding of their corners); NaN rows for other
    cells and degenerate polygons."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonDataModel import vtkPolyData, vtkUnstructuredGrid
    out = np.full((ds.GetNumberOfCells(), 3), np.nan)
    if isinstance(ds, vtkPolyData):
        polys = ds.GetPolys()
        first = ds.GetNumberOfVerts() + ds.GetNumberOfLines()    # VTK's cell order
        ids = first + np.arange(polys.GetNumberOfCells())
        rows = np.arange(len(ids))
    elif isinstance(ds, vtkUnstructuredGrid):
        polys = ds.GetCells()
        from ._vtk import cell_types
        types = cell_types(ds)          # any VTK version (9.6 keeps none for one type)
        ids = rows = np.flatnonzero(np.isin(types, (5, 7, 9)))    # triangle, polygon, quad
    else:
        return out
    if not len(ids):
        return out
    offsets = vtk_to_numpy(polys.GetOffsetsArray()).astype(np.int64)
    conn = vtk_to_numpy(polys.GetConnectivityArray()).astype(np.int64)
    starts, sizes = offsets[rows], offsets[rows + 1] - offsets[rows]
    good = sizes >= 3
    ids, starts, sizes = ids[good], starts[good], sizes[good]
    if not len(ids):
        return out
    first_of = np.cumsum(sizes) - sizes                 # each polygon's first row below
    pos = np.repeat(starts, sizes) + (np.arange(sizes.sum()) - np.repeat(first_of, sizes))
    nxt = pos + 1
    nxt[np.cumsum(sizes) - 1] = starts                  # each polygon's last edge closes it
    p = np.asarray(points, dtype=np.float64)
    base = np.repeat(p[conn[starts]], sizes, axis=0)    # about a corner: less round-off
    a, b = p[conn[pos]] - base, p[conn[nxt]] - base
    n = np.add.reduceat(np.cross(a, b), first_of, axis=0)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    scale = np.maximum.reduceat(np.abs(a).max(axis=1), first_of) ** 2
    ok = norm[:, 0] > 1e-12 * np.maximum(scale, np.finfo(float).tiny)    # not degenerate
    out[ids[ok]] = n[ok] / norm[ok]
    return out


def transform_normals(before, after, deformation, inverse=False):
    """Set the surface normals of ``after`` (``before``, a VTK dataset, with its points
    moved by ``deformation``, a :class:`hexmap.Deformation`; ``inverse`` for its way back)
    to the deformed ones; returns ``(point array names, cell array names)``.

    Point normals are ``J^-T n`` (:meth:`hexmap.Deformation.transform_normals`); cell
    normals become the moved face's own normal (:func:`polygon_normals`), on the side the
    old normal had of the old face: the deformation keeps orientation (``det J > 0``:
    ``(Ja) x (Jb) = det J  J^-T (a x b)``), so that is the side of ``J^-T n``, without a
    Jacobian per cell (which, at the face's centre, is off by degrees on faces whose corners
    lie in different lattice cells: the deformation has a kink there, the face does not);
    ``J^-T n`` at the cell's centre where a cell is no polygon.  Copied, they were the old
    surface's."""
    from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy

    from ._vtk import dataset_points
    done = []
    for kind, count in (("point", before.GetNumberOfPoints()),
                        ("cell", before.GetNumberOfCells())):
        src = before.GetPointData() if kind == "point" else before.GetCellData()
        dst = after.GetPointData() if kind == "point" else after.GetCellData()
        names = normals_names(src, count)
        if names and kind == "point":
            pts = dataset_points(before)
        if names and kind == "cell":
            faces_before = polygon_normals(before, dataset_points(before))
            faces = polygon_normals(before, dataset_points(after))
            polygon = np.isfinite(faces).all(axis=1) & np.isfinite(faces_before).all(axis=1)
            centres = None
        for name in names:
            old = vtk_to_numpy(src.GetArray(name))
            old64 = old.astype(np.float64)
            if kind == "point":
                new = deformation.transform_normals(pts, old64, inverse=inverse)
            else:
                side = np.sign((faces_before * old64).sum(axis=1))
                use = polygon & (side != 0)
                new = np.zeros_like(old64)
                new[use] = faces[use] * side[use, None]
                rest = np.flatnonzero(~use & (np.abs(old64).sum(axis=1) > 0))
                if rest.size:            # no polygon (or a normal along its face): J^-T n
                    if centres is None:
                        centres = _cell_centres(before)
                    new[rest] = deformation.transform_normals(centres[rest], old64[rest],
                                                              inverse=inverse)
            arr = numpy_to_vtk(np.ascontiguousarray(new.astype(old.dtype)), deep=True)
            arr.SetName(name)
            active = dst.GetNormals()
            dst.AddArray(arr)                   # replaces the array of that name
            if active is not None and active.GetName() == name:
                dst.SetNormals(arr)
        done.append(names)
    return done[0], done[1]

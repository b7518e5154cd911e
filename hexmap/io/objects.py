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

"""Mesh and point-cloud files: the only place hexmap touches VTK readers, meshio or pyvista
for I/O, and the only place node orders are permuted (``reference.VOXEL_TO_HEX``).

Entry points
------------
``read(path) -> Mesh`` and ``write(path, mesh)`` pick the format from the extension:

- VTK, through VTK's own readers/writers: ``.vtu`` (read, write), legacy ``.vtk``
  (unstructured or structured grid; read, write; a DataFile Version 5.1 file whose
  ``vtktypeint32`` arrays VTK's reader refuses, as meshio writes them, is read by meshio), ``.vts`` (structured; read, write, the
  (I, J, K) grid survives), ``.vti`` / ``.vtr`` (read as structured hexahedra).
- meshio: Gmsh ``.msh`` (reads MSH 4.1 and 2.2, writes 2.2), Exodus ``.e/.exo/.ex2``,
  XDMF ``.xdmf/.xmf``, Abaqus ``.inp``, MED ``.med`` (see ``hexmap/io/_meshio.py`` for
  what each keeps: Exodus drops cell data, Abaqus all data; Exodus needs netCDF4, XDMF and
  MED need h5py); medit ``.mesh/.meshb``, Tecplot ``.dat/.tec``, SU2 ``.su2``, Netgen
  ``.vol``, AVS-UCD ``.avs``, FLAC3D ``.f3grid``, MDPA ``.mdpa``, PERMAS ``.post/.dato``
  (read, write); Nastran ``.bdf/.nas/.fem``, CGNS ``.cgns``, UGRID ``.ugrid``, H5M ``.h5m``
  (read only: meshio's writers fail on hexahedra there).  A ``.msh`` that is not Gmsh is
  read as ANSYS/Fluent.

Binary files are exact.  ASCII legacy ``.vtk`` keeps about 11 significant digits (VTK's
legacy writer); ASCII ``.vtu``/``.vts``/``.msh`` are exact.  ``.vtu``/``.vtk`` record a
structured mesh's ``structured_shape`` in field data, so it survives those files too.

Hexahedra (VTK_HEXAHEDRON, and VTK_VOXEL reordered) become ``Mesh.cells``; other cells
go to ``Mesh.other_cells`` with meshio type names, their rows of the cell arrays to
``Mesh.other_cell_data`` (written back with them: a Gmsh boundary's tags).  Point data
and the hexahedra's cell data are kept (bool arrays come back as uint8, arrays with more
than 2 dimensions as ``(n, -1)``).  Gmsh, XDMF and Tecplot hold arrays of a few component
counts only; others are written as ``NAME_0`` .. ``NAME_{k-1}`` and joined back on read
(docs/meshio.md); :func:`keeps_data` says which formats drop point or cell data.  Writes
are atomic and never replace ``mesh.source``.
"""

from pathlib import Path

import numpy as np

from hexmap._lazy import submodules
from hexmap.errors import (
    InvalidArgumentError,
    InvalidMeshError,
    MeshFormatError,
)

from ._atomic import atomic_output, output_group
from ._paths import check_output_path, existing_file
from ._points import PointsWriter, iter_points, read_points, write_points
from ._surface import SURFACE_SUFFIXES, is_surface_file, read_surface, write_tets
from .adapters import from_meshio, from_skfem, to_meshio, to_skfem

__all__ = ["from_skfem", "to_skfem", "from_meshio", "to_meshio", "read", "read_cells",
           "read_surface", "write", "write_tets", "is_surface_file", "SURFACE_SUFFIXES",
           "atomic_output", "output_group", "check_output_path", "to_pyvista", "from_pyvista",
           "read_points", "read_vtk", "keeps_data",
           "iter_points", "write_points", "PointsWriter", "write_like", "READ_FORMATS",
           "WRITE_FORMATS"]

_VTK_READ = (".vtu", ".vtk", ".vts", ".vti", ".vtr")
_VTK_WRITE = (".vtu", ".vtk", ".vts")
from ._meshio import FORMATS as _MESHIO_FORMATS
from ._meshio import READ_ONLY as _MESHIO_READ_ONLY

_MESHIO = tuple(_MESHIO_FORMATS)
#: Extensions :func:`read` accepts.
READ_FORMATS = _VTK_READ + _MESHIO
#: Extensions :func:`write` accepts.
WRITE_FORMATS = _VTK_WRITE + tuple(e for e in _MESHIO if e not in _MESHIO_READ_ONLY)


def read(path, *, keep_other=True):
    """Read a hexahedral mesh file.

    Parameters
    ----------
    path : str or Path
        A file with one of :data:`READ_FORMATS` (by extension, case-insensitive).
    keep_other : bool
        Keep non-hexahedral cells in ``Mesh.other_cells`` (default) or drop them.

    Returns
    -------
    Mesh
        ``points (p, 3) float64``, ``cells (n, 8) int64`` in VTK_HEXAHEDRON order, named
        point and cell data, ``structured_shape`` for structured grids, ``source=str(path)``.
        A .vtu/.vtk of degree-1 rational Bézier hexahedra (VTK type 79, ``hexmap weights
        --bezier``) is read as :func:`hexmap.read_bezier` reads a .vtu: the mesh's
        ``rational_weights`` are the file's (``cell_kind == "rational"``), 1 where it has no
        ``RationalWeights`` array (polynomial Bézier cells, as VTK draws them; VTK's and
        pyvista's legacy .vtk writers do not keep that array, so write Bézier files as
        .vtu); every other file gives linear hexahedra (``cell_kind == "linear"``).

    Raises
    ------
    MeshFileNotFoundError, MeshFormatError (unknown extension, corrupt file),
    InvalidMeshError (no hexahedra, bad indices, NaN/inf points, empty structured grid),
    MissingDependencyError (a format whose optional package is not installed).

    Examples
    --------
    >>> import os, tempfile
    >>> import hexmap
    >>> from hexmap.meshing.samples import box_grid
    >>> path = os.path.join(tempfile.mkdtemp(), "box.vtu")
    >>> hexmap.write(path, box_grid((2, 3, 4)))
    >>> mesh = hexmap.read(path)
    >>> mesh.n_cells, mesh.n_points, mesh.structured_shape
    (24, 60, (2, 3, 4))
    """
    path = existing_file(path)
    suffix = path.suffix.lower()
    if suffix in _VTK_READ:
        from ._vtk import read_mesh
        try:
            out = read_mesh(path, keep_other=keep_other)
        except MeshFormatError as exc:
            if suffix != ".vtk" or "vtktype" not in str(exc):
                raise
            # a legacy file as meshio writes it (DataFile Version 5.1, arrays typed
            # vtktypeint32 / vtktypeint64), whose arrays VTK's legacy reader refuses
            from ._meshio import read_meshio
            return read_meshio(path, keep_other=keep_other, fmt="vtk")
        from hexmap.mesh.mesh import Mesh
        if not isinstance(out, Mesh):       # a dataset of rational Bézier cells
            from .bezier import grid_to_bezier
            return grid_to_bezier(out, str(path))[0]
        return out
    if suffix in _MESHIO:
        from ._meshio import read_meshio
        return read_meshio(path, keep_other=keep_other)
    raise MeshFormatError(f"{path}: unknown mesh format {suffix or '(no extension)'!r}; "
                          f"hexmap reads {', '.join(READ_FORMATS)}.")


def read_cells(path):
    """Every cell of a mesh file, by type, hexahedra or not (what meshing needs).

    Parameters
    ----------
    path : str or Path
        A file with one of :data:`READ_FORMATS`.

    Returns
    -------
    points : (p, 3) float64
    blocks : dict of str -> (m, k) int64
        Connectivity per meshio cell type name (``"tetra"``, ``"wedge"``, ``"pyramid"``,
        ``"hexahedron"`` (voxels reordered into it), ``"triangle"``, ...), VTK point order,
        every id checked against ``points``.  A structured grid gives its hexahedra.
    """
    path = existing_file(path)
    suffix = path.suffix.lower()
    if suffix in _VTK_READ:
        import pyvista as pv

        from ._vtk import cell_blocks, dataset_to_mesh, read_dataset
        try:
            ds = pv.wrap(read_dataset(path))
        except MeshFormatError as exc:
            if suffix != ".vtk" or "vtktype" not in str(exc):
                raise
            # as read(): a legacy file as meshio writes it, read by meshio
            from ._meshio import read_meshio_cells
            ds = read_meshio_cells(path, fmt="vtk")
        if isinstance(ds, tuple):
            points, found = ds
        elif isinstance(ds, (pv.StructuredGrid, pv.ImageData, pv.RectilinearGrid)):
            mesh = dataset_to_mesh(ds, source=str(path))
            return mesh.points, {"hexahedron": mesh.cells}
        else:
            if not isinstance(ds, pv.UnstructuredGrid):
                ds = ds.cast_to_unstructured_grid()
            _, hexes, other = cell_blocks(ds, f"{path}: ")
            points, found = np.asarray(ds.points, dtype=np.float64).reshape(-1, 3), other
            if len(hexes):
                found = [("hexahedron", hexes)] + other
    elif suffix in _MESHIO:
        from ._meshio import read_meshio_cells
        points, found = read_meshio_cells(path)
    else:
        raise MeshFormatError(f"{path}: unknown mesh format {suffix or '(no extension)'!r}; "
                              f"hexmap reads {', '.join(READ_FORMATS)}.")
    blocks = {}
    for name, block in found:
        if block.size and (block.min() < 0 or block.max() >= len(points)):
            raise InvalidMeshError(f"{path}: {name} cells reference point indices outside "
                                   f"0..{len(points) - 1}; the connectivity is corrupt.")
        blocks[name] = np.concatenate([blocks[name], block]) if name in blocks else block
    if not blocks:
        raise InvalidMeshError(f"{path}: the file holds no cells.")
    return points, blocks


def write(path, mesh, *, other_cells="keep", binary=True, overwrite_protect=True,
          compression="zlib", rational="keep"):
    """Write ``mesh`` atomically (temporary file in the same folder, then rename).

    Parameters
    ----------
    path : str or Path
        Output file with one of :data:`WRITE_FORMATS`.  ``.vts`` needs a structured mesh.
    mesh : Mesh
    other_cells : {"keep", "drop"}
        Write ``mesh.other_cells`` with the hexahedra, every cell at its file id
        (:attr:`Mesh.file_ids`, :attr:`Mesh.other_file_ids`: a read-write round trip keeps
        the file's cell order; a mesh built from arrays numbers its other cells after the
        hexahedra), or omit them.
    binary : bool
        Binary data (default) or ASCII where the format has both (.vtu, .vts, .vtk, .msh).
    overwrite_protect : bool or iterable of paths
        ``True``: refuse to replace ``mesh.source`` (the file it was read from).  An iterable
        adds those paths (e.g. every input of a command).  ``False``: no check.
    compression : {"zlib", "lz4", "none"}
        Compressor of a binary .vtu / .vts (other formats ignore it): zlib (default,
        smallest), lz4 (~15x faster to write, a little larger), none (fastest).
    rational : {"keep", "drop"}
        A mesh of rational Bézier cells (``mesh.rational_weights``, as read from a
        ``hexmap weights --bezier`` file): ``"keep"`` writes them as such to a ``.vtu``
        (:func:`hexmap.io.bezier.write_bezier`) and refuses other formats, which would lose
        the weights; ``"drop"`` writes linear hexahedra.

    Raises
    ------
    OutputExistsError, InvalidArgumentError, MeshFormatError, MissingDependencyError.
    """
    from hexmap.mesh.mesh import Mesh
    if not isinstance(mesh, Mesh):
        raise InvalidArgumentError(f"`mesh` must be a hexmap.Mesh; got {type(mesh).__name__}.")
    if other_cells not in ("keep", "drop"):
        raise InvalidArgumentError(f"`other_cells` must be 'keep' or 'drop'; got {other_cells!r}.")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in WRITE_FORMATS:
        raise MeshFormatError(f"{path}: unknown output format {suffix or '(no extension)'!r}; "
                              f"hexmap writes {', '.join(WRITE_FORMATS)}.")
    if overwrite_protect is False:
        protect = []
    else:
        protect = [] if overwrite_protect is True else list(overwrite_protect)
        protect.append(mesh.source)
    if suffix == ".vts" and mesh.other_cells and other_cells == "keep":
        raise MeshFormatError(f"{path}: a .vts file cannot hold the mesh's "
                              f"{sum(mesh.other_cell_counts.values())} non-hexahedral cells; "
                              "write .vtu (from Python, other_cells='drop' leaves them out).")
    _check_arrays(path, mesh)
    from ._points import _check_compression
    _check_compression(compression)
    if rational not in ("keep", "drop"):
        raise InvalidArgumentError(f"`rational` must be 'keep' or 'drop'; got {rational!r}.")
    if rational == "keep" and getattr(mesh, "rational_weights", None) is not None:
        if suffix != ".vtu":
            raise MeshFormatError(f"{path}: the mesh's cells are rational Bézier hexahedra "
                                  "(VTK type 79, as `hexmap weights --bezier` writes them) and "
                                  "only .vtu keeps them; write a .vtu (from Python, "
                                  "rational='drop' writes linear cells).")
        if mesh.other_cells and other_cells == "keep":
            raise MeshFormatError(f"{path}: a rational Bézier file holds hexahedra only, not "
                                  f"the mesh's {sum(mesh.other_cell_counts.values())} other "
                                  "cells; from Python, other_cells='drop' leaves them out.")
        from .bezier import write_bezier
        write_bezier(path, mesh, mesh.rational_weights, protect=protect, binary=binary,
                     compression=compression)
        return
    if suffix in _VTK_WRITE:
        import functools

        from ._vtk import write_vtk
        writer = functools.partial(write_vtk, compression=compression)
    else:
        from ._meshio import write_meshio as writer
    with atomic_output(path, protect=protect) as tmp:
        writer(tmp, mesh, suffix, other_cells=other_cells, binary=binary, path=path)


def keeps_data(path):
    """``(point data, cell data)``: whether :func:`write` keeps them in the format of
    ``path`` (by extension).  VTK and Gmsh, XDMF, MED, Tecplot, AVS-UCD keep both; Exodus
    drops cell data; Abaqus, medit, SU2, Netgen, FLAC3D, MDPA and PERMAS drop all data
    (meshio's writers, without a warning)."""
    suffix = Path(path).suffix.lower()
    if suffix not in WRITE_FORMATS:
        raise MeshFormatError(f"{path}: unknown output format {suffix or '(no extension)'!r}; "
                              f"hexmap writes {', '.join(WRITE_FORMATS)}.")
    if suffix in _VTK_WRITE:
        return True, True
    from ._meshio import keeps_data as _keeps
    return _keeps(suffix)


def read_vtk(path):
    """A pyvista dataset of any file VTK or pyvista reads (``.vtu``, ``.vtp``, ``.stl``, ...),
    read in an isolated child process: a file that crashes or warns VTK's reader raises
    :class:`~hexmap.errors.MeshFormatError` instead of taking the process down."""
    from ._vtk import read_vtk as _read
    return _read(existing_file(path))


def _check_arrays(path, mesh):
    """Every data array must be numeric and named in plain text: a str or object array would
    be dropped silently, and ``<``, ``>``, ``&`` or ``"`` in a name make XML unreadable."""
    for where, arrays in (("point", mesh.point_data), ("cell", mesh.cell_data)):
        for name, arr in arrays.items():
            kind = np.asarray(arr).dtype.kind
            if kind not in "biuf":
                raise InvalidArgumentError(
                    f"{path}: {where} data {name!r} has dtype {np.asarray(arr).dtype}; only "
                    "numeric (bool, int, float) arrays can be written — convert it or drop it.")
            if not isinstance(name, str) or any(c in name for c in '<>&"\n\r\0'):
                raise InvalidArgumentError(
                    f"{path}: {where} data name {name!r} holds one of < > & \" or a line "
                    "break, which VTK writes unescaped (an unreadable file); rename it.")


def to_pyvista(mesh, other_cells="keep"):
    """``pyvista.UnstructuredGrid`` of ``mesh``: hexahedra are cells ``0..n-1`` (VTK type
    12), then the other cells if ``other_cells="keep"``; point and cell data attached
    (copies: editing the grid in place leaves ``mesh`` as it was)."""
    from ._vtk import mesh_to_ugrid
    return mesh_to_ugrid(mesh, other_cells, copy=True)


def from_pyvista(dataset, source=None, keep_other=True):
    """A :class:`~hexmap.Mesh` from a pyvista or VTK dataset (structured grids keep
    their ``structured_shape``; voxels are reordered)."""
    from ._vtk import dataset_to_mesh
    return dataset_to_mesh(dataset, source=source, keep_other=keep_other)


#: Extensions :func:`write_like` accepts (VTK XML datasets, written in their own type).
LIKE_FORMATS = (".vti", ".vtr", ".vts", ".vtu", ".vtp")


def write_like(path, template, point_arrays, protect=()):
    """Write the VTK dataset ``template`` again with extra point data, keeping its type.

    For targets hexmap does not model as a hex mesh, such as image data (``.vti``) and
    rectilinear grids (``.vtr``): the output is the same kind of grid, so ParaView and VTK
    users get back what they gave.  ``point_arrays`` maps names to ``(p, ...)`` arrays in the
    template's point order (the order :func:`read` and :func:`read_points` use).  Atomic;
    never over ``template`` or the paths in ``protect``.
    """
    template = existing_file(template)
    suffix = Path(path).suffix.lower()
    if suffix not in LIKE_FORMATS or suffix != template.suffix.lower():
        raise MeshFormatError(f"{path}: write_like keeps the template's format; give a "
                              f"{template.suffix} file (supported: {', '.join(LIKE_FORMATS)}).")
    from ._vtk import read_vtk
    grid = read_vtk(template)
    for name, values in point_arrays.items():
        values = np.asarray(values)
        if len(values) != grid.n_points:
            raise InvalidArgumentError(f"point array {name!r} has {len(values)} rows; "
                                       f"{template} has {grid.n_points} points.")
        grid.point_data[name] = values.astype(np.uint8) if values.dtype == bool else values
    from ._vtk import save_xml
    with atomic_output(path, protect=(template, *protect)) as tmp:
        save_xml(tmp, grid, path)


__getattr__ = submodules(__name__)   # hexmap.io.<module> on first use

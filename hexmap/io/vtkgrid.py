"""VTK datasets <-> :class:`~hexmap.Mesh` with ``vtkmodules`` and numpy only.

Inside ParaView (its own Python and its own VTK) neither the pip ``vtk`` package nor
pyvista may be imported, so the ParaView plugin (:mod:`hexmap.paraview`) and the cell quality
of :func:`hexmap.check_mesh` go through this module: it uses nothing but the classes every
VTK build has (``vtkmodules.vtkCommonDataModel``, ``vtkCommonCore``, ``vtkFiltersCore``) and
``vtkmodules.util.numpy_support``.  It works on plain VTK objects and on pyvista's wrappers
(which are VTK objects) alike.

- :func:`grid_to_mesh`: any dataset whose cells are linear hexahedra (VTK 12), voxels (11,
  reordered) or degree-1 rational Bézier hexahedra (79) -> ``(mesh, weights)``, ``weights``
  None for linear cells and the file's ``RationalWeights`` per corner for Bézier cells.
- :func:`mesh_to_grid`: a Mesh -> ``vtkUnstructuredGrid`` of VTK_HEXAHEDRON cells.
- :func:`dataset_points` (the ``(k, 3)`` points of any dataset, image data included),
  :func:`vtk_arrays` and :func:`add_arrays` (named numeric arrays <-> numpy), defined in
  ``_vtk`` and re-exported here.
"""

import numpy as np

from hexmap.errors import InvalidMeshError

from ._vtk import (
    add_arrays,
    as_unstructured,
    cell_blocks,
    cell_types,
    cells_to_grid,
    dataset_points,
    higher_order_hint,
    type_name,
    vtk_arrays,
)

__all__ = [
    "add_arrays",
    "as_unstructured",
    "cell_types",
    "cells_to_grid",
    "dataset_points",
    "grid_to_mesh",
    "mesh_to_grid",
    "vtk_arrays",
]

#: VTK cell type ids hexmap reads as hexahedra.
VTK_HEXAHEDRON, VTK_VOXEL = 12, 11


def grid_to_mesh(dataset, source=None):
    """A :class:`Mesh` and its weights from a VTK dataset of hexahedra.

    Parameters
    ----------
    dataset : vtkDataSet
        Linear hexahedra (VTK 12) and voxels (11), with any other cells kept aside in
        ``Mesh.other_cells``; or only degree-1 rational Bézier hexahedra (VTK 79), as
        :func:`hexmap.io.bezier.write_bezier` writes them.
    source : str, optional
        Named in messages (a file, a ParaView source).

    Returns
    -------
    mesh : Mesh
    weights : (n, 8) float or None
        None for linear cells; for Bézier cells the active ``RationalWeights`` of each
        corner (1 where there are none).

    Raises
    ------
    InvalidMeshError (no hexahedra), MeshFormatError (Bézier cells mixed with others, or of
    degree above 1).
    """
    from .bezier import VTK_BEZIER_HEXAHEDRON, grid_to_bezier

    where = f"{source}: " if source else ""
    ds = as_unstructured(dataset)
    if (cell_types(ds) == VTK_BEZIER_HEXAHEDRON).any():
        return grid_to_bezier(ds, source)
    hex_ids, cells, other, other_ids = cell_blocks(ds, where, ids=True)
    if hex_ids.size == 0:
        types = cell_types(ds)
        found = ", ".join(f"{n} {type_name(t)}" for t, n in zip(*np.unique(types,
                                                                          return_counts=True)))
        raise InvalidMeshError(f"{where}no hexahedra found (cells: {found}); hexmap needs "
                               "hexahedral cells (VTK_HEXAHEDRON 12, VTK_VOXEL 11 or degree-1 "
                               "VTK_BEZIER_HEXAHEDRON 79)."
                               + higher_order_hint([type_name(t) for t in np.unique(types)]))
    from hexmap.mesh.mesh import Mesh
    every = vtk_arrays(ds.GetCellData())
    cell_data = {k: v[hex_ids] for k, v in every.items()}
    mesh = Mesh(dataset_points(ds), cells, point_data=vtk_arrays(ds.GetPointData()),
                cell_data=cell_data, other_cells=other, source=source, file_ids=hex_ids,
                other_file_ids=other_ids,
                other_cell_data=[{k: v[ids] for k, v in every.items()} for ids in other_ids])
    from ._vtk import skipped_cells
    mesh.skipped_cells = skipped_cells(cell_types(ds))
    return mesh, None


def mesh_to_grid(mesh):
    """A ``vtkUnstructuredGrid`` of ``mesh``'s hexahedra (VTK 12, cells ``0..n-1``) with its
    point and cell data (``other_cells`` are left out)."""
    return cells_to_grid(mesh.points, mesh.cells, VTK_HEXAHEDRON, mesh.point_data,
                         mesh.cell_data)

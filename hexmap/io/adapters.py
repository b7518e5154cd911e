"""In-memory adapters: hexmap meshes to and from scikit-fem and meshio objects.

The node orders are the only thing that differs: hexmap keeps VTK_HEXAHEDRON order
(:mod:`hexmap.cell.reference`); meshio's linear hexahedra are in VTK order too; scikit-fem's
``MeshHex`` numbers the 8 corners of its reference cube differently, and ``SKFEM_TO_VTK``
(from scikit-fem's own meshio conversion) maps between them: VTK corner ``v`` is
scikit-fem's corner ``SKFEM_TO_VTK[v]``.
"""

import copy

import numpy as np

from hexmap._validation import not_a_mesh
from hexmap.errors import InvalidArgumentError, MissingDependencyError
from hexmap.mesh.mesh import Mesh

#: (8,) int: VTK corner ``v`` of a hexahedron is scikit-fem ``MeshHex`` corner
#: ``SKFEM_TO_VTK[v]`` (``skfem.io.meshio.HEX_MAPPING[:8]``).
SKFEM_TO_VTK = np.array([0, 3, 6, 2, 1, 5, 7, 4], dtype=np.int64)


def from_skfem(mesh, point_data=None, cell_data=None):
    """A :class:`hexmap.Mesh` of a scikit-fem ``MeshHex`` (linear hexahedra).

    ``hexmap.Mesh(m.p.T, m.t.T)`` would take scikit-fem's corner order for VTK's and find
    every cell inverted; this reorders the corners.  Cells of the other handedness (which
    scikit-fem accepts: those of ``m.mirrored(...)``) get their top and bottom faces
    swapped, the same cell and Q1 interpolant in VTK's orientation; cell ``i`` stays
    element ``i`` and point ``i`` node ``i``.

    Examples
    --------
    >>> import skfem, hexmap
    >>> m = skfem.MeshHex.init_tensor([0, 1, 2], [0, 1], [0, 0.5, 1])
    >>> mesh = hexmap.io.from_skfem(m)
    >>> bool(hexmap.check_mesh(mesh, quality=False).ok), mesh.n_cells
    (True, 4)
    """
    p = getattr(mesh, "p", None)
    t = getattr(mesh, "t", None)
    if p is None or t is None or np.asarray(t).shape[0] != 8:
        raise InvalidArgumentError(f"`mesh` must be a scikit-fem MeshHex (linear hexahedra, "
                                   f"t of shape (8, n)); got {type(mesh).__name__}.")
    elem = getattr(getattr(mesh, "elem", None), "__name__", "ElementHex1")
    if elem != "ElementHex1":
        # MeshHex2 keeps its 27 nodes per cell in p (t: the 8 corners), MeshHex1DG its
        # per-element copies: the corners alone are neither its geometry nor its nodes.
        raise InvalidArgumentError(
            f"`mesh` must be a scikit-fem MeshHex of linear hexahedra (ElementHex1); got "
            f"{type(mesh).__name__} ({elem}): hexmap's cells are linear, and this mesh's p "
            "holds nodes that are not cell corners. Convert it first, e.g. "
            "skfem.MeshHex1(m.p[:, :m.nvertices], m.t) (straight-sided cells).")
    points = np.asarray(p, dtype=np.float64).T
    cells = np.asarray(t).T[:, SKFEM_TO_VTK]
    if len(cells) and cells.min() >= 0 and cells.max() < len(points):
        # scikit-fem takes either handedness (|det J| in its integrals), and its own
        # m.mirrored(...) keeps t as it is, so the cells of a mirrored mesh (m + m.mirrored)
        # are left-handed: read as they come, every such cell was "inverted" and refused.
        # Top and bottom faces swapped, the cell is the same with the same Q1 interpolant.
        flip = _left_handed(points[cells])
        if flip.any():
            cells = cells.copy()
            cells[flip] = cells[flip][:, MIRROR_CORNERS]
    return Mesh(points, cells, point_data=point_data, cell_data=cell_data)


#: The corners of a VTK hexahedron with its bottom and top faces swapped: the same cell,
#: of the other handedness.
MIRROR_CORNERS = np.array([4, 5, 6, 7, 0, 1, 2, 3], dtype=np.int64)


def _left_handed(corners):
    """``(n,) bool``: cells (``(n, 8, 3)`` VTK-ordered corners) whose Jacobian at the centre
    has a negative determinant (the mean edge vectors along s, t and u)."""
    c = corners
    ds = (c[:, [1, 2, 5, 6]] - c[:, [0, 3, 4, 7]]).sum(axis=1)
    dt = (c[:, [3, 2, 7, 6]] - c[:, [0, 1, 4, 5]]).sum(axis=1)
    du = (c[:, 4:] - c[:, :4]).sum(axis=1)
    return np.einsum("ij,ij->i", np.cross(ds, dt), du) < 0


def to_skfem(mesh):
    """A scikit-fem ``MeshHex1`` of a :class:`hexmap.Mesh` (its hexahedra only), node ``i``
    being the mesh's point ``i``.  Points that no hexahedron uses (those of a mixed mesh's
    other cells) stay nodes, so that point data keep their indices, and a warning says so:
    their degrees of freedom have no element, which makes an FE system singular there
    (``.remove_unused_nodes()`` on the result renumbers them away)."""
    try:
        import skfem
    except ImportError as exc:
        raise MissingDependencyError("to_skfem needs scikit-fem: pip install scikit-fem") from exc
    if not isinstance(mesh, Mesh):
        raise not_a_mesh(mesh)
    used = np.zeros(mesh.n_points, dtype=bool)
    used[mesh.cells.ravel()] = True
    if not used.all():
        import warnings
        warnings.warn(f"to_skfem: {int((~used).sum())} of {mesh.n_points} points are used by no "
                      "hexahedron (the mesh's other cells, or unused points); they stay nodes "
                      "without an element, so an FE system is singular at them: call "
                      ".remove_unused_nodes() on the result (it renumbers the nodes) or "
                      "condense them out.", stacklevel=2)
    t = np.empty_like(mesh.cells)
    t[:, SKFEM_TO_VTK] = mesh.cells
    return skfem.MeshHex(np.ascontiguousarray(mesh.points.T), np.ascontiguousarray(t.T))


def from_meshio(m, keep_other=True):
    """A :class:`hexmap.Mesh` of a ``meshio.Mesh``: its hexahedron blocks are the cells,
    other blocks go to ``other_cells`` (``keep_other``), numeric data are kept."""
    from ._meshio import mesh_from_meshio
    if not hasattr(m, "cells") or not hasattr(m, "points"):
        raise InvalidArgumentError(f"`m` must be a meshio.Mesh; got {type(m).__name__}.")
    # copies: the Mesh shared m's points and point data, so m.points *= 1000 moved it
    # under its cached corners (hexmap.read converts a meshio.Mesh of its own, uncopied)
    return mesh_from_meshio(copy.deepcopy(m), keep_other=keep_other)


def to_meshio(mesh, other_cells="keep"):
    """A ``meshio.Mesh`` of a :class:`hexmap.Mesh` (hexahedra first, then its other cells
    with ``other_cells="keep"``)."""
    from ._meshio import mesh_to_meshio
    if not isinstance(mesh, Mesh):
        raise not_a_mesh(mesh)
    if other_cells not in ("keep", "drop"):
        raise InvalidArgumentError(f"`other_cells` must be 'keep' or 'drop'; got {other_cells!r}.")
    return copy.deepcopy(mesh_to_meshio(mesh, other_cells))   # not the mesh's own arrays

"""Repairs of what ``check`` reports but nothing in a mesh's geometry needs: unreferenced
points, mirrored hexahedra and (opt-in) duplicate points — what ``hexmap fix`` does.

:func:`fix_mesh` returns a new :class:`~hexmap.Mesh` and a :class:`FixReport`.  Each repair is
chosen by its flag; whatever is found but not repaired is counted in the report too.

- **unreferenced points** (no hexahedron or other cell uses them; they make a finite element
  system singular): removed, the other points renumbered in order, point data with them.
- **mirrored hexahedra** (status inverted, ``signed_volume < 0``): the corners are put in
  VTK's order by the first of :data:`REORDERINGS` that makes the cell Configuration 1 —
  ``"mirrored"`` swaps the quadrilaterals ``0123`` and ``4567`` (a mirror image of VTK's
  order, as some exporters write), ``"scikit-fem"`` reads the corners in scikit-fem's
  ``MeshHex`` order (``hexmap.Mesh(m.p.T, m.t.T)`` without
  :func:`hexmap.io.from_skfem`); when neither gives Configuration 1, the mirror (which
  always makes the volume positive).  Cell arrays of 8 components per cell (``weights``)
  are per-corner and permuted with the corners; every other cell array stays as it is.
- **duplicate points** (within ``tol.degenerate`` of the bounding-box diagonal and 1e-6 of
  the median edge, the test of ``check``, :meth:`Mesh.duplicate_points`): every group is
  merged into its lowest id (its
  coordinates and point data kept), cells renumbered; the merged-away points are removed.
  A cell that then uses one point twice is counted (``n_collapsed_cells``), and so are the
  merged-away points whose point data differed (``conflicting_point_data``).

Cells are never removed or reordered, so cell data, the other cells and the file's cell
ids (``Mesh.file_ids``) are kept; a structured grid stays one unless cells were mirrored.
"""

from dataclasses import asdict, dataclass, field

import numpy as np

from hexmap._validation import check_tol, not_a_mesh
from hexmap.tolerances import TOL

__all__ = ["FixReport", "fix_mesh", "MIRROR", "REORDERINGS"]

#: Corner ``v`` of a mirrored hexahedron's VTK order is its corner ``MIRROR[v]``.
MIRROR = np.array([4, 5, 6, 7, 0, 1, 2, 3])
#: (name, permutation): the corner orders an inverted cell is tried in, first to last
#: (VTK corner ``v`` is the cell's corner ``perm[v]``; scikit-fem's from
#: ``hexmap.io.adapters.SKFEM_TO_VTK``).
REORDERINGS = (("mirrored", MIRROR),
               ("scikit-fem", np.array([0, 3, 6, 2, 1, 5, 7, 4])))


@dataclass
class FixReport:
    """What :func:`fix_mesh` found and changed.  Cell ids are the file's
    (``Mesh.file_ids``), point ids the input's.

    Attributes
    ----------
    n_points_before, n_points_after : int
    n_unreferenced, n_mirrored, n_duplicates : int
        Found: unreferenced points, mirrored (inverted) hexahedra, points that duplicate a
        lower-numbered point.
    removed_unreferenced, reordered_mirrored, merged_duplicates : int
        Changed (0 where the repair was not asked for).
    reorderings : dict of str -> int
        How many mirrored cells each of :data:`REORDERINGS` fixed.
    n_mirrored_left_unusable : int
        Reordered cells that are still outside Configuration 1 (nonplanar, nonconvex, ...).
    n_collapsed_cells : int
        Cells that use one point twice after merging duplicates (degenerate).
    n_duplicates_left : int
        Duplicate points still in the output (0 after merging; removing unreferenced
        points removes the unused ones).
    conflicting_point_data : dict of str -> int
        Per point array, how many merged-away points had other values than the point they
        were merged into (whose values were kept; NaN equals NaN).
    unreferenced_ids, mirrored_cells, duplicate_ids : list of int
        The first ``max_listed`` of each (input point ids; file cell ids); ``duplicate_ids``
        lists those left in the output when they were not merged.
    """

    n_points_before: int
    n_points_after: int
    n_cells: int
    n_unreferenced: int
    n_mirrored: int
    n_duplicates: int
    removed_unreferenced: int = 0
    reordered_mirrored: int = 0
    merged_duplicates: int = 0
    n_collapsed_cells: int = 0
    n_duplicates_left: int = 0
    reorderings: dict = field(default_factory=dict)
    n_mirrored_left_unusable: int = 0
    conflicting_point_data: dict = field(default_factory=dict)
    unreferenced_ids: list = field(default_factory=list)
    mirrored_cells: list = field(default_factory=list)
    duplicate_ids: list = field(default_factory=list)

    @property
    def changed(self):
        """True when the mesh was changed."""
        return bool(self.removed_unreferenced or self.reordered_mirrored
                    or self.merged_duplicates)

    def to_dict(self):
        """JSON-ready dict of the fields (and ``changed``)."""
        return dict(asdict(self), changed=self.changed)


def fix_mesh(mesh, unreferenced=True, mirrored=True, merge_duplicates=False, tol=TOL,
             max_listed=100):
    """Remove unreferenced points, reorder mirrored hexahedra, merge duplicate points.

    Parameters
    ----------
    mesh : Mesh
    unreferenced, mirrored, merge_duplicates : bool
        Which repairs to make (default: the two that never change the solid).
    tol : Tolerances
        ``tol.degenerate`` sets the duplicate distance (as in :func:`check_mesh`).
    max_listed : int
        Ids listed per category in the report.

    Returns
    -------
    (Mesh, FixReport)
        The repaired mesh (a new object; ``source`` kept, so writing it over its input is
        refused) and what was found and changed.

    Examples
    --------
    >>> import numpy as np, hexmap
    >>> from hexmap.meshing.samples import box_grid
    >>> box = box_grid((2, 1, 1))
    >>> extra = np.vstack([box.points, [[9.0, 9.0, 9.0]]])       # one unused point
    >>> cells = box.cells.copy(); cells[1] = cells[1][[4, 5, 6, 7, 0, 1, 2, 3]]   # mirrored
    >>> fixed, report = hexmap.fix_mesh(hexmap.Mesh(extra, cells))
    >>> report.removed_unreferenced, report.reordered_mirrored, fixed.n_points
    (1, 1, 12)
    """
    tol = check_tol(tol)
    from hexmap.cell.geometry import INVERTED
    from hexmap.mesh.mesh import Mesh

    from .check import _duplicates, classify_blocks

    if not isinstance(mesh, Mesh):
        raise not_a_mesh(mesh)
    points, cells = mesh.points, mesh.cells.copy()
    other = [(t, c.copy()) for t, c in mesh.other_cells]
    point_data, cell_data = dict(mesh.point_data), dict(mesh.cell_data)
    rational = mesh.rational_weights                     # Bézier cells stay Bézier cells

    status = classify_blocks(points, cells, tol=tol, margins=False).status
    inverted = np.flatnonzero(status == INVERTED)
    dup, dup_of = _duplicates(mesh, tol)
    report = FixReport(n_points_before=mesh.n_points, n_points_after=mesh.n_points,
                       n_cells=mesh.n_cells, n_unreferenced=0, n_mirrored=int(inverted.size),
                       n_duplicates=int(dup.size),
                       mirrored_cells=mesh.file_cell_ids(inverted[:max_listed]).tolist(),
                       duplicate_ids=dup[:max_listed].tolist())
    shape = mesh.structured_shape
    if mirrored and inverted.size:
        perms = _reorderings(points, cells[inverted], tol)
        per_corner = [k for k, v in cell_data.items() if v.ndim == 2 and v.shape[1] == 8]
        for name in per_corner:                          # per corner (weights)
            cell_data[name] = cell_data[name].copy()
        for k, (name, perm) in enumerate(REORDERINGS):
            rows = inverted[perms == k]
            report.reorderings[name] = int(rows.size)
            cells[rows] = cells[rows][:, perm]
            for array in per_corner:
                cell_data[array][rows] = cell_data[array][rows][:, perm]
            if rational is not None and rows.size:
                rational = rational.copy()
                rational[rows] = rational[rows][:, perm]
        from hexmap.cell.geometry import CONFIG1
        after = classify_blocks(points, cells[inverted], tol=tol, margins=False).status
        report.n_mirrored_left_unusable = int(np.count_nonzero(after != CONFIG1))
        report.reordered_mirrored = int(inverted.size)
        shape = None                                     # no longer numbered as a grid

    keep = np.ones(mesh.n_points, dtype=bool)
    if merge_duplicates and dup.size:
        target = np.arange(mesh.n_points)
        target[dup] = dup_of
        cells = target[cells]
        other = [(t, target[c]) for t, c in other]
        keep[dup] = False
        report.merged_duplicates = int(dup.size)
        report.conflicting_point_data = _conflicts(point_data, dup, dup_of)
        report.n_collapsed_cells = int(np.count_nonzero(
            (np.sort(cells, axis=1)[:, 1:] == np.sort(cells, axis=1)[:, :-1]).any(axis=1)))
    used = np.zeros(mesh.n_points, dtype=bool)
    used[cells] = True
    for _, block in other:
        used[block] = True
    unused = np.flatnonzero(~used & keep)
    report.n_unreferenced = int(unused.size)
    report.unreferenced_ids = unused[:max_listed].tolist()
    if unreferenced:
        keep &= used
        report.removed_unreferenced = int(unused.size)
    if not keep.all():
        new_id = np.cumsum(keep) - 1
        points = points[keep]
        cells = new_id[cells]
        other = [(t, new_id[c]) for t, c in other]
        point_data = {k: v[keep] for k, v in point_data.items()}
        shape = None
    report.n_points_after = int(len(points))
    if not merge_duplicates:
        left = _left_duplicates(dup, dup_of, keep)
        report.n_duplicates_left = int(left.size)
        report.duplicate_ids = left[:max_listed].tolist()
    fixed = Mesh(points, cells, point_data=point_data, cell_data=cell_data, other_cells=other,
                 structured_shape=shape, source=mesh.source, file_ids=mesh.file_ids,
                 other_file_ids=mesh.other_file_ids, rational_weights=rational,
                 other_cell_data=mesh.other_cell_data)
    fixed.skipped_cells = dict(mesh.skipped_cells)
    fixed.dropped_sets = dict(mesh.dropped_sets)
    return fixed, report


def _conflicts(point_data, dup, dup_of):
    """``{name: count}`` of the points ``dup`` whose values in a point array differ from
    those of the point ``dup_of`` they merge into (every component; NaN equals NaN)."""
    out = {}
    for name, arr in point_data.items():
        a = np.asarray(arr)
        x, y = a[dup].reshape(len(dup), -1), a[dup_of].reshape(len(dup), -1)
        same = x == y
        if np.issubdtype(a.dtype, np.inexact):
            same |= np.isnan(x) & np.isnan(y)
        elif a.dtype.kind in "mM":                      # NaT equals NaT as NaN does
            same |= np.isnat(x) & np.isnat(y)
        n = int(np.count_nonzero(~same.all(axis=1)))
        if n:
            out[name] = n
    return out


def _reorderings(points, cells, tol):
    """Per cell of ``cells`` (all inverted), the index into :data:`REORDERINGS` of the first
    order that makes it Configuration 1, else 0 (the mirror)."""
    from hexmap.cell.geometry import CONFIG1

    from .check import classify_blocks
    choice = np.full(len(cells), -1)
    for k, (_, perm) in enumerate(REORDERINGS):
        todo = np.flatnonzero(choice < 0)
        if not todo.size:
            break
        status = classify_blocks(points, cells[todo][:, perm], tol=tol, margins=False).status
        choice[todo[status == CONFIG1]] = k
    choice[choice < 0] = 0
    return choice


def _left_duplicates(dup, dup_of, keep):
    """Ids of the duplicates ``dup`` (of ``dup_of``) that stay a duplicate of a kept point
    when only the points ``keep`` remain (each group's lowest kept id is not one)."""
    if dup.size == 0:
        return dup
    reps = np.unique(dup_of)
    ids, labels = np.concatenate([dup, reps]), np.concatenate([dup_of, reps])
    kept = keep[ids]
    ids, labels = ids[kept], labels[kept]
    order = np.lexsort((ids, labels))
    ids, labels = ids[order], labels[order]
    later = np.r_[False, labels[1:] == labels[:-1]]
    return np.sort(ids[later])

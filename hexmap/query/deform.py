"""Free-form deformation (FFD) through two lattices, with an exact inverse.

A *source* lattice and a *target* lattice (the source after editing) have the same cells.
Deforming a point ``x``:

1. locate ``x`` in the source lattice: cell ``c`` and the closed-form birational ``stu``
   (:class:`hexmap.Locator`, no Newton);
2. evaluate the target lattice's rational map of cell ``c`` at ``stu``.

The inverse swaps the roles: locate in the target lattice (its closed-form inverse), map
through the source.  Both steps are exact bijections of each cell, so ``inverse(forward(x))
== x`` to round-off, the identity lattice pair is the identity, and deformations compose:
``A -> B`` then ``B -> C`` equals ``A -> C``.

Continuity.  Two cells sharing a face parametrise it alike when their four weights on the
face are proportional.  With such weights on both lattices the deformation is continuous
across lattice faces, edges and corners: a point on a shared face gets the same image from
either cell.  ``weights="auto"`` takes a lattice's 8-component cell data ``weights`` when they are
birational for its cells (what ``hexmap lattice`` writes: one weight per vertex, exact for
plane lattices; stale weights of a lattice whose points were moved are not) or else solves
:func:`hexmap.conforming_weights`; the largest remaining face mismatch is reported
(:attr:`Deformation.face_mismatch`).

Outside points follow an explicit policy: ``"keep"`` (they stay where they are; continuous
only where the lattice boundary does not move) or ``"error"``.
"""

import numpy as np

from hexmap._validation import check_points
from hexmap.errors import InvalidArgumentError, InvalidMeshError, NotBirationalError
from hexmap.mesh.mesh import Mesh
from hexmap.tolerances import TOL

from .locator import CHUNK_SIZE, Locator

_OUTSIDE = ("keep", "error")


def _as_mesh(lattice, name):
    from hexmap.meshing.lattice import PlaneLattice
    if isinstance(lattice, PlaneLattice):
        return lattice.to_mesh()
    if not isinstance(lattice, Mesh):
        raise InvalidArgumentError(f"`{name}` must be a hexmap.Mesh or PlaneLattice; got "
                                   f"{type(lattice).__name__}.")
    return lattice


def _failing_cells(mesh, name, tol):
    """Raise :class:`NotBirationalError` naming the cells outside Configuration 1."""
    from hexmap.cell.geometry import classify_cells
    cls = classify_cells(mesh.corners, tol=tol)
    bad = np.flatnonzero(~cls.config1)
    if bad.size:
        where = mesh.source or f"the {name} lattice"
        listed = "; ".join(f"cell {c}: {cls.reason(c)}" for c in bad[:5])
        raise NotBirationalError(
            f"{where}: {bad.size} of {mesh.n_cells} cell(s) are outside Configuration 1, so "
            f"their map is not birational ({listed}{'; ...' if bad.size > 5 else ''}). Edit "
            "lattice planes instead of single points (`hexmap lattice --edits`), or bring "
            "freely moved points back to planes with `hexmap lattice --refit`.")


#: Corner order of a hexahedron mirrored across its ``s`` axis (VTK order).
_MIRROR_S = [1, 0, 3, 2, 5, 4, 7, 6]


def _right_handed(src, dst):
    """The lattice pair with every cell's corners renumbered across ``s`` when the source
    is left-handed: all its cells' corner Jacobians negative (a structured grid whose index
    runs along -x, as some grid tools write; every cell was refused as "inverted" with the
    advice to edit planes).  Both lattices get the same order, so each point still meets
    the same cell and the deformation is unchanged: only ``s`` becomes ``1 - s``."""
    jac = corner_jacobians(src.points, src.cells, "hexahedron")
    if not (jac < 0).all():
        return src, dst

    def mirrored(mesh):
        data = {k: (np.asarray(v)[:, _MIRROR_S] if k == "weights" and
                    np.shape(v) == (mesh.n_cells, 8) else v)
                for k, v in mesh.cell_data.items()}
        return Mesh(mesh.points, mesh.cells[:, _MIRROR_S], point_data=dict(mesh.point_data),
                    cell_data=data, structured_shape=mesh.structured_shape, source=mesh.source)
    return mirrored(src), mirrored(dst)


def _weights(mesh, weights, name, tol):
    """Birational weights of a lattice and the largest face mismatch (log)."""
    from .parametric import shared_weights
    try:
        return shared_weights(mesh, weights, tol=tol)
    except InvalidArgumentError as exc:
        raise InvalidArgumentError(f"`{name}_weights`: {exc}") from None


class Deformation:
    """A free-form deformation from ``source`` to ``target`` (module docstring).

    Parameters
    ----------
    source, target : Mesh or PlaneLattice
        The lattice before and after editing: same cells (point ids), every cell in
        Configuration 1 in both.
    source_weights, target_weights : "auto" or (n, 8) float
        Birational weights (module docstring for ``"auto"``).
    tol : Tolerances

    Attributes
    ----------
    source, target : Mesh
    face_mismatch : dict
        ``{"source": float, "target": float}``: the largest spread of ``log w_a - log w_b``
        over a shared face (0 for plane lattices): how far the deformation is from
        continuous across lattice faces.
    """

    def __init__(self, source, target, source_weights="auto", target_weights="auto", tol=TOL):
        src, dst = _as_mesh(source, "source"), _as_mesh(target, "target")
        if src.n_points != dst.n_points or not np.array_equal(src.cells, dst.cells):
            names = [f" ({m.source})" if m.source else "" for m in (src, dst)]
            raise InvalidMeshError(
                f"the lattices differ in topology: the source{names[0]} has "
                f"{src.n_points} points / {src.n_cells} cells, the target{names[1]} "
                f"{dst.n_points} / {dst.n_cells}"
                + ("" if src.n_cells != dst.n_cells or src.n_points != dst.n_points else
                   ", with different connectivity")
                + "; the target must be the source lattice with moved points (same cells).")
        src, dst = _right_handed(src, dst)
        _failing_cells(src, "source", tol)
        _failing_cells(dst, "target", tol)
        self.source, self.target, self.tol = src, dst, tol
        ws, ms = _weights(src, source_weights, "source", tol)
        wt, mt = _weights(dst, target_weights, "target", tol)
        self.face_mismatch = {"source": ms, "target": mt}
        from hexmap.errors import NotBirationalError
        try:
            self.source_locator = Locator(src, weights=ws, tol=tol)
        except NotBirationalError as exc:
            if isinstance(source_weights, str):
                raise
            raise NotBirationalError(f"`source_weights`: {exc}") from None
        self._target_weights = wt
        self._target_locator = None
        if not isinstance(target_weights, str):
            # given weights are tested now, as the source's are, not at the first forward()
            try:
                self.target_locator
            except NotBirationalError as exc:
                raise NotBirationalError(f"`target_weights`: {exc}") from None

    @property
    def target_locator(self):
        """The target lattice's :class:`Locator` (built on first use; its maps serve the
        forward deformation, its index the inverse)."""
        if self._target_locator is None:
            self._target_locator = Locator(self.target, weights=self._target_weights,
                                           tol=self.tol)
        return self._target_locator

    @property
    def n_cells(self):
        return self.source.n_cells

    def _map(self, points, find, through, outside, report):
        if outside not in _OUTSIDE:
            raise InvalidArgumentError(f"`outside` must be one of {_OUTSIDE}; got {outside!r}.")
        pts = check_points(points)
        if not np.isfinite(pts).all():
            row = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
            raise InvalidArgumentError(f"point {row} has a NaN or infinite coordinate; fix the "
                                       "object's points.")
        if find._numpy_for(len(pts)):   # a small job, or first use: no compile for it
            from ._numpy_points import map_sorted
        else:
            from ._kernels import map_sorted
        out = np.empty_like(pts)
        cell_ids = np.empty(len(pts), dtype=np.int64)
        # Located in the locator's spatially grouped order; mapped and scattered back.
        for sl, order, cid, stu, _, _ in find.iter_chunks(pts, chunk_size=CHUNK_SIZE):
            if order is None:
                order = np.arange(sl.stop - sl.start)
            map_sorted(order, pts[sl][order], cid, stu, through.corners, through.origin,
                       through.weights, out[sl], cell_ids[sl])
        inside = cell_ids >= 0
        if outside == "error" and not inside.all():
            row = int(np.flatnonzero(~inside)[0])
            raise InvalidArgumentError(
                f"point {row} {pts[row].tolist()} is outside the "
                f"{'source' if find is self.source_locator else 'target'} lattice; use "
                "outside='keep' to leave such points where they are, or a larger lattice.")
        if report is not None:
            report["points"] = len(pts)
            report["outside"] = int((~inside).sum())
            report["cell_ids"] = cell_ids
        return out

    def forward(self, points, outside="keep", report=None):
        """Deform ``(k, 3)`` points; returns ``(k, 3)``.

        ``outside``: ``"keep"`` leaves points outside the source lattice unchanged;
        ``"error"`` raises :class:`InvalidArgumentError` naming the first.  ``report``, a
        dict, gets ``points``, ``outside`` (count) and ``cell_ids``.
        """
        return self._map(points, self.source_locator, self.target_locator.maps, outside,
                         report)

    def inverse(self, points, outside="keep", report=None):
        """Map deformed ``(k, 3)`` points back exactly (target lattice's closed-form inverse,
        then the source map); same options as :meth:`forward`."""
        return self._map(points, self.target_locator, self.source_locator.maps, outside,
                         report)

    def jacobian(self, points, inverse=False):
        """``(k, 3, 3)`` derivative of the deformation at ``(k, 3)`` points.

        ``J = J_target(stu) J_source(stu)^-1`` with ``J_lattice = d phi / d(s, t, u)`` of the
        cell containing the point (analytic, :func:`hexmap.jacobian`); the identity for
        points outside the lattice.  ``inverse=True``: of the inverse map, at deformed
        points.  Normals transform by ``J^-T`` (:meth:`transform_normals`).
        """
        find = self.target_locator if inverse else self.source_locator
        there = self.source_locator.maps if inverse else self.target_locator.maps
        pts = check_points(points)
        res = find.locate(pts)
        jac = np.broadcast_to(np.eye(3), (len(pts), 3, 3)).copy()
        ok = res.cell_ids >= 0
        if ok.any():
            c, stu = res.cell_ids[ok], res.stu[ok]
            j_here = find.maps.jacobian(stu, cell_ids=c)
            j_there = there.jacobian(stu, cell_ids=c)
            jac[ok] = j_there @ np.linalg.inv(j_here)
        return jac

    def transform_normals(self, points, normals, inverse=False):
        """Unit normals of a surface after the deformation: ``J^-T n``, normalised.

        ``points (k, 3)`` before the deformation (after it with ``inverse=True``),
        ``normals (k, 3)``.  Zero normals stay zero.
        """
        normals = np.asarray(normals, dtype=np.float64)
        if normals.shape != (len(points), 3):
            raise InvalidArgumentError(f"`normals` must have shape ({len(points)}, 3); got "
                                       f"{normals.shape}.")
        jac = self.jacobian(points, inverse=inverse)
        out = np.linalg.solve(np.swapaxes(jac, 1, 2), normals[..., None])[..., 0]
        norm = np.linalg.norm(out, axis=1, keepdims=True)
        return np.divide(out, norm, out=np.zeros_like(out), where=norm > 0)

    def __repr__(self):
        return f"Deformation({self.n_cells} lattice cells)"


def deform(obj, source, target, inverse=False, outside="keep", report=None, **kwargs):
    """Deform an object through the lattice pair ``source -> target`` (one-shot).

    Parameters
    ----------
    obj : (k, 3) float or Mesh
        Points, or a mesh (its point and cell data carried along).
    source, target : Mesh or PlaneLattice
    inverse : bool
        Map a deformed object back (target -> source) exactly.
    outside : {"keep", "error"}
    report : dict, optional
        Filled as by :meth:`Deformation.forward`, plus ``inverted_cells`` for a Mesh.
    **kwargs
        ``source_weights``, ``target_weights``, ``tol`` of :class:`Deformation`.

    Returns
    -------
    (k, 3) float or Mesh (a copy with moved points).
    """
    deformation = Deformation(source, target, **kwargs)
    step = deformation.inverse if inverse else deformation.forward
    if isinstance(obj, Mesh):
        moved = step(obj.points, outside=outside, report=report)
        out = obj.moved(moved)      # arrays of the old geometry kept as before_<name>
        if report is not None:
            blocks = [("hexahedron", obj.cells)] + list(obj.other_cells)
            report["inverted_cells"] = {k: v for k, v in
                                        inverted_cells(obj.points, moved, blocks).items()
                                        if len(v)}
        return out
    if not isinstance(obj, (np.ndarray, list, tuple)) and hasattr(obj, "points"):
        raise InvalidArgumentError(
            f"`obj` must be (k, 3) points or a hexmap.Mesh; got {type(obj).__name__}. Deform "
            "its points (a copy: moved = obj.copy(); moved.points = hexmap.deform("
            "np.asarray(obj.points), ...)), or a hex mesh of it: hexmap.io.from_pyvista / "
            "from_meshio.")
    return step(obj, outside=outside, report=report)


#: Cell types :func:`inverted_cells` measures (meshio names).
CHECKED_TYPES = ("tetra", "hexahedron", "wedge", "pyramid")

# Corners and their three edge neighbours, ordered so that the triple product is the
# positive corner Jacobian of a positively oriented cell (VTK orders).
_CORNER_FRAMES = {
    "tetra": [(0, 1, 2, 3)],
    "hexahedron": [(0, 1, 3, 4), (1, 2, 0, 5), (2, 3, 1, 6), (3, 0, 2, 7),
                   (4, 7, 5, 0), (5, 4, 6, 1), (6, 5, 7, 2), (7, 6, 4, 3)],
    "wedge": [(0, 1, 2, 3), (1, 2, 0, 4), (2, 0, 1, 5), (3, 5, 4, 0), (4, 3, 5, 1),
              (5, 4, 3, 2)],
    "pyramid": [(0, 1, 3, 4), (1, 2, 0, 4), (2, 3, 1, 4), (3, 0, 2, 4)],
}


def corner_jacobians(points, cells, cell_type):
    """``(m, c)`` triple products of the edges at each corner of volume cells.

    Parameters
    ----------
    points : (p, 3) float
    cells : (m, k) int, in VTK order for ``cell_type`` (one of :data:`CHECKED_TYPES`)

    ``det[e1, e2, e3]`` with ``e_i = x[n_i] - x[corner]`` for the corner's three edge
    neighbours, ordered so that it is positive for a valid, positively oriented cell.
    """
    frames = np.array(_CORNER_FRAMES[cell_type])
    x = points[np.asarray(cells)]
    c, a, b, d = (x[:, frames[:, i]] for i in range(4))
    return np.einsum("mci,mci->mc", np.cross(a - c, b - c), d - c)


def inverted_cells(before, after, cell_blocks):
    """Volume cells whose orientation a deformation broke.

    Parameters
    ----------
    before, after : (p, 3) float, the object's points before and after
    cell_blocks : list of (meshio type name, (m, k) int)
        Types other than :data:`CHECKED_TYPES` (surfaces, lines) are skipped.

    Returns
    -------
    dict of type name -> (r,) int64
        Per checked type, the cells with a corner whose Jacobian changed sign or vanished
        (sign taken from the cell before the deformation, so left-handed input meshes work).
    """
    out = {}
    for name, cells in cell_blocks:
        if name not in CHECKED_TYPES or len(cells) == 0:
            continue
        j0 = corner_jacobians(np.asarray(before, float), cells, name)
        j1 = corner_jacobians(np.asarray(after, float), cells, name)
        sign = np.sign(np.where(np.abs(j0).max(axis=1, keepdims=True) > 0,
                                j0.sum(axis=1, keepdims=True), 1.0))
        bad = ((j1 * sign) <= 0).any(axis=1) & ~((j0 * sign) <= 0).any(axis=1)
        out[name] = np.flatnonzero(bad).astype(np.int64)
    return out

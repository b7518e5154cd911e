"""Parametric space of a hex mesh: per-cell ``(cell_id, s, t, u)`` and grid index coordinates.

Every point of a mesh of Configuration 1 cells has *cell coordinates* ``(cell_id, stu)``:
the cell that contains it (lowest id on shared faces, :mod:`hexmap.locate`) and the
closed-form birational inverse of that cell's map.  For a structured mesh (``.vts``, a
:class:`~hexmap.PlaneLattice`, a mesh with grid point data ``ijk``, or an unstructured mesh
whose connectivity is recognised as a grid by
:func:`hexmap.structured.grid_coordinates`) it also has *index
coordinates* ``X = (I + s, J + t, K + u)`` in ``[0, NI] x [0, NJ] x [0, NK]`` (the
"computational space" of CFD).  A cell whose corners are numbered in another order than
the grid's keeps its own ``stu``; ``X = G0 + M stu`` with ``G0`` the grid index of its
corner 0 and ``M`` the signed permutation from its local axes to the grid's.

Moving fields between the two spaces:

- :meth:`ParametricSpace.pull` samples a *physical* field (a mesh's point/cell data, a
  :class:`~hexmap.RegularGrid` image such as a CT volume, or a callable of points) at the
  images of a regular grid in parametric space: a :class:`RegularGrid` over index space
  (``m`` samples per cell edge, the "straightened" volume) or per-cell reference samples
  ``(n, m, m, m, ...)`` at ``stu = (a/(m-1), b/(m-1), c/(m-1))``.
- :meth:`ParametricSpace.push` evaluates a *parametric* field (a RegularGrid over index
  space, per-cell samples, or a callable of index coordinates) at physical points.

Interpolation in parametric space is **trilinear** on the sample grid (index grid or
per-cell grid).  It reproduces fields affine in the parameters exactly, so pull then push
of such a field is exact (to round-off), and a smooth field converges as ``h^2`` in the
sample spacing.  Physical images (RegularGrid fields) are interpolated trilinearly too.
"""

import numpy as np

from hexmap._validation import check_points
from hexmap.cell import reference as ref
from hexmap.errors import InvalidArgumentError, InvalidMeshError
from hexmap.mesh.mesh import Mesh
from hexmap.mesh.structured import RegularGrid, _axis_maps, mesh_grid
from hexmap.tolerances import TOL

from .locator import Locator

_OUTSIDE = ("none", "error")


def _birational_rows(corners, weights, tol):
    """``(n,) bool``: the weights of each cell are birational by Theorem 2 or, where not,
    by Theorem 3 (what ``hexmap weights --theorem auto`` and ``hexmap mesh`` write for
    Configuration 2 cells: :func:`hexmap.is_birational` alone refuses those rows)."""
    from hexmap.cell.quadric import is_birational_112
    from hexmap.cell.weights import is_birational
    ok = is_birational(corners, weights, tol=tol)
    rest = np.flatnonzero(~ok & np.isfinite(weights).all(axis=1))
    if rest.size:
        ok[rest] = is_birational_112(corners[rest], weights[rest], tol=tol)
    return ok


def plane_lattice_weights(mesh, tol=TOL):
    """``(n, 8)`` weights of a mesh that is a plane lattice, or None: a grid
    (:func:`hexmap.mesh.structured.mesh_grid`) whose every grid surface is one plane (to
    ``tol.planarity``).

    The weights are those :meth:`hexmap.PlaneLattice.to_mesh` (``hexmap lattice``) writes:
    ``|det|`` of the unit normals of the three planes through each vertex, one per vertex.
    Another conforming family (:func:`hexmap.conforming_weights` picks the minimum-norm one)
    is birational too, but parametrises the cells differently: a lattice read from a
    ``.vts`` deformed into the same lattice written by ``hexmap lattice`` was not the
    identity, and editing one plane moved points in cells the edit did not touch.
    """
    from hexmap.meshing.lattice import PlaneLattice
    G = mesh_grid(mesh)       # structured shape, point data ijk, or the connectivity
    if G is None or G.min() < 0:
        return None
    shape = tuple(int(v) for v in G.max(axis=0))
    grid_id = G[:, 0] + (shape[0] + 1) * (G[:, 1] + (shape[1] + 1) * G[:, 2])
    n_grid = int(np.prod(np.add(shape, 1)))
    if min(shape) < 1 or n_grid != mesh.n_points or \
            np.bincount(grid_id, minlength=n_grid).max() != 1:
        return None
    grid = np.empty((n_grid, 3))
    grid[grid_id] = mesh.points
    try:
        with np.errstate(all="ignore"):
            lattice, _ = PlaneLattice.fit(grid, shape)
            fitted = lattice.points
    except (InvalidArgumentError, np.linalg.LinAlgError):
        return None
    size = float(np.ptp(grid, axis=0).max())
    if not np.isfinite(fitted).all() or np.abs(fitted - grid).max() > tol.planarity * size:
        return None
    weights = lattice.vertex_weights()[grid_id][mesh.cells]
    if not (np.isfinite(weights).all() and (weights > 0).all()
            and _birational_rows(mesh.corners, weights, tol).all()):
        return None
    return weights


def shared_weights(mesh, weights="auto", tol=TOL, strict=False):
    """Birational weights for a mesh whose cells should agree on shared faces.

    ``weights="auto"``: the mesh's 8-component cell data ``weights`` when they are
    birational for its cells, by Theorem 2 or 3 (what ``hexmap lattice`` and ``hexmap
    weights`` write; stale weights of a mesh whose points moved are not); else, for a
    plane lattice (structured, or recognised as a grid), the weights ``hexmap
    lattice`` writes (:func:`plane_lattice_weights`), so that it parametrises its cells as
    that file does; else :func:`hexmap.conforming_weights`
    (exact on plane lattices and projective grids; ``theorem="auto"``, so Configuration 2
    cells get Theorem 3 weights).  Cells of neither configuration get weights 1, the
    trilinear map of the locator's fallback (:class:`Locator`), unless ``strict``: then
    they are refused.  An ``(n, 8)`` array is taken as is.

    Returns ``(weights (n, 8), face_mismatch)``, the largest spread of ``log w_a - log w_b``
    over a shared face.
    """
    from hexmap.mesh.conforming import conforming_weights, face_mismatches
    if isinstance(weights, str):
        if weights != "auto":
            raise InvalidArgumentError(f"`weights` must be 'auto' or an (n, 8) array; got "
                                       f"{weights!r}.")
        w = mesh.cell_data.get("weights")
        if w is not None and np.shape(w) == (mesh.n_cells, 8) and \
                _birational_rows(mesh.corners, np.asarray(w, dtype=np.float64), tol).all():
            weights = np.asarray(w, dtype=np.float64)
        elif (plane := plane_lattice_weights(mesh, tol)) is not None:
            weights = plane
        else:
            from hexmap.cell.geometry import classify_cells
            cls = classify_cells(mesh.corners, tol=tol)
            theorem = "2" if cls.config1.all() else "auto"
            weights = conforming_weights(mesh.points, mesh.cells, tol=tol,
                                         theorem=theorem).weights.copy()
            none = np.isnan(weights).any(axis=1)            # in neither configuration
            if strict and none.any():
                bad = np.flatnonzero(none)
                from hexmap.errors import NotBirationalError
                raise NotBirationalError(
                    f"{mesh.source or 'the mesh'}: {bad.size} of {mesh.n_cells} cell(s) are "
                    f"outside Configurations 1 and 2 (first: cell {mesh.file_ids[bad[0]]}: "
                    f"{cls.reason(bad[0])}); neither Theorem 2 nor 3 gives birational weights "
                    "there. Run `hexmap check`.")
            weights[none] = 1.0                             # the trilinear fallback
    weights = np.asarray(weights, dtype=np.float64)
    if weights.shape != (mesh.n_cells, 8):
        raise InvalidArgumentError(f"`weights` must have shape ({mesh.n_cells}, 8); got "
                                   f"{weights.shape}.")
    _, mismatch = face_mismatches(mesh.cells, weights)
    return weights, float(mismatch.max()) if len(mismatch) else 0.0


class ParametricResult:
    """Result of :meth:`ParametricSpace.to_parametric`.

    Attributes
    ----------
    cell_ids : (k,) int64, -1 outside
    stu : (k, 3) float, NaN outside
    index : (k, 3) float or None
        ``(I + s, J + t, K + u)`` for a structured mesh (NaN outside), else None.
    inside : (k,) bool
    exact : (k,) bool
        The point's cell has a closed-form inverse (False in a trilinear-fallback cell and
        outside), as :attr:`hexmap.query.locator.LocateResult.exact`.
    """

    def __init__(self, cell_ids, stu, index, inside, exact=None):
        self.cell_ids, self.stu, self.index, self.inside = cell_ids, stu, index, inside
        self.exact = inside.copy() if exact is None else exact

    def __iter__(self):
        return iter((self.cell_ids, self.stu))


#: How far beyond ``[0, 1]`` a cell coordinate of :meth:`ParametricSpace.to_physical` may lie
#: and still name a point of its cell (round-off, and points located within the inside
#: tolerance just outside a face); beyond it the row gives NaN.
STU_SLACK = 1e-6


class ParametricSpace:
    """The parametric space of a hex mesh (module docstring): locate once, move fields.

    Parameters
    ----------
    mesh : Mesh or PlaneLattice
        Cells of Configuration 1 or 2 are exact; any other cell takes the trilinear map
        (:class:`Locator`'s fallback; its parameters come from Newton).
    weights : (n, 8) float or "auto", optional
        Birational weights (:func:`shared_weights`).  Weights that agree across shared
        faces make the parametrisation continuous across faces: with per-cell weights a
        point on a shared face has two slightly different parameters.
    tol : Tolerances
    grid : bool or None
        None: detect the grid structure (:func:`mesh_grid`); False: per-cell only.
    strict : bool
        Refuse cells outside Configurations 1 and 2 (:class:`NotBirationalError`).

    Attributes
    ----------
    mesh, locator, maps
    face_mismatch : float
        Largest spread of ``log w_a - log w_b`` over a shared face (0: continuous).
    shape : (NI, NJ, NK) or None
    grid : (p, 3) int or None, grid coordinates of the points
    """

    def __init__(self, mesh, weights="auto", tol=TOL, grid=None, strict=False):
        from hexmap.meshing.lattice import PlaneLattice
        if isinstance(mesh, PlaneLattice):
            mesh = mesh.to_mesh()
        if not isinstance(mesh, Mesh):
            raise InvalidArgumentError(f"`mesh` must be a hexmap.Mesh or PlaneLattice; got "
                                       f"{type(mesh).__name__}.")
        weights, self.face_mismatch = shared_weights(mesh, weights, tol=tol, strict=strict)
        self.mesh = mesh
        self.locator = Locator(mesh, weights=weights, tol=tol, strict=strict)
        self.maps = self.locator.maps
        self.grid = mesh_grid(mesh) if grid is None or grid else None
        if grid and self.grid is None:
            raise InvalidMeshError(f"{mesh.source or 'mesh'}: not a structured grid (no "
                                   "structured shape, no 'ijk' point data, connectivity not a "
                                   "grid); use cell coordinates (cell_id, s, t, u).")
        self.shape = None
        if self.grid is not None:
            gc = self.grid[mesh.cells]
            self.shape = tuple(int(x) for x in self.grid.max(axis=0))
            self._g0 = gc[:, 0].astype(np.float64)
            self._M = _axis_maps(gc).astype(np.float64)
            lo = gc.min(axis=1)
            self._cell_at = np.full(self.shape[::-1], -1, dtype=np.int64)
            self._cell_at[lo[:, 2], lo[:, 1], lo[:, 0]] = np.arange(mesh.n_cells)

    @property
    def n_cells(self):
        return self.mesh.n_cells

    def _need_grid(self, what):
        if self.shape is None:
            raise InvalidArgumentError(f"{what} needs index coordinates, and "
                                       f"{self.mesh.source or 'this mesh'} is not a structured "
                                       "grid; use cell coordinates (cell_ids, stu) instead.")

    # -- points -----------------------------------------------------------------------------
    def stu_to_index(self, cell_ids, stu):
        """``(k,)`` cells, ``(k, 3)`` stu -> ``(k, 3)`` index coordinates ``G0 + M stu``."""
        self._need_grid("stu_to_index")
        out = np.full((len(cell_ids), 3), np.nan)
        ok = cell_ids >= 0
        c = cell_ids[ok]
        out[ok] = self._g0[c] + np.einsum("kab,kb->ka", self._M[c], stu[ok])
        return out

    def index_to_stu(self, index):
        """``(k, 3)`` index coordinates -> ``cell_ids (k,)`` (-1 outside the index box) and
        ``stu (k, 3)``.  On a shared face the lower cell along each axis is used, except at
        the upper bound ``N``."""
        self._need_grid("index_to_stu")
        index = check_points(index)
        N = np.array(self.shape)
        ok = np.isfinite(index).all(axis=1) & (index >= 0).all(axis=1) & (index <= N).all(axis=1)
        base = np.clip(np.floor(np.nan_to_num(index)).astype(np.int64), 0, N - 1)
        cell = np.where(ok, self._cell_at[base[:, 2], base[:, 1], base[:, 0]], -1)
        stu = np.full(index.shape, np.nan)
        c = cell[ok]
        stu[ok] = np.einsum("kba,kb->ka", self._M[c], index[ok] - self._g0[c])
        return cell, stu

    def to_parametric(self, points, outside="none"):
        """Physical ``(k, 3)`` points -> :class:`ParametricResult` (closed-form inverse).

        ``outside``: ``"none"`` (-1 / NaN) or ``"error"`` (:class:`InvalidArgumentError`
        naming the first point in no cell).
        """
        if outside not in _OUTSIDE:
            raise InvalidArgumentError(f"`outside` must be one of {_OUTSIDE}; got {outside!r}.")
        res = self.locator.locate(points)
        if outside == "error" and not res.inside.all():
            # Locator's own refusal would suggest outside='nearest', which this has not
            first = int(np.flatnonzero(~res.inside)[0])
            why = ("has a NaN or infinite coordinate" if not res.finite[first]
                   else "is inside no cell (beyond the tolerance)")
            raise InvalidArgumentError(
                f"point {first} {np.asarray(points, dtype=float)[first].tolist()} {why}; use "
                "outside='none' to accept such points (cell_id -1, NaN coordinates).")
        index = self.stu_to_index(res.cell_ids, res.stu) if self.shape else None
        return ParametricResult(res.cell_ids, res.stu, index, res.inside, res.exact)

    def to_physical(self, params, cell_ids=None):
        """Parametric points -> physical ``(k, 3)`` points (the forward rational map).

        ``params``: ``(k, 3)`` stu with ``cell_ids (k,)``, or index coordinates when
        ``cell_ids`` is None (structured meshes).  Rows with ``cell_ids == -1``, index
        coordinates beyond ``[0, N]``, or cell coordinates beyond ``[0, 1]`` (by more than
        :data:`STU_SLACK`: not a point of that cell; :func:`hexmap.forward` evaluates the
        map anywhere) give NaN.
        """
        params = check_points(params)
        if cell_ids is None:
            cell_ids, params = self.index_to_stu(params)
        else:
            cell_ids = np.asarray(cell_ids)
            if cell_ids.shape != (len(params),) or not np.issubdtype(cell_ids.dtype, np.integer):
                raise InvalidArgumentError(f"`cell_ids` must be an integer array of shape "
                                           f"({len(params)},); got {cell_ids.dtype} "
                                           f"{cell_ids.shape}.")
            if len(cell_ids) and cell_ids.max() >= self.n_cells:
                raise InvalidArgumentError(f"`cell_ids` must lie in -1..{self.n_cells - 1}; got "
                                           f"up to {cell_ids.max()}.")
        out = np.full(params.shape, np.nan)
        ok = (cell_ids >= 0) & np.isfinite(params).all(axis=1) & \
            ((params >= -STU_SLACK) & (params <= 1 + STU_SLACK)).all(axis=1)
        if ok.any():
            out[ok] = self.maps.forward(params[ok], cell_ids=cell_ids[ok])
        return out

    # -- sample grids in parametric space ---------------------------------------------------
    def index_grid(self, samples_per_cell=1):
        """The :class:`RegularGrid` over index space with ``m`` intervals per cell edge."""
        self._need_grid("an index-space grid")
        m = _positive_int(samples_per_cell, "samples_per_cell")
        return RegularGrid(np.zeros(3), np.full(3, 1.0 / m), np.array(self.shape) * m + 1)

    @staticmethod
    def cell_samples_stu(m):
        """``(m**3, 3)`` reference points of per-cell samples, ``s`` slowest (C order of
        ``(m, m, m)``): ``stu = (a, b, c) / (m - 1)``."""
        m = _positive_int(m, "m", minimum=2)
        a = np.linspace(0.0, 1.0, m)
        s, t, u = np.meshgrid(a, a, a, indexing="ij")
        return np.stack([s.ravel(), t.ravel(), u.ravel()], axis=1)

    # -- fields -----------------------------------------------------------------------------
    def pull(self, field, to="index", samples_per_cell=2, names=None):
        """Sample a physical field at the images of a regular grid in parametric space.

        Parameters
        ----------
        field : Mesh, RegularGrid or callable
            A mesh with point/cell data (interpolated by :func:`hexmap.sample`), an image
            (trilinear), or ``f(points (k, 3)) -> (k, ...)`` (one field named ``"field"``).
        to : {"index", "cells"}
            ``"index"``: a :class:`RegularGrid` over index space with ``samples_per_cell``
            intervals per cell edge (structured meshes).  ``"cells"``: per-cell samples,
            ``{name: (n, m, m, m, ...)}`` with ``m = samples_per_cell`` points per edge.
        names : list of str, optional
            Fields to pull (default: all).

        Returns
        -------
        RegularGrid (``to="index"``) or dict (``to="cells"``); points whose image is
        outside ``field`` get NaN.
        """
        if to == "index":
            grid = self.index_grid(samples_per_cell)
            values = _evaluate_physical(field, self.to_physical(grid.points), names)
            return grid.copy(point_data=values)
        if to == "cells":
            m = _positive_int(samples_per_cell, "samples_per_cell", minimum=2)
            stu = self.cell_samples_stu(m)
            n = self.n_cells
            cells = np.repeat(np.arange(n), len(stu))
            pts = self.to_physical(np.tile(stu, (n, 1)), cell_ids=cells)
            values = _evaluate_physical(field, pts, names)
            return {k: v.reshape((n, m, m, m) + v.shape[1:]) for k, v in values.items()}
        raise InvalidArgumentError(f"`to` must be 'index' or 'cells'; got {to!r}.")

    def push(self, field, target, names=None, outside="none"):
        """Evaluate a parametric field at physical points (exact inverse, then trilinear).

        Parameters
        ----------
        field : RegularGrid, dict or callable
            A RegularGrid over index space; per-cell samples ``{name: (n, m, m, m, ...)}``
            (as :meth:`pull` with ``to="cells"`` returns); or a callable of index
            coordinates ``f(X (k, 3)) -> (k, ...)`` (structured meshes; one field named
            ``"field"``).
        target : (k, 3) float, Mesh or RegularGrid
            Where to evaluate: points, a mesh's points, a physical image's points.
        outside : {"none", "error"}
            Points in no cell get NaN, or raise.

        Returns
        -------
        For points: ``{name: (k, ...)}`` plus ``valid (k,) uint8`` and ``cell_id (k,)``; for a
        Mesh or RegularGrid target: a copy with those arrays added to its point data (its own
        arrays of the same names renamed ``target_<name>``).
        """
        if isinstance(target, (Mesh, RegularGrid)):
            pts = target.points
        else:
            pts = check_points(target)
        res = self.to_parametric(pts, outside=outside)
        ok = res.cell_ids >= 0
        if isinstance(field, RegularGrid):
            self._need_grid("a RegularGrid parametric field")
            values = field.interpolate(res.index[ok], names)
        elif isinstance(field, dict):
            values = self._interpolate_cells(field, res.cell_ids[ok], res.stu[ok], names)
        elif callable(field):
            self._need_grid("a callable of index coordinates")
            values = {"field": np.asarray(field(res.index[ok]), dtype=np.float64)}
        else:
            raise InvalidArgumentError(f"`field` must be a RegularGrid, a dict of per-cell "
                                       f"samples or a callable; got {type(field).__name__}.")
        out = {}
        for name, v in values.items():
            v = np.asarray(v, dtype=np.float64)
            if len(v) != ok.sum():
                raise InvalidArgumentError(f"field {name!r} returned {len(v)} rows for "
                                           f"{ok.sum()} points.")
            full = np.full((len(pts),) + v.shape[1:], np.nan)
            full[ok] = v
            out[name] = full
        out["valid"] = ok.astype(np.uint8)
        out["cell_id"] = res.cell_ids
        if isinstance(target, (Mesh, RegularGrid)):
            # the target's own arrays are kept, as target_<name> where a pushed one has the
            # name (as sample and `hexmap push` do); they were replaced without a word
            from .transfer import merge_point_data
            merged, _ = merge_point_data(dict(target.point_data or {}), out)
            return target.copy(point_data=merged)
        return out

    def _interpolate_cells(self, samples, cell_ids, stu, names):
        names = list(samples) if names is None else list(names)
        out = {}
        for name in names:
            if name not in samples:
                raise InvalidArgumentError(f"per-cell samples have no field {name!r}; they have "
                                           f"{sorted(samples)}.")
            arr = np.asarray(samples[name], dtype=np.float64)
            if arr.ndim < 4 or arr.shape[0] != self.n_cells or \
                    not (arr.shape[1] == arr.shape[2] == arr.shape[3] >= 2):
                raise InvalidArgumentError(f"per-cell samples {name!r} must have shape "
                                           f"({self.n_cells}, m, m, m, ...) with m >= 2; got "
                                           f"{arr.shape}.")
            m = arr.shape[1]
            g = np.clip(stu, 0.0, 1.0) * (m - 1)
            base = np.minimum(np.floor(g).astype(np.int64), m - 2)
            f = g - base
            flat = arr.reshape(arr.shape[:4] + (-1,))
            res = np.zeros((len(cell_ids), flat.shape[-1]))
            for v in range(8):
                i, j, k = ref.IJK[v]
                w = (f[:, 0] if i else 1 - f[:, 0]) * (f[:, 1] if j else 1 - f[:, 1]) * \
                    (f[:, 2] if k else 1 - f[:, 2])
                res += w[:, None] * flat[cell_ids, base[:, 0] + i, base[:, 1] + j,
                                         base[:, 2] + k]
            out[name] = res.reshape((len(cell_ids),) + arr.shape[4:])
        return out

    def __repr__(self):
        grid = f", index space {self.shape}" if self.shape else ", per-cell only"
        return f"ParametricSpace({self.n_cells} cells{grid})"


def _positive_int(value, name, minimum=1):
    try:
        v = int(value)
    except (TypeError, ValueError):
        v = None
    if v is None or v != value or v < minimum:
        raise InvalidArgumentError(f"`{name}` must be an integer >= {minimum}; got {value!r}.")
    return v


def _evaluate_physical(field, points, names):
    """``{name: (k, ...)}`` of a physical field at ``points`` (NaN rows stay NaN)."""
    from .transfer import sample
    ok = np.isfinite(points).all(axis=1)
    if isinstance(field, Mesh):
        if names is None:
            both = sorted(set(field.point_data) & set(field.cell_data))
            if both:        # sample()'s message names its own point_data= / cell_data=
                raise InvalidArgumentError(
                    f"{both[0]!r} is both point data and cell data of the field mesh (a "
                    "lattice's 'weights' are); name the fields to pull: `names=[...]` "
                    f"(hexmap pull --fields A,B); it has point data {sorted(field.point_data)} "
                    f"and cell data {sorted(field.cell_data)}.")
            res = sample(field, points[ok])
        else:
            res = sample(field, points[ok],
                         point_data=[n for n in names if n in field.point_data],
                         cell_data=[n for n in names if n in field.cell_data])
            missing = [n for n in names if n not in field.point_data and n not in field.cell_data]
            if missing:
                raise InvalidArgumentError(f"the field mesh has no array {missing}; it has "
                                           f"{sorted(field.point_data) + sorted(field.cell_data)}.")
        for key in ("valid", "cell_id", "exact"):   # sample()'s bookkeeping, not fields
            res.pop(key, None)
    elif isinstance(field, RegularGrid):
        res = field.interpolate(points[ok], names)
    elif callable(field):
        res = {"field": np.asarray(field(points[ok]), dtype=np.float64)}
    else:
        raise InvalidArgumentError(f"`field` must be a Mesh, a RegularGrid or a callable; got "
                                   f"{type(field).__name__}.")
    out = {}
    for name, v in res.items():
        v = np.asarray(v, dtype=np.float64)
        full = np.full((len(points),) + v.shape[1:], np.nan)
        full[ok] = v
        out[name] = full
    return out


def to_parametric(mesh, points, weights="auto", outside="none"):
    """One-shot :meth:`ParametricSpace.to_parametric`: ``res = hexmap.to_parametric(mesh, x)``;
    ``res.cell_ids, res.stu, res.index``."""
    return ParametricSpace(mesh, weights=weights).to_parametric(points, outside=outside)


def to_physical(mesh, params, cell_ids=None, weights="auto"):
    """One-shot :meth:`ParametricSpace.to_physical`."""
    return ParametricSpace(mesh, weights=weights).to_physical(params, cell_ids=cell_ids)

"""Plane lattices for free-form deformation (FFD) that stay birational by construction.

A lattice of ``shape = (NI, NJ, NK)`` cells is cut by three families of planes: ``i``
planes ``P[0..NI]``, ``j`` planes ``Q[0..NJ]`` and ``k`` planes ``R[0..NK]``.  Vertex
``(i, j, k)`` is the intersection of ``P[i]``, ``Q[j]`` and ``R[k]`` (a 3x3 solve).  A
designer edits *planes* (offset along the normal, tilt of the normal), never single
points, so every grid surface stays one plane, every cell face stays planar, and every
cell stays in Configuration 1 as long as it stays convex (:meth:`PlaneLattice.check`).

Weights that agree across all cells
-----------------------------------
With unit plane normals, the Theorem 2 weights with ``alpha = beta = gamma = -1`` are
``w[i,j,k] = |det(n(P[i]), n(Q[j]), n(R[k]))|`` up to a common scale (``D`` alternates in
sign along each axis in Configuration 1).  That number depends only on the three planes
through the vertex, not on the cell, so the weights are the same in every cell that
shares the vertex: the lattice is one rational Bézier volume with shared points.  This
holds for any three families of planes (the planes of a family need not form a pencil).
:meth:`PlaneLattice.vertex_weights` returns them.

Points are numbered ``i + (NI + 1) * (j + (NJ + 1) * k)`` and cells as in
:func:`hexmap.meshing.samples.grid_cells`, so a lattice is a structured :class:`~hexmap.Mesh`.

Plane ``a = (a0, a1, a2, a3)`` means ``a(x) = a0 + a1 x + a2 y + a3 z = 0``; lattice planes
are kept with unit normals pointing towards increasing index.
"""

import numpy as np

from hexmap.cell.geometry import classify_cells
from hexmap.errors import InvalidArgumentError, InvalidMeshError
from hexmap.mesh.grid import grid_cells
from hexmap.mesh.mesh import Mesh

FAMILIES = ("i", "j", "k")

#: An object axis is flat (padded from the largest extent, :meth:`PlaneLattice.around`) when
#: its extent is at most this fraction of the largest: a sheet, to the round-off of float32
#: points some way from the origin.
FLAT = 1e-5


def _family(family):
    if not isinstance(family, bool) and family in (0, 1, 2):     # True is not family 'j'
        return int(family)
    if family not in FAMILIES:
        raise InvalidArgumentError(f"`family` must be one of 'i', 'j', 'k' (or 0, 1, 2); got "
                                   f"{family!r}.")
    return FAMILIES.index(family)


def _normalise(planes):
    planes = np.asarray(planes, dtype=np.float64)
    norm = np.linalg.norm(planes[..., 1:], axis=-1, keepdims=True)
    if np.any(norm == 0) or not np.all(np.isfinite(planes)):
        raise InvalidArgumentError("plane normals must be finite and non-zero.")
    return planes / norm


def intersect_planes(p, q, r):
    """Intersection points of plane triples.

    Parameters
    ----------
    p, q, r : (..., 4) float
        Planes ``a0 + n . x = 0``.

    Returns
    -------
    points : (..., 3) float
        Solution of ``[n_p; n_q; n_r] x = -(a0_p, a0_q, a0_r)``; NaN where the normals
        are (nearly) linearly dependent.
    """
    a = np.stack([p[..., 1:], q[..., 1:], r[..., 1:]], axis=-2)
    b = -np.stack([p[..., 0], q[..., 0], r[..., 0]], axis=-1)
    det = np.linalg.det(a)
    ok = np.abs(det) > 1e-12
    out = np.full(b.shape, np.nan)
    out[ok] = np.linalg.solve(a[ok], b[ok][..., None])[..., 0]
    return out


def fit_plane(points):
    """``(k, 3)`` points -> ``(4,)`` total-least-squares plane (unit normal) and rms distance."""
    c = points.mean(axis=0)
    _, s, vt = np.linalg.svd(points - c, full_matrices=False)
    n = vt[-1]
    rms = s[-1] / np.sqrt(len(points)) if len(s) == 3 else 0.0
    return np.concatenate([[-n @ c], n]), rms


def rotation_matrix(rotate, points=None):
    """``(3, 3)`` matrix whose columns are the lattice axes.

    ``rotate``: None (axis-aligned), ``"pca"`` (principal axes of ``points``, largest
    variance first, right-handed), or three angles in degrees (extrinsic x, y, z).
    """
    if rotate is None:
        return np.eye(3)
    if isinstance(rotate, str):
        if rotate != "pca":
            raise InvalidArgumentError(f"`rotate` must be None, 'pca' or 3 angles; got "
                                       f"{rotate!r}.")
        if points is None or len(points) < 3:
            raise InvalidArgumentError("`rotate='pca'` needs at least 3 object points.")
        x = points - points.mean(axis=0)
        _, vecs = np.linalg.eigh(x.T @ x)
        axes = vecs[:, ::-1].copy()
        for a in range(3):     # deterministic signs: largest component positive
            if axes[np.argmax(np.abs(axes[:, a])), a] < 0:
                axes[:, a] *= -1
        if np.linalg.det(axes) < 0:
            axes[:, 2] *= -1
        return axes
    angles = np.asarray(rotate, dtype=np.float64)
    if angles.shape != (3,):
        raise InvalidArgumentError(f"`rotate` angles must be 3 numbers (degrees); got "
                                   f"{angles.shape}.")
    from scipy.spatial.transform import Rotation
    return Rotation.from_euler("xyz", angles, degrees=True).as_matrix()


class PlaneLattice:
    """A lattice cut by three families of planes (module docstring).

    Parameters
    ----------
    planes : sequence of 3 arrays ``(NI + 1, 4)``, ``(NJ + 1, 4)``, ``(NK + 1, 4)`` float
        The ``i``, ``j`` and ``k`` planes; normalised to unit normals on construction.

    Instances are immutable: edits return new lattices.
    """

    def __init__(self, planes):
        if len(planes) != 3:
            raise InvalidArgumentError(f"`planes` must be 3 arrays (i, j, k families); got "
                                       f"{len(planes)}.")
        fams = []
        for f, pl in enumerate(planes):
            pl = np.asarray(pl, dtype=np.float64)
            if pl.ndim != 2 or pl.shape[1] != 4 or pl.shape[0] < 2:
                raise InvalidArgumentError(f"planes of family {FAMILIES[f]!r} must have shape "
                                           f"(m, 4) with m >= 2; got {pl.shape}.")
            pl = _normalise(pl)
            pl.flags.writeable = False
            fams.append(pl)
        self.planes = tuple(fams)
        self.shape = tuple(len(p) - 1 for p in self.planes)
        self._points = None

    # -- construction -------------------------------------------------------------------
    @classmethod
    def box(cls, shape, lower, upper, axes=None, origin=None):
        """An evenly spaced box lattice.

        ``lower``, ``upper``: ``(3,)`` box bounds in the frame with ``axes`` (``(3, 3)``,
        columns) through ``origin`` (default: identity frame at 0).
        """
        shape = _check_shape(shape)
        axes = np.eye(3) if axes is None else np.asarray(axes, dtype=np.float64)
        origin = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64)
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        if np.any(upper <= lower):
            raise InvalidArgumentError(f"box bounds must satisfy lower < upper on every axis; "
                                       f"got lower {lower}, upper {upper} (flat object? use "
                                       "padding).")
        fams = []
        for a in range(3):
            x = np.linspace(lower[a], upper[a], shape[a] + 1)
            n = axes[:, a]
            fams.append(np.stack([-(n @ origin) - x, *np.broadcast_to(n, (len(x), 3)).T], 1))
        return cls(fams)

    @classmethod
    def around(cls, points, shape, padding=0.1, rotate=None):
        """A box lattice fitted to ``(k, 3)`` object points.

        ``padding``: fraction of the object's extent added on every side of each axis (the
        extent of a flat axis, at most :data:`FLAT` of the largest, counts as the largest
        extent).  ``rotate``: see
        :func:`rotation_matrix` (None, ``"pca"`` or 3 angles in degrees).
        """
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
            raise InvalidArgumentError(f"`points` must have shape (k, 3) with k > 0; got "
                                       f"{points.shape}.")
        if not np.isfinite(points).all():
            raise InvalidArgumentError("`points` has NaN or infinite coordinates.")
        if not (np.isfinite(padding) and padding >= 0):
            raise InvalidArgumentError(f"`padding` must be >= 0; got {padding}.")
        axes = rotation_matrix(rotate, points)
        centre = points.mean(axis=0)
        local = (points - centre) @ axes
        lo, hi = local.min(axis=0), local.max(axis=0)
        extent = hi - lo
        if extent.max() == 0:
            raise InvalidArgumentError("the object is a single point; a lattice needs extent.")
        # Flat: a sheet to round-off too (a plane surface tilted or --rotate'd, float32
        # points): exactly 0 only, it got a lattice 1e-8 thick whose every edit folded.
        solid = extent > FLAT * extent.max()
        pad = padding * np.where(solid, extent, extent.max())
        pad = np.where(solid, pad, np.maximum(pad, 0.05 * extent.max()))
        return cls.box(shape, lo - pad, hi + pad, axes=axes, origin=centre)

    @classmethod
    def fit(cls, points, shape):
        """Fit one plane per grid surface to a lattice whose points were moved freely.

        Parameters
        ----------
        points : (p, 3) float
            Lattice points in grid order (``i`` fastest).
        shape : (NI, NJ, NK)

        Returns
        -------
        lattice : PlaneLattice
        rms : tuple of 3 ``(m,)`` float
            Rms distance of each grid surface's points from its fitted plane.
        """
        shape = _check_shape(shape)
        grid = np.asarray(points, dtype=np.float64)
        n_expected = int(np.prod(np.add(shape, 1)))
        if grid.shape != (n_expected, 3):
            raise InvalidArgumentError(f"`points` must have shape ({n_expected}, 3) for a "
                                       f"{shape} lattice; got {grid.shape}.")
        grid = grid.reshape(shape[2] + 1, shape[1] + 1, shape[0] + 1, 3).transpose(2, 1, 0, 3)
        fams, rms = [], []
        for a in range(3):
            surf = np.moveaxis(grid, a, 0).reshape(shape[a] + 1, -1, 3)
            fitted = [fit_plane(s) for s in surf]
            pl = np.array([f[0] for f in fitted])
            direction = surf[-1].mean(axis=0) - surf[0].mean(axis=0)
            pl[pl[:, 1:] @ direction < 0] *= -1
            fams.append(pl)
            rms.append(np.array([f[1] for f in fitted]))
        return cls(fams), tuple(rms)

    # -- derived ------------------------------------------------------------------------
    @property
    def n_points(self):
        return int(np.prod(np.add(self.shape, 1)))

    @property
    def points(self):
        """``(p, 3) float``: vertices, intersections of their three planes (cached)."""
        if self._points is None:
            ni, nj, nk = self.shape
            p, q, r = self.planes
            pk, pj, pi = np.meshgrid(np.arange(nk + 1), np.arange(nj + 1), np.arange(ni + 1),
                                     indexing="ij")
            pts = intersect_planes(p[pi.ravel()], q[pj.ravel()], r[pk.ravel()])
            pts.flags.writeable = False
            self._points = pts
        return self._points

    @property
    def ijk(self):
        """``(p, 3) int``: grid index of every point."""
        ni, nj, nk = self.shape
        k, j, i = np.meshgrid(np.arange(nk + 1), np.arange(nj + 1), np.arange(ni + 1),
                              indexing="ij")
        return np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1)

    @property
    def cells(self):
        """``(n, 8) int``: hexahedra in VTK order (:func:`hexmap.meshing.samples.grid_cells`)."""
        return grid_cells(self.shape)

    def vertex_weights(self):
        """``(p,) float``: ``|det(n(P[i]), n(Q[j]), n(R[k]))|`` per vertex (module docstring).

        Per cell, ``vertex_weights()[cells]`` are birational (Theorem 2 with
        ``alpha = beta = gamma = -1``) and shared points get one weight.
        """
        ijk = self.ijk
        n = np.stack([self.planes[0][ijk[:, 0], 1:], self.planes[1][ijk[:, 1], 1:],
                      self.planes[2][ijk[:, 2], 1:]], axis=1)
        return np.abs(np.linalg.det(n))

    def to_mesh(self):
        """A structured :class:`~hexmap.Mesh` with point data ``ijk`` and ``weights`` and
        cell data ``weights (n, 8)``."""
        w = self.vertex_weights()
        return Mesh(self.points, self.cells, point_data={"ijk": self.ijk, "weights": w},
                    cell_data={"weights": w[self.cells]}, structured_shape=self.shape)

    def check(self, tol=None):
        """Raise :class:`~hexmap.InvalidMeshError` unless every cell is in Configuration 1.

        Returns the :class:`~hexmap.cell.geometry.CellClassification` when all pass.
        """
        from hexmap.tolerances import TOL
        if not np.isfinite(self.points).all():
            raise InvalidMeshError("some lattice vertices are at infinity: three of its planes "
                                   "are (nearly) parallel; undo the last plane edit.")
        cls = classify_cells(self.points[self.cells], tol=tol or TOL)
        bad = np.flatnonzero(~cls.config1)
        if bad.size:
            raise InvalidMeshError(f"{self._folded(cls)}; the plane edits fold the lattice: use "
                                   "smaller offsets or tilts.")
        return cls

    @staticmethod
    def _folded(classes):
        """Which cells of a :meth:`check` classification fail, and why the first does."""
        bad = np.flatnonzero(~classes.config1)
        return (f"{bad.size} lattice cell(s) are not convex with planar faces (first: cell "
                f"{bad[0]}: {classes.reason(bad[0])})")

    # -- edits --------------------------------------------------------------------------
    def with_plane(self, family, index, plane):
        """A new lattice with plane ``index`` of ``family`` replaced by ``(4,)`` ``plane``."""
        f = _family(family)
        index = _plane_index(index, len(self.planes[f]), FAMILIES[f])
        fams = [p.copy() for p in self.planes]
        fams[f][index] = plane
        return PlaneLattice(fams)

    def move_plane(self, family, index, offset=0.0, tilt=(0.0, 0.0, 0.0)):
        """Offset and tilt one grid plane; returns a new lattice.

        The plane first turns about its anchor ``c`` (the centroid of its vertices) to the
        unit normal ``normalise(n + tilt)``, then moves by ``offset`` (absolute length)
        along that normal: ``a'(x) = n' . (x - c) - offset``.
        """
        f = _family(family)
        tilt = np.asarray(tilt, dtype=np.float64)
        if tilt.shape != (3,) or not np.isfinite(tilt).all() or not np.isfinite(offset):
            raise InvalidArgumentError(f"`tilt` must be 3 finite numbers and `offset` finite; "
                                       f"got tilt {tilt.tolist()}, offset {offset}.")
        index = _plane_index(index, len(self.planes[f]), FAMILIES[f])
        plane = self.planes[f][index]
        anchor = self.points[self.ijk[:, f] == index].mean(axis=0)
        n = plane[1:] + tilt
        norm = np.linalg.norm(n)
        if norm == 0:
            raise InvalidArgumentError("`tilt` cancels the plane normal; use a smaller tilt.")
        n = n / norm
        return self.with_plane(f, index, np.concatenate([[-n @ anchor - offset], n]))

    def apply_edits(self, edits):
        """Apply a list of ``{"family", "index", "offset", "tilt"}`` dicts in order."""
        lat = self
        for e, edit in enumerate(edits):
            if not isinstance(edit, dict) or "family" not in edit or "index" not in edit:
                raise InvalidArgumentError(f"edit {e} must be an object with 'family' and "
                                           f"'index' (and 'offset', 'tilt'); got {edit!r}.")
            unknown = set(edit) - {"family", "index", "offset", "tilt"}
            if unknown:
                raise InvalidArgumentError(f"edit {e}: unknown key(s) {sorted(unknown)}; known: "
                                           "family, index, offset, tilt.")
            index, offset = edit["index"], edit.get("offset", 0.0)
            tilt = edit.get("tilt", (0, 0, 0))
            if isinstance(index, float) and index.is_integer():
                index = int(index)              # 2.0 from a JSON writer is plane 2
            if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
                # int(1.5) was plane 1 and int(True) plane 1, without a word
                raise InvalidArgumentError(f"edit {e}: 'index' must be an integer plane number; "
                                           f"got {index!r}.")
            if not (_is_number(offset) and isinstance(tilt, (list, tuple, np.ndarray))
                    and len(tilt) == 3 and all(_is_number(v) for v in tilt)):
                raise InvalidArgumentError(f"edit {e}: 'offset' must be a number and 'tilt' 3 "
                                           f"numbers; got offset {offset!r}, tilt {tilt!r}.")
            try:
                lat = lat.move_plane(edit["family"], index, float(offset), tilt)
            except InvalidArgumentError as exc:     # which edit of the list, too
                raise InvalidArgumentError(f"edit {e}: {exc}") from None
        return lat

    def __repr__(self):
        return f"PlaneLattice(shape={self.shape}, {self.n_points} points)"


def _is_number(value):
    """A real number (not a bool, a string or None), as an edits file must give."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _plane_index(index, count, family):
    """``index`` as a plane number ``0..count-1``; negative numbers are refused (in an edits
    file ``-1`` is more often a typo than "the last plane")."""
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise InvalidArgumentError(f"plane index must be an integer 0..{count - 1} for family "
                                   f"{family!r}; got {index!r}.")
    if not 0 <= index < count:
        raise InvalidArgumentError(f"plane index {index} is out of range for family {family!r}: "
                                   f"planes are numbered 0..{count - 1} (the last is "
                                   f"{count - 1}).")
    return int(index)


def _check_shape(shape):
    shape = tuple(int(s) for s in np.asarray(shape).ravel())
    if len(shape) != 3 or min(shape) < 1:
        raise InvalidArgumentError(f"`shape` must be 3 positive cell counts (NX, NY, NZ); got "
                                   f"{shape}.")
    return shape


def refit(points, shape):
    """Bring a freely moved lattice back to a plane lattice.

    Returns ``(lattice, displacement (p,) float, rms)``: the refitted
    :class:`PlaneLattice`, how far each vertex moved, and the per-surface fit rms.
    """
    lat, rms = PlaneLattice.fit(points, shape)
    moved = np.linalg.norm(lat.points - np.asarray(points, dtype=np.float64), axis=1)
    return lat, moved, rms


def lattice_structure(mesh):
    """The ``(NI, NJ, NK)`` shape of a lattice mesh and its points in grid order.

    Uses ``mesh.structured_shape`` (``.vts`` files) or point data ``ijk`` (written by
    ``hexmap lattice``).  Returns ``(shape, points (p, 3))``.
    """
    if "ijk" in mesh.point_data:
        raw = np.asarray(mesh.point_data["ijk"]).reshape(mesh.n_points, -1)
        bad = raw.shape[1] != 3 or not np.issubdtype(raw.dtype, np.number) or \
            not np.isfinite(raw).all() or not np.array_equal(raw, np.round(raw))
        ijk = raw.astype(np.int64) if not bad else None
        if not bad:
            shape = tuple(int(s) for s in ijk.max(axis=0))
            ni, nj = shape[0] + 1, shape[1] + 1
            grid_id = ijk[:, 0] + ni * (ijk[:, 1] + nj * ijk[:, 2])
            # every grid place once: a repeated or fractional index left points of the grid
            # unset (np.empty) or truncated, and refit fitted planes to garbage
            bad = ijk.min() < 0 or int(np.prod(np.add(shape, 1))) != mesh.n_points or \
                np.bincount(grid_id, minlength=mesh.n_points).max() != 1
        if bad:
            raise InvalidMeshError(f"{mesh.source or 'mesh'}: point data 'ijk' is not a full "
                                   "lattice index (integer (i, j, k) of every grid place once, "
                                   "as hexmap lattice writes it); restore it or give a .vts.")
        order = np.empty(mesh.n_points, dtype=np.int64)
        order[grid_id] = np.arange(mesh.n_points)
        return shape, mesh.points[order]
    if mesh.structured_shape is not None:
        shape = mesh.structured_shape
        if np.prod(np.add(shape, 1)) != mesh.n_points:
            raise InvalidMeshError(f"{mesh.source or 'mesh'}: structured grid has extra points.")
        return shape, mesh.points
    raise InvalidMeshError(f"{mesh.source or 'mesh'}: not a structured lattice (no structured "
                           "shape, no 'ijk' point data); give a .vts file or a file written by "
                           "hexmap lattice.")

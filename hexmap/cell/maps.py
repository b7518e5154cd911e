"""Birational maps of cells of either theorem, in the one form the locator's kernels read.

:class:`BirationalMaps` holds, for ``n`` cells each birational by Theorem 2 (Configuration
1) or by Theorem 3 (Configuration 2, one pair of opposite quadric faces along an axis
``a``), six *face values* per point whose signs decide the inside test and whose ratios
give the closed-form inverse:

- a planar face ``f``: ``S_f(x) = planes[c, f, 0] + planes[c, f, 1:] . (x - origin[c])``,
  the signed distance (inward unit normal);
- the quadric pair of a Theorem 3 cell (faces ``2a, 2a+1``): ``S_2a = f D_0(x)`` and
  ``S_2a+1 = -f D_1(x)`` with ``D_k = sigma1 v[0,k] / delta[0,k] - eps sigma0 v[1,k] /
  delta[1,k]`` (quadratic in ``x``; ``docs/theory.md``, Theorem 3) and ``f = +-1`` chosen so
  that both are positive inside.

Then for every cell and axis ``m``: ``stu[m] = S_2m / (S_2m - c_m S_2m+1)`` with ``c = abg``
(the constants ``alpha, beta, gamma`` of Theorem 2; for Theorem 3 the paper's ``alpha,
beta`` on the planar axes and ``-gamma`` on the quadric axis).  All ``c_m < 0``, so ``x`` is
in the cell exactly when all six values are ``>= 0``.

Inside test with tolerance: a planar value counts when ``S_f >= -tol.inside * size``; a
quadric value when ``S >= -tol.inside * size * |grad S|`` (in the cell's frame scaled by
its size), i.e. its first-order distance from the curved face is at least minus the
tolerance.  Points on a curved face (``D_k = 0``) are inside, like points on a planar face.

For the bin index and the nearest-cell search each quadric face is replaced by the plane
that bounds it from outside: its best-fit plane moved out by its warp (the bilinear patch
lies within the warp of that plane), so :attr:`planes` always describes a convex polytope
that contains the cell.

Trilinear fallback (``fallback=True``): a cell of neither theorem whose corner Jacobians are
all positive (warped or non-convex, not inverted or degenerate) gets the trilinear map
(weights 1, :attr:`theorem` 1).  It has no closed-form inverse: its ``stu`` comes from
Newton (:func:`hexmap.cell.mapping.trilinear_inverse`; in the locator's kernel the same
iteration), and its face values are ``s, 1 - s, t, 1 - t, u, 1 - u`` with ``c = -1``, so
that the closed-form expression above returns ``stu`` unchanged and the inside test reads
``stu`` within ``[-tol.inside, 1 + tol.inside]``.  Its planes bound the convex hull of its
corners (which contains the trilinear cell), moved out by the reach of that tolerance.
"""

import numpy as np

from hexmap._validation import check_cell_ids, check_rows, check_weights, corner_rows, corners_of
from hexmap.errors import NotBirationalError
from hexmap.tolerances import TOL

from . import reference as ref
from . import weights as _weights
from .geometry import DEGENERATE, INVERTED, cell_geometry, classify_rows, compiled_for
from .mapping import forward, jacobian, trilinear_inverse
from .quadric import AXIS_ORDER, DEFAULT_Q, QuadricMaps, _grouped, quadric_weights
from .weights import (
    ONE_PASS_STRATEGIES,
    compiled_weights,
    constants_from_weights,
    corner_determinants,
    hexahedral_weights,
    interaction_from_determinants,
    weights_from_determinants,
)

#: Width of a row of :attr:`BirationalMaps.qrec` (a Theorem 3 cell's curved-face terms).
QREC_WIDTH = 32

#: ``qrec[:, 27]`` of a trilinear-fallback cell (Theorem 3 rows hold their axis, 0..2).
TRILINEAR_ROW = 3.0

#: :attr:`BirationalMaps.theorem` of a trilinear-fallback cell.
TRILINEAR = 1


def config2_candidates(warp_rel, mask, tol=TOL):
    """``(n,)`` int: the only axis along which each cell of ``mask`` can be in Configuration
    2 — its 4 side faces planar, its pair not (tests 1 and 5 of
    :func:`hexmap.classify_config2`) — from the relative face warps ``(n, 6)``; -1 where
    none.  The remaining tests need Theorem 3's geometry on that one axis only."""
    planar = warp_rel <= tol.planarity
    axis = np.full(len(warp_rel), -1, dtype=np.int64)
    for a in (2, 1, 0):
        side = np.delete(planar, [2 * a, 2 * a + 1], axis=1).all(axis=1)
        pair = ~planar[:, [2 * a, 2 * a + 1]].all(axis=1)
        axis[mask & side & pair] = a
    return axis


def theorem_weights(corners, theorem="auto", strategy="closest", free=None, tol=TOL,
                    classification=None, progress=None):
    """Birational weights per cell by the theorem that applies: Theorem 2 in Configuration
    1, and with ``theorem="auto"`` Theorem 3 (with its quadric axis) in Configuration 2.

    Parameters
    ----------
    corners : (n, 8, 3) float or Mesh
        A :class:`hexmap.Mesh` is read through its points and cells (no ``(n, 8, 3)``
        corners are built when ``classification`` is given).
    theorem : {"auto", "2"}
    strategy : {"closest", "unit"}
        The free weights of each cell (:func:`hexmap.hexahedral_weights`); ``free``
        overrides it.
    free : (4,) or (n, 4) float, optional
    classification : CellClassification, optional
        The cells' classification (:func:`classify_compiled`) when the caller has it: the
        geometry pass is then not repeated (it is most of the time on large meshes).
    progress : callable(fraction) or None
        With ``classification``: called with the fraction of the corner determinants done.

    Returns
    -------
    weights : (n, 8) float
        NaN for cells of neither theorem.
    abg : (n, 3) float
        The constants of each theorem's closed form (paper axis order, Theorem 3's gamma
        positive), NaN for cells of neither.
    theorem : (n,) int8
        2, 3 or 0.
    axis : (n,) int8
        The quadric axis of Theorem 3 cells, else -1.
    """
    mesh = corners if hasattr(corners, "points") and hasattr(corners, "cells") else None
    if classification is None:
        res = hexahedral_weights(corners if mesh is None else mesh.corners, free=free,
                                 strategy=strategy, tol=tol)
    elif free is None and strategy in ONE_PASS_STRATEGIES and \
            compiled_for(len(classification.status), _weights.COMPILED_MIN_CELLS):
        # D and the weights in one compiled pass, as hexahedral_weights takes from this size
        pts, cl = corner_rows(corners) if mesh is None else (mesh.points, mesh.cells)
        res = compiled_weights(pts, cl, classification.config1, strategy=strategy,
                               progress=progress)
    else:
        res = weights_from_determinants(corner_determinants(corners, progress=progress),
                                        classification.config1,
                                        free=free, strategy=strategy)
    n = len(res.weights)
    weights = res.weights.copy()
    abg = np.stack([res.alpha, res.beta, res.gamma], axis=1)
    kind = np.where(res.valid, 2, 0).astype(np.int8)
    axis = np.full(n, -1, dtype=np.int8)
    if theorem == "auto" and not res.valid.all():
        if classification is not None:
            warps = classification.warp_rel
        else:
            pts, cl = corner_rows(corners) if mesh is None else (mesh.points, mesh.cells)
            warps = classify_rows(pts, cl, tol=tol).warp_rel
        cand = config2_candidates(warps, ~res.valid, tol)
        others = np.flatnonzero(cand >= 0)
        sub_free = free if free is None or np.ndim(free) == 1 else np.asarray(free)[others]
        sub = corners[others] if mesh is None else mesh.points[mesh.cells[others]]
        q = quadric_weights(sub, free=sub_free, tol=tol, axis=cand[others],
                            strategy="unit" if strategy == "unit" else "closest")
        ids = others[q.valid]
        weights[ids] = q.weights[q.valid]
        abg[ids] = np.stack([q.alpha, q.beta, q.gamma], axis=1)[q.valid]
        kind[ids] = 3
        axis[ids] = q.axis[q.valid]
    return weights, abg, kind, axis


class BirationalMaps:
    """Precomputed birational maps of cells of Theorem 2 or Theorem 3.

    Parameters
    ----------
    corners : (n, 8, 3) float or Mesh
    weights : (n, 8) float, optional
        Birational weights per cell, of either theorem (each cell is tested: Theorem 2's
        rank conditions, else Theorem 3's with the cell's quadric axis).  When None:
        :func:`hexmap.assign_weights` with ``theorem="auto"`` (strategy ``"closest"``).
    tol : Tolerances
    fallback : bool
        Give cells of neither theorem the trilinear map instead of refusing them (module
        docstring); cells that are inverted, degenerate or have a non-positive corner
        Jacobian are refused all the same, and so are Configuration 1 or 2 cells whose
        given weights are not birational.
    cell_ids : (n,) int, optional
        How the refusal message names cells (``Mesh.file_ids``: the file's ids); default
        ``0..n-1``.

    Attributes
    ----------
    corners, weights : (n, 8, 3), (n, 8) float
    theorem : (n,) int8
        2 or 3 per cell, 1 for a trilinear-fallback cell.
    exact : (n,) bool
        ``theorem >= 2``: the cell's inverse is closed-form (round-off exact).
    axis : (n,) int8
        The quadric axis of Theorem 3 cells, -1 for Theorem 2 cells.
    origin : (n, 3) float
        Corner 0 of each cell (the frame of ``planes``).
    planes : (n, 6, 4) float
        Inward unit-normal planes of the planar faces; for a quadric face, the plane that
        bounds it from outside (module docstring).
    abg : (n, 3) float
        The constants ``c`` of the closed form, all negative.
    size : (n,) float
        Longest main diagonal per cell.
    qrow : (n,) int64
        Row of :attr:`qrec` of a Theorem 3 cell, -1 for Theorem 2 cells.
    qrec : (m, QREC_WIDTH) float
        Per Theorem 3 cell: ``sigma0, sigma1`` (8), ``v[i,k] / delta[i,k]`` for ``(i, k) =
        (0,0), (0,1), (1,0), (1,1)`` (16), all in the frame ``(x - origin) / size``, then
        ``eps``, ``f``, ``1 / size``, the axis.  Per trilinear-fallback cell (after them):
        its 8 corners in that frame (24), then ``1 / size`` at 26 and
        :data:`TRILINEAR_ROW` at 27.
    """

    def __init__(self, corners, weights=None, tol=TOL, fallback=False, cell_ids=None,
                 _compiled=None, _n_total=None):
        corners = corners_of(corners)
        n = len(corners)
        weights_given = weights is not None
        # One geometry pass and one determinant pass, as CellMaps: Theorem 2 cells cost
        # what they cost before Theorem 3 cells were accepted.
        cls, planes = cell_geometry(corners, tol=tol, compiled=_compiled)
        d = corner_determinants(corners, compiled=_compiled)
        if weights is None:
            weights = weights_from_determinants(d, cls.config1).weights.copy()
        else:
            weights = check_weights(weights, n)
        theorem = np.where(interaction_from_determinants(d, cls.config1, weights)
                           <= tol.birational, 2, 0).astype(np.int8)
        axis = np.full(n, -1, dtype=np.int8)
        # Configuration 2 candidates from the warps already measured: an axis is possible only
        # where its 4 side faces are planar and its pair is not (tests 1 and 5 of
        # classify_config2), so one pass of Theorem 3's geometry over those cells suffices.
        cand_axis = config2_candidates(cls.warp_rel, theorem == 0, tol)
        cand = np.flatnonzero(cand_axis >= 0)
        self._quadric = None
        config2 = np.zeros(n, dtype=bool)
        if cand.size:
            sub_axes = cand_axis[cand]
            G, ok, groups = _grouped(corners[cand], sub_axes, tol, DEFAULT_Q)
            if not weights_given:
                weights = weights.copy()
                weights[cand] = weights_from_determinants(G, ok).weights
            config2[cand[ok]] = True
            good = ok & (interaction_from_determinants(G, ok, weights[cand]) <= tol.birational)
            theorem[cand[good]] = 3
            axis[cand[good]] = sub_axes[good]
            keep = np.flatnonzero(good)
            if keep.size:
                groups = _subset_groups(groups, keep)
                self._quadric = QuadricMaps.from_geometry(
                    corners[cand[keep]], weights[cand[keep]], sub_axes[keep], G[keep],
                    ok[keep], groups, tol=tol)
        tri = np.zeros(n, dtype=bool)
        if fallback:
            tri = (theorem == 0) & _trilinear_usable(cls, d)
            if weights_given:       # given weights of a Configuration 1 or 2 cell must hold
                tri &= ~cls.config1 & ~config2
            if tri.any():
                weights = weights.copy()
                weights[tri] = 1.0
                theorem[tri] = TRILINEAR
        _refuse(theorem == 0, cls, weights_given, weights, cell_ids, _n_total,
                config=cls.config1 | config2)
        self.corners, self.weights, self.tol = corners, weights, tol
        self.theorem, self.axis = theorem, axis
        self.origin = np.ascontiguousarray(corners[:, 0, :])
        self.size = cls.size
        self.abg = np.empty((n, 3))
        t2 = np.flatnonzero(theorem == 2)
        self.abg[t2] = np.stack(constants_from_weights(d[t2], weights[t2]), axis=1)
        t3 = np.flatnonzero(theorem == 3)
        t1 = np.flatnonzero(tri)
        self.qrow = np.full(n, -1, dtype=np.int64)
        self.qrow[t3] = np.arange(t3.size)
        self.qrow[t1] = t3.size + np.arange(t1.size)
        self.qrec = np.zeros((t3.size + t1.size, QREC_WIDTH))
        if t3.size:
            self._quadric_terms(t3, cls, planes)
        self.reach = np.zeros(n)         # reach of the inside tolerance of fallback cells
        if t1.size:
            self._trilinear_terms(t1, planes)
        self.planes = np.ascontiguousarray(planes)
        self.exact = theorem >= 2

    def _trilinear_terms(self, t1, planes):
        """Rows of :attr:`qrec`, constants and bounding planes of trilinear-fallback cells."""
        self.abg[t1] = -1.0
        local = self.corners[t1] - self.origin[t1, None, :]
        size = self.size[t1]
        rec = self.qrec[self.qrow[t1]]
        rec[:, :24] = (local / size[:, None, None]).reshape(-1, 24)
        rec[:, 26] = 1.0 / size
        rec[:, 27] = TRILINEAR_ROW
        self.qrec[self.qrow[t1]] = rec
        # The best-fit face planes moved out until the 8 corners (so the convex hull, which
        # holds the trilinear cell) are inside, then by the reach of the inside tolerance
        # in reference coordinates (tol * (|X_s| + |X_t| + |X_u|) <= 3 tol * longest edge).
        pl = planes[t1]
        vals = pl[:, :, :1] + np.einsum("cfi,cvi->cfv", pl[:, :, 1:], local)    # (m, 6, 8)
        edges = np.linalg.norm(local[:, ref.EDGES[:, 1]] - local[:, ref.EDGES[:, 0]], axis=2)
        eps = self.tol.inside * size
        reach = 3.0 * self.tol.inside * edges.max(axis=1) * (1 + 1e-6)
        shift = np.maximum(0.0, -vals.min(axis=2)) * (1 + 1e-9) + 1e-15 * size[:, None]
        planes[t1, :, 0] += shift + np.maximum(reach - eps, 0.0)[:, None]
        self.reach[t1] = np.maximum(reach, eps)
    def _quadric_terms(self, t3, cls, planes):
        q = self._quadric
        a = self.axis[t3].astype(np.int64)
        rows = np.arange(t3.size)
        order = AXIS_ORDER[a]                                   # (m, 3) caller axis of paper m
        abg = np.empty((t3.size, 3))
        abg[rows[:, None], order] = q.abg * np.array([1.0, 1.0, -1.0])
        self.abg[t3] = abg
        rec = self.qrec[:t3.size]           # the Theorem 3 rows (the fallback rows follow)
        rec[:, 0:8] = q.sigma.reshape(-1, 8)
        a_ik = q.v / q.delta[..., None]                         # (m, 2, 2, 4) [i, k]
        rec[:, 8:24] = a_ik.reshape(-1, 16)
        rec[:, 24] = q.eps
        rec[:, 25] = 1.0
        rec[:, 26] = 1.0 / q.size
        rec[:, 27] = a
        # f: the sign that makes D_0 positive at the cell's centre.
        centre = q.forward(np.full((t3.size, 3), 0.5))
        d0 = _quadric_values(rec, (centre - self.origin[t3]) * rec[:, 26:27])[0]
        rec[:, 25] = np.where(d0 < 0, -1.0, 1.0)
        # Quadric faces in the index: the best-fit plane moved out by the face's warp.
        for k in (0, 1):
            f = 2 * a + k
            h = cls.warp_abs[t3, f]
            planes[t3, f, 0] += h * (1 + 1e-9) + 1e-15 * self.size[t3]

    @property
    def n_cells(self):
        return len(self.corners)

    def _ids(self, cell_ids, k):
        ids = check_cell_ids(cell_ids, k, self.n_cells)
        return np.arange(k) if ids is None else ids

    def face_values(self, points, cell_ids=None):
        """``(raw, distance)``, both ``(k, 6)``: the face values of ``points (k, 3)`` in
        their cells (module docstring) and their first-order distances (equal to ``raw``
        on planar faces), positive inside.  A trilinear-fallback cell's values are
        ``s, 1 - s, ...`` by Newton, its "distances" those times the cell size (NaN where
        Newton did not converge)."""
        points = check_rows("points", points, None, 3)
        ids = self._ids(cell_ids, points.shape[0])
        x = points - self.origin[ids]
        pl = self.planes[ids]
        raw = pl[:, :, 0] + np.einsum("kfi,ki->kf", pl[:, :, 1:], x)
        dist = raw.copy()
        tri = np.flatnonzero(self.theorem[ids] == TRILINEAR)
        if tri.size:
            c = ids[tri]
            stu, _ = trilinear_inverse(self.corners[c], points[tri])
            raw[tri, 0::2], raw[tri, 1::2] = stu, 1.0 - stu
            dist[tri] = raw[tri] * self.size[c, None]
        quad = np.flatnonzero((self.qrow[ids] >= 0) & (self.theorem[ids] == 3))
        if quad.size:
            c = ids[quad]
            rec = self.qrec[self.qrow[c]]
            d0, d1, g0, g1 = _quadric_values(rec, x[quad] * rec[:, 26:27])
            f = 2 * self.axis[c].astype(np.int64)
            raw[quad, f], raw[quad, f + 1] = d0, d1
            with np.errstate(invalid="ignore", divide="ignore"):
                dist[quad, f] = d0 / g0 * self.size[c]
                dist[quad, f + 1] = d1 / g1 * self.size[c]
        return raw, dist

    def inverse(self, points, cell_ids=None):
        """``(k, 3)`` points -> ``(k, 3)`` stu, the closed form of each cell's theorem."""
        raw, _ = self.face_values(points, cell_ids)
        abg = self.abg[self._ids(cell_ids, raw.shape[0])]
        with np.errstate(invalid="ignore", divide="ignore"):
            return raw[:, 0::2] / (raw[:, 0::2] - abg * raw[:, 1::2])

    def forward(self, stu, cell_ids=None):
        """``(k, 3)`` stu -> ``(k, 3)`` points (:func:`hexmap.forward`)."""
        stu = check_rows("stu", stu, None, 3)
        ids = self._ids(cell_ids, stu.shape[0])
        return forward(self.corners[ids], self.weights[ids], stu)

    def jacobian(self, stu, cell_ids=None):
        """``(k, 3)`` stu -> ``(k, 3, 3)`` analytic Jacobian (:func:`hexmap.jacobian`)."""
        stu = check_rows("stu", stu, None, 3)
        ids = self._ids(cell_ids, stu.shape[0])
        return jacobian(self.corners[ids], self.weights[ids], stu)


def _quadric_values(rec, x):
    """``(D0, D1, |grad D0|, |grad D1|)`` of local points ``x (k, 3)`` (frame ``(x - origin)
    / size``) for rows ``rec (k, QREC_WIDTH)``, oriented: ``D0 = f D_0`` and ``D1 = -f D_1``
    (the face values of the quadric pair)."""
    def plane(off):
        p = rec[:, off:off + 4]
        return p[:, 0] + np.einsum("ki,ki->k", p[:, 1:], x), p[:, 1:]

    s0, n_s0 = plane(0)
    s1, n_s1 = plane(4)
    eps, f = rec[:, 24], rec[:, 25]
    out = []
    for k, sign in ((0, 1.0), (1, -1.0)):
        a, n_a = plane(8 + 4 * k)               # v[0,k] / delta[0,k]
        b, n_b = plane(16 + 4 * k)              # v[1,k] / delta[1,k]
        d = s1 * a - eps * s0 * b
        grad = (s1[:, None] * n_a + a[:, None] * n_s1
                - eps[:, None] * (s0[:, None] * n_b + b[:, None] * n_s0))
        out.append((sign * f * d, np.linalg.norm(grad, axis=1)))
    (d0, g0), (d1, g1) = out
    return d0, d1, g0, g1


def _trilinear_usable(cls, d):
    """Cells that can take the trilinear fallback: neither inverted nor degenerate, and a
    positive Jacobian at each corner (``D`` of :func:`corner_determinants` with the
    corner's sign), the usual validity test of a trilinear element."""
    positive = (d * ref.CORNER_SIGNS > 0).all(axis=1)
    return positive & (cls.status != INVERTED) & (cls.status != DEGENERATE)


def _subset_groups(groups, keep):
    """``_grouped``'s ``(rows, axis, geometry)`` groups restricted to the rows ``keep``
    (indices into the grouped cells), renumbered ``0..len(keep)-1``."""
    where = np.full(max((r.max() + 1 for r, _, _ in groups), default=0), -1)
    where[keep] = np.arange(len(keep))
    out = []
    for rows, a, g in groups:
        sel = np.flatnonzero(where[rows] >= 0)
        if sel.size:
            sub = {k: (v[sel] if isinstance(v, np.ndarray) and len(v) == len(rows) else v)
                   for k, v in g.items()}
            out.append((where[rows[sel]], a, sub))
    return out


def _config_name(cls, c):
    """How a refusal names a cell in Configuration 1 or 2 (``cls.reason`` gives a Theorem 2
    failure for a Configuration 2 cell: one of its faces is not planar)."""
    return "Configuration 1" if cls.config1[c] else "Configuration 2"


def _refuse(bad, cls, weights_given, weights=None, cell_ids=None, n_total=None, config=None):
    """NotBirationalError naming the first cells of mask ``bad`` and why, unless none; cells
    are named by ``cell_ids[c]`` (the file's ids, ``Mesh.file_ids``) when given.  ``n_total``:
    the cells of the whole mesh when these are some of them (the message counts those).
    ``config``: the cells in Configuration 1 or 2 (NaN weights there are not a cell without
    weights but weights of the wrong theorem, e.g. ``hexmap weights`` without ``--theorem
    auto`` on Configuration 2 cells)."""
    ids = np.flatnonzero(bad)
    n_total = len(bad) if n_total is None else int(n_total)
    if ids.size == 0:
        return
    name = (lambda c: c) if cell_ids is None else (lambda c: int(cell_ids[c]))
    first = ", ".join(f"{name(c)} ({cls.reason(c)})" for c in ids[:3])
    more = f" and {ids.size - 3} more" if ids.size > 3 else ""
    nan = weights_given and np.isnan(weights[ids]).any(axis=1).all()
    if nan and config is not None and config[ids].any():
        ids = np.concatenate([ids[config[ids]], ids[~config[ids]]])    # those cells first
        first = ", ".join(f"{name(c)} ({_config_name(cls, c)})" for c in ids[:3])
        why = ("their weights are NaN, as `hexmap weights --skip-invalid` writes them for cells "
               f"that have none, but {int(config[ids].sum())} of them are in Configuration "
               "1 or 2 and have birational weights: Configuration 2 cells get Theorem 3 "
               "weights from `hexmap weights --theorem auto` only; recompute the weights "
               "with --theorem auto (CLI) or hexmap.assign_weights(mesh, theorem='auto') "
               "(library), or give no weights")
    elif nan:
        why = ("their weights are NaN, as `hexmap weights --skip-invalid` writes them for cells "
               "that have none: those cells are outside Configurations 1 and 2; make them "
               "planar (`hexmap planarize`) or remove them")
    elif weights_given:
        why = ("the weights are not birational there: the cell is outside Configurations 1 "
               "and 2, or its weights are of neither theorem's form; compute them with "
               "`hexmap weights --theorem auto` (CLI) or hexmap.assign_weights (library)")
    else:
        why = ("outside Configurations 1 and 2 (neither Theorem 2 nor Theorem 3 gives "
               "birational weights there)")
    hint = ""
    if (cls.status[ids] == INVERTED).all() and ids.size == n_total:
        hint = (" Every cell is inverted: the corners are in a mirrored order (scikit-fem's "
                "MeshHex numbers them differently from VTK: convert with "
                "hexmap.io.from_skfem(mesh)).")
    elif (cls.status[ids] == DEGENERATE).any() and not weights_given:
        hint = (" A degenerate cell (corners repeated or coincident: often a wedge or pyramid "
                "stored as a hexahedron) has no inverse map: write it as the cell it is "
                "(wedge, pyramid: hexmap ignores other cells and says so) or remove it.")
    raise NotBirationalError(f"{ids.size} of {n_total} cell(s) are not usable: {why}; "
                             f"cells {first}{more}. Run `hexmap check` to see why.{hint}")

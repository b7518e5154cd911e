"""The rational trilinear map of a cell, its closed-form inverse and its Jacobian.

No search, no mesh object: every function takes per-row cells (one cell per point) or a
precomputed :class:`CellMaps` plus ``cell_ids``.

Forward map (B0(s) = 1 - s, B1(s) = s; corner v at reference (i, j, k) = IJK[v])::

    phi(s,t,u) = sum_v w_v p_v B_i(s) B_j(t) B_k(u) / sum_v w_v B_i(s) B_j(t) B_k(u)

Inverse (paper (3.11)), for birational weights (Theorem 2) with inward face planes
``sigma0, sigma1, tau0, tau1, nu0, nu1`` and constants ``alpha, beta, gamma``::

    s = sigma0(x) / (sigma0(x) - alpha sigma1(x))
    t = tau0(x)   / (tau0(x)   - beta  tau1(x))
    u = nu0(x)    / (nu0(x)    - gamma nu1(x))

All evaluation happens in a per-cell local frame (``x - origin``, origin = corner 0), so
results do not depend on how far the cell is from the coordinate origin.
"""

import numpy as np

from hexmap._validation import check_cell_ids, check_corners, check_rows, check_tol
from hexmap.errors import InvalidArgumentError, NotBirationalError
from hexmap.tolerances import TOL

from . import reference as ref
from .geometry import cell_geometry
from .weights import (
    constants_from_weights,
    corner_determinants,
    interaction_from_determinants,
    require_birational_rows,
    weights_from_determinants,
)


def bernstein(stu):
    """``(k, 3)`` reference points -> ``(k, 8)`` trilinear Bernstein basis at the VTK corners."""
    s = np.stack([1.0 - stu, stu], axis=1)             # (k, 2, 3): B0, B1 per axis
    i, j, k = ref.IJK[:, 0], ref.IJK[:, 1], ref.IJK[:, 2]
    return s[:, i, 0] * s[:, j, 1] * s[:, k, 2]


def bernstein_gradient(stu):
    """``(k, 3)`` -> ``(k, 8, 3)``: derivatives of the basis with respect to (s, t, u)."""
    b = np.stack([1.0 - stu, stu], axis=1)              # (k, 2, 3)
    db = np.array([-1.0, 1.0])
    i, j, k = ref.IJK[:, 0], ref.IJK[:, 1], ref.IJK[:, 2]
    ds = db[i] * b[:, j, 1] * b[:, k, 2]
    dt = b[:, i, 0] * db[j] * b[:, k, 2]
    du = b[:, i, 0] * b[:, j, 1] * db[k]
    return np.stack([ds, dt, du], axis=-1)


def _forward_local(local, weights, stu):
    wb = weights * bernstein(stu)
    return np.einsum("kv,kvi->ki", wb, local) / wb.sum(axis=1)[:, None]


def _jacobian_local(local, weights, stu):
    b = bernstein(stu)
    db = bernstein_gradient(stu)                        # (k, 8, 3)
    wb = weights * b
    W = wb.sum(axis=1)                                  # (k,)
    N = np.einsum("kv,kvi->ki", wb, local)              # (k, 3)
    dW = np.einsum("kv,kva->ka", weights, db)           # (k, 3)
    dN = np.einsum("kv,kvi,kva->kia", weights, local, db)   # (k, 3 coords, 3 params)
    return (dN * W[:, None, None] - N[:, :, None] * dW[:, None, :]) / (W ** 2)[:, None, None]



def forward(corners, weights, stu):
    """The rational trilinear map, one cell per row.

    Parameters
    ----------
    corners : (k, 8, 3) float
    weights : (k, 8) float, positive
    stu : (k, 3) float, reference coordinates

    Returns
    -------
    (k, 3) float: physical points ``phi(stu)``.
    """
    corners = check_corners(corners)
    k = corners.shape[0]
    weights = _positive(check_rows("weights", weights, k, 8))
    stu = check_rows("stu", stu, k, 3)
    origin = corners[:, 0, :]
    return _forward_local(corners - origin[:, None, :], weights, stu) + origin


def _positive(weights):
    """``weights`` unless a row holds a weight <= 0 (the map's denominator may vanish, and
    numpy answered NaN or a point on the wrong side with a RuntimeWarning): then an
    InvalidArgumentError naming the first such row.  NaN rows (no weights, as ``hexmap
    weights --skip-invalid`` writes for cells outside the theorems) give NaN points."""
    with np.errstate(invalid="ignore"):
        bad = np.flatnonzero((weights <= 0).any(axis=1))
    if bad.size:
        r = int(bad[0])
        raise InvalidArgumentError(
            f"`weights` must be positive; row {r} is {weights[r].tolist()} ({bad.size} row(s) "
            "with a weight <= 0). Birational weights are positive: hexmap.hexahedral_weights "
            "gives them.")
    return weights


def jacobian(corners, weights, stu):
    """Analytic Jacobian ``d phi / d(s, t, u)``, ``(k, 3, 3)`` (row = x, y, z; column = s, t, u).

    ``phi = N / W`` with ``N = sum w p B``, ``W = sum w B``: ``dphi = (dN W - N dW) / W^2``.
    """
    corners = check_corners(corners)
    k = corners.shape[0]
    weights = _positive(check_rows("weights", weights, k, 8))
    stu = check_rows("stu", stu, k, 3)
    return _jacobian_local(corners - corners[:, :1, :], weights, stu)


#: Seeds of :func:`trilinear_inverse` after the centre: the centres of the 8 octants.
TRILINEAR_SEEDS = np.array([[0.5, 0.5, 0.5]] + [[0.25 + 0.5 * i, 0.25 + 0.5 * j, 0.25 + 0.5 * k]
                                                for k in (0, 1) for j in (0, 1) for i in (0, 1)])


def trilinear_inverse(corners, points, max_iter=30, residual_tol=1e-13):
    """Newton's method for the trilinear map (all weights 1), one cell per row.

    The inverse of a cell outside Configurations 1 and 2, where no closed form exists.
    Newton runs in the cell's frame scaled by its size (longest main diagonal), from the centre and, for rows
    that did not converge there, from the centres of the 8 octants in turn (the first
    seed that converges wins).  Converged means: residual at most ``residual_tol`` of the
    cell size, the last step at most ``1e-14`` (or no longer shrinking at a residual that
    passed: round-off), and a positive Jacobian determinant at the solution (a fold of a
    distorted cell is never accepted).

    Parameters
    ----------
    corners : (k, 8, 3) float
    points : (k, 3) float

    Returns
    -------
    stu : (k, 3) float
        NaN where no seed converged.
    converged : (k,) bool
    """
    corners = check_corners(corners)
    k = corners.shape[0]
    points = check_rows("points", points, k, 3)
    origin = corners[:, 0, :]
    local = corners - origin[:, None, :]
    diag = local[:, ref.MAIN_DIAGONALS[:, 1]] - local[:, ref.MAIN_DIAGONALS[:, 0]]
    size = np.maximum(np.linalg.norm(diag, axis=2).max(axis=1), np.finfo(float).tiny)
    local = local / size[:, None, None]
    x = (points - origin) / size[:, None]
    stu = np.full((k, 3), np.nan)
    done = np.zeros(k, dtype=bool)
    # A row whose Newton diverges (a seed far from the point in a distorted cell) meets
    # overflow, 0 / 0 and singular Jacobians on its way out; it is stopped by the
    # isfinite tests below, so numpy's RuntimeWarnings there are not the user's concern
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        _newton_seeds(local, x, stu, done, max_iter, residual_tol)
    return stu, done


def _newton_seeds(local, x, stu, done, max_iter, residual_tol):
    """:func:`trilinear_inverse`'s Newton from each seed in turn, writing ``stu`` and
    ``done`` in place."""
    for seed in TRILINEAR_SEEDS:
        rows = np.flatnonzero(~done & np.isfinite(x).all(axis=1))
        if rows.size == 0:
            break
        s = np.tile(seed, (rows.size, 1))
        ones = np.ones((rows.size, 8))
        ok = np.zeros(rows.size, dtype=bool)
        active = np.ones(rows.size, dtype=bool)
        prev = np.full(rows.size, np.inf)
        for _ in range(max_iter):
            a = np.flatnonzero(active)
            if a.size == 0:
                break
            r = x[rows[a]] - _forward_local(local[rows[a]], ones[a], s[a])
            J = _jacobian_local(local[rows[a]], ones[a], s[a])
            det = np.linalg.det(J)
            good = np.isfinite(det) & (np.abs(det) > 0)
            step = np.zeros((a.size, 3))
            if good.any():
                step[good] = np.linalg.solve(J[good], r[good][..., None])[..., 0]
            rn = np.abs(r).max(axis=1)
            sn = np.abs(step).max(axis=1)
            passed = rn <= residual_tol
            floor = passed & (sn > 1e-14) & (sn >= 0.5 * prev[a])
            s[a[~floor]] += step[~floor]
            finished = (passed & (sn <= 1e-14)) | floor | (~good & passed)
            ok[a[finished]] = True
            stop = finished | ~good | ~np.isfinite(sn)
            active[a[stop]] = False
            prev[a] = sn
        if ok.any():
            J = _jacobian_local(local[rows[ok]], ones[ok], s[ok])
            ok[np.flatnonzero(ok)[np.linalg.det(J) <= 0]] = False
        stu[rows[ok]] = s[ok]
        done[rows[ok]] = True


def inverse(corners, weights, points, tol=TOL):
    """The closed-form inverse (3.11), one cell per row.

    Refuses (:class:`NotBirationalError`, naming the cells) weights that are not birational
    for their cell.  Points outside the cell get coordinates outside [0, 1] (or inf/NaN far
    away, where a denominator vanishes).

    Parameters
    ----------
    corners : (k, 8, 3) float
    weights : (k, 8) float, birational for each cell (Theorem 2)
    points : (k, 3) float

    Returns
    -------
    (k, 3) float: ``stu``.
    """
    tol = check_tol(tol)
    maps = CellMaps(corners, weights, tol=tol)
    return maps.inverse(points)


class CellMaps:
    """Precomputed birational maps of many cells, for repeated forward/inverse evaluation.

    Parameters
    ----------
    corners : (n, 8, 3) float
    weights : (n, 8) float, optional
        Birational weights (checked: :class:`NotBirationalError` names offending cells).
        When None, computed in the same pass with ``strategy`` / ``free`` as in
        :func:`hexmap.hexahedral_weights` (cells outside Configuration 1 are refused).

    Attributes
    ----------
    origin : (n, 3) float
        Local frame origin per cell (its corner 0).
    planes : (n, 6, 4) float
        Inward unit-normal face planes in the local frame (evaluate at ``x - origin``), in
        FACE_NAMES order: ``sigma0, sigma1, tau0, tau1, nu0, nu1``.
    abg : (n, 3) float
        ``alpha, beta, gamma`` (negative in Configuration 1).
    size : (n,) float
        Longest main diagonal per cell (the length scale of relative tolerances).
    corners, weights : as given (float64).
    """

    def __init__(self, corners, weights=None, tol=TOL, strategy="closest", free=None):
        corners = check_corners(corners)
        n = corners.shape[0]
        cls, self.planes = cell_geometry(corners, tol=tol)
        d = corner_determinants(corners)
        if weights is None:
            # One pass: the weights from the same planes (hexmap.hexahedral_weights).
            result = weights_from_determinants(d, cls.config1, free=free, strategy=strategy)
            if not result.valid.all():
                bad = np.flatnonzero(~result.valid)
                raise NotBirationalError(
                    f"{bad.size} cell(s) are outside Configuration 1 (first ids: "
                    f"{bad[:10].tolist()}); Theorem 2 gives no birational weights there. "
                    "Run `hexmap check` to see why.")
            weights = result.weights
        weights = check_rows("weights", weights, n, 8)
        require_birational_rows(interaction_from_determinants(d, cls.config1, weights), tol)
        self.corners = corners
        self.weights = weights
        self.origin = corners[:, 0, :].copy()
        self._local = corners - self.origin[:, None, :]
        self.abg = np.stack(constants_from_weights(d, weights), axis=1)
        self.size = cls.size
        self.tol = tol

    @property
    def n_cells(self):
        return self.origin.shape[0]

    def _ids(self, cell_ids, k):
        ids = check_cell_ids(cell_ids, k, self.n_cells)
        return slice(None) if ids is None else ids

    def plane_values(self, points, cell_ids=None):
        """``(k, 6)``: signed distances of ``points (k, 3)`` to the six face planes of their
        cells (positive inside)."""
        points = check_rows("points", points, None, 3)
        ids = self._ids(cell_ids, points.shape[0])
        x = points - self.origin[ids]
        pl = self.planes[ids]
        return pl[:, :, 0] + np.einsum("kfi,ki->kf", pl[:, :, 1:], x)

    def inverse(self, points, cell_ids=None):
        """``(k, 3)`` points -> ``(k, 3)`` stu by the closed form (3.11)."""
        v = self.plane_values(points, cell_ids)
        abg = self.abg[self._ids(cell_ids, v.shape[0])]
        with np.errstate(invalid="ignore", divide="ignore"):
            return v[:, 0::2] / (v[:, 0::2] - abg * v[:, 1::2])

    def forward(self, stu, cell_ids=None):
        """``(k, 3)`` stu -> ``(k, 3)`` points."""
        stu = check_rows("stu", stu, None, 3)
        ids = self._ids(cell_ids, stu.shape[0])
        return _forward_local(self._local[ids], self.weights[ids], stu) + self.origin[ids]

    def jacobian(self, stu, cell_ids=None):
        """``(k, 3)`` stu -> ``(k, 3, 3)`` analytic Jacobian."""
        stu = check_rows("stu", stu, None, 3)
        ids = self._ids(cell_ids, stu.shape[0])
        return _jacobian_local(self._local[ids], self.weights[ids], stu)

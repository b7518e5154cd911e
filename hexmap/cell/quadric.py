"""Birational weights of type (1,1,2): Theorem 3 of González-Mazón & Busé (2023).

Cells of *Configuration 2* (axis ``u``): the faces ``s = 0, 1`` (planes ``sigma[i]``) and
``t = 0, 1`` (``tau[j]``) are planar, the faces ``u = 0, 1`` are bilinear quads that need not
be planar (doubly ruled quadrics), and the four edge lines ``p[i,j,0] p[i,j,1]`` meet in one
point ``V`` (homogeneous, ``V in R^4``; ``V[0] = 0`` when the edges are parallel).  Planes are
4-vectors ``a`` with ``a(X) = a . X`` for homogeneous ``X = (1, x, y, z)``; normals
``n(a) = a[1:]``; ``sigma``, ``tau`` are oriented inward.

Formulas as implemented (paper section 4; ``docs/theory.md``, "Theorem 3")
-------------------------------------------------------------
* ``V``, ``W``: an orthonormal basis of the line ``tau0 ∩ tau1`` (the null space of
  ``[tau0; tau1]``) with ``V`` the point of it closest to ``sigma0 ∩ sigma1``.
* ``Q[k] = W + q[k] V`` (default ``q = (-1, 1)``): two distinct points of that line, ``!= V``.
* ``v[i,k]``: the plane through ``p[i,0,k]``, ``p[i,1,k]``, ``Q[k]``, with
  ``v[i,k](p[i,j,1-k]) > 0``.
* ``delta[i,k] = v[i,k](V)``;  ``Delta[i,j,k] = det[n(sigma[i]); n(tau[j]); n(v[i,k])]``.
* ``eps = sigma1(Q) / sigma0(Q)`` for any ``Q != V`` on ``tau0 ∩ tau1`` (``W`` is used).  This
  is the paper's ``E1 / E0`` (``eps sigma0 - sigma1`` lies in ``span(tau0, tau1)``, proof of
  Lemma 4.2), written so that it also holds for ``V`` at infinity, where ``E0 = E1 = 0``.
* ``G[i,j,k] = Delta[i,j,k] / delta[i,k]``.  (4.3) reads ``w[i,j,k] = alpha^i beta^j gamma^k
  G[i,j,k] w000 / G[0,0,0]`` with ``alpha = (w100 / G100) / (w000 / G000)`` and likewise
  ``beta``, ``gamma``: Theorem 2's formula with ``D`` replaced by ``G``; in Configuration 2,
  ``G`` alternates in sign along the two planar axes ((4.4), (4.7)) but not along the
  quadric axis (4.8), so ``alpha, beta < 0`` and ``gamma > 0`` (for the quadric axis u; the
  constant of the quadric axis is the positive one) and all weights are positive.  ``G`` does not depend on ``Q``, nor on how any plane is scaled.
* Inverse: ``s = sigma0 / (sigma0 - alpha sigma1)``, ``t = tau0 / (tau0 - beta tau1)``,
  ``u = D0 / (D0 - gamma D1)`` with
  ``Dk(x) = sigma1(x) v[0,k](x) / delta[0,k] - eps sigma0(x) v[1,k](x) / delta[1,k]``.

The weights are birational iff ``log w - log|G|`` is affine in ``(i, j, k)`` (equivalent to
the rank conditions (4.5) and (4.6); :func:`quadric_rank_matrices`).  Types (1,2,1) and
(2,1,1) (the quadric pair along ``t`` or ``s``) are handled by the cyclic permutation
``CORNER_PERM[axis]`` of the corners that makes ``axis`` the paper's ``u``; weights, ``stu``
and ``alpha, beta, gamma`` are returned in the caller's axis order.

Everything is computed per cell in a local frame ``(x - corner0) / size`` (size: the longest
main diagonal), so results depend neither on position nor on scale.
"""

from typing import NamedTuple

import numpy as np

from hexmap._validation import check_cell_ids, check_corners, check_rows, check_tol
from hexmap.errors import InvalidArgumentError, NotBirationalError
from hexmap.tolerances import TOL

from . import reference as ref
from .geometry import cell_sizes, evaluate_planes, face_planes, quad_warps, signed_volumes
from .mapping import forward
from .weights import (
    constants_from_weights,
    interaction_from_determinants,
    weights_from_determinants,
)

#: (3, 3) int: ``AXIS_ORDER[axis][m]`` is the caller's reference axis that plays the paper's
#: axis ``m`` (s, t, u) when the quadric pair lies along ``axis``; cyclic, so orientation is kept.
AXIS_ORDER = np.array([[1, 2, 0], [2, 0, 1], [0, 1, 2]], dtype=np.int64)


def _corner_perm(order):
    perm = np.empty(8, dtype=np.int64)
    for v, ijk in enumerate(ref.IJK):
        orig = np.empty(3, dtype=np.int64)
        orig[order] = ijk
        perm[v] = ref.IJK_TO_VTK[tuple(orig)]
    return perm


#: (3, 8) int: paper corner ``v`` is the caller's VTK corner ``CORNER_PERM[axis][v]``.
CORNER_PERM = np.stack([_corner_perm(o) for o in AXIS_ORDER])

#: (8,) float: ``(-1)^(i+j)``, the sign pattern of ``G`` (paper frame, up to one overall sign)
#: in Configuration 2: it alternates along s (4.4) and t (4.7) but *not* along u (4.8).
G_SIGN = (1 - 2 * ((ref.IJK[:, 0] + ref.IJK[:, 1]) % 2)).astype(np.float64)

#: Default parameters of ``Q[k] = W + q[k] V``.
DEFAULT_Q = (-1.0, 1.0)


class QuadricWeightResult(NamedTuple):
    """Birational weights of type (1,1,2) (and permutations) of a set of cells.

    Attributes
    ----------
    weights : (n, 8) float
        VTK corner order; NaN where not ``valid``.
    alpha, beta, gamma : (n,) float
        The constants of the caller's axes s, t, u (the one of the quadric axis is the
        paper's gamma): negative for the two planar axes, positive for the quadric axis;
        NaN where not ``valid``.
    valid : (n,) bool
        Cells in Configuration 2 for ``axis``.
    axis : (n,) int
        The axis of the quadric face pair (0 = s, 1 = t, 2 = u); -1 if invalid.
    """

    weights: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    valid: np.ndarray
    axis: np.ndarray


def _det3(a, b, c):
    """Row determinants ``det[a; b; c]`` of ``(..., 3)`` arrays."""
    return np.einsum("...i,...i->...", a, np.cross(b, c))


def _cofactor_plane(a, b, c):
    """``(..., 4)`` homogeneous points -> ``(..., 4)`` plane ``x`` with ``x . X = det[a; b; c; X]``."""
    m = np.stack([a, b, c], axis=-2)
    cols = ([1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2])
    return np.stack([(-1.0) ** (col + 1) * np.linalg.det(m[..., cols[col]])
                     for col in range(4)], axis=-1)


def config2_terms(sigma, tau, points, q=DEFAULT_Q):
    """The quantities of Theorem 3 from the side planes and the corners (paper axis order).

    Parameters
    ----------
    sigma, tau : (m, 2, 4) float
        Planes ``sigma[i]``, ``tau[j]`` (any nonzero scale, inward orientation).
    points : (m, 8, 3) float
        Corners in VTK order of the paper frame (the quadric pair along u).
    q : (2,) or (m, 2) float
        ``Q[k] = W + q[k] V`` (module docstring).

    Returns
    -------
    dict with ``V, W (m, 4)``, ``Q (m, 2, 4)``, ``v (m, 2, 2, 4)`` (``[i, k]``, unit normals),
    ``delta (m, 2, 2)``, ``Delta (m, 8)``, ``G (m, 8)`` (``Delta / delta`` per VTK corner),
    ``eps (m,)``, ``concurrency (m,)`` (smallest / largest singular value of
    ``[sigma0; sigma1; tau0; tau1]`` with unit normals).
    """
    m = points.shape[0]
    sigma = np.nan_to_num(np.asarray(sigma, dtype=np.float64))
    tau = np.nan_to_num(np.asarray(tau, dtype=np.float64))
    planes = np.concatenate([sigma, tau], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = planes / np.linalg.norm(planes[..., 1:], axis=-1, keepdims=True)
    sv = np.linalg.svd(np.nan_to_num(unit), compute_uv=False)
    with np.errstate(invalid="ignore", divide="ignore"):
        concurrency = sv[:, 3] / sv[:, 0]
    # The line tau0 ∩ tau1: an orthonormal basis N of the null space of [tau0; tau1].
    _, _, vt = np.linalg.svd(tau, full_matrices=True)
    nb = vt[:, 2:, :]                                            # (m, 2, 4) rows
    s = np.einsum("mia,mka->mik", sigma, nb)                     # sigma_i at the basis
    _, _, vt2 = np.linalg.svd(s)
    V = np.einsum("mk,mka->ma", vt2[:, 1], nb)
    W = np.einsum("mk,mka->ma", vt2[:, 0], nb)
    V = V * np.where(V[:, :1] < 0, -1.0, 1.0)
    qk = np.broadcast_to(np.asarray(q, dtype=np.float64), (m, 2))
    Q = W[:, None, :] + qk[..., None] * V[:, None, :]            # (m, 2, 4)
    hom = np.concatenate([np.ones((m, 8, 1)), points], axis=-1)  # (m, 8, 4)
    vtk = ref.IJK_TO_VTK
    v = np.empty((m, 2, 2, 4))
    for i in range(2):
        for k in range(2):
            pl = _cofactor_plane(hom[:, vtk[i, 0, k]], hom[:, vtk[i, 1, k]], Q[:, k])
            opposite = 0.5 * (hom[:, vtk[i, 0, 1 - k]] + hom[:, vtk[i, 1, 1 - k]])
            sign = np.where(np.einsum("ma,ma->m", pl, opposite) < 0, -1.0, 1.0)
            with np.errstate(invalid="ignore", divide="ignore"):
                v[:, i, k] = pl * (sign / np.linalg.norm(pl[:, 1:], axis=-1))[:, None]
    delta = np.einsum("mika,ma->mik", v, V)
    Delta = np.empty((m, 8))
    for c, (i, j, k) in enumerate(ref.IJK):
        Delta[:, c] = _det3(sigma[:, i, 1:], tau[:, j, 1:], v[:, i, k, 1:])
    with np.errstate(invalid="ignore", divide="ignore"):
        G = Delta / delta[:, ref.IJK[:, 0], ref.IJK[:, 2]]
        eps = np.einsum("ma,ma->m", sigma[:, 1], W) / np.einsum("ma,ma->m", sigma[:, 0], W)
    return dict(V=V, W=W, Q=Q, v=v, delta=delta, Delta=Delta, G=G, eps=eps,
                concurrency=concurrency)


def _in_plane_margins(points, v):
    """``(m, 8)``: signed distance of ``p[i,j,1-k]`` from the line ``p[i,0,k] p[i,1,k]`` (sign of
    ``v[i,k]``), stored at corner ``(i, j, 1-k)``; Q-independent form of (4.1) for ``v``."""
    vtk = ref.IJK_TO_VTK
    out = np.empty(points.shape[:2])
    for c, (i, j, kk) in enumerate(ref.IJK):
        k = 1 - kk
        a, b, p = points[:, vtk[i, 0, k]], points[:, vtk[i, 1, k]], points[:, c]
        e = b - a
        with np.errstate(invalid="ignore", divide="ignore"):
            dist = np.linalg.norm(np.cross(p - a, e), axis=-1) / np.linalg.norm(e, axis=-1)
        side = v[:, i, k, 0] + np.einsum("mi,mi->m", v[:, i, k, 1:], p)
        out[:, c] = np.sign(side) * dist
    return out


def _axis_geometry(corners, axis, tol, q=DEFAULT_Q):
    """Configuration 2 tests and Theorem 3 terms of every cell for one quadric ``axis``.

    ``corners (m, 8, 3)`` in the caller's order.  Returns a dict: the :func:`config2_terms`
    (paper frame, local normalised coordinates) plus ``origin (m, 3)``, ``size (m,)``,
    ``side_warp``, ``pair_warp``, ``margin``, ``volume (m,)``, ``ok (m,)`` (Configuration 2
    without the non-planarity of the pair) and ``G_caller (m, 8)`` in the caller's corner order.
    """
    perm = CORNER_PERM[axis]
    origin = corners[:, 0, :]
    size = cell_sizes(corners - origin[:, None, :])
    with np.errstate(invalid="ignore", divide="ignore"):
        local = (corners[:, perm, :] - origin[:, None, :]) / size[:, None, None]
    local = np.nan_to_num(local)
    planes, face_ok = face_planes(local, tol=tol)
    # Orient each plane explicitly: positive at the centroid of the opposite face.
    centroids = local[:, ref.FACES, :].mean(axis=2)
    opp = evaluate_planes(planes, centroids[:, ref.OPPOSITE_FACE])
    planes = planes * np.where(opp < 0, -1.0, 1.0)[..., None]
    _, warp = quad_warps(local[:, ref.FACES, :])
    warp = np.nan_to_num(warp, nan=np.inf)
    terms = config2_terms(planes[:, 0:2], planes[:, 2:4], local, q=q)
    # (4.1): sigma, tau at the corners not on them; v via the in-plane line distance.
    ijk = ref.IJK
    m_sig = evaluate_planes(planes[:, 1 - ijk[:, 0]], local)
    m_tau = evaluate_planes(planes[:, 2 + 1 - ijk[:, 1]], local)
    m_v = _in_plane_margins(local, terms["v"])
    margin = np.nan_to_num(np.min(np.concatenate([m_sig, m_tau, m_v], axis=1), axis=1),
                           nan=-np.inf)
    volume = signed_volumes(local)
    G = terms["G"]
    pattern = G * G_SIGN * np.sign(G[:, :1])
    ok = (face_ok[:, :4].all(axis=1)
          & (warp[:, :4].max(axis=1) <= tol.planarity)
          & (np.nan_to_num(terms["concurrency"], nan=np.inf) <= tol.planarity)
          & (margin > tol.convexity)
          & (volume > tol.degenerate)
          & np.isfinite(terms["eps"])
          & np.isfinite(G).all(axis=1) & (np.nan_to_num(pattern) > 0).all(axis=1))
    G_caller = np.empty_like(G)
    G_caller[:, perm] = G
    terms.update(origin=origin, size=size, side_warp=warp[:, :4].max(axis=1),
                 pair_warp=warp[:, 4:].max(axis=1), margin=margin, volume=volume, ok=ok,
                 planes=planes, G_caller=G_caller, local=local)
    return terms


def _global_point(V, origin, size):
    """Homogeneous point of the local frame ``(x - origin) / size`` -> caller's frame, unit norm,
    first coordinate >= 0."""
    out = np.concatenate([V[:, :1], V[:, :1] * origin + size[:, None] * V[:, 1:]], axis=1)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out * np.where(out[:, :1] < 0, -1.0, 1.0)


def classify_config2(corners, tol=TOL):
    """Which cells are in Configuration 2 (Theorem 3), and along which axis.

    For each axis ``a`` (0 = s, 1 = t, 2 = u) the cell is permuted so that ``a`` is the paper's
    ``u`` and tested, in the local frame ``(x - corner0) / size``:

    1. the 4 side faces are planar: relative warp (:func:`hexmap.planarity_residuals`) at most
       ``tol.planarity``, and not degenerate;
    2. the 4 edge lines along ``a`` are concurrent: the smallest singular value of the 4 x 4
       matrix of the side planes (unit normals; rows ``(a0, n)``) divided by the largest is at
       most ``tol.planarity``; ``V`` may be at infinity (parallel edges);
    3. (4.1), strictly: every ``sigma[i]``, ``tau[j]`` is above ``tol.convexity`` (relative to
       the cell size) at the 4 corners not on it, and ``p[i,j,1-k]`` is at more than
       ``tol.convexity`` on the positive side of the line ``p[i,0,k] p[i,1,k]`` in the face
       ``sigma[i]`` (the sign of ``v[i,k]`` there does not depend on ``Q``);
    4. positive volume (above ``tol.degenerate``), finite ``eps`` and the sign pattern of
       ``G = Delta / delta`` that makes every (4.3) weight positive (implied by 3);
    5. property B.1: the two faces along ``a`` are *not both* planar (warp above
       ``tol.planarity``).  With 5 the axis is unique: the other axes have a non-planar side.

    A cell with six planar faces fails 5 on every axis (``kind = -1``): it is a Theorem 2 cell
    if convex (:func:`hexmap.classify_cells`).  ``info["config2"]`` still reports tests 1-4
    per axis; e.g. projective images of boxes pass them on all three axes, and
    :func:`quadric_weights` with an explicit ``axis`` then gives Theorem 2's weight family.

    Parameters
    ----------
    corners : (n, 8, 3) float, VTK order.

    Returns
    -------
    kind : (n,) int
        The quadric axis (0, 1, 2), or -1 where the cell is not in Configuration 2.
    V : (n, 4) float
        The common point of the edge lines along ``kind``, homogeneous in the caller's frame
        (``x = V[1:] / V[0]``; ``V[0] = 0`` at infinity), unit norm; NaN where ``kind = -1``.
    info : dict of arrays, per axis ``(n, 3)``
        ``side_warp`` (largest relative warp of the 4 side faces), ``pair_warp`` (of the 2
        faces along the axis), ``concurrency`` (test 2), ``margin`` (smallest relative (4.1)
        margin), ``config2`` (tests 1-4); and ``volume (n,)`` (signed, caller's frame).
    """
    tol = check_tol(tol)
    corners = check_corners(corners)
    n = corners.shape[0]
    keys = ("side_warp", "pair_warp", "concurrency", "margin", "config2")
    info = {key: np.empty((n, 3), dtype=bool if key == "config2" else np.float64)
            for key in keys}
    Vs = np.empty((n, 3, 4))
    for axis in range(3):
        g = _axis_geometry(corners, axis, tol)
        for key in keys[:4]:
            info[key][:, axis] = g[key]
        info["config2"][:, axis] = g["ok"]
        Vs[:, axis] = _global_point(g["V"], g["origin"], g["size"])
        volume = g["volume"] * g["size"] ** 3
    info["volume"] = volume if n else np.zeros(0)
    accept = info["config2"] & (info["pair_warp"] > tol.planarity)
    kind = np.where(accept.any(axis=1), np.argmax(accept, axis=1), -1)
    V = np.full((n, 4), np.nan)
    has = kind >= 0
    V[has] = Vs[has, kind[has]]
    return kind, V, info


def _resolve_axis(corners, axis, tol):
    """``(n,)`` int axis per cell: classified (``axis=None``) or given (int or ``(n,)``)."""
    n = corners.shape[0]
    if axis is None:
        return classify_config2(corners, tol=tol)[0]
    axis = np.asarray(axis)
    if not np.issubdtype(axis.dtype, np.integer) or axis.shape not in ((), (n,)):
        raise InvalidArgumentError(f"`axis` must be None, 0, 1, 2 or an integer array of shape "
                                   f"({n},); got {axis.dtype} {axis.shape}.")
    if ((axis < -1) | (axis > 2)).any():
        raise InvalidArgumentError(f"`axis` must be 0 (s), 1 (t), 2 (u) or -1 (none); got "
                                   f"values {np.unique(axis).tolist()}.")
    return np.broadcast_to(axis, (n,)).astype(np.int64)


def _grouped(corners, axes, tol, q):
    """Per-axis geometry of the cells, gathered back into caller order: ``G (n, 8)`` in the
    caller's corners, ``valid (n,)`` and the list of ``(rows, axis, geometry)`` groups."""
    n = corners.shape[0]
    G = np.zeros((n, 8))
    valid = np.zeros(n, dtype=bool)
    groups = []
    qn = np.broadcast_to(np.asarray(q, dtype=np.float64), (n, 2))
    for axis in range(3):
        rows = np.flatnonzero(axes == axis)
        if rows.size == 0:
            continue
        g = _axis_geometry(corners[rows], axis, tol, q=qn[rows])
        G[rows] = np.where(g["ok"][:, None], g["G_caller"], 1.0)
        valid[rows] = g["ok"]
        groups.append((rows, axis, g))
    return G, valid, groups


def quadric_weights(corners, free=None, strategy="closest", axis=None, tol=TOL, q=DEFAULT_Q):
    """Birational weights of type (1,1,2) / (1,2,1) / (2,1,1) (Theorem 3), vectorised.

    ``w[i,j,k] = alpha^i beta^j gamma^k G[i,j,k] w000 / G000`` with ``G = Delta / delta`` (4.3)
    (module docstring); in logarithms ``log w = log|G| + theta . (1, i, j, k)``, and the
    strategies choose ``theta`` exactly as :func:`hexmap.hexahedral_weights` does:
    ``"closest"`` minimises ``sum (log w)^2``; ``"unit"`` sets ``w000 = w100 = w010 = w001 = 1``.

    Parameters
    ----------
    corners : (n, 8, 3) float, VTK order.
    free : (4,) or (n, 4) float, optional
        ``(w000, w100, w010, w001)`` at VTK corners 0, 1, 3, 4; overrides ``strategy``.
    strategy : {"closest", "unit"}
    axis : None, int or (n,) int
        The quadric axis; None classifies (:func:`classify_config2`).  An explicit axis skips
        the non-planarity test 5, so cells with a planar pair are accepted (their (4.3)
        family is Theorem 2's).
    tol : Tolerances
    q : (2,) or (n, 2) float
        The points ``Q[k] = W + q[k] V`` (must differ); the weights do not depend on them.

    Returns
    -------
    QuadricWeightResult
        ``(weights, alpha, beta, gamma, valid, axis)``; NaN weights where not ``valid``.
    """
    tol = check_tol(tol)
    corners = check_corners(corners)
    axes = _resolve_axis(corners, axis, tol)
    G, valid, _ = _grouped(corners, axes, tol, q)
    if strategy not in ("closest", "unit"):
        raise InvalidArgumentError(f"`strategy` must be 'closest' or 'unit'; got {strategy!r}.")
    res = weights_from_determinants(G, valid, free=free, strategy=strategy)
    return QuadricWeightResult(res.weights, res.alpha, res.beta, res.gamma, valid,
                               np.where(valid, axes, -1))


def quadric_determinants(corners, axis=None, tol=TOL, q=DEFAULT_Q):
    """Theorem 3's ``G (n, 8)`` in the caller's corner order, the Configuration 2 mask
    ``valid (n,)`` and the quadric ``axis (n,)`` (-1 where not valid).

    ``G`` plays the role of Theorem 2's ``D``: the birational weights are exactly those with
    ``log w - log|G|`` affine in ``(i, j, k)``, so mesh-wide solvers written for ``D``
    (``hexmap.conforming_weights``) take ``G`` unchanged.  ``G`` is 1 where not valid.
    """
    corners = check_corners(corners)
    axes = _resolve_axis(corners, axis, tol)
    G, valid, _ = _grouped(corners, axes, tol, q)
    return G, valid, np.where(valid, axes, -1)


def quadric_interaction_terms(corners, weights, axis=None, tol=TOL):
    """``(n,) float``: the non-affine part of ``log w - log|G|`` (largest entry); ``inf`` outside
    Configuration 2 or for non-positive weights.  0 (round-off) iff (4.5) and (4.6) hold."""
    corners = check_corners(corners)
    weights = check_rows("weights", weights, corners.shape[0], 8)
    axes = _resolve_axis(corners, axis, tol)
    G, valid, _ = _grouped(corners, axes, tol, DEFAULT_Q)
    return interaction_from_determinants(G, valid, weights)


def is_birational_112(corners, weights, axis=None, tol=TOL):
    """``(n,) bool``: the weights are of the form (4.3) for a Configuration 2 cell.

    Tested as "``log w - log|G|`` is affine in ``(i, j, k)``" to within ``tol.birational``,
    equivalent to the rank conditions (4.5), (4.6) (:func:`quadric_rank_matrices`).
    """
    tol = check_tol(tol)
    return quadric_interaction_terms(corners, weights, axis=axis, tol=tol) <= tol.birational


def quadric_rank_matrices(corners, weights, axis):
    """The ``2 x 4`` matrices (4.5) and (4.6) of the paper, ``(n, 2, 2, 4)``, in the paper frame
    of ``axis`` (int).  The weights are birational of type (1,1,2) iff both have rank 1.

    (4.5): rows ``delta[1,k] w[1,j,k] Delta[0,j,k]`` and ``delta[0,k] w[0,j,k] Delta[1,j,k]``;
    (4.6): rows ``Delta[i,0,k] w[i,1,k]`` and ``Delta[i,1,k] w[i,0,k]``; columns over the
    other two indices.  Offered for checks.
    """
    corners = check_corners(corners)
    n = corners.shape[0]
    w = check_rows("weights", weights, n, 8)[:, CORNER_PERM[axis]]
    g = _axis_geometry(corners, axis, TOL)
    d, dl = g["Delta"], g["delta"]
    v = ref.IJK_TO_VTK
    out = np.empty((n, 2, 2, 4))
    for col, (j, k) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
        out[:, 0, 0, col] = dl[:, 1, k] * w[:, v[1, j, k]] * d[:, v[0, j, k]]
        out[:, 0, 1, col] = dl[:, 0, k] * w[:, v[0, j, k]] * d[:, v[1, j, k]]
    for col, (i, k) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
        out[:, 1, 0, col] = d[:, v[i, 0, k]] * w[:, v[i, 1, k]]
        out[:, 1, 1, col] = d[:, v[i, 1, k]] * w[:, v[i, 0, k]]
    return out


class QuadricMaps:
    """Precomputed birational maps of type (1,1,2) (and permutations) for many cells.

    Parameters
    ----------
    corners : (n, 8, 3) float
    weights : (n, 8) float, optional
        Weights of the form (4.3) (checked: :class:`NotBirationalError` names offending
        cells).  When None, computed with ``strategy`` / ``free`` (:func:`quadric_weights`).
    axis : None, int or (n,) int, as in :func:`quadric_weights`.
    q : the points ``Q[k]`` (the inverse does not depend on them).

    Attributes
    ----------
    corners, weights : (n, 8, 3), (n, 8) float; axis : (n,) int; abg : (n, 3) float, the
    constants alpha, beta, gamma of the paper frame (gamma: the quadric axis).
    """

    def __init__(self, corners, weights=None, axis=None, tol=TOL, strategy="closest",
                 free=None, q=DEFAULT_Q):
        corners = check_corners(corners)
        axes = _resolve_axis(corners, axis, tol)
        G, valid, groups = _grouped(corners, axes, tol, q)
        if weights is None:
            if not valid.all():
                bad = np.flatnonzero(~valid)
                raise NotBirationalError(
                    f"{bad.size} cell(s) are outside Configuration 2 (first ids: "
                    f"{bad[:10].tolist()}); Theorem 3 gives no birational weights there. "
                    "See hexmap.classify_config2 for the failing test.")
            weights = weights_from_determinants(G, valid, free=free, strategy=strategy).weights
        self._build(corners, weights, axes, G, valid, groups, tol)

    @classmethod
    def from_geometry(cls, corners, weights, axes, G, valid, groups, tol=TOL):
        """The maps from geometry already computed by the caller (``_grouped``: one pass
        over the cells instead of another), for checked ``corners`` and ``(n,)`` axes."""
        self = cls.__new__(cls)
        self._build(corners, weights, axes, G, valid, groups, tol)
        return self

    def _build(self, corners, weights, axes, G, valid, groups, tol):
        n = corners.shape[0]
        weights = check_rows("weights", weights, n, 8)
        ok = interaction_from_determinants(G, valid, weights) <= tol.birational
        if not ok.all():
            bad = np.flatnonzero(~ok)
            raise NotBirationalError(
                f"weights are not birational of type (1,1,2) for {bad.size} cell(s) (first "
                f"ids: {bad[:10].tolist()}): either the cell is outside Configuration 2 "
                "(hexmap.classify_config2) or its weights are not of the form (4.3); compute "
                "them with hexmap.quadric_weights.")
        self.corners, self.weights, self.axis, self.tol = corners, weights, axes, tol
        self.origin = corners[:, 0, :].copy()
        self.size = np.empty(n)
        self.sigma, self.tau = np.empty((n, 2, 4)), np.empty((n, 2, 4))
        self.v, self.delta = np.empty((n, 2, 2, 4)), np.empty((n, 2, 2))
        self.eps, self.abg = np.empty(n), np.empty((n, 3))
        for rows, a, g in groups:
            self.size[rows] = g["size"]
            self.sigma[rows], self.tau[rows] = g["planes"][:, 0:2], g["planes"][:, 2:4]
            self.v[rows], self.delta[rows], self.eps[rows] = g["v"], g["delta"], g["eps"]
            w = weights[rows][:, CORNER_PERM[a]]
            self.abg[rows] = np.stack(constants_from_weights(g["G"], w), axis=1)

    @property
    def n_cells(self):
        return self.origin.shape[0]

    def _ids(self, cell_ids, k):
        ids = check_cell_ids(cell_ids, k, self.n_cells)
        return np.arange(k) if ids is None else ids

    def inverse(self, points, cell_ids=None):
        """``(k, 3)`` points -> ``(k, 3)`` stu (caller's axis order), closed form of Theorem 3."""
        points = check_rows("points", points, None, 3)
        ids = self._ids(cell_ids, points.shape[0])
        x = (points - self.origin[ids]) / self.size[ids, None]
        X = np.concatenate([np.ones((len(x), 1)), x], axis=1)
        sg = np.einsum("kia,ka->ki", self.sigma[ids], X)
        ta = np.einsum("kja,ka->kj", self.tau[ids], X)
        vv = np.einsum("kmna,ka->kmn", self.v[ids], X) / self.delta[ids]      # [i, k]
        eps = self.eps[ids]
        dk = sg[:, 1:2] * vv[:, 0, :] - (eps[:, None] * sg[:, 0:1]) * vv[:, 1, :]   # (k, 2)
        a, b, c = self.abg[ids].T
        with np.errstate(invalid="ignore", divide="ignore"):
            paper = np.stack([sg[:, 0] / (sg[:, 0] - a * sg[:, 1]),
                              ta[:, 0] / (ta[:, 0] - b * ta[:, 1]),
                              dk[:, 0] / (dk[:, 0] - c * dk[:, 1])], axis=1)
        out = np.empty_like(paper)
        out[np.arange(len(ids))[:, None], AXIS_ORDER[self.axis[ids]]] = paper
        return out

    def forward(self, stu, cell_ids=None):
        """``(k, 3)`` stu -> ``(k, 3)`` points (:func:`hexmap.forward`)."""
        stu = check_rows("stu", stu, None, 3)
        ids = self._ids(cell_ids, stu.shape[0])
        return forward(self.corners[ids], self.weights[ids], stu)


def quadric_inverse(corners, weights, points, axis=None, tol=TOL):
    """The closed-form inverse of Theorem 3, one cell per row.

    Parameters
    ----------
    corners : (k, 8, 3) float
    weights : (k, 8) float, of the form (4.3) for each cell (else :class:`NotBirationalError`)
    points : (k, 3) float
    axis : None, int or (k,) int, the quadric axis (None: :func:`classify_config2`)

    Returns
    -------
    (k, 3) float: ``stu`` (outside [0, 1] for points outside the cell).
    """
    tol = check_tol(tol)
    return QuadricMaps(corners, weights, axis=axis, tol=tol).inverse(points)

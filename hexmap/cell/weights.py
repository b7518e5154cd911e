"""Birational weights per cell: Theorem 2 of González-Mazón & Busé (2023).

For a cell in Configuration 1 with inward face planes ``sigma[i]`` (s = i), ``tau[j]``
(t = j), ``nu[k]`` (u = k) and normals ``n(.)``, let

    D[i,j,k] = det [ n(sigma[i]) ; n(tau[j]) ; n(nu[k]) ]

Given four free weights ``w000, w100, w010, w001 > 0`` (VTK corners 0, 1, 3, 4) and
``c = w000 / D[0,0,0]``::

    alpha = (w100 / D[1,0,0]) / c,  beta = (w010 / D[0,1,0]) / c,  gamma = (w001 / D[0,0,1]) / c
    w[i,j,k] = alpha^i beta^j gamma^k D[i,j,k] c

and the rational trilinear map with these weights is birational; these are the only
birational weights.  In logarithms, ``log w[i,j,k] = log|D[i,j,k]| + theta . (1, i, j, k)``
with ``theta = (log c', log|alpha|, log|beta|, log|gamma|)``: the four free weights are the
four numbers ``theta``, and every strategy below is a way of choosing them.

Strategies
----------
``unit``
    ``w000 = w100 = w010 = w001 = 1``.
``closest`` (default)
    ``theta`` minimising ``sum (log w)^2`` over the 8 corners: the weights as close to 1 as
    possible in the log sense, so the map stays close to the ordinary trilinear one.  The
    design matrix ``X = [1, i, j, k]`` (8 x 4) is the same for every cell, so this is one
    ``(8, 4)`` pseudo-inverse applied to all cells: ``theta = -pinv(X) log|D|``.
``conforming``
    :func:`conforming_weights`: ``theta`` for all cells at once, so that cells sharing a
    point give it the same weight as nearly as possible (sparse least squares).
explicit
    ``free`` given by the user, shape ``(4,)`` or ``(n, 4)``.
"""

from typing import NamedTuple

import numpy as np

from hexmap._validation import check_corners, check_tol, check_weights, corner_rows, kernel_array
from hexmap.errors import InvalidArgumentError, NotBirationalError
from hexmap.tolerances import TOL

from . import reference as ref
from .geometry import COMPILED_MIN_CELLS as _GEOMETRY_COMPILED_MIN_CELLS
from .geometry import cell_geometry, compiled_for

#: (8, 4) float: design matrix rows (1, i, j, k) for the VTK corners.
DESIGN = np.concatenate([np.ones((8, 1)), ref.IJK.astype(np.float64)], axis=1)
#: (4, 8) float: its pseudo-inverse (least-squares fit of (theta0, theta) to 8 log values).
DESIGN_PINV = np.linalg.pinv(DESIGN)
#: (8, 8) float: projector onto the log-affine functions of (i, j, k).
AFFINE_PROJECTOR = DESIGN @ DESIGN_PINV

STRATEGIES = ("closest", "unit", "conforming")


def rows_times(a, b):
    """``(n, k) @ (k, m)`` for tall ``a`` and a tiny ``b``, without BLAS.

    einsum's plain loop is 5x faster here than a multi-threaded BLAS call, which spends its
    time on thread hand-offs for such thin products (worse on a busy machine).
    """
    return np.einsum("nk,km->nm", a, b)


#: From this many cells on, :func:`corner_determinants` uses its compiled twin (same
#: formula, no ``(n, 8, 3, 3)`` temporaries); below, numpy is faster than a kernel call
#: (and than numba's import).  The threshold of ``cell_geometry`` too, defined there.
COMPILED_MIN_CELLS = _GEOMETRY_COMPILED_MIN_CELLS


class WeightResult(NamedTuple):
    """Birational weights of a set of cells (Theorem 2).

    Attributes
    ----------
    weights : (n, 8) float
        VTK corner order; NaN where not ``valid``.
    alpha, beta, gamma : (n,) float
        The constants of the inverse map (negative in Configuration 1); NaN where not
        ``valid``.
    valid : (n,) bool
        Cells in Configuration 1 (Theorem 2 applies).
    """

    weights: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    valid: np.ndarray



def corner_determinants(corners, compiled=None, progress=None):
    """``D (n, 8)``, the determinant of the unit normals of the three faces at each corner.

    At corner ``v = (i, j, k)`` the faces ``sigma[i]``, ``tau[j]``, ``nu[k]`` contain the edge
    vectors ``e_s, e_t, e_u`` from ``v`` to its neighbours, so for planar faces their unit
    normals are ``e_t x e_u``, ``e_u x e_s``, ``e_s x e_t`` normalised, and (Cauchy-Binet)

        |D[i,j,k]| = det(e_s, e_t, e_u)^2 / (|e_t x e_u| |e_u x e_s| |e_s x e_t|)

    with sign ``(-1)^(i+j+k)`` (inward normals, positively oriented cell).  Equal to the
    determinant of the face planes' unit normals for Configuration 1 cells, but without the
    cancellation of a determinant of nearly coplanar unit normals (thin cells: aspect 1e-3
    loses ~1e-9 relative that way, ~1e-12 this way).  From :data:`COMPILED_MIN_CELLS` cells
    on, the same formula runs compiled (:mod:`hexmap.cell._kernels`); ``compiled`` True or
    False picks the path whatever the size (the two agree to round-off, not bit for bit: a
    subset of a mesh must take the path of the whole to give its bits).  ``corners`` may be
    a :class:`hexmap.Mesh` (or anything with ``points`` and ``cells``): the compiled path
    then reads them without building the ``(n, 8, 3)`` corners.  ``progress``: called
    with the fraction of cells done, after each block (compiled path).
    """
    mesh = corners if hasattr(corners, "points") and hasattr(corners, "cells") else None
    n = len(mesh.cells) if mesh is not None else len(corners)
    if compiled is None:
        compiled = compiled_for(n, COMPILED_MIN_CELLS)
    if compiled:
        from ._kernels import corner_determinants_kernel
        out = np.empty((n, 8))
        if mesh is not None:            # the same bits, without the (n, 8, 3) gather
            points, cells = mesh.points, mesh.cells
        else:
            points, cells = corner_rows(corners)
        points, cells = kernel_array(points, np.float64), kernel_array(cells, np.int64)
        points = _safe_scale(points)
        from .geometry import blocks_of
        for sl in blocks_of(n, progress):
            corner_determinants_kernel(points, cells[sl], out[sl])
            if progress is not None:
                progress(sl.stop / max(n, 1))
        return out
    corners = np.asarray(mesh.points[mesh.cells] if mesh is not None else corners,
                         dtype=np.float64)
    e = corners[:, ref.CORNER_NEIGHBOURS, :] - corners[:, :, None, :]    # (n, 8, 3 edges, 3)
    # D is of degree 0 in the edges, but det^2 and den are of degree 6: edges beyond
    # ~1e51 overflowed and below ~1e-51 underflowed to 0 / 0 = NaN (valid cells got NaN
    # weights).  Each cell's edges scaled by a power of 2 to a longest component in
    # [0.5, 1): exact, so the bits are those of the unscaled formula wherever it was finite.
    with np.errstate(invalid="ignore"):
        longest = np.abs(e).max(axis=(1, 2, 3))
    exponent = np.frexp(np.where(np.isfinite(longest) & (longest > 0), longest, 0.5))[1]
    e *= np.ldexp(1.0, -exponent)[:, None, None, None]
    es, et, eu = e[:, :, 0], e[:, :, 1], e[:, :, 2]
    tu, us, st = np.cross(et, eu), np.cross(eu, es), np.cross(es, et)
    det = np.einsum("nvi,nvi->nv", es, tu)
    den = (np.linalg.norm(tu, axis=-1) * np.linalg.norm(us, axis=-1)
           * np.linalg.norm(st, axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return ref.CORNER_SIGNS * det * det / den


#: Points whose largest ``|coordinate|`` lies in ``[2**-SAFE_EXPONENT, 2**SAFE_EXPONENT]`` go
#: to the determinant kernels as they are; others are scaled by a power of 2 first
#: (:func:`_safe_scale`).  Cell edges are then at most ~2**SAFE_EXPONENT and, being at
#: least ~1e-16 of the coordinates for a cell that is not degenerate, at least ~2**-117:
#: their 6th powers stay within float64's range.
SAFE_EXPONENT = 64


def _safe_scale(points):
    """``points`` times a power of 2 that brings the largest ``|coordinate|`` near 1 when it
    is beyond ``2**+-SAFE_EXPONENT`` (``points`` itself otherwise).

    ``D`` and the Theorem 2 weights do not change when the cell is scaled, and scaling by a
    power of 2 is exact, so the kernels give the bits they give at the original scale
    wherever that does not overflow or underflow (edges beyond ~1e51 or below ~1e-51 did:
    NaN weights for valid cells)."""
    if not points.size:
        return points
    top = max(-float(points.min()), float(points.max()))    # no |points| temporary
    if not np.isfinite(top) or top == 0.0:
        return points
    exponent = np.frexp(top)[1]
    if -SAFE_EXPONENT <= exponent <= SAFE_EXPONENT:
        return points
    return np.ascontiguousarray(points * np.ldexp(1.0, -exponent))


def cell_determinants(corners, tol=TOL, planes=False):
    """``D (n, 8)`` of every cell (:func:`corner_determinants`) and its Configuration 1 mask
    ``valid (n,)``.

    With ``planes=True`` also returns the ``(n, 6, 4)`` local-frame face planes:
    ``(d, valid, planes)``.
    """
    cls, pl = cell_geometry(corners, tol=tol)
    d = corner_determinants(corners)
    return (d, cls.config1, pl) if planes else (d, cls.config1)


def _theta_to_weights(log_abs_d, theta):
    """``log|D| (n, 8)`` and ``theta (n, 4)`` -> ``(n, 8)`` weights ``exp(log|D| + X theta)``."""
    return np.exp(log_abs_d + rows_times(theta, DESIGN.T))


def constants_from_weights(d, weights):
    """``alpha, beta, gamma (n,)`` from ``D (n, 8)`` and birational ``weights (n, 8)``.

    ``alpha = (w100 / D100) / (w000 / D000)`` and likewise with VTK corners 3 (010) and 4 (001).
    """
    c = weights[:, 0] / d[:, 0]
    return (weights[:, 1] / d[:, 1] / c, weights[:, 3] / d[:, 3] / c,
            weights[:, 4] / d[:, 4] / c)


def _free_to_theta(free, n, log_abs_d, valid):
    try:
        free = np.asarray(free, dtype=np.float64)
    except (TypeError, ValueError):        # "abc", None entries: was a bare ValueError
        raise InvalidArgumentError(f"`free` must be 4 numbers (w000, w100, w010, w001) or "
                                   f"(n, 4) of them; got {free!r:.60}.") from None
    if free.shape == (4,):
        free = np.broadcast_to(free, (n, 4))
    if free.shape != (n, 4):
        raise InvalidArgumentError(f"`free` must have shape (4,) or (n, 4) = (4,) or ({n}, 4) "
                                   f"(w000, w100, w010, w001 at VTK corners 0, 1, 3, 4); got "
                                   f"{free.shape}.")
    # Rows of cells outside Configuration 1 are ignored (their weights come back NaN).
    ok = np.isfinite(free) & (free > 0)
    bad = valid & ~ok.all(axis=1)
    if bad.any():
        ids = np.flatnonzero(bad)
        raise InvalidArgumentError(f"`free` weights must be finite and > 0; cells "
                                   f"{ids[:10].tolist()} have {free[ids[0]].tolist()}.")
    free = np.where(valid[:, None], free, 1.0)
    # log w_v = log|D_v| + theta0 + theta.(i,j,k) at v = 0 (000), 1 (100), 3 (010), 4 (001).
    lf = np.log(free) - log_abs_d[:, [0, 1, 3, 4]]
    return np.stack([lf[:, 0], lf[:, 1] - lf[:, 0], lf[:, 2] - lf[:, 0], lf[:, 3] - lf[:, 0]],
                    axis=1)


def hexahedral_weights(corners, free=None, strategy="closest", tol=TOL):
    """Birational weights of every cell (Theorem 2), vectorised.

    Parameters
    ----------
    corners : (n, 8, 3) float
        Cell corners in VTK_HEXAHEDRON order.
    free : (4,) or (n, 4) float, optional
        Explicit free weights ``(w000, w100, w010, w001)`` (VTK corners 0, 1, 3, 4); when
        given, ``strategy`` is ignored.
    strategy : {"closest", "unit"}
        How to choose the free weights when ``free`` is None (module docstring).  For
        ``"conforming"`` use :func:`conforming_weights`, which needs the mesh connectivity.
    tol : Tolerances

    Returns
    -------
    WeightResult
        ``(weights, alpha, beta, gamma, valid)``; cells outside Configuration 1 have
        ``valid = False`` and NaN weights and constants (never silent garbage).  From
        :data:`COMPILED_MIN_CELLS` cells on, ``closest`` and ``unit`` weights come from
        :func:`compiled_weights` (one compiled pass; equal to the numpy path to a few ulps).

    Examples
    --------
    A projective image of a box: the weights make the rational map invert exactly.

    >>> import numpy as np
    >>> import hexmap
    >>> from hexmap.meshing.samples import projective_grid
    >>> mesh, _ = projective_grid((2, 2, 2), seed=1)
    >>> res = hexmap.hexahedral_weights(mesh.corners)
    >>> bool(res.valid.all()), bool((res.weights > 0).all())
    (True, True)
    >>> stu = np.full((mesh.n_cells, 3), 0.3)
    >>> x = hexmap.forward(mesh.corners, res.weights, stu)
    >>> bool(np.abs(hexmap.inverse(mesh.corners, res.weights, x) - stu).max() < 1e-12)
    True
    """
    tol = check_tol(tol)
    narrow = _narrow_float(corners)
    corners = check_corners(corners)
    n = len(corners)
    if free is None and strategy in ONE_PASS_STRATEGIES and compiled_for(n, COMPILED_MIN_CELLS):
        from .geometry import classify_compiled
        points, cells = corner_rows(corners)
        valid = classify_compiled(points, cells, tol=tol, margins=False).config1
        out = compiled_weights(points, cells, valid, strategy=strategy)
    else:
        d, valid = cell_determinants(corners, tol=tol)
        out = weights_from_determinants(d, valid, free=free, strategy=strategy)
    if narrow and not out.valid.all() and tol.planarity < FLOAT32_PLANARITY:
        bad = np.flatnonzero(~out.valid)
        saved = cell_determinants(corners[bad], tol=tol.with_(
            planarity=FLOAT32_PLANARITY))[1]
        if saved.any():
            _warn_narrow(narrow, int(np.count_nonzero(saved)), len(bad), n, tol)
    return out


#: The planarity tolerance that float32 rounding needs (~1e-7 of a face, with margin).
FLOAT32_PLANARITY = 1e-6


def _narrow_float(a):
    """The dtype name of ``a`` when it is a float array narrower than float64, else None."""
    dtype = getattr(a, "dtype", None)
    if dtype is not None and np.issubdtype(dtype, np.floating) and dtype.itemsize < 8:
        return str(dtype)
    return None


def _warn_narrow(dtype, saved, bad, n, tol):
    """The warning of weights refused on float32 (float16) corners where rounding is the
    cause: ``saved`` of the ``bad`` refused cells pass :data:`FLOAT32_PLANARITY`."""
    import warnings
    warnings.warn(f"hexahedral_weights: the corners are {dtype}, whose rounding alone warps "
                  f"planar faces by ~1e-7 of their size, beyond the planarity tolerance "
                  f"({tol.planarity:g}): {bad} of {n} cells got no weights (valid False), "
                  f"{saved} of them only for that.  Pass float64 corners (from the file's "
                  "float64 points), or a looser tolerance: "
                  f"tol=hexmap.tolerances.TOL.with_(planarity={FLOAT32_PLANARITY:g}).",
                  UserWarning, stacklevel=3)


#: The strategies :func:`compiled_weights` computes in its one pass.
ONE_PASS_STRATEGIES = ("closest", "unit")


def compiled_weights(points, cells, valid, strategy="closest", progress=None):
    """:func:`weights_from_determinants` of :func:`corner_determinants` of
    ``points[cells]`` in one compiled pass (``strategy`` in :data:`ONE_PASS_STRATEGIES`).

    Parameters
    ----------
    points : (p, 3) float
    cells : (n, 8) int
        VTK_HEXAHEDRON order.
    valid : (n,) bool
        Configuration 1 cells (the others get NaN weights and constants).
    strategy : {"closest", "unit"}
    progress : callable(fraction) or None
        Called with the fraction of cells done, after each block of cells.

    Returns
    -------
    WeightResult

    The path of :func:`hexahedral_weights` (and of ``hexmap weights``) from
    :data:`COMPILED_MIN_CELLS` cells on, 3x faster than the determinants kernel followed by
    numpy's ``log``, einsum and ``exp`` over ``(n, 8)`` arrays.  The same formulas in the
    same order (:func:`hexmap.cell._kernels.theorem2_weights_kernel`), but compiled
    ``log``/``exp`` and sums are not numpy's: the weights agree with the numpy path to a
    few ulps, not bit for bit, and pass the same rank test (:func:`is_birational`).
    """
    if strategy not in ONE_PASS_STRATEGIES:
        raise InvalidArgumentError(f"`strategy` must be one of {ONE_PASS_STRATEGIES} here; "
                                   f"got {strategy!r}.")
    from ._kernels import theorem2_weights_kernel
    from .geometry import blocks_of
    points, cells = kernel_array(points, np.float64), kernel_array(cells, np.int64)
    points = _safe_scale(points)          # the weights do not change with the cell's scale
    valid = kernel_array(valid, np.bool_)
    n = len(cells)
    weights, abg = np.empty((n, 8)), np.empty((n, 3))
    for sl in blocks_of(n, progress):
        theorem2_weights_kernel(points, cells[sl], valid[sl], strategy == "unit", weights[sl],
                                abg[sl])
        if progress is not None:
            progress(sl.stop / max(n, 1))
    return WeightResult(weights, abg[:, 0], abg[:, 1], abg[:, 2], np.array(valid))


def weights_from_determinants(d, valid, free=None, strategy="closest"):
    """:func:`hexahedral_weights` from precomputed ``D (n, 8)`` and ``valid (n,)``."""
    n = d.shape[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        log_abs_d = np.log(np.abs(d))
    log_abs_d[~valid] = 0.0
    if free is not None:
        theta = _free_to_theta(free, n, log_abs_d, valid)
    elif strategy == "closest":
        theta = -rows_times(log_abs_d, DESIGN_PINV.T)
    elif strategy == "unit":
        theta = _free_to_theta(np.ones(4), n, log_abs_d, valid)
    elif strategy == "conforming":
        raise InvalidArgumentError("strategy 'conforming' needs the mesh connectivity: call "
                                   "hexmap.conforming_weights(points, cells) instead.")
    else:
        raise InvalidArgumentError(f"`strategy` must be one of {STRATEGIES}; got {strategy!r}.")
    weights = _theta_to_weights(log_abs_d, theta)
    weights[~valid] = np.nan
    with np.errstate(invalid="ignore", divide="ignore"):
        alpha, beta, gamma = constants_from_weights(d, weights)
    return WeightResult(weights, alpha, beta, gamma, valid)


def interaction_terms(corners, weights, tol=TOL):
    """How far ``weights`` are from birational: the non-affine part of ``log w - log|D|``.

    Returns ``(n,) float``: the largest absolute entry of ``(I - P)(log w - log|D|)`` with
    ``P`` the projector onto log-affine functions of ``(i, j, k)``; 0 (round-off) exactly
    when the rank conditions (3.13)-(3.15) hold.  ``inf`` where a weight is not positive or
    the cell is not in Configuration 1.
    """
    corners = check_corners(corners)
    weights = check_weights(weights, len(corners))    # a mismatch was a broadcast error
    d, valid = cell_determinants(corners, tol=tol)
    return interaction_from_determinants(d, valid, weights)


def interaction_from_determinants(d, valid, weights):
    """:func:`interaction_terms` from precomputed ``D (n, 8)`` and ``valid (n,)``."""
    weights = np.asarray(weights, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        r = np.log(weights / np.abs(d))
        r -= rows_times(r, AFFINE_PROJECTOR.T)
    out = np.max(np.abs(r), axis=1)
    bad = ~valid | ~(weights > 0).all(axis=1) | ~np.isfinite(out)
    out[bad] = np.inf
    return out


def is_birational(corners, weights, tol=TOL):
    """``(n,) bool``: the 8 weights of each cell give a birational map (Theorem 2).

    True iff the cell is in Configuration 1, all weights are positive and the rank
    conditions (3.13)-(3.15) hold, tested in the equivalent form "``log w - log|D|`` is an
    affine function of ``(i, j, k)``" to within ``tol.birational``.
    """
    tol = check_tol(tol)
    return interaction_terms(corners, weights, tol=tol) <= tol.birational


def rank_condition_matrices(corners, weights):
    """The three ``2 x 4`` matrices (3.13), (3.14), (3.15) of the paper, ``(n, 3, 2, 4)``.

    Row 1 pairs ``w`` at the ``+1`` side with ``D`` at the ``0`` side along each axis, row 2 the
    reverse; the weights are birational iff each has rank 1.  ((3.15) with its misprint
    repaired: the last entry of the second row is ``w110 D111``.)  Offered for checks.
    """
    corners = check_corners(corners)
    d, _ = cell_determinants(corners)
    w = np.asarray(weights, dtype=np.float64)
    v = ref.IJK_TO_VTK
    out = np.empty((len(w), 3, 2, 4))
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        cols = []
        for b in (0, 1):
            for a in (0, 1):
                idx0 = [0, 0, 0]
                idx0[others[0]], idx0[others[1]] = a, b
                idx1 = list(idx0)
                idx1[axis] = 1
                cols.append((v[tuple(idx0)], v[tuple(idx1)]))
        for col, (z, o) in enumerate(cols):
            out[:, axis, 0, col] = w[:, o] * d[:, z]
            out[:, axis, 1, col] = w[:, z] * d[:, o]
    return out


def require_birational_rows(interaction, tol=TOL, what="weights"):
    """Raise :class:`NotBirationalError` for rows whose ``interaction`` exceeds the tolerance."""
    ok = interaction <= tol.birational
    if not ok.all():
        bad = np.flatnonzero(~ok)
        raise NotBirationalError(
            f"{what} are not birational for {bad.size} cell(s) (first ids: {bad[:10].tolist()}): "
            "either the cell is outside Configuration 1 (run `hexmap check`) or its weights are "
            "not of the Theorem 2 form; compute them with `hexmap weights` (CLI) or "
            "hexmap.hexahedral_weights (library). Configuration 2 cells with Theorem 3 "
            "weights (assign_weights' theorem 3, `hexmap mesh --shell`) are inverted by "
            "hexmap.Locator and ParametricSpace, not by this closed form.")
    return ok

"""Weights chosen over the whole mesh so that neighbouring cells agree (``conforming``).

Each cell's birational weights are ``log w[c, v] = log|D[c, v]| + X[v] . theta[c]`` with
four free numbers ``theta[c]`` (:mod:`hexmap.cell.weights`).  Cells sharing a point generally
give it different weights, and then parametrize their shared face differently (a field
interpolated with the rational basis jumps slightly across it).  This module chooses all
``theta`` at once, with an unknown log weight ``l[p]`` per mesh point, by the sparse linear
least-squares problem

    minimise  sum_{c, v} ( log|D[c, v]| + X[v] . theta[c] - l[cells[c, v]] )^2

in its minimum-norm solution: among the equally good choices it keeps the log weights
small, i.e. the weights near 1 (see :func:`_solve_point_logs`; a sparse direct solve: about
5 s for 27k cells, growing faster than linearly — use ``closest`` on very large meshes).  Every cell's weights stay
exactly birational whatever the solution (they keep the Theorem 2 form); only the
agreement between cells is approximate.

On a lattice cut by three families of planes (every grid surface a single plane, e.g. a
projective image of a box grid) an exact solution exists: with unit normals, the weight
``|det(n_S, n_T, n_N)|`` of the three planes through each vertex is consistent across cells.
The least-squares problem then reaches zero mismatch (round-off level).

Reported mismatch
-----------------
``point_mismatch (p,)``: spread (max - min) of ``log w`` over the cells sharing each point.
``face_mismatch (f,)``: for each interior face, the spread over its 4 points of
``log w_a - log w_b`` (zero iff the two cells' weights on the face are proportional, i.e.
they parametrize it the same way).
"""

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from hexmap._validation import check_corners, check_tol
from hexmap.cell import reference as ref
from hexmap.cell.weights import (
    AFFINE_PROJECTOR,
    DESIGN,
    DESIGN_PINV,
    cell_determinants,
    constants_from_weights,
    rows_times,
)
from hexmap.errors import InvalidArgumentError
from hexmap.mesh.topology import unique_faces
from hexmap.tolerances import TOL


class ConformingResult(NamedTuple):
    """Result of :func:`conforming_weights`.

    Attributes
    ----------
    weights : (n, 8) float
        Birational per cell (NaN where not valid).
    alpha, beta, gamma : (n,) float
        The constants of each cell's inverse (negative; NaN where not valid).
    valid : (n,) bool
        Cells with weights (Configuration 1; with ``theorem="auto"`` also Configuration 2).
    point_mismatch : (p,) float
        Spread of log weight per point (0 for unshared points).
    face_mismatch : (f,) float
        Proportionality mismatch per interior face (NaN next to a cell outside
        Configuration 1, which has no weights).
    faces : (f, 2) int
        The two cells of each interior face (rows of ``face_mismatch``).
    iterations : int
        Refinement steps used.
    theorem : (n,) int8
        2 or 3: the theorem whose weights each valid cell got (0: none).
    """

    weights: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    valid: np.ndarray
    point_mismatch: np.ndarray
    face_mismatch: np.ndarray
    faces: np.ndarray
    iterations: int
    theorem: np.ndarray


def face_mismatches(cells, weights, faces=None):
    """Proportionality mismatch of the weights on every interior face.

    Parameters
    ----------
    cells : (n, 8) int
    weights : (n, 8) float
    faces : Faces, optional
        :func:`~hexmap.mesh.topology.unique_faces` of ``cells`` when already known
        (:attr:`hexmap.Mesh.faces` caches it).

    Returns
    -------
    pairs : (f, 2) int, the two cells of each interior face.
    mismatch : (f,) float, ``max - min`` over the face's 4 points of ``log w_a - log w_b``.
    """
    faces = unique_faces(cells) if faces is None else faces
    interior = faces.interior
    pairs, local = faces.face_cells[interior], faces.face_local[interior]
    pa = cells[pairs[:, 0, None], ref.FACES[local[:, 0]]]         # (f, 4) point ids
    with np.errstate(invalid="ignore", divide="ignore"):          # w <= 0: NaN, no weights
        la = np.log(weights[pairs[:, 0, None], ref.FACES[local[:, 0]]])
        lb_all = np.log(weights[pairs[:, 1, None], ref.FACES[local[:, 1]]])
    # the matching corners of cell b: look up each point id among b's face corners
    pb_local = ref.FACES[local[:, 1]]                              # (f, 4) corner indices
    pb = cells[pairs[:, 1, None], pb_local]
    match = pa[:, :, None] == pb[:, None, :]                       # (f, 4, 4)
    # NaN where either cell has no weights (outside Configuration 1, or w <= 0: log -inf).
    with np.errstate(invalid="ignore"):                          # inf - inf, 0 * inf
        lb = np.einsum("fij,fj->fi", match.astype(float), lb_all)
        diff = la - lb
        return pairs, diff.max(axis=1) - diff.min(axis=1)


#: ``eps`` of the factorised ``L + eps I`` (the refinement removes its effect).
REGULARISATION = 1e-6


def _solve_point_logs(cells, g, p, atol, max_iter):
    """Minimum-norm ``l (p,)`` minimising ``sum_c |Q (l[cells[c]] - g[c])|^2``.

    ``Q = I - P`` removes the log-affine part, so the minimum over ``theta`` is already taken:
    ``theta[c] = pinv(X) (l[cells[c]] - g[c])``.  Normal equations ``L l = r`` with
    ``L = sum_c E_c^T Q E_c`` (assembled like a stiffness matrix with the same 8 x 8 block
    for every cell) and ``r = sum_c E_c^T Q g_c``.  ``L`` is singular (constants, and every
    exactly conforming family, are in its null space) and ``r`` is in its range; the
    minimum-norm solution is reached by a sparse factorisation of ``L + eps I`` followed by
    iterative refinement (each step keeps the null-space part at zero).  ``L`` behaves like
    a fourth-order operator (smooth fields are nearly log-affine on small cells), so Krylov
    methods without multigrid need ~N^2 iterations per digit; the direct solver is used.
    Returns ``(l, iterations)``.
    """
    q = np.eye(8) - AFFINE_PROJECTOR
    m = cells.shape[0]
    rows = np.repeat(cells, 8, axis=1).ravel()
    cols = np.tile(cells, (1, 8)).ravel()
    lap = sp.csc_matrix((np.broadcast_to(q.ravel(), (m, 64)).ravel(), (rows, cols)),
                        shape=(p, p))
    rhs = np.zeros(p)
    np.add.at(rhs, cells.ravel(), (g @ q.T).ravel())
    scale = max(np.abs(rhs).max(), 1e-300)
    # L + eps I is SPD; the symmetric minimum-degree ordering keeps the fill-in moderate.
    lu = splu((lap + REGULARISATION * sp.identity(p, format="csc")).tocsc(),
              permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
              options=dict(SymmetricMode=True))
    ell = np.zeros(p)
    it = 0
    previous = np.inf
    for it in range(1, max_iter + 1):
        res = rhs - lap @ ell
        size = np.abs(res).max()
        if size <= atol * scale or size > 0.5 * previous:
            break   # converged, or stagnating at round-off: more steps only shuffle bits
        previous = size
        ell += lu.solve(res)
    return ell, it


def conforming_weights(points, cells, tol=TOL, atol=1e-13, max_iter=20, theorem="2"):
    """Birational weights for all cells, agreeing across cells as nearly as possible.

    Parameters
    ----------
    points : (p, 3) float
    cells : (n, 8) int, VTK_HEXAHEDRON order
    theorem : {"2", "auto"}
        ``"2"``: Configuration 1 cells (Theorem 2's ``D``); ``"auto"``: also Configuration 2
        cells, with Theorem 3's ``G`` in place of ``D`` (the same log-affine family, so one
        solve makes planar and curved shared faces agree where the geometry allows).
    atol : float
        Stopping tolerance on the normal-equation residual, relative to the right-hand side.
    max_iter : int, optional
        Cap on refinement steps.

    Returns
    -------
    ConformingResult
    """
    tol = check_tol(tol)
    points = np.asarray(points, dtype=np.float64)
    cells = np.asarray(cells)
    if cells.ndim != 2 or cells.shape[1] != 8 or not np.issubdtype(cells.dtype, np.integer):
        raise InvalidArgumentError(f"`cells` must be an integer array of shape (n, 8); got "
                                   f"{cells.dtype} {cells.shape}.")
    if cells.size and (cells.min() < 0 or cells.max() >= len(points)):   # was an IndexError
        raise InvalidArgumentError(f"`cells` has point ids outside 0..{len(points) - 1}; the "
                                   "connectivity does not match `points`.")
    corners = check_corners(points[cells])
    n, p = cells.shape[0], points.shape[0]
    if theorem == 2:                    # the number, as '2'
        theorem = "2"
    if theorem not in ("2", "auto"):
        raise InvalidArgumentError(f"`theorem` must be '2' or 'auto'; got {theorem!r}.")
    d, valid = cell_determinants(corners, tol=tol)
    kind = np.where(valid, 2, 0).astype(np.int8)
    if theorem == "auto" and not valid.all():
        from hexmap.cell.geometry import classify_rows
        from hexmap.cell.maps import config2_candidates
        from hexmap.cell.quadric import quadric_determinants
        warps = classify_rows(points, cells, tol=tol).warp_rel
        axis = config2_candidates(warps, ~valid, tol)
        rest = np.flatnonzero(axis >= 0)
        G, ok, _ = quadric_determinants(corners[rest], axis=axis[rest], tol=tol)
        d[rest[ok]] = G[ok]
        valid = valid.copy()
        valid[rest[ok]] = True
        kind[rest[ok]] = 3
    with np.errstate(invalid="ignore", divide="ignore"):
        log_abs_d = np.log(np.abs(d))
    vc = np.flatnonzero(valid)
    theta = np.zeros((n, 4))
    iterations = 0
    if vc.size:
        ell, iterations = _solve_point_logs(cells[vc], log_abs_d[vc], p, atol, max_iter)
        theta[vc] = rows_times(ell[cells[vc]] - log_abs_d[vc], DESIGN_PINV.T)
    log_abs_d[~valid] = 0.0
    weights = np.exp(log_abs_d + rows_times(theta, DESIGN.T))
    weights[~valid] = np.nan
    with np.errstate(invalid="ignore", divide="ignore"):
        alpha, beta, gamma = constants_from_weights(d, weights)
    lw = np.log(weights[vc]).ravel()
    ids = cells[vc].ravel()
    hi = np.full(p, -np.inf)
    lo = np.full(p, np.inf)
    np.maximum.at(hi, ids, lw)
    np.minimum.at(lo, ids, lw)
    point_mismatch = np.where(np.isfinite(hi), hi - lo, 0.0)
    pairs, face_mismatch = face_mismatches(cells, weights)
    return ConformingResult(weights, alpha, beta, gamma, valid, point_mismatch, face_mismatch,
                            pairs, iterations, kind)

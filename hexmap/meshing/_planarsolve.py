"""The numerical core of :func:`hexmap.planarize`: constraints, vertex frames, solvers.

Unknowns
--------
Every point moves as ``x = x0 + B y``: ``B (3 p, k)`` is sparse with three columns per
point that may move (none for pinned points, unused points and points of non-hexahedral
cells).  On the boundary the columns are scaled (:func:`reduction`) so that the norm of
``y`` charges motion off the input boundary surface ``normal_weight`` times more than
motion along it (sliding in the tangent plane, along feature edges): the solver's
closest-point steps keep boundary points on the surface where the planarity constraints
allow and leave it, by a reported distance, where they do not.

Planarity constraint of a face
------------------------------
With corners ``q0..q3`` (cyclic), ``a = q2 - q0``, ``b = q3 - q1``, ``c = q1 - q0``,
``m = a x b`` and ``L`` the longer diagonal::

    g = T / (2 |m| L),   T = (a x b) . c = det(a, b, c)

is the signed relative warp of :func:`hexmap.geometry.quad_warps` (``|g| = h / L``).  Its
gradient is taken with ``2 |m| L`` frozen at the current iterate (the root set is the same):
``dT/da = b x c``, ``dT/db = c x a``, ``dT/dc = a x b``.

Solvers
-------
``local_global``: Shape-Up with a closeness term -- project each face's corners on its
best-fit plane, then solve ``min |C x - r|^2 + w |x - x0|^2`` (``C`` centres the corners of
every face); the matrix is constant and factored once.

``gauss_newton_step``: the least-norm Levenberg-Marquardt step on ``g(x0 + B y) = 0``,
``d = -J^T (J J^T + mu I)^{-1} g`` with ``J = dg/dy (f, k)`` (equal to
``-(J^T J + mu I)^{-1} J^T g``; the face-sized system is the smaller and sparser one);
``mu`` is relative to the mean of ``diag(J J^T)``.  The step is the smallest motion, in the
metric of ``B``, that cancels the linearised warps.  (The closest-point variant, which
linearises ``min |y|^2 s.t. g = 0`` and so pulls every step back towards the input, was
tried and diverged on twisted blocks: it is not used.)
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

#: Vertex kinds of :func:`vertex_frames`.
FREE, SURFACE, EDGE, FIXED = 0, 1, 2, 3


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n, n[..., 0]


def face_constraints(points, faces):
    """``(p, 3)`` points, ``(f, 4)`` faces -> ``g (f,)`` signed relative warps and the
    ``(f, 12)`` gradient (corner-major, xyz minor) of the module docstring."""
    q = points[faces]
    a, b, c = q[:, 2] - q[:, 0], q[:, 3] - q[:, 1], q[:, 1] - q[:, 0]
    m = np.cross(a, b)
    scale = 2 * np.linalg.norm(m, axis=1) * np.maximum(np.linalg.norm(a, axis=1),
                                                       np.linalg.norm(b, axis=1))
    scale = np.where(scale > 0, scale, np.inf)
    g = np.einsum("fi,fi->f", m, c) / scale
    da, db, dc = np.cross(b, c), np.cross(c, a), m
    grad = np.stack([-da - dc, -db + dc, da, db], axis=1) / scale[:, None, None]
    return g, grad.reshape(-1, 12)


def jacobian(points, faces, B):
    """``(g (f,), J (f, k) csr)``: constraints and their gradient in the reduced unknowns."""
    g, grad = face_constraints(points, faces)
    f = faces.shape[0]
    cols = (3 * faces[:, :, None] + np.arange(3)).reshape(f, 12)
    rows = np.repeat(np.arange(f), 12)
    J = sp.csr_matrix((grad.ravel(), (rows, cols.ravel())), shape=(f, B.shape[0]))
    return g, (J @ B).tocsr()


def vertex_frames(points, faces, boundary, feature_angle, fixed, return_edges=False):
    """Kind and tangent frame of every point.

    Parameters
    ----------
    points : (p, 3) float
    faces : (f, 4) int, every unique face; ``boundary (f,) bool`` marks those of one cell.
    feature_angle : float
        Degrees; a boundary edge whose two faces' normals differ by more is a feature edge.
    fixed : (p,) bool
        Points that must not move (pinned, unused, shared with other cells).

    Returns
    -------
    kind : (p,) int8, :data:`FREE`, :data:`SURFACE`, :data:`EDGE` or :data:`FIXED`.
    normal : (p, 3) float, boundary normal (NaN off the boundary).
    tangent : (p, 3) float, feature-edge direction (NaN off feature edges).
    n_feature_edges : int
    feature_edges : (e, 2) int, only with ``return_edges``: the feature edges' point pairs.
    """
    p = points.shape[0]
    kind = np.full(p, FREE, dtype=np.int8)
    normal = np.full((p, 3), np.nan)
    tangent = np.full((p, 3), np.nan)
    bf = faces[boundary]
    n_feature = 0
    fe = np.zeros((0, 2), dtype=np.int64)
    if len(bf):
        q = points[bf]
        m = np.cross(q[:, 2] - q[:, 0], q[:, 3] - q[:, 1])     # outward, ~2x area
        acc = np.zeros((p, 3))
        for i in range(4):
            np.add.at(acc, bf[:, i], m)
        on = np.zeros(p, dtype=bool)
        on[bf.ravel()] = True
        un, length = _unit(acc[on])
        normal[on] = un
        kind[on] = SURFACE
        kind[np.flatnonzero(on)[~(length > 0)]] = FIXED
        # Boundary edges and the dihedral angle between their (two) faces.
        e = np.stack([bf, np.roll(bf, -1, axis=1)], axis=2).reshape(-1, 2)
        face_of = np.repeat(np.arange(len(bf)), 4)
        key = np.sort(e, axis=1)
        uniq, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        inv = inv.ravel()
        order = np.argsort(inv, kind="stable")
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        fn, _ = _unit(m)
        feature = counts != 2
        two = np.flatnonzero(counts == 2)
        f1, f2 = face_of[order[start[two]]], face_of[order[start[two] + 1]]
        cosang = np.einsum("ei,ei->e", fn[f1], fn[f2])
        feature[two] = ~(cosang >= np.cos(np.radians(feature_angle)))
        fe = uniq[feature]
        n_feature = int(len(fe))
        deg = np.bincount(fe.ravel(), minlength=p)
        # Direction of a point on a feature line: from one feature neighbour to the other.
        vert = np.concatenate([fe[:, 0], fe[:, 1]])
        nbr = np.concatenate([fe[:, 1], fe[:, 0]])
        order = np.argsort(vert, kind="stable")
        vert, nbr = vert[order], nbr[order]
        dirs = np.zeros((p, 3))
        if len(vert):
            first = np.flatnonzero(np.r_[True, vert[1:] != vert[:-1]])
            two = first[deg[vert[first]] == 2]
            dirs[vert[two]] = points[nbr[two + 1]] - points[nbr[two]]
        edge_v = deg == 2
        tv, tl = _unit(dirs[edge_v])
        tangent[edge_v] = tv
        kind[edge_v & on] = EDGE
        kind[np.flatnonzero(edge_v)[~(tl > 0)]] = FIXED
        kind[(deg == 1) | (deg > 2)] = FIXED
    kind[fixed] = FIXED
    if return_edges:
        return kind, normal, tangent, n_feature, fe
    return kind, normal, tangent, n_feature


def reduction(kind, normal, tangent, fixed, normal_weight, inverse=False):
    """``B (3 p, k) csr``: 3 columns per point that may move, none for ``fixed`` points.

    The columns of an interior point are the unit vectors.  On the boundary they are
    scaled so that ``|y|^2`` costs ``normal_weight`` times more per unit of motion off the
    input surface (along the normal; across the feature line on feature edges; in every
    direction at feature corners) than along it: ``M = s I + (1 - s) P`` with
    ``s = normal_weight ** -0.5`` and ``P`` the projector on the allowed directions.
    """
    p = kind.shape[0]
    s = 1.0 / np.sqrt(normal_weight)
    M = np.broadcast_to(np.eye(3), (p, 3, 3)).copy()
    surf = kind == SURFACE
    n = np.nan_to_num(normal[surf])
    M[surf] = s * np.eye(3) + (1 - s) * (np.eye(3) - n[:, :, None] * n[:, None, :])
    edge = kind == EDGE
    t = np.nan_to_num(tangent[edge])
    M[edge] = s * np.eye(3) + (1 - s) * t[:, :, None] * t[:, None, :]
    M[kind == FIXED] = s * np.eye(3)
    moving = np.flatnonzero(~fixed)
    rows = (3 * moving[:, None, None] + np.arange(3)[None, :, None]).repeat(3, axis=2)
    cols = (3 * np.arange(moving.size)[:, None, None] + np.arange(3)[None, None, :])
    cols = np.broadcast_to(cols, rows.shape)
    B = sp.csr_matrix((M[moving].ravel(), (rows.ravel(), cols.ravel())),
                      shape=(3 * p, 3 * moving.size))
    if not inverse:
        return B
    # (s I + (1 - s) P)^-1 = I / s + (1 - 1 / s) P for a projector P.
    Minv = (M[moving] - s * np.eye(3)) / (1 - s) * (1 - 1 / s) + np.eye(3) / s \
        if s != 1 else M[moving]
    Binv = sp.csr_matrix((Minv.ravel(), (cols.ravel(), rows.ravel())),
                         shape=(3 * moving.size, 3 * p))
    return B, Binv


class LocalGlobal:
    """Prefactored Shape-Up iterations with closeness weight ``w`` (module docstring)."""

    def __init__(self, x0, faces, B, w=1e-3):
        f = faces.shape[0]
        p3 = x0.size
        # C: (12 f, 3 p), row (4 f' + i) * 3 + j = x[faces[f', i], j] - mean_i x[faces[f', :], j]
        rows = np.repeat(np.arange(12 * f), 4)
        corner_rows = (np.arange(f)[:, None, None] * 4 + np.arange(4)[None, :, None])
        r = (corner_rows * 3)[..., None] + np.arange(3)           # (f, 4, 1, 3)
        r = np.broadcast_to(r, (f, 4, 1, 3))
        cols = 3 * faces[:, None, :, None] + np.arange(3)           # (f, 1, 4, 3)
        vals = np.where(np.eye(4)[None, :, :, None] > 0, 0.75, -0.25)
        rows = np.broadcast_to(r, (f, 4, 4, 3)).transpose(0, 1, 3, 2).ravel()
        cols = np.broadcast_to(cols, (f, 4, 4, 3)).transpose(0, 1, 3, 2).ravel()
        vals = np.broadcast_to(vals, (f, 4, 4, 3)).transpose(0, 1, 3, 2).ravel()
        self.C = sp.csr_matrix((vals, (rows, cols)), shape=(12 * f, p3))
        self.B, self.faces, self.x0, self.w = B, faces, x0.ravel(), w
        CB = (self.C @ B).tocsc()
        M = (CB.T @ CB + w * sp.identity(B.shape[1])).tocsc()
        self.CB = CB
        self.lu = splu(M) if B.shape[1] else None

    def step(self, y):
        """One local (plane projection) + global (prefactored solve) step from ``y``."""
        if self.lu is None:
            return y
        x = (self.x0 + self.B @ y).reshape(-1, 3)
        q = x[self.faces]
        c = q.mean(axis=1, keepdims=True)
        n, _ = _unit(np.cross(q[:, 2] - q[:, 0], q[:, 3] - q[:, 1]))
        n = np.nan_to_num(n)[:, None, :]
        rel = q - c
        target = rel - np.einsum("fvi,fvi->fv", rel, n)[..., None] * n
        rhs = self.CB.T @ (target.ravel() - self.C @ self.x0)
        return self.lu.solve(rhs)


def gauss_newton_step(points, faces, B, mu_rel, active=None):
    """The damped Gauss-Newton step (module docstring) -> ``(d (k,), g (f,))``.

    ``active (k,) bool``: unknowns allowed to move in this step (the others stay).
    """
    g, J = jacobian(points, faces, B)
    if active is not None and not active.all():
        J = (J @ sp.diags(active.astype(np.float64))).tocsr()
    A = (J @ J.T).tocsc()
    diag = A.diagonal()
    scale = float(diag[diag > 0].mean()) if np.any(diag > 0) else 1.0
    A = A + (mu_rel * scale) * sp.identity(A.shape[0], format="csc")
    # J J^T + mu I is symmetric positive definite: symmetric ordering, no pivoting.
    lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
              options={"SymmetricMode": True})
    return -(J.T @ lu.solve(g)), g


def point_triangle_closest(x, a, b, c):
    """``(m, 3)`` points and triangles ``a, b, c (m, 3)`` -> ``(m, 3)`` closest points of the
    triangles (by region, Ericson, *Real-Time Collision Detection* 5.1.5)."""
    ab, ac, ap = b - a, c - a, x - a
    dot = lambda u, v: np.einsum("mi,mi->m", u, v)   # noqa: E731
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp, cp = x - b, x - c
    d3, d4, d5, d6 = dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = va + vb + vc
        v, w = vb / denom, vc / denom
        closest = a + v[:, None] * ab + w[:, None] * ac               # interior
        # Edges, then vertices, overwrite in order of precedence.
        t = d1 / (d1 - d3)
        sel = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        closest[sel] = (a + t[:, None] * ab)[sel]
        t = d2 / (d2 - d6)
        sel = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        closest[sel] = (a + t[:, None] * ac)[sel]
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        sel = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        closest[sel] = (b + t[:, None] * (c - b))[sel]
    closest[(d1 <= 0) & (d2 <= 0)] = a[(d1 <= 0) & (d2 <= 0)]
    closest[(d3 >= 0) & (d4 <= d3)] = b[(d3 >= 0) & (d4 <= d3)]
    closest[(d6 >= 0) & (d5 <= d6)] = c[(d6 >= 0) & (d5 <= d6)]
    return closest


def point_triangle_distances(x, a, b, c):
    """``(m, 3)`` points and triangles ``a, b, c (m, 3)`` -> ``(m,)`` Euclidean distances."""
    return np.linalg.norm(x - point_triangle_closest(x, a, b, c), axis=1)


def point_segment_closest(x, a, b):
    """``(m, 3)`` points and segments ``a, b (m, 3)`` -> ``(m, 3)`` closest points."""
    ab = b - a
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.einsum("mi,mi->m", x - a, ab) / np.einsum("mi,mi->m", ab, ab)
    t = np.clip(np.nan_to_num(t), 0.0, 1.0)
    return a + t[:, None] * ab


def boundary_drift(points0, points, boundary_faces):
    """``(p,) float``: distance of each boundary point from the input boundary surface near
    it (the triangles of its incident input faces, both diagonal splits); NaN elsewhere."""
    p = points0.shape[0]
    drift = np.full(p, np.nan)
    if not len(boundary_faces):
        return drift
    tris = np.concatenate([boundary_faces[:, [0, 1, 2]], boundary_faces[:, [0, 2, 3]],
                           boundary_faces[:, [0, 1, 3]], boundary_faces[:, [1, 2, 3]]])
    owner = np.tile(np.arange(len(boundary_faces)), 4)
    v = boundary_faces[owner]                                     # (t, 4) vertex of each tri
    verts = v.ravel()
    tri = np.repeat(np.arange(len(tris)), 4)
    t = tris[tri]
    dist = point_triangle_distances(points[verts], points0[t[:, 0]], points0[t[:, 1]],
                                    points0[t[:, 2]])
    drift[np.unique(verts)] = np.inf
    np.fmin.at(drift, verts, dist)
    return drift


def levenberg_marquardt(x0, x, faces, B, bad_cells, target, max_iter, active, col_point, held,
                        cells, history, report):
    """Gauss-Newton steps (:func:`gauss_newton_step`) under Levenberg-Marquardt damping.

    A step is accepted when it lowers the sum of squared warps and ``bad_cells(points)``
    returns no cell; else the damping grows; at the largest damping the points of the
    offending cells are held (``held``, ``active`` updated in place).  Returns
    ``(points, stop_reason)``.
    """
    mu, mu_min, mu_max = 1e-6, 1e-16, 1e-1
    g = face_constraints(x, faces)[0]
    it = 0
    while it < max_iter and np.nanmax(np.abs(g), initial=0.0) > target:
        it += 1
        d, g = gauss_newton_step(x, faces, B, mu, active)
        x_new = x + (B @ d).reshape(-1, 3)
        bad = bad_cells(x_new)
        g_new = face_constraints(x_new, faces)[0]
        if not bad.size and np.dot(g_new, g_new) < np.dot(g, g):
            x, g = x_new, g_new
            mu = max(mu / 10, mu_min)
            w = float(np.nanmax(np.abs(g), initial=0.0))
            history.append({"phase": "gauss_newton", "iteration": it, "max_warp": w,
                            "damping": mu})
            report(it, w)
        elif mu < mu_max:
            mu *= 10
        elif bad.size:
            held[np.unique(cells[bad].ravel())] = True
            active &= ~held[col_point]
            mu = 1e-6
            history.append({"phase": "gauss_newton", "iteration": it,
                            "max_warp": float(np.nanmax(np.abs(g), initial=0.0)),
                            "damping": mu, "held_cells": bad[:20].tolist()})
        else:
            return x, "no descent at the largest damping"
    converged = np.nanmax(np.abs(g), initial=0.0) <= target
    return x, "converged" if converged else f"iteration limit ({max_iter}) reached"


def relax(x0, x, faces, B, Binv, B1, bad_cells, target, n_iter, active, history,
          corrections=3):
    """Move a converged ``x`` towards ``x0`` in the metric of ``B`` staying planar.

    Each iteration: the closest-point step ``y' = -J^T (J J^T + mu I)^{-1} (g - J y)``
    (``y = Binv (x - x0)``: the point of the linearised constraint set nearest to ``x0``),
    then up to ``corrections`` Gauss-Newton steps in the metric of ``B1`` back to
    ``target``; kept only when it lowers ``|y|`` by 0.1 % or more and breaks no cell.
    """
    mask = active.astype(np.float64)
    u = (x - x0).ravel()
    y = Binv @ u
    cost = float(y @ y)
    for it in range(n_iter):
        g, J = jacobian(x, faces, B)
        J = (J @ sp.diags(mask)).tocsr()
        A = (J @ J.T).tocsc()
        diag = A.diagonal()
        scale = float(diag[diag > 0].mean()) if np.any(diag > 0) else 1.0
        A = A + 1e-12 * scale * sp.identity(A.shape[0], format="csc")
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
        y_cp = np.where(active, -(J.T @ lu.solve(g - J @ (y * mask))), y)
        for alpha in (1.0, 0.5, 0.25):
            x_new = x0 + (B @ (y + alpha * (y_cp - y))).reshape(-1, 3)
            for _ in range(corrections):
                g_new = face_constraints(x_new, faces)[0]
                if np.nanmax(np.abs(g_new), initial=0.0) <= target:
                    break
                d, _ = gauss_newton_step(x_new, faces, B1, 1e-12, active)
                x_new = x_new + (B1 @ d).reshape(-1, 3)
            g_new = face_constraints(x_new, faces)[0]
            y_new = Binv @ (x_new - x0).ravel()
            new_cost = float(y_new @ y_new)
            if (np.nanmax(np.abs(g_new), initial=0.0) <= target
                    and new_cost < (1 - 1e-3) * cost and not bad_cells(x_new).size):
                break
        else:
            break
        x, y, cost = x_new, y_new, new_cost
        history.append({"phase": "relax", "iteration": it + 1,
                        "max_warp": float(np.nanmax(np.abs(g_new), initial=0.0)),
                        "weighted_displacement": float(np.sqrt(cost))})
    return x


class BoundarySurface:
    """The input boundary near each moving boundary point, and the point's distance to it.

    A point on a boundary surface is measured against the triangles of its incident input
    faces (both diagonal splits of each quadrilateral: what :func:`boundary_drift`
    reports); with ``features`` a point of a feature edge against its incident input
    feature segments and a feature corner against its input position, so that sliding
    keeps feature lines and corners where they were.
    """

    def __init__(self, x0, boundary_faces, kind, fixed, feature_edges, features=True):
        p = x0.shape[0]
        self.x0 = x0
        on = np.zeros(p, dtype=bool)
        on[boundary_faces.ravel()] = True
        on &= ~fixed
        surf = on.copy()
        edge = np.zeros(p, dtype=bool)
        corner = np.zeros(p, dtype=bool)
        if features:
            edge = on & (kind == EDGE)
            corner = on & (kind == FIXED)
            surf = on & ~edge & ~corner
        self.points = np.flatnonzero(on)
        # (vertex, triangle) pairs: the 4 triangles of every incident face.
        tris = np.concatenate([boundary_faces[:, [0, 1, 2]], boundary_faces[:, [0, 2, 3]],
                               boundary_faces[:, [0, 1, 3]], boundary_faces[:, [1, 2, 3]]])
        owner = np.tile(np.arange(len(boundary_faces)), 4)
        verts = boundary_faces[owner].ravel()
        tri = np.repeat(np.arange(len(tris)), 4)
        keep = surf[verts]
        self.t_vert, self.t_tri = verts[keep], tris[tri[keep]]
        fe = np.asarray(feature_edges, dtype=np.int64).reshape(-1, 2)
        sv = np.concatenate([fe[:, 0], fe[:, 1]])
        seg = np.concatenate([fe, fe])
        keep = edge[sv]
        self.s_vert, self.s_seg = sv[keep], seg[keep]
        self.corners = np.flatnonzero(corner)

    @staticmethod
    def _nearest(vert, dist, p):
        """Index (into the pairs) of each vertex's nearest candidate."""
        order = np.lexsort((dist, vert))
        v = vert[order]
        first = np.r_[True, v[1:] != v[:-1]] if v.size else np.zeros(0, bool)
        return order[first]

    def residuals(self, x):
        """``(e (p, 3), P (p, 3, 3))``: each point's vector from its nearest input boundary
        point and the projector on the directions it is charged in (zero elsewhere)."""
        p = x.shape[0]
        e = np.zeros((p, 3))
        P = np.zeros((p, 3, 3))
        if self.t_vert.size:
            a, b, c = (self.x0[self.t_tri[:, i]] for i in range(3))
            cp = point_triangle_closest(x[self.t_vert], a, b, c)
            dv = x[self.t_vert] - cp
            k = self._nearest(self.t_vert, np.einsum("mi,mi->m", dv, dv), p)
            v = self.t_vert[k]
            e[v] = dv[k]
            n, length = _unit(dv[k])
            tn, _ = _unit(np.cross(b[k] - a[k], c[k] - a[k]))
            small = ~(length > 1e-12 * np.linalg.norm(b[k] - a[k], axis=1))
            n[small] = tn[small]
            n = np.nan_to_num(n)
            P[v] = n[:, :, None] * n[:, None, :]
        if self.s_vert.size:
            a, b = self.x0[self.s_seg[:, 0]], self.x0[self.s_seg[:, 1]]
            cp = point_segment_closest(x[self.s_vert], a, b)
            dv = x[self.s_vert] - cp
            k = self._nearest(self.s_vert, np.einsum("mi,mi->m", dv, dv), p)
            v = self.s_vert[k]
            e[v] = dv[k]
            t, _ = _unit(b[k] - a[k])
            t = np.nan_to_num(t)
            P[v] = np.eye(3) - t[:, :, None] * t[:, None, :]
        if self.corners.size:
            e[self.corners] = x[self.corners] - self.x0[self.corners]
            P[self.corners] = np.eye(3)
        return e, P


def _metric(P, w, eps, moving):
    """``B (3 p, 3 m)`` with ``B B^T = H^-1``, ``H = eps I + w P`` per moving point."""
    p = P.shape[0]
    M = P / np.sqrt(eps + w)[:, None, None] + (np.eye(3) - P) / np.sqrt(eps)
    rows = (3 * moving[:, None, None] + np.arange(3)[None, :, None]).repeat(3, axis=2)
    cols = (3 * np.arange(moving.size)[:, None, None] + np.arange(3)[None, None, :])
    cols = np.broadcast_to(cols, rows.shape)
    return sp.csr_matrix((M[moving].ravel(), (rows.ravel(), cols.ravel())),
                         shape=(3 * p, 3 * moving.size))


def reduce_drift(x, faces, surface, fixed, bad_cells, cells, target, n_iter, history,
                 p_norm=2.0, corrections=8, report=None):
    """Move a planar ``x`` along the planarity constraints so that boundary points come
    closer to the input boundary surface (:class:`BoundarySurface`).

    Sequential quadratic programming on ``min sum_v |e_v|^p`` (``e_v``: vector from the
    nearest input boundary point, ``p = p_norm``: large ``p`` aims at the largest drift)
    subject to ``g(x) = 0``: each iteration linearises the constraints and takes the
    Gauss-Newton model ``sum_v w_v |e_v + P_v d_v|^2 + eps |d|^2`` with the reweighting
    ``w_v = (|e_v| / max |e|)^(p - 2)``; its minimiser on ``g + J d = 0`` is one solve of
    the face-by-face system ``J H^-1 J^T`` (as in :func:`gauss_newton_step`).  Interior
    points and sliding cost only ``eps``, the trust parameter (Levenberg-Marquardt: it
    falls after an accepted step, grows after a rejected one).  After the step, chord
    corrections (the same factorisation), then Gauss-Newton steps, bring the warps back to
    ``target``; the step is kept only when it lowers the ``p``-norm of the drift and
    ``bad_cells`` finds no cell it breaks; when it does, the points of those cells are
    frozen for the rest of the phase and the step is recomputed.
    """
    frozen = fixed.copy()
    if not (~frozen).any() or not surface.points.size:
        return x

    def merit(e):
        r = np.linalg.norm(e[surface.points], axis=1)
        top = r.max(initial=0.0)
        return top * (np.mean((r / top) ** p_norm) ** (1 / p_norm)) if top > 0 else 0.0, r

    e, P = surface.residuals(x)
    cost, r = merit(e)
    eps = 1.0
    it = 0
    tops = [r.max(initial=0.0)]
    while it < n_iter and cost > 0 and eps < 1e6:
        # Stop when the largest drift fell by less than 1 % over the last 5 iterations (3 %
        # in 4 stopped the twisted block on a plateau at 3.0e-2 instead of 1.2e-2).
        if len(tops) > 5 and tops[-1] > 0.99 * tops[-6]:
            break
        it += 1
        moving = np.flatnonzero(~frozen)
        top = r.max()
        w = np.zeros(x.shape[0])
        w[surface.points] = np.maximum((r / top) ** (p_norm - 2), 1e-6)
        B = _metric(P, w, eps, moving)
        grad = (w[:, None] * e).ravel()          # P e = e (e lies in the range of P)
        b = B.T @ grad
        g, Jr = jacobian(x, faces, B)
        A = (Jr @ Jr.T).tocsc()
        diag = A.diagonal()
        scale = float(diag[diag > 0].mean()) if np.any(diag > 0) else 1.0
        A = A + 1e-12 * scale * sp.identity(A.shape[0], format="csc")
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
        x_new = x + (B @ (-b - Jr.T @ lu.solve(g - Jr @ b))).reshape(-1, 3)
        # Back to the target: chord steps (this factorisation) while they converge fast,
        # else Gauss-Newton steps in the same metric (refactored).
        prev, chord = np.inf, True
        for _ in range(corrections):
            now = np.nanmax(np.abs(face_constraints(x_new, faces)[0]), initial=0.0)
            if now <= target:
                break
            if chord and now > 0.05 * prev:
                chord = False
            elif not chord and not now < 0.5 * prev:
                break
            prev = now
            if chord:
                x_new = x_new - (B @ (Jr.T @ lu.solve(face_constraints(x_new, faces)[0]))
                                 ).reshape(-1, 3)
            else:
                x_new = x_new + (B @ gauss_newton_step(x_new, faces, B, 1e-12)[0]).reshape(-1, 3)
        g_new = face_constraints(x_new, faces)[0]
        warp = np.nanmax(np.abs(g_new), initial=0.0)
        e_new, P_new = surface.residuals(x_new)
        cost_new, r_new = merit(e_new)
        broken = bad_cells(x_new) if warp <= target and cost_new < cost else None
        if broken is not None and not broken.size:
            improved = cost - cost_new
            x, e, P, cost, r = x_new, e_new, P_new, cost_new, r_new
            eps = max(eps / 4, 1e-6)
            history.append({"phase": "drift", "iteration": it, "max_warp": float(warp),
                            "max_drift": float(r.max(initial=0.0)), "damping": eps})
            if report is not None:
                report(it, float(r.max(initial=0.0)))
            if improved < 1e-4 * cost:
                break
        elif broken is not None and eps >= 4 and not frozen[cells[broken].ravel()].all():
            frozen[cells[broken].ravel()] = True      # at their floor: they stay
            eps = 1.0
        else:
            eps *= 4
        tops.append(r.max(initial=0.0))
    return x

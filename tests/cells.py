"""Random Configuration 1 cells and planar meshes for the weight / mapping / conforming tests.

Not a test module (pytest collects only ``test_*.py``); ``conftest.py`` puts this folder on
``sys.path``, so test files ``import cells``.

Every generator takes a seeded ``numpy.random.Generator`` and returns corners
``(n, 8, 3)`` in VTK_HEXAHEDRON order.  Families (``family_corners``):

``projective``  images of random boxes under random homographies whose denominator varies
                by a factor ``ratio`` (3..10) over the box: strong perspective.
``planar``      6 random planes around a point, every vertex the intersection of 3 of them
                (non-convex draws rejected with ``classify_cells``).
``tetsplit``    ``tets_to_hexes`` of random well-shaped tetrahedra.
``thin``        the above squeezed along a random direction (aspect ratio 1e-3).
``stretched``   the above stretched along a random direction (aspect ratio 1e3), sheared.
``far``         the above translated by ~1e6 in a random direction.
"""

import numpy as np

from hexmap.cell import reference as ref
from hexmap.cell.geometry import classify_cells
from hexmap.mesh.grid import grid_cells, grid_points
from hexmap.meshing.tetsplit import tets_to_hexes

FAMILIES = ("projective", "planar", "tetsplit", "thin", "stretched", "far")

#: Distance of the ``far`` family from the origin.
FAR = 1e6


def random_rotation(rng):
    """A uniformly random proper rotation ``(3, 3)``."""
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def random_affine(rng, cond=3.0):
    """A random linear map ``(3, 3)`` with ``det > 0`` and singular values in [1/cond, cond]^(1/2)."""
    sv = np.exp(rng.uniform(-0.5, 0.5, 3) * np.log(cond))
    return random_rotation(rng) @ np.diag(sv) @ random_rotation(rng)


def apply_homographies(h, points):
    """``(n, 4, 4)`` maps applied to ``(n, k, 3)`` points -> ``(n, k, 3)``."""
    hom = np.einsum("nij,nkj->nki", h[:, :3, :3], points) + h[:, None, :3, 3]
    den = np.einsum("nj,nkj->nk", h[:, 3, :3], points) + h[:, 3, None, 3]
    return hom / den[..., None]


def homography_denominators(h, points):
    """``(n, 4, 4)``, ``(n, k, 3)`` -> ``(n, k)`` denominators ``c . x + d``."""
    return np.einsum("nj,nkj->nk", h[:, 3, :3], points) + h[:, 3, None, 3]


class ProjectiveBoxes:
    """Images of boxes ``[lo, hi]`` under homographies ``h``; attributes are arrays over cells.

    corners (n, 8, 3), h (n, 4, 4), lo, hi (n, 3), box_corners (n, 8, 3), ratio (n,).
    """

    def __init__(self, rng, n, ratio=None):
        ratio = rng.uniform(3.0, 10.0, n) if ratio is None else np.broadcast_to(ratio, (n,))
        lo = rng.uniform(-2.0, 2.0, (n, 3))
        hi = lo + np.exp(rng.uniform(np.log(0.3), np.log(3.0), (n, 3)))
        box = lo[:, None, :] + ref.IJK[None] * (hi - lo)[:, None, :]
        h = np.zeros((n, 4, 4))
        for c in range(n):
            h[c, :3, :3] = random_affine(rng)
            h[c, :3, 3] = rng.standard_normal(3)
            # Denominator: an affine function whose values at the box corners span
            # [1, ratio] exactly (its extremes over the box are at corners).
            direction = rng.standard_normal(3)
            v = box[c] @ direction
            scale = (ratio[c] - 1.0) / (v.max() - v.min())
            h[c, 3, :3] = scale * direction
            h[c, 3, 3] = 1.0 - scale * v.min()
            if np.linalg.det(h[c]) < 0:      # Jacobian det = det(h) / den^4: keep it > 0
                h[c, 0] *= -1
        self.h, self.lo, self.hi, self.box_corners, self.ratio = h, lo, hi, box, ratio
        self.corners = apply_homographies(h, box)

    def denominators(self):
        """``(n, 8)``: exact birational weights (the projective denominators at the corners)."""
        return homography_denominators(self.h, self.box_corners)

    def inverse(self, points):
        """``(n, k, 3)`` physical points -> ``(n, k, 3)`` exact reference coordinates."""
        y = apply_homographies(np.linalg.inv(self.h), points)
        return (y - self.lo[:, None, :]) / (self.hi - self.lo)[:, None, :]

    def forward(self, stu):
        """``(n, k, 3)`` reference coordinates -> ``(n, k, 3)`` exact physical points."""
        y = self.lo[:, None, :] + stu * (self.hi - self.lo)[:, None, :]
        return apply_homographies(self.h, y)


def projective_corners(rng, n, ratio=None):
    return ProjectiveBoxes(rng, n, ratio).corners


def planar_corners(rng, n, tilt=0.35):
    """Cells cut by 6 random planes: vertex ``(i,j,k)`` is ``sigma_i ∩ tau_j ∩ nu_k``."""
    out = []
    eye = np.eye(3)
    while sum(len(o) for o in out) < n:
        m = 2 * n
        normals = np.empty((m, 6, 3))
        offsets = np.empty((m, 6))
        half = rng.uniform(0.3, 1.5, (m, 3))
        for f in range(6):
            a, side = ref.FACE_AXIS[f], ref.FACE_SIDE[f]
            nrm = (1.0 - 2.0 * side) * eye[a] + tilt * rng.standard_normal((m, 3))
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)          # inward normal
            q = (2.0 * side - 1.0) * half[:, a, None] * eye[a] \
                + 0.1 * half * rng.standard_normal((m, 3))             # a point on the plane
            normals[:, f], offsets[:, f] = nrm, np.einsum("mi,mi->m", nrm, q)
        rows = ref.FACES_CONTAINING                                    # (8, 3) planes of v
        a = normals[:, rows]                                           # (m, 8, 3, 3)
        b = offsets[:, rows]                                           # (m, 8, 3)
        corners = np.linalg.solve(a, b[..., None])[..., 0]
        corners = corners @ random_rotation(rng).T + rng.standard_normal((1, 1, 3))
        ok = classify_cells(corners).config1
        out.append(corners[ok])
    return np.concatenate(out)[:n]


def random_tets(rng, m, min_quality=0.1):
    """``(m, 4, 3)`` well-shaped random tetrahedra (volume / mean edge^3, normalised)."""
    out = []
    while sum(len(o) for o in out) < m:
        x = rng.uniform(-1.0, 1.0, (2 * m, 4, 3)) * np.exp(rng.uniform(-1, 1, (2 * m, 1, 1)))
        e = x[:, [1, 2, 3, 2, 3, 3]] - x[:, [0, 0, 0, 1, 1, 2]]
        length = np.linalg.norm(e, axis=2).mean(axis=1)
        vol = np.abs(np.einsum("mi,mi->m", np.cross(e[:, 0], e[:, 1]), e[:, 2])) / 6
        q = vol / length ** 3 * 6 * np.sqrt(2)      # 1 for the regular tetrahedron
        out.append(x[q > min_quality])
    return np.concatenate(out)[:m]


def tetsplit_corners(rng, n, min_quality=0.1):
    m = -(-n // 4)
    x = random_tets(rng, m, min_quality).reshape(-1, 3)
    pts, cells = tets_to_hexes(x, np.arange(4 * m).reshape(m, 4))
    return pts[cells][:n]


def _base(rng, n):
    k = [n // 3, n // 3, n - 2 * (n // 3)]
    return np.concatenate([projective_corners(rng, k[0]), planar_corners(rng, k[1]),
                           tetsplit_corners(rng, k[2])])


def squeeze(corners, rng, aspect):
    """Scale every cell by ``aspect`` along one random direction (then shear a little)."""
    n = len(corners)
    out = np.empty_like(corners)
    for c in range(n):
        r = random_rotation(rng)
        a = r @ np.diag([aspect, 1.0, 1.0]) @ r.T @ random_affine(rng, cond=1.5)
        out[c] = (corners[c] - corners[c].mean(axis=0)) @ a.T
    return out


def family_corners(family, rng, n):
    """``(n, 8, 3)`` Configuration 1 corners of the named family (module docstring)."""
    if family == "projective":
        return projective_corners(rng, n)
    if family == "planar":
        return planar_corners(rng, n)
    if family == "tetsplit":
        return tetsplit_corners(rng, n)
    if family == "thin":
        return squeeze(_base(rng, n), rng, 1e-3)
    if family == "stretched":
        return squeeze(_base(rng, n), rng, 1e3)
    if family == "far":
        return _base(rng, n) + far_offsets(rng, n)[:, None, :]
    raise ValueError(family)


def far_offsets(rng, n, distance=FAR):
    d = rng.standard_normal((n, 3))
    return distance * d / np.linalg.norm(d, axis=1, keepdims=True)


def random_stu(rng, n, k=None, margin=0.0):
    """Random reference points in ``[margin, 1 - margin]^3``: ``(n, 3)`` or ``(n, k, 3)``."""
    shape = (n, 3) if k is None else (n, k, 3)
    return rng.uniform(margin, 1.0 - margin, shape)


def random_inside_points(rng, corners):
    """One random point per cell, a random convex combination of its corners (inside,
    since the cells are convex)."""
    lam = rng.dirichlet(np.full(8, 0.7), len(corners))
    return np.einsum("nv,nvi->ni", lam, corners)


def random_free(rng, n, spread=10.0):
    """``(n, 4)`` free weights, log-uniform in [1/spread, spread]."""
    return np.exp(rng.uniform(-1.0, 1.0, (n, 4)) * np.log(spread))


# -- meshes ---------------------------------------------------------------------------------

def pencil_chain(rng, n_cells=4, rotate=0.3):
    """A chain of cells along ``i`` with exactly planar faces that is *not* a plane lattice.

    The ``i`` planes ``S[0..n]`` are shared.  Cell 0 has random ``tau_j``, ``nu_k`` planes;
    cell ``m + 1`` takes the planes ``tau_j + lambda S[m+1]`` and ``nu_k + mu S[m+1]`` of the
    pencils through the lines ``tau_j ∩ S[m+1]`` and ``nu_k ∩ S[m+1]``, so the shared face is
    the same quadrilateral for both cells, but the ``j`` and ``k`` grid surfaces bend at every
    interface.  (It is nevertheless exactly conformable: on a shared planar face, D is fixed
    by the face up to one factor per ``j`` and per ``k``; see test_conforming.)

    Returns ``points (4 (n+1), 3)``, ``cells (n, 8)`` (VTK order), all in Configuration 1.
    """
    for _ in range(100):
        s = np.zeros((n_cells + 1, 4))
        s[:, 1:] = np.array([1.0, 0, 0]) + 0.15 * rng.standard_normal((n_cells + 1, 3))
        s[:, 0] = -np.arange(n_cells + 1) * 1.0 + 0.1 * rng.standard_normal(n_cells + 1)
        t = np.array([[0.0, 0, 1, 0], [-1.0, 0, 1, 0]]) + 0.1 * rng.standard_normal((2, 4))
        u = np.array([[0.0, 0, 0, 1], [-1.0, 0, 0, 1]]) + 0.1 * rng.standard_normal((2, 4))
        t[:, 1] = u[:, 1] = 0.0
        t[:, 1:3] += 0.1 * rng.standard_normal((2, 2))
        u[:, 1:4:2] += 0.1 * rng.standard_normal((2, 2))
        pts = np.empty((n_cells + 1, 2, 2, 3))          # [i, j, k]
        for i in range(n_cells + 1):
            for j in range(2):
                for k in range(2):
                    a = np.stack([s[i, 1:], t[j, 1:], u[k, 1:]])
                    pts[i, j, k] = np.linalg.solve(a, -np.array([s[i, 0], t[j, 0], u[k, 0]]))
            # the next cell's t, u planes: rotate in the pencils through S[i+1]
            if i + 1 <= n_cells:
                t = t + rotate * rng.standard_normal((2, 1)) * s[i + 1]
                u = u + rotate * rng.standard_normal((2, 1)) * s[i + 1]
        # i fastest, then j, then k: point id i + (n+1) (j + 2 k)
        points = pts.transpose(2, 1, 0, 3).reshape(-1, 3)
        cells = grid_cells((n_cells, 1, 1))
        if classify_cells(points[cells]).config1.all():
            return points, cells
    raise RuntimeError("could not draw a convex pencil chain")


def glued_projective_grids(rng, shape=(2, 2, 2), strength=0.25):
    """Two projective grids glued along the plane ``x = 1``: not a plane lattice (the ``j``
    and ``k`` grid surfaces bend at the interface), but exactly conformable.

    Block 0 is ``h`` applied to a box grid of ``[0, 1] x [0, 1]^2``, block 1 is ``h g``
    applied to ``[1, 2] x [0, 1]^2`` with ``g = I + v a^T`` and ``a = (1, 0, 0, -1)`` the
    plane ``x = 1``: ``g`` fixes that plane pointwise (even in homogeneous coordinates), so
    the blocks agree on the interface, denominators included.

    Returns ``points``, ``cells``, ``den (p,)`` (the exact shared point weights).
    """
    ni, nj, nk = shape
    grid = grid_points((2 * ni, nj, nk), bounds=((0.0, 2.0), (0.0, 1.0), (0.0, 1.0)))
    cells = grid_cells((2 * ni, nj, nk))
    a = np.array([1.0, 0.0, 0.0, -1.0])
    for _ in range(100):
        h = np.zeros((4, 4))
        h[:3, :3], h[:3, 3] = random_affine(rng, cond=2.0), rng.standard_normal(3)
        c = rng.uniform(-1, 1, 3)
        h[3, :3], h[3, 3] = strength * c / np.abs(c).sum() / 2, 1.0
        g = np.eye(4) + 0.3 * np.outer(rng.standard_normal(4), a)
        if np.linalg.det(h) < 0:
            h[0] *= -1
        maps = [h, h @ g]
        second = grid[:, 0] > 1.0 + 1e-12          # the interface belongs to block 0
        hom = np.concatenate([grid, np.ones((len(grid), 1))], axis=1)
        out = np.empty((len(grid), 4))
        out[~second] = hom[~second] @ maps[0].T
        out[second] = hom[second] @ maps[1].T
        den = out[:, 3]
        points = out[:, :3] / den[:, None]
        if (den > 0).all() and np.linalg.det(h @ g) > 0 \
                and classify_cells(points[cells]).config1.all():
            return points, cells, den
    raise RuntimeError("could not draw glued projective grids")


def determinant_condition(planes):
    """``(n, 6, 4)`` unit-normal planes -> ``(n,)``: relative condition number of the
    determinants ``D`` under a relative perturbation of the normals, the largest over the 8
    corners of ``(|n_t x n_u| + |n_u x n_s| + |n_s x n_t|) / |D|`` (first-order bound: a
    perturbation ``e`` of each unit normal changes ``D`` by at most that sum times ``e``).
    About 3 for a cube; large for flat cells, whose normals are nearly coplanar."""
    ijk = ref.IJK
    ns = planes[:, 0 + ijk[:, 0], 1:]
    nt = planes[:, 2 + ijk[:, 1], 1:]
    nu = planes[:, 4 + ijk[:, 2], 1:]
    d = np.abs(np.einsum("nvi,nvi->nv", ns, np.cross(nt, nu)))
    grad = sum(np.linalg.norm(np.cross(a, b), axis=-1) for a, b in ((nt, nu), (nu, ns), (ns, nt)))
    return (grad / d).max(axis=1)


def plane_determinants(planes):
    """The definition of Theorem 2's D, as an oracle: ``(n, 6, 4)`` face planes ->
    ``(n, 8)`` ``D[i,j,k] = n(sigma[i]) . (n(tau[j]) x n(nu[k]))`` at the VTK corners
    (the library computes D from the corner edges, ``weights.corner_determinants``)."""
    p = np.asarray(planes, dtype=np.float64)
    d = np.empty((p.shape[0], 8))
    for v, (i, j, k) in enumerate(ref.IJK):
        d[:, v] = np.linalg.det(np.stack([p[:, i, 1:], p[:, 2 + j, 1:], p[:, 4 + k, 1:]],
                                         axis=1))
    return d

"""Meshes made from formulas, for examples, tests and benchmarks (no files needed).

``projective_grid`` is the reference case of the project: the image of a box grid under a
projective map ``x -> (A x + b) / (c . x + d)``.  Its faces are exactly planar, its cells
are convex where the denominator is positive, and its exact birational weights are known
in closed form (the denominators ``c . x + d`` at the corners), so tests can compare
against exact answers instead of copied numbers.
"""

import numpy as np

from hexmap.mesh.grid import grid_cells, grid_points
from hexmap.mesh.mesh import Mesh


def box_grid(shape, bounds=((0.0, 1.0), (0.0, 1.0), (0.0, 1.0)), spacing=None):
    """A structured :class:`Mesh` of an axis-aligned box (optionally graded via ``spacing``)."""
    return Mesh(grid_points(shape, bounds, spacing), grid_cells(shape), structured_shape=shape)


def random_homography(rng, strength=0.3):
    """A random 4x4 projective map whose denominator stays in [1 - strength, 1 + strength]
    ... on the unit cube (so images of sub-boxes of the unit cube are bounded and convex).

    The affine part is a random well-conditioned matrix; the last row is ``(c, d)`` with
    ``|c|_1 <= strength`` and ``d = 1``, shifted so that the denominator is >= 1 - strength.
    The map preserves orientation (``det h > 0``: its Jacobian determinant is
    ``det h / (c . x + d)^4``), so cells of the image are not inverted; a random ``A`` with
    ``det A < 0`` is mirrored by negating the first output coordinate.
    """
    a = np.eye(3) + 0.3 * rng.standard_normal((3, 3))
    b = rng.standard_normal(3)
    c = rng.uniform(-1.0, 1.0, 3)
    c *= strength / np.abs(c).sum()
    d = 1.0 - np.minimum(c, 0).sum()     # minimum of c.x + d over the cube is 1
    h = np.zeros((4, 4))
    h[:3, :3], h[:3, 3], h[3, :3], h[3, 3] = a, b, c, d
    if np.linalg.det(h) < 0:
        h[0] *= -1          # mirror the image: same denominators, positive orientation
    return h


def apply_homography(h, points):
    """``(4, 4)`` map applied to ``(k, 3)`` points -> ``(k, 3)`` images."""
    points = np.asarray(points, dtype=np.float64)
    hom = points @ h[:3, :3].T + h[:3, 3]
    den = points @ h[3, :3] + h[3, 3]
    return hom / den[:, None]


def homography_denominators(h, points):
    """``(k,)`` values ``c . x + d`` of the projective map ``h`` at ``(k, 3)`` points."""
    return np.asarray(points, dtype=np.float64) @ h[3, :3] + h[3, 3]


def projective_grid(shape=(4, 4, 4), homography=None, seed=0, strength=0.3):
    """The image of the unit-cube box grid under a projective map (see module docstring).

    Returns
    -------
    mesh : Mesh
        Structured, planar faces, strictly convex cells (Configuration 1).
    homography : (4, 4) float
        The map used; its denominators at the cell corners are exact birational weights.
    """
    if homography is None:
        homography = random_homography(np.random.default_rng(seed), strength)
    pts = grid_points(shape)
    mesh = Mesh(apply_homography(homography, pts), grid_cells(shape), structured_shape=shape)
    return mesh, homography

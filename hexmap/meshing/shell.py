"""Shells of Configuration 2 cells: cubed-sphere shells and layers extruded along rays.

Both generators make hexahedra whose four side faces are planes through one point (the
centre, the focus) and whose two faces along the rays are bilinear quads on spheres or on
scaled copies of a surface: the four edges along the rays meet in that point, so every cell
is in Configuration 2 along ``u`` (the radial axis) and Theorem 3 gives it birational
weights (``hexmap check`` reports ``theorem 3``, ``quadric_axis 2``).

Cubed sphere
------------
Each of the 6 faces of the cube ``[-1, 1]^3`` carries an ``n x n`` grid; a grid point with
integer coordinates ``I in 0..n`` (per axis, the face's normal coordinate at 0 or n) maps to
the direction ``g(I) / |g(I)|`` with ``g`` applied per coordinate: ``g(I) = 2 I / n - 1``
(*gnomonic*: equal steps on the cube) or ``g(I) = tan(pi / 4 (2 I / n - 1))``
(*equiangular*: equal angles, the usual choice of atmosphere and mantle codes).  Points on
cube edges are shared by construction (same integer coordinates).  Radii ``r_0 < ... <
r_L`` (``layers + 1`` of them, geometric or linear between the inner and outer radius)
give the layers; cell ``u`` runs outward.
"""

import numpy as np

from hexmap.errors import InvalidArgumentError
from hexmap.mesh.mesh import Mesh

#: Spacing of the radii between the inner and the outer sphere.
RADIAL = ("geometric", "linear")

#: Maps from cube-face grid coordinates to directions.
PROJECTIONS = ("equiangular", "gnomonic")


def _radii(r_inner, r_outer, layers, radial):
    if not (np.isfinite(r_inner) and np.isfinite(r_outer) and 0 < r_inner < r_outer):
        raise InvalidArgumentError(f"radii must satisfy 0 < inner < outer (finite); got inner "
                                   f"{r_inner}, outer {r_outer}.")
    if int(layers) != layers or layers < 1:
        raise InvalidArgumentError(f"`layers` must be an integer >= 1; got {layers!r}.")
    if radial not in RADIAL:
        raise InvalidArgumentError(f"`radial` must be one of {RADIAL}; got {radial!r}.")
    if radial == "geometric":
        return r_inner * (r_outer / r_inner) ** (np.arange(layers + 1) / layers)
    return np.linspace(r_inner, r_outer, int(layers) + 1)


def cubed_sphere(n, layers, r_inner=0.5, r_outer=1.0, projection="equiangular",
                 radial="geometric"):
    """A spherical shell of ``6 n^2 layers`` hexahedra, every one in Configuration 2.

    Parameters
    ----------
    n : int
        Cells per cube-face edge (``n x n`` per face).
    layers : int
        Radial layers.
    r_inner, r_outer : float
        Radii of the inner and outer sphere (the corners lie on the spheres).
    projection : {"equiangular", "gnomonic"}
    radial : {"geometric", "linear"}
        Spacing of the ``layers + 1`` radii.

    Returns
    -------
    Mesh
        VTK hexahedra, positively oriented, ``u`` radial (outward).  Point data ``radius``;
        cell data ``panel`` (0..5: +x, -x, +y, -y, +z, -z) and ``layer``.

    Examples
    --------
    >>> from hexmap.meshing.shell import cubed_sphere
    >>> mesh = cubed_sphere(4, 2)
    >>> mesh.n_cells, mesh.n_points
    (192, 294)
    """
    if int(n) != n or n < 1:
        raise InvalidArgumentError(f"`n` must be an integer >= 1; got {n!r}.")
    if projection not in PROJECTIONS:
        raise InvalidArgumentError(f"`projection` must be one of {PROJECTIONS}; got "
                                   f"{projection!r}.")
    n = int(n)
    radii = _radii(float(r_inner), float(r_outer), layers, radial)
    # Integer cube-surface points of the 6 panels: (panel, a, b) -> (I, J, K).
    a, b = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    a, b = a.ravel(), b.ravel()
    full, zero = np.full_like(a, n), np.zeros_like(a)
    # Each panel: (I, J, K) of grid point (a, b), ordered so that (e_a, e_b, outward normal)
    # is right-handed (then (s, t, u) = (a, b, radial) is positively oriented).
    panels = [np.stack([full, a, b], 1), np.stack([zero, b, a], 1),
              np.stack([b, full, a], 1), np.stack([a, zero, b], 1),
              np.stack([a, b, full], 1), np.stack([b, a, zero], 1)]
    ijk = np.concatenate(panels)                                   # (6 (n+1)^2, 3)
    keys, inverse = np.unique(ijk, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    g = 2.0 * keys / n - 1.0
    if projection == "equiangular":
        g = np.tan(np.pi / 4 * g)
        g[np.abs(keys * 2 - n) == n] = np.sign(g[np.abs(keys * 2 - n) == n])   # exactly +-1
    directions = g / np.linalg.norm(g, axis=1, keepdims=True)
    m = len(directions)
    points = (radii[:, None, None] * directions[None]).reshape(-1, 3)
    # Cells of panel p, grid cell (i, j), layer l: VTK order (s = a, t = b, u = radial).
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    i, j = i.ravel(), j.ravel()
    cells, panel, layer = [], [], []
    stride = (n + 1) ** 2
    for p in range(6):
        base = p * stride
        quad = np.stack([inverse[base + i * (n + 1) + j], inverse[base + (i + 1) * (n + 1) + j],
                         inverse[base + (i + 1) * (n + 1) + j + 1],
                         inverse[base + i * (n + 1) + j + 1]], axis=1)      # (n^2, 4)
        for L in range(int(layers)):
            cells.append(np.concatenate([quad + L * m, quad + (L + 1) * m], axis=1))
            panel.append(np.full(n * n, p))
            layer.append(np.full(n * n, L))
    return Mesh(points, np.concatenate(cells),
                point_data={"radius": np.repeat(radii, m)},
                cell_data={"panel": np.concatenate(panel).astype(np.int32),
                           "layer": np.concatenate(layer).astype(np.int32)})


def extrude_rays(points, quads, focus, factors):
    """Layers of hexahedra between scaled copies of a quad surface, along rays from a focus.

    Parameters
    ----------
    points : (p, 3) float
        The surface's points (none at the focus).
    quads : (f, 4) int
        Its quadrilaterals, counter-clockwise seen from the side away from the focus... or
        either way: each cell is oriented positively.
    focus : (3,) float
        The point the rays start from.
    factors : (L + 1,) float
        Increasing positive scale factors; layer ``l`` spans ``focus + factors[l] (x - focus)``
        to ``factors[l + 1]``.

    Returns
    -------
    Mesh
        ``f L`` hexahedra, ``u`` along the rays; cell data ``layer``.
    """
    points = np.asarray(points, dtype=np.float64)
    quads = np.asarray(quads)
    focus = np.asarray(focus, dtype=np.float64)
    factors = np.asarray(factors, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InvalidArgumentError(f"`points` must have shape (p, 3); got {points.shape}.")
    if quads.ndim != 2 or quads.shape[1] != 4 or not np.issubdtype(quads.dtype, np.integer):
        raise InvalidArgumentError(f"`quads` must be an integer array (f, 4); got {quads.dtype} "
                                   f"{quads.shape}.")
    if focus.shape != (3,) or not np.isfinite(focus).all():
        raise InvalidArgumentError(f"`focus` must be 3 finite numbers; got {focus.tolist()}.")
    if (factors.ndim != 1 or len(factors) < 2 or not np.isfinite(factors).all()
            or not (factors > 0).all() or not (np.diff(factors) > 0).all()):
        raise InvalidArgumentError("`factors` must be at least 2 increasing positive numbers; "
                                   f"got {factors.tolist()}.")
    if len(quads) and (quads.min() < 0 or quads.max() >= len(points)):
        raise InvalidArgumentError(f"`quads` has point ids outside 0..{len(points) - 1}.")
    rel = points - focus
    if (np.linalg.norm(rel, axis=1) == 0).any():
        raise InvalidArgumentError("a surface point lies at the focus; rays need a direction.")
    p = len(points)
    layers = len(factors) - 1
    new_points = (focus + factors[:, None, None] * rel[None]).reshape(-1, 3)
    # Orientation: (e_s, e_t, ray) right-handed at corner 0, else reverse the quad.
    x = rel[quads]
    normal = np.cross(x[:, 1] - x[:, 0], x[:, 3] - x[:, 0])
    flip = np.einsum("fi,fi->f", normal, x.mean(axis=1)) < 0
    quads = np.where(flip[:, None], quads[:, ::-1], quads).astype(np.int64)
    cells = [np.concatenate([quads + L * p, quads + (L + 1) * p], axis=1) for L in range(layers)]
    layer = np.repeat(np.arange(layers), len(quads)).astype(np.int32)
    return Mesh(new_points, np.concatenate(cells), cell_data={"layer": layer})

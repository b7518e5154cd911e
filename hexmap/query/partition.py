"""Spatial partition of a mesh into blocks with halos: meshes larger than one worker.

The mesh's bounding box is cut into a regular grid of ``(bx, by, bz)`` blocks.  A cell
belongs to every block its *reach* overlaps: its bounding box grown by how far the
locator's inside test reaches beyond it (:func:`cell_reach`), so the cells that cross a
block boundary are in both blocks (the halo).  A point belongs to exactly one block, the
one its coordinates fall in (points on a block boundary go to the upper block; the last
block is closed).  Then every cell that can contain a point is in that point's block, and a
:class:`~hexmap.Locator` built on the block's cells (kept in increasing global id, so the
lowest-id tie-break is the same) gives the point the answer of the whole mesh's locator:
the inside test, the weights ("closest": per cell) and the closed forms are per cell.

:func:`hexmap.dask.locate` with ``blocks=`` routes each chunk's points to their blocks, so
that no worker needs more than the blocks it is working on.
"""

import numpy as np

from hexmap._validation import corners_of
from hexmap.errors import InvalidArgumentError
from hexmap.tolerances import TOL


def cell_reach(corners, tol=TOL, weights=None):
    """``(n,)`` how far beyond its corners' bounding box a point can be and still be inside
    a cell for :class:`~hexmap.Locator`: the corner growth when the faces move out by
    ``tol.inside`` times the cell size (:func:`hexmap.query.index.tolerance_margins`; the
    cell lies in its corners' convex hull, curved faces included), at least the reach of
    the trilinear fallback's tolerance (3 ``tol.inside`` times the longest edge), plus 16
    ulps of the coordinates.  ``tol.inside * size`` is at least the Locator's round-off
    floor (:data:`~hexmap.query.locator.INSIDE_ULPS`), times ``size * max |J^-1|``
    (:func:`~hexmap.query.locator.inverse_jacobian_floor`) in the cells that may take the
    trilinear fallback: those outside Configuration 1, and with ``weights`` (the user's,
    which may fail Theorem 2's test) any cell."""
    from hexmap.cell import reference as ref
    from hexmap.cell.geometry import cell_geometry

    from .index import tolerance_margins
    from .locator import FALLBACK_FLOOR_REACH, INSIDE_ULPS, inverse_jacobian_floor
    cls, planes = cell_geometry(corners, tol=tol)
    # the Locator's eps: at least INSIDE_ULPS ulps of the cell's largest |coordinate|, and
    # (a trilinear-fallback cell's; here any cell's where it can matter) that times its
    # size * max |J^-1|: with tol.inside * size alone the halo of a mesh far from the
    # origin missed points inside a cell by that floor (cell -1 with blocks=, not in memory)
    unit = INSIDE_ULPS * np.finfo(np.float64).eps
    flat = corners.reshape(len(corners), -1)
    top = np.maximum(flat.max(axis=1), -flat.min(axis=1))
    eps = np.fmax(tol.inside * cls.size, unit * top)
    # (the J^-1 factor only where a fallback can be: ~2.5 s per 1e6 cells otherwise)
    maybe = np.ones(len(corners), dtype=bool) if weights is not None else \
        cls.status != ref.CONFIG1
    far = np.flatnonzero(maybe & (unit * (top + cls.size) * FALLBACK_FLOOR_REACH > eps))
    for a in range(0, far.size, 1 << 14):
        f = far[a:a + (1 << 14)]
        eps[f] = np.fmax(eps[f], inverse_jacobian_floor(corners[f], cls.size[f]))
    grow = tolerance_margins(np.nan_to_num(planes), eps)
    edges = np.linalg.norm(corners[:, ref.EDGES[:, 1]] - corners[:, ref.EDGES[:, 0]], axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = eps / cls.size                                    # the fallback's stu tolerance
    tol_stu = np.where(np.isfinite(q), np.fmax(tol.inside, q), tol.inside)
    grow = np.maximum(np.nan_to_num(grow, nan=0.0, posinf=0.0),
                      3.0 * tol_stu * edges.max(axis=1) * (1 + 1e-6))
    scale = float(np.abs(corners).max()) if corners.size else 0.0
    return grow + 16 * np.finfo(float).eps * scale


def block_shape(blocks, extent):
    """``(bx, by, bz)`` from ``blocks``: a 3-tuple as given, or a count split over the
    longest axes first (4 -> two cuts of the two longest axes)."""
    if np.ndim(blocks) == 1 and len(blocks) == 3:
        shape = tuple(int(b) for b in blocks)
    elif np.ndim(blocks) == 0 and float(blocks) == int(blocks):
        n = int(blocks)
        if n < 1:
            raise InvalidArgumentError(f"`blocks` must be >= 1; got {blocks}.")
        shape = [1, 1, 1]
        ext = np.asarray(extent, dtype=float).copy()
        while np.prod(shape) * 2 <= n:
            a = int(np.argmax(ext / shape))
            shape[a] *= 2
        shape = tuple(shape)
    else:
        raise InvalidArgumentError(f"`blocks` must be a count or 3 counts (bx, by, bz); got "
                                   f"{blocks!r}.")
    if min(shape) < 1:
        raise InvalidArgumentError(f"`blocks` counts must be >= 1; got {shape}.")
    return shape


class MeshPartition:
    """Blocks of a mesh (module docstring).

    Parameters
    ----------
    mesh : Mesh or (n, 8, 3) corners
    blocks : int or (3,) int
        Number of blocks (split over the longest axes) or ``(bx, by, bz)``.
    tol : Tolerances
        The locator's tolerances (they set the halo).
    weights : (n, 8) float, optional
        The locators' weights, if given (their cells may take the trilinear fallback, whose
        tolerance reaches farther: :func:`cell_reach`).

    Attributes
    ----------
    shape : (bx, by, bz)
    lo, size : (3,) float
        The grid: block ``(i, j, k)`` spans ``lo + (i, j, k) * size`` to ``+ size``.
    cells : list of (m_b,) int64
        Global cell ids of each block, increasing (block ``i + bx * (j + by * k)``).
    """

    def __init__(self, mesh, blocks, tol=TOL, weights=None):
        corners = corners_of(mesh)
        reach = cell_reach(corners, tol, weights)
        lo_c = corners.min(axis=1) - reach[:, None]
        hi_c = corners.max(axis=1) + reach[:, None]
        self.lo = lo_c.min(axis=0)
        self.hi = hi_c.max(axis=0)
        ext = np.maximum(self.hi - self.lo, np.finfo(float).tiny)
        self.shape = block_shape(blocks, ext)
        dims = np.array(self.shape)
        self.size = ext / dims
        b0 = np.clip(np.floor((lo_c - self.lo) / self.size).astype(np.int64), 0, dims - 1)
        b1 = np.clip(np.floor((hi_c - self.lo) / self.size).astype(np.int64), 0, dims - 1)
        self.cells = []
        for k in range(dims[2]):
            for j in range(dims[1]):
                for i in range(dims[0]):
                    b = np.array([i, j, k])
                    self.cells.append(np.flatnonzero(((b0 <= b) & (b <= b1)).all(axis=1)))

    @property
    def n_blocks(self):
        return len(self.cells)

    def block_of(self, points):
        """``(k,) int64``: the block of each point, -1 outside the grid (or non-finite)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        dims = np.array(self.shape)
        with np.errstate(invalid="ignore"):
            inside = np.isfinite(pts).all(axis=1) & (pts >= self.lo).all(axis=1) & \
                (pts <= self.hi).all(axis=1)
            idx = np.floor((np.where(inside[:, None], pts, self.lo) - self.lo) / self.size)
        idx = np.clip(idx.astype(np.int64), 0, dims - 1)
        flat = idx[:, 0] + dims[0] * (idx[:, 1] + dims[1] * idx[:, 2])
        return np.where(inside, flat, -1)

    def stats(self):
        """dict: blocks, cells per block (max, total with halos), halo overhead."""
        counts = np.array([len(c) for c in self.cells])
        n = len(np.unique(np.concatenate(self.cells))) if counts.sum() else 0
        return {"blocks": self.n_blocks, "shape": list(self.shape),
                "max_cells_per_block": int(counts.max(initial=0)),
                "cells_with_halos": int(counts.sum()), "cells": n,
                "halo_fraction": float(counts.sum() / n - 1) if n else 0.0}

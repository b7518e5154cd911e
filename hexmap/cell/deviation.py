"""How far a cell's rational map is from its ordinary trilinear map.

For a cell with corners ``p_v`` and weights ``w_v`` the rational map is
``phi_w(s,t,u) = sum_v w_v B_v p_v / sum_v w_v B_v`` and the trilinear map is ``phi_1``
(all weights 1).  Both interpolate the corners, so they agree there; elsewhere they
differ by

    d(s,t,u) = |phi_w(s,t,u) - phi_1(s,t,u)|

:func:`trilinear_distances` reports ``max d / size`` over a fixed tensor grid of
reference points (faces and edges included), with ``size`` the cell's longest main
diagonal (:func:`hexmap.cell.geometry.cell_sizes`).  It is an estimate from below of the true
maximum; with 5 samples per axis it came within 6% of a 41-per-axis estimate on projective
grids with free weights far from 1 (and within 0.2% for weights near 1).
"""

import numpy as np

from hexmap._validation import check_corners, check_weights, corner_rows, kernel_array
from hexmap.errors import InvalidArgumentError

from . import reference as ref
from .geometry import cell_sizes

#: Cells per block: keeps the ``(block, samples^3, 7)`` temporaries in cache.
BLOCK = 1024


def trilinear_distances(corners, weights, samples=5, engine="auto", progress=None):
    """Largest distance between the rational and the trilinear map, relative to cell size.

    Parameters
    ----------
    corners : (n, 8, 3) float or Mesh
        VTK_HEXAHEDRON order; a :class:`hexmap.Mesh` is read through its points and cells
        (no ``(n, 8, 3)`` copy with the compiled engine).
    weights : (n, 8) float
        Positive weights; rows with NaN give NaN.
    samples : int
        Reference points per axis (``samples^3`` per cell, corners and faces included).
    engine : {"auto", "numba", "numpy"}
        A compiled kernel (one pass per cell, compiled on first use) or the same
        interpolation with numpy arrays (reference; 5-10x slower; sizes from
        :func:`cell_sizes`, equal to the kernel's up to the last bit).  The two agree to
        round-off, not bit for bit (the kernel fuses multiply-adds).  ``"auto"`` (default):
        numpy below :data:`hexmap.cell.geometry.COMPILED_MIN_CELLS` cells (a small mesh
        does not pay numba's import and cache load), the kernel from there on.
    progress : callable(fraction) or None
        Called with the fraction of cells done, after each block of cells.

    Returns
    -------
    (n,) float
        ``max over the grid of |phi_w - phi_1| / size`` (formula in the module docstring);
        0 for weights proportional to 1 (up to round-off).
    """
    if int(samples) != samples or samples < 2:
        raise InvalidArgumentError(f"`samples` must be an integer >= 2; got {samples!r}.")
    if engine not in ("auto", "numba", "numpy"):
        raise InvalidArgumentError(
            f"`engine` must be 'auto', 'numba' or 'numpy'; got {engine!r}.")
    if engine == "auto":
        from .geometry import compiled_for
        n_rows = len(corners.cells) if hasattr(corners, "cells") else len(corners)
        engine = "numba" if compiled_for(n_rows) else "numpy"
    x = np.linspace(0.0, 1.0, int(samples))
    lex = ref.IJK_TO_VTK                     # (i, j, k) -> VTK corner
    if engine == "numba":
        if hasattr(corners, "points") and hasattr(corners, "cells"):
            points = np.ascontiguousarray(corners.points, dtype=np.float64)
            cells = np.ascontiguousarray(corners.cells, dtype=np.int64)
            n = len(cells)
        else:
            corners = check_corners(corners)
            n = corners.shape[0]
            points, cells = corner_rows(corners)
        weights = check_weights(weights, n)
        from ._kernels import deviation_kernel
        from .geometry import blocks_of
        out = np.empty(n)
        weights = np.ascontiguousarray(weights, dtype=np.float64)
        points, cells = kernel_array(points, np.float64), kernel_array(cells, np.int64)
        for sl in blocks_of(n, progress):
            deviation_kernel(points, cells[sl], weights[sl], lex, x, out[sl])
            if progress is not None:
                progress(sl.stop / max(n, 1))
        return out
    corners = check_corners(getattr(corners, "corners", corners))
    n = corners.shape[0]
    weights = check_weights(weights, n)
    local = corners - corners[:, :1, :]
    size = cell_sizes(local)
    # Channels (w p, w, p) at the corners as a (m, i, j, k, 7) array; both maps are
    # trilinear interpolation of these (the rational one in homogeneous coordinates), done
    # one axis at a time on the tensor grid: elementwise, no small matrix products.
    out = np.empty(n)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):   # NaN rows: NaN
        _numpy_blocks(local, weights, lex, x, out, progress)
    with np.errstate(invalid="ignore", divide="ignore"):
        return out / size


def _numpy_blocks(local, weights, lex, x, out, progress):
    """The numpy engine of :func:`trilinear_distances` into ``out``, block by block."""
    n = len(local)
    for lo in range(0, n, BLOCK):
        hi = min(lo + BLOCK, n)
        loc = local[lo:hi]
        w = weights[lo:hi, :, None]
        h = np.concatenate([w * loc, w, loc], axis=2)[:, lex]      # (m, 2, 2, 2, 7)
        h = h[:, 0, None] + x[:, None, None, None] * (h[:, 1] - h[:, 0])[:, None]
        h = h[:, :, 0, None] + x[:, None, None] * (h[:, :, 1] - h[:, :, 0])[:, :, None]
        h = h[:, :, :, 0, None] + x[:, None] * (h[:, :, :, 1] - h[:, :, :, 0])[:, :, :, None]
        # phi_w = (w p) * (1 / w): one division per sample, as the kernel does
        d = h[..., 0:3] * (1.0 / h[..., 3:4]) - h[..., 4:7]         # (m, S, S, S, 3)
        out[lo:hi] = np.sqrt(np.einsum("nabci,nabci->nabc", d, d).reshape(hi - lo, -1)
                             .max(axis=1))
        if progress is not None:
            progress(hi / n)

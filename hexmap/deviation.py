"""How far a cell's rational map is from its ordinary trilinear map.

For a cell with corners ``p_v`` and weights ``w_v`` the rational map is
``phi_w(s,t,u) = sum_v w_v B_v p_v / sum_v w_v B_v`` and the trilinear map is ``phi_1``
(all weights 1).  Both interpolate the corners, so they agree there; elsewhere they
differ by

    d(s,t,u) = |phi_w(s,t,u) - phi_1(s,t,u)|

:func:`trilinear_distances` reports ``max d / size`` over a fixed tensor grid of
reference points (faces and edges included), with ``size`` the cell's longest main
diagonal (:func:`hexmap.geometry.cell_sizes`).  It is an estimate from below of the true
maximum; with 5 samples per axis it came within 6% of a 41-per-axis estimate on projective
grids with free weights far from 1 (and within 0.2% for weights near 1).
"""

import numpy as np

from .geometry import cell_sizes
from .mapping import bernstein
from .weights import check_corners

#: Cells per block: keeps the ``(samples^3, block, 3)`` temporaries in cache (1024 was
#: 4x faster than 16384 on 27k cells).
BLOCK = 1024


def sample_grid(samples=5):
    """``(samples^3, 3) float``: the tensor grid ``linspace(0, 1, samples)^3`` of (s, t, u)."""
    if int(samples) != samples or samples < 2:
        raise ValueError(f"`samples` must be an integer >= 2; got {samples!r}.")
    x = np.linspace(0.0, 1.0, int(samples))
    s, t, u = np.meshgrid(x, x, x, indexing="ij")
    return np.stack([s.ravel(), t.ravel(), u.ravel()], axis=1)


def trilinear_distances(corners, weights, samples=5):
    """Largest distance between the rational and the trilinear map, relative to cell size.

    Parameters
    ----------
    corners : (n, 8, 3) float
        VTK_HEXAHEDRON order.
    weights : (n, 8) float
        Positive weights; rows with NaN give NaN.
    samples : int
        Reference points per axis (``samples^3`` per cell, corners and faces included).

    Returns
    -------
    (n,) float
        ``max over the grid of |phi_w - phi_1| / size`` (formula in the module docstring);
        0 for weights proportional to 1 (up to round-off).
    """
    from .errors import InvalidArgumentError

    corners = check_corners(corners)
    n = corners.shape[0]
    weights = np.asarray(weights, dtype=np.float64)
    if weights.shape != (n, 8):
        raise InvalidArgumentError(f"`weights` must have shape ({n}, 8); got {weights.shape}.")
    try:
        b = bernstein(sample_grid(samples))                 # (k, 8)
    except ValueError as exc:
        raise InvalidArgumentError(str(exc)) from None
    local = corners - corners[:, :1, :]
    size = cell_sizes(local)
    out = np.empty(n)
    for lo in range(0, n, BLOCK):
        hi = min(lo + BLOCK, n)
        loc = local[lo:hi]                                          # (m, 8, 3)
        w = weights[lo:hi]
        m = hi - lo
        # Two plain (k, 8) x (8, 3m) products instead of m tiny ones.
        tri = b @ loc.transpose(1, 0, 2).reshape(8, 3 * m)            # (k, 3m)
        num = b @ (w[:, :, None] * loc).transpose(1, 0, 2).reshape(8, 3 * m)
        den = b @ w.T                                               # (k, m)
        d = (num.reshape(-1, m, 3) / den[:, :, None]) - tri.reshape(-1, m, 3)
        out[lo:hi] = np.sqrt(np.einsum("kni,kni->kn", d, d).max(axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return out / size

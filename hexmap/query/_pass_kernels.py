"""Numba kernels of the passes around the locate kernel: the per-point flags.

Kept apart from :mod:`hexmap.query._kernels` so that changing them does not invalidate
numba's cache of those kernels (one stamp per source file).  Each has a numpy twin in
``tests/test_kernels.py``.
"""

import numpy as np

from hexmap._numba import njit, prange


@njit(cache=True, parallel=True)
def chunk_flags(points, cell, exact_cells, inside, finite, distance, converged, exact):
    """The per-point flags of a located chunk in one pass: ``inside = converged = cell >=
    0``, ``finite`` (True where inside, else whether every coordinate is finite),
    ``distance`` 0 inside and NaN elsewhere, ``exact = exact_cells[cell]`` (False where
    ``cell`` is -1; ``exact_cells`` not empty).  Returns the number of points inside."""
    k = cell.shape[0]
    n = 0
    for p in prange(k):         # branch-free: inside and outside points come mixed
        c = cell[p]
        ok = c >= 0
        inside[p] = ok
        converged[p] = ok
        fin = np.isfinite(points[p, 0]) & np.isfinite(points[p, 1]) & np.isfinite(points[p, 2])
        finite[p] = ok | fin
        distance[p] = 0.0 if ok else np.nan
        exact[p] = ok & exact_cells[max(c, 0)]
        n += np.int64(ok)
    return n

"""Structured grids as unstructured hexahedra: point and cell numbering, i fastest.

The topology that ``io`` (structured VTK files), ``meshing`` (lattices, sample meshes) and
the tests share: cell ``i + NI * (j + NJ * k)`` spans the grid points ``(i..i+1, j..j+1,
k..k+1)``, and grid point ``(i, j, k)`` is point ``i + (NI + 1) * (j + (NJ + 1) * k)``.
"""

import numpy as np


def grid_points(shape, bounds=((0.0, 1.0), (0.0, 1.0), (0.0, 1.0)), spacing=None):
    """Points of a structured grid of ``shape = (NI, NJ, NK)`` cells, i fastest.

    ``spacing`` may give explicit 1-D coordinate arrays (for graded grids) instead.
    Returns ``(p, 3) float`` with ``p = (NI+1)(NJ+1)(NK+1)``.
    """
    if spacing is None:
        spacing = [np.linspace(lo, hi, n + 1) for (lo, hi), n in zip(bounds, shape)]
    z, y, x = np.meshgrid(spacing[2], spacing[1], spacing[0], indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def grid_cells(shape):
    """``(NI*NJ*NK, 8) int`` hexahedra of a structured grid, VTK order, cell id i fastest."""
    ni, nj, nk = shape
    i, j, k = np.meshgrid(np.arange(ni), np.arange(nj), np.arange(nk), indexing="ij")
    i, j, k = (a.transpose(2, 1, 0).ravel() for a in (i, j, k))   # i fastest

    def pid(di, dj, dk):
        return (i + di) + (ni + 1) * ((j + dj) + (nj + 1) * (k + dk))

    return np.stack([pid(0, 0, 0), pid(1, 0, 0), pid(1, 1, 0), pid(0, 1, 0),
                     pid(0, 0, 1), pid(1, 0, 1), pid(1, 1, 1), pid(0, 1, 1)], axis=1)

"""The usual cell-quality figures (scaled Jacobian, volume), computed by VTK's filter.

hexmap does not re-implement mesh quality: :func:`cell_quality` hands the hexahedra to
``vtkMeshQuality`` (the Verdict library behind ParaView's "Mesh Quality" filter), so the
numbers are the ones users see in ParaView.  The VTK grid is built by
:func:`hexmap.io.to_pyvista`, the one place that converts to VTK.

``vtkMeshQuality`` measures (Verdict definitions):

- ``scaled_jacobian``: the smallest, over the 8 corners and the centre, of the Jacobian
  determinant divided by the product of the three edge lengths there; 1 for a cube, <= 0
  for a cell folded or inverted at some corner.
- ``volume``: the volume of the hexahedron (negative for an inverted cell).

Where Verdict cannot measure a cell (a degenerate one: a zero-length edge) it returns its
sentinel ``VERDICT_DBL_MAX`` (+-1e30); :func:`cell_quality` reports NaN there instead, so
summaries and ParaView colour maps are not swamped by a fake 1e30.
"""

import numpy as np

from hexmap.errors import InvalidArgumentError, MissingDependencyError

#: quality name -> vtkMeshQuality setter for hexahedra.
MEASURES = {
    "scaled_jacobian": "SetHexQualityMeasureToScaledJacobian",
    "volume": "SetHexQualityMeasureToVolume",
    "jacobian": "SetHexQualityMeasureToJacobian",
    "skew": "SetHexQualityMeasureToSkew",
}

#: Verdict's "could not measure" value (``VERDICT_DBL_MAX``); values this large become NaN.
VERDICT_DBL_MAX = 1e30

#: Percentiles reported by :func:`summarize`.
PERCENTILES = (1, 5, 50, 95, 99)


def cell_quality(mesh, measures=("scaled_jacobian", "volume")):
    """Per-hexahedron quality figures from VTK's mesh-quality filter.

    Parameters
    ----------
    mesh : Mesh
        Only its hexahedra are measured (other cells are left out).
    measures : sequence of str
        Names from :data:`MEASURES`.

    Returns
    -------
    dict of str -> (n,) float
        One array per measure, in cell order; NaN where VTK could not measure the cell
        (Verdict's +-1e30 sentinel, e.g. a degenerate cell).
    """
    bad = [m for m in measures if m not in MEASURES]
    if bad:
        raise InvalidArgumentError(f"`measures` must be among {sorted(MEASURES)}; got {bad}.")
    try:
        from vtkmodules.util.numpy_support import vtk_to_numpy
        from vtkmodules.vtkFiltersVerdict import vtkMeshQuality
    except ImportError as exc:  # pragma: no cover - vtk is a dependency
        raise MissingDependencyError("cell quality needs VTK: pip install vtk") from exc
    from hexmap.io.vtkgrid import mesh_to_grid

    grid = mesh_to_grid(mesh)           # vtkmodules only: also runs in ParaView's Python
    if grid.GetNumberOfCells() != mesh.n_cells:
        raise InvalidArgumentError(f"the VTK grid of the mesh has {grid.GetNumberOfCells()} cells; "
                                   f"expected {mesh.n_cells} hexahedra.")
    out = {}
    for name in measures:
        filt = vtkMeshQuality()
        filt.SetInputData(grid)
        getattr(filt, MEASURES[name])()
        filt.SaveCellQualityOn()
        filt.Update()
        arr = filt.GetOutput().GetCellData().GetArray("Quality")
        values = np.array(vtk_to_numpy(arr), dtype=np.float64)
        values[np.abs(values) >= VERDICT_DBL_MAX] = np.nan
        out[name] = values
    return out


def summarize(values, percentiles=PERCENTILES):
    """``(n,) float`` -> dict with ``min``, ``max``, ``mean`` and ``p<q>`` percentiles.

    NaN values are ignored; an empty or all-NaN input gives NaN everywhere.
    """
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    keys = ["min", "max", "mean"] + [f"p{q}" for q in percentiles]
    if v.size == 0:
        return {k: float("nan") for k in keys}
    pct = np.percentile(v, percentiles)
    out = {"min": float(v.min()), "max": float(v.max()), "mean": float(v.mean())}
    out.update({f"p{q}": float(x) for q, x in zip(percentiles, pct)})
    return out

"""Field transfer: evaluate a source mesh's point and cell data at target points.

Built on :class:`hexmap.Locator`: each target point is located exactly in the source
mesh, then

- **point data** are interpolated in the found cell, with the rational basis
  ``R_v = w_v B_v / sum_u w_u B_u`` at the birational coordinates (``coords="birational"``,
  the default) or with the trilinear basis ``B_v`` at the trilinear coordinates
  (``coords="trilinear"``, what VTK and Q1 finite elements use).  Both reproduce affine
  fields exactly (to round-off), because both maps reproduce the cell's geometry;
- **cell data** are piecewise constant: the value of the found cell.

Points inside no source cell get NaN (or the nearest cell's clamped values with
``outside="nearest"``); the result always has a ``valid`` mask (1 where the point is inside
the source mesh, as VTK's ``vtkValidPointMask``) and the source ``cell_id`` (-1 none).
Fields are returned as float64 (integer fields are converted so that they can hold NaN).
"""

import numpy as np

from hexmap._validation import check_points
from hexmap.errors import InvalidArgumentError
from hexmap.mesh.mesh import Mesh

from .locator import CHUNK_SIZE, NEWTON_MAX_ITER, Locator

#: Names of the arrays :func:`sample` adds besides the fields.
VALID_NAME, CELL_ID_NAME, EXACT_NAME = "valid", "cell_id", "exact"


def _select(available, names, what):
    if names is None:
        return list(available)
    if isinstance(names, str):
        names = [names]
    missing = [n for n in names if n not in available]
    if missing:
        raise InvalidArgumentError(f"source has no {what} {missing}; available: "
                                   f"{sorted(available)}.")
    return list(names)


def sample(source, target, point_data=None, cell_data=None, coords="birational",
           outside="none", weights=None, locator=None, chunk_size=CHUNK_SIZE, progress=None,
           report=None, max_iter=NEWTON_MAX_ITER, strict=False):
    """Evaluate ``source``'s fields at ``target``'s points (the pyvista ``sample`` use case).

    Parameters
    ----------
    source : Mesh
        The mesh whose ``point_data`` and ``cell_data`` are sampled.
    target : Mesh or (k, 3) float
        Where to sample (a mesh's points, a point cloud, the points of a grid).
    point_data, cell_data : list of str, optional
        Names to transfer (default: all).  Pass ``[]`` to skip a kind.
    coords : {"birational", "trilinear"}
        Interpolation of point data (module docstring).
    outside : {"none", "nearest", "error"}
        See :meth:`Locator.locate`.
    weights : (n, 8) float, optional
        Birational weights of the source cells (default strategy when None).
    locator : Locator, optional
        A prebuilt locator of ``source`` (then ``weights`` is ignored).
    chunk_size : int
    progress : callable, optional
        ``progress(points_done)`` after each chunk.
    report : dict, optional
        Filled with ``{"unconverged": int}``: the points located in a cell whose trilinear
        Newton (``coords="trilinear"``) did not converge, so their values are not
        trustworthy (always 0 for ``"birational"``).
    max_iter : int
        Newton iteration limit for ``coords="trilinear"`` (as :meth:`Locator.locate`).
    strict : bool
        As in :class:`Locator`: True refuses source cells outside Configurations 1 and 2;
        False (default) gives them the trilinear map (``exact`` 0 at their points).

    Returns
    -------
    Mesh or dict
        For a Mesh target: a copy of it with the sampled arrays added to its point data.
        For points: ``{name: (k, ...) float64}`` plus ``valid (k,) uint8``,
        ``cell_id (k,) int64`` and ``exact (k,) uint8`` (1 where the point's cell has a
        closed-form inverse, :attr:`LocateResult.exact`).

    Examples
    --------
    An affine field is interpolated exactly:

    >>> import hexmap
    >>> from hexmap.meshing.samples import box_grid
    >>> mesh = box_grid((2, 2, 2))
    >>> mesh.point_data["f"] = 1 + 2 * mesh.points[:, 0] - mesh.points[:, 2]
    >>> out = hexmap.sample(mesh, [[0.3, 0.6, 0.2], [5.0, 0.0, 0.0]])
    >>> out["f"].round(12).tolist(), out["valid"].tolist(), out["cell_id"].tolist()
    ([1.4, nan], [1, 0], [2, -1])
    """
    if not isinstance(source, Mesh):
        raise InvalidArgumentError(f"`source` must be a hexmap.Mesh; got "
                                   f"{type(source).__name__}.")
    pts = target.points if isinstance(target, Mesh) else check_points(target)
    pnames = _select(source.point_data, point_data, "point data")
    cnames = _select(source.cell_data, cell_data, "cell data")
    loc = locator if locator is not None else Locator(source, weights=weights, strict=strict)
    if loc.n_cells != source.n_cells:
        raise InvalidArgumentError(f"`locator` has {loc.n_cells} cells; `source` has "
                                   f"{source.n_cells}: build it from the same mesh.")
    k = len(pts)
    pvals = [np.asarray(source.point_data[n]) for n in pnames]
    pmat = (np.ascontiguousarray(np.concatenate([v.reshape(len(v), -1) for v in pvals], axis=1),
                                 dtype=np.float64) if pvals else np.zeros((source.n_points, 0)))
    widths = [int(np.prod(v.shape[1:], dtype=np.int64)) for v in pvals]
    pout = np.empty((k, pmat.shape[1]))
    valid = np.zeros(k, dtype=np.uint8)
    cell_id = np.full(k, -1, dtype=np.int64)
    from ._kernels import gather_cells, interpolate, scatter_rows
    cmats = {n: np.ascontiguousarray(np.asarray(source.cell_data[n], dtype=np.float64)
                                     .reshape(source.n_cells, -1)) for n in cnames}
    cout = {n: np.empty((k, v.shape[1])) for n, v in cmats.items()}
    rational = coords == "birational"
    unconverged = 0
    # Rows come in the locator's spatial order where it can (fast gathers), then scatter.
    for sl, order, cid, stu, inside, conv in loc.iter_chunks(pts, coords, outside,
                                                             chunk_size, max_iter):
        unconverged += int(((cid >= 0) & ~conv).sum())

        def put(values, out):
            if order is None:
                out[...] = values
            else:
                scatter_rows(order, values.reshape(len(order), -1),
                             out.reshape(len(order), -1))

        if pmat.shape[1]:
            buf = np.empty((len(cid), pmat.shape[1]))
            interpolate(cid, stu, loc.weights, rational, loc.cells, pmat, np.nan, buf)
            put(buf, pout[sl])
        for n in cnames:
            buf = np.empty((len(cid), cmats[n].shape[1]))
            gather_cells(cid, cmats[n], np.nan, buf)
            put(buf, cout[n][sl])
        if order is None:
            valid[sl], cell_id[sl] = inside, cid
        else:
            valid[sl.start + order] = inside
            cell_id[sl.start + order] = cid
        if progress is not None:
            progress(sl.stop)
    result = {}
    col = 0
    for n, v, w in zip(pnames, pvals, widths):
        result[n] = pout[:, col:col + w].reshape((k,) + v.shape[1:])
        col += w
    for n in cnames:
        if n in result:
            raise InvalidArgumentError(f"{n!r} is both point data and cell data of the source; "
                                       "select one with `point_data=` / `cell_data=`.")
        result[n] = cout[n].reshape((k,) + np.asarray(source.cell_data[n]).shape[1:])
    if report is not None:
        report["unconverged"] = unconverged
    result[VALID_NAME] = valid
    result[CELL_ID_NAME] = cell_id
    exact = np.zeros(k, dtype=np.uint8)
    assigned = cell_id >= 0
    exact[assigned] = loc.exact[cell_id[assigned]]
    result[EXACT_NAME] = exact
    if report is not None:
        report["approximate"] = int(assigned.sum() - exact.sum())
    if isinstance(target, Mesh):
        merged = dict(target.point_data)
        merged.update(result)
        return target.copy(point_data=merged)
    return result

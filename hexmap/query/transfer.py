"""Field transfer: evaluate a source mesh's point and cell data at target points.

Built on :class:`hexmap.Locator`: each target point is located exactly in the source
mesh (face-plane inside test, closed-form birational inverse), then

- **point data** are interpolated in the found cell the way the source's cells mean them
  (``coords="source"``, the default): trilinearly for linear hexahedra (VTK type 12: every
  ordinary mesh file and every :class:`~hexmap.Mesh` built from arrays; what VTK, ParaView
  and Q1 finite elements do between the corners), with the trilinear coordinates from a
  Newton step seeded by the birational solution; and with the rational basis
  ``R_v = w_v B_v / sum_u w_u B_u`` at the birational coordinates for rational Bézier
  hexahedra (``Mesh.rational_weights`` set, VTK type 79 as ``hexmap weights --bezier``
  writes them), with their own weights.  ``coords="birational"`` / ``"trilinear"`` force
  one basis.  Both reproduce affine fields exactly (to round-off); on a non-affine cell
  they differ by up to about 1 % of a field's range, so the wrong one is a real error;
- **cell data** are piecewise constant: the value of the found cell (integer arrays stay
  integer, 0 where no cell was found, as VTK's probe filter; float arrays get NaN).

Points inside no source cell get NaN (or the nearest cell's clamped values with
``outside="nearest"``, and then their ``distance`` to it); the result always has a
``valid`` mask (1 where the point is inside the source mesh, as VTK's
``vtkValidPointMask``), the source ``cell_id`` (-1 none) and ``exact`` (1 where that cell
has a closed-form inverse).  Point data are returned as
float64 (integer fields are interpolated, so they become float).  A source field whose
name is one of the names :func:`sample` adds (:data:`OUTPUT_NAMES`) is returned as
``source_<name>``; ``report["renamed"]`` lists such renames.
"""

import numpy as np

from hexmap._validation import check_points, kernel_array
from hexmap.errors import InvalidArgumentError
from hexmap.mesh.mesh import Mesh

from .locator import CHUNK_SIZE, NEWTON_MAX_ITER, Locator

#: Names of the arrays :func:`sample` adds besides the fields.
VALID_NAME, CELL_ID_NAME, EXACT_NAME = "valid", "cell_id", "exact"
DISTANCE_NAME = "distance"
#: Every name :func:`sample` may add (``distance`` with ``outside="nearest"`` only):
#: source fields of these names are renamed ``source_<name>``.
OUTPUT_NAMES = (VALID_NAME, CELL_ID_NAME, EXACT_NAME, DISTANCE_NAME)
#: Accepted ``coords`` of :func:`sample`.
COORDS = ("source", "birational", "trilinear")

#: What ``interpolate`` gets for weights where the basis is not rational (it reads none);
#: read-only float64, the signature of the real weights.
_NO_WEIGHTS = kernel_array(np.ones((1, 8)), np.float64)
SOURCE_PREFIX, TARGET_PREFIX = "source_", "target_"


def source_coords(mesh):
    """The interpolation a mesh's own cells mean: ``"birational"`` (the rational basis with
    the cells' weights) for rational Bézier hexahedra, ``"trilinear"`` for linear ones."""
    return "birational" if mesh.cell_kind == "rational" else "trilinear"


def resolve_coords(mesh, coords):
    """``coords`` of :func:`sample` as the one it runs: "source" -> :func:`source_coords`."""
    if coords not in COORDS:
        raise InvalidArgumentError(f"`coords` must be one of {COORDS}; got {coords!r}.")
    return source_coords(mesh) if coords == "source" else coords


def free_names(names, taken, prefix):
    """``{name: output name}`` for ``names``: a name in ``taken`` gets ``prefix`` (again,
    until it is free of ``taken`` and of the other names); the others keep theirs."""
    taken = set(taken)
    out = {}
    for n in names:
        if n in taken:
            new = prefix + n
            while new in taken or new in names or new in out.values():
                new = prefix + new
            out[n] = new
        else:
            out[n] = n
    return out


def merge_point_data(existing, sampled, prefix=TARGET_PREFIX):
    """``existing`` (a target's own point data) and the ``sampled`` arrays in one dict,
    no array replaced: an existing name that ``sampled`` also has gets ``prefix``.

    Returns ``(merged, renamed)``, ``renamed`` mapping old to new names of ``existing``."""
    names = free_names(list(existing), set(sampled), prefix)
    merged = {names[n]: v for n, v in existing.items()}
    merged.update(sampled)
    return merged, {a: b for a, b in names.items() if a != b}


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


def check_field_dtypes(source, pnames, cnames):
    """Refuse the selected arrays of ``source`` that :func:`sample` cannot interpolate
    (complex, strings, objects), naming the fix."""
    for kind, names, data in (("point", pnames, source.point_data),
                              ("cell", cnames, source.cell_data)):
        for n in names:
            dtype = np.asarray(data[n]).dtype
            if dtype.kind not in "biuf":
                # complex values lost their imaginary part (a ComplexWarning and the real
                # part back); strings were a ValueError
                fix = (f"sample the real and imaginary parts as two arrays ({n}.real, "
                       f"{n}.imag)" if dtype.kind == "c" else "convert it to numbers")
                raise InvalidArgumentError(
                    f"source {kind} data {n!r} has dtype {dtype}; only bool, integer and real "
                    f"arrays are interpolated: {fix}, or leave it out with "
                    f"`{kind}_data=[names]`.")


def sample(source, target, point_data=None, cell_data=None, coords="source",
           outside="none", weights=None, locator=None, chunk_size=CHUNK_SIZE, progress=None,
           report=None, max_iter=NEWTON_MAX_ITER, strict=False, reserved=()):
    """Evaluate ``source``'s fields at ``target``'s points (the pyvista ``sample`` use case).

    Parameters
    ----------
    source : Mesh
        The mesh whose ``point_data`` and ``cell_data`` are sampled.
    target : Mesh or (k, 3) float
        Where to sample (a mesh's points, a point cloud, the points of a grid).
    point_data, cell_data : list of str, optional
        Names to transfer (default: all).  Pass ``[]`` to skip a kind.
    coords : {"source", "birational", "trilinear"}
        Interpolation of point data (module docstring): ``"source"`` (default) the one the
        source's cells mean (trilinear for linear hexahedra, rational for rational Bézier
        ones, :attr:`Mesh.cell_kind`); the others force a basis.
    outside : {"none", "nearest", "error"}
        See :meth:`Locator.locate`.  With ``"nearest"`` the result has ``distance``.
    weights : (n, 8) float, optional
        Birational weights of the source cells (default: ``source.rational_weights`` for
        rational Bézier cells, else the default strategy).
    locator : Locator, optional
        A prebuilt locator of ``source`` (then ``weights`` is ignored).
    chunk_size : int
    progress : callable, optional
        ``progress(points_done)`` after each chunk.
    report : dict, optional
        Filled with ``{"unconverged": int, "coords": str, "renamed": dict, "approximate":
        int}``: the points located in a cell whose trilinear Newton did not converge, so
        their values are not trustworthy (always 0 for ``"birational"``); the interpolation
        used; the source fields returned under another name (``{"valid": "source_valid"}``);
        the points in cells without a closed-form inverse (``exact`` 0).
    max_iter : int
        Newton iteration limit for trilinear coordinates (as :meth:`Locator.locate`).
    strict : bool
        As in :class:`Locator`: True refuses source cells outside Configurations 1 and 2;
        False (default) gives them the trilinear map (``exact`` 0 at their points).
    reserved : iterable of str
        More names the caller's output uses (the CLI passes ``x, y, z`` for point files):
        source fields named so are renamed ``source_<name>`` too.  For a Mesh target its
        cell data names count as reserved.

    Returns
    -------
    Mesh or dict
        For a Mesh target: a copy of it with the sampled arrays added to its point data
        (its own point arrays of the same names renamed ``target_<name>``).
        For points: ``{name: (k, ...) array}`` plus ``valid (k,) uint8``,
        ``cell_id (k,) int64``, ``exact (k,) uint8`` (1 where the point's cell has a
        closed-form inverse, :attr:`LocateResult.exact`) and, for ``outside="nearest"``,
        ``distance (k,) float64``.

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
    coords = resolve_coords(source, coords)
    if int(chunk_size) < 1:
        raise InvalidArgumentError(f"`chunk_size` must be >= 1; got {chunk_size}.")
    chunk_size = int(chunk_size)
    pts = target.points if isinstance(target, Mesh) else check_points(target)
    pnames = _select(source.point_data, point_data, "point data")
    cnames = _select(source.cell_data, cell_data, "cell data")
    check_field_dtypes(source, pnames, cnames)
    both = sorted(set(pnames) & set(cnames))
    if both:
        raise InvalidArgumentError(f"{both[0]!r} is both point data and cell data of the "
                                   "source; select one with `point_data=` / `cell_data=`.")
    taken = set(OUTPUT_NAMES) | set(reserved)
    if isinstance(target, Mesh):
        taken |= set(target.cell_data)
    out_name = free_names(pnames + cnames, taken, SOURCE_PREFIX)
    if locator is None and weights is None:
        weights = source.rational_weights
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
    distance = np.zeros(k) if outside == "nearest" else None
    # a small job on a small mesh (the locator's numpy path) samples in numpy too, with
    # the kernels' bits: no numba import for it (Locator engine "auto")
    if loc._numpy_for(k):
        from ._numpy_points import gather_cells, interpolate, scatter_rows
    else:
        from ._kernels import gather_cells, interpolate, scatter_rows
    cvals = {n: np.asarray(source.cell_data[n]) for n in cnames}
    # Integer (and bool) cell arrays are gathered as they are (0 where no cell); the others
    # as float64 (NaN where no cell).
    exact_dtype = {n: v.dtype.kind in "biu" for n, v in cvals.items()}
    cmats = {n: (np.ascontiguousarray(v.reshape(source.n_cells, -1)) if exact_dtype[n] else
                 np.ascontiguousarray(np.asarray(v, dtype=np.float64).reshape(source.n_cells, -1)))
             for n, v in cvals.items()}
    cout = {n: np.empty((k, v.shape[1]), dtype=v.dtype) for n, v in cmats.items()}
    rational = coords == "birational"
    unconverged = 0
    # Rows come in the locator's spatial order where it can (fast gathers), then scatter.
    for sl, order, cid, stu, inside, conv, dist in _chunks(loc, pts, coords, outside,
                                                            chunk_size, max_iter):
        unconverged += int(((cid >= 0) & ~conv).sum())

        def put(values, out):
            if order is None:
                out[...] = values
            elif values.dtype == np.float64:
                scatter_rows(order, values.reshape(len(order), -1),
                             out.reshape(len(order), -1))
            else:
                out.reshape(len(order), -1)[order] = values.reshape(len(order), -1)

        if pmat.shape[1]:
            buf = np.empty((len(cid), pmat.shape[1]))
            # the weights only where the basis is rational (the Locator derives them on
            # first use: ~2.5 us a cell, 0.1 s of a 43k-cell transfer)
            w = kernel_array(loc.weights, np.float64) if rational else _NO_WEIGHTS
            interpolate(cid, stu, w, rational,
                        kernel_array(loc.cells, np.int64), kernel_array(pmat, np.float64),
                        np.nan, buf)
            put(buf, pout[sl])
        for n in cnames:
            if exact_dtype[n]:
                buf = cmats[n][np.maximum(cid, 0)]
                buf[cid < 0] = 0
            else:
                buf = np.empty((len(cid), cmats[n].shape[1]))
                gather_cells(cid, kernel_array(cmats[n], np.float64), np.nan, buf)
            put(buf, cout[n][sl])
        if order is None:
            valid[sl], cell_id[sl] = inside, cid
        else:
            valid[sl.start + order] = inside
            cell_id[sl.start + order] = cid
        if distance is not None:
            distance[sl] = dist
        if progress is not None:
            progress(sl.stop)
    result = {}
    col = 0
    for n, v, w in zip(pnames, pvals, widths):
        result[out_name[n]] = pout[:, col:col + w].reshape((k,) + v.shape[1:])
        col += w
    for n in cnames:
        result[out_name[n]] = cout[n].reshape((k,) + cvals[n].shape[1:])
    if report is not None:
        report["unconverged"] = unconverged
        report["coords"] = coords
        report["renamed"] = {a: b for a, b in out_name.items() if a != b}
    result[VALID_NAME] = valid
    result[CELL_ID_NAME] = cell_id
    exact = np.zeros(k, dtype=np.uint8)
    assigned = cell_id >= 0
    exact[assigned] = loc.exact[cell_id[assigned]]
    result[EXACT_NAME] = exact
    if report is not None:
        report["approximate"] = int(assigned.sum() - exact.sum())
    if distance is not None:
        result[DISTANCE_NAME] = distance
    if isinstance(target, Mesh):
        merged, renamed = merge_point_data(target.point_data, result)
        if report is not None:
            report["target_renamed"] = renamed
        return target.copy(point_data=merged)
    return result


def _chunks(loc, pts, coords, outside, chunk_size, max_iter):
    """``(slice, order, cell ids, stu, inside, converged, distance)`` per chunk: the
    locator's :meth:`~Locator.iter_chunks` (spatial order), or for ``outside="nearest"``
    its :meth:`~Locator.locate` per chunk, which also gives the distance to the nearest
    cell (input order)."""
    if outside != "nearest":
        for sl, order, cid, stu, inside, conv in loc.iter_chunks(pts, coords, outside,
                                                                 chunk_size, max_iter):
            yield sl, order, cid, stu, inside, conv, None
        return
    for a in range(0, len(pts), chunk_size):
        sl = slice(a, min(a + chunk_size, len(pts)))
        res = loc.locate(pts[sl], coords=coords, outside=outside, chunk_size=chunk_size,
                         max_iter=max_iter)
        dist = np.where(res.inside, 0.0, res.distance)
        yield sl, None, res.cell_ids, res.stu, res.inside, res.converged, dist

"""Rational Bézier hexahedra of degree (1, 1, 1) in VTK XML (``.vtu``) files.

A hexahedral cell with corners ``p_v`` and weights ``w_v`` (VTK_HEXAHEDRON order) is the
rational trilinear map ``phi = sum w B p / sum w B`` (:mod:`hexmap.cell.mapping`).  VTK draws
exactly this map as a VTK_BEZIER_HEXAHEDRON (cell type 79) with 8 control points in the
same order, provided the weights are the point data's *active* ``RationalWeights``
attribute (``<PointData RationalWeights="...">`` in the file).  A merely named array is
ignored by VTK, the legacy ``.vtk`` writer drops the attribute and meshio cannot write it,
so only ``.vtu`` through ``vtkXMLUnstructuredGridWriter`` is offered.  The cell data
``HigherOrderDegrees`` (``(n, 3)``, all 1) is written as the active attribute too: VTK
would infer degree 1 from 8 points, ParaView and other readers need not.

Weights are per *point* in VTK, per *cell corner* in hexmap.  :func:`write_bezier` gives
cells their own copy of a mesh point wherever their weights on it differ (relative
difference above ``share_tol``) and shares the point where they agree, so a mesh with
conforming weights (:func:`hexmap.conforming_weights`, a plane lattice) becomes one
connected rational volume, and per-cell weights that disagree are still drawn exactly.
Point data ``hexmap_point_id`` records the mesh point each copy came from, which lets
:func:`read_bezier` rebuild the original mesh.

What the file holds is written as compactly as VTK reads it alike: the connectivity,
offsets and ``hexmap_point_id`` as Int32 while the counts fit (Int64 beyond), the degrees
as UInt8 (VTK reads them as numbers, through ``GetTuple``).
"""

from pathlib import Path
from typing import NamedTuple

import numpy as np

from hexmap._validation import check_weights
from hexmap.errors import InvalidArgumentError, MeshFormatError
from hexmap.mesh.mesh import Mesh

from ._vtk import _vtk_array_ready as _vtk_ready
from ._vtk import configure_xml_writer, run_writer

#: VTK cell type id of VTK_BEZIER_HEXAHEDRON.
VTK_BEZIER_HEXAHEDRON = 79
#: Names of the arrays this module adds (and :func:`read_bezier` removes again).
WEIGHTS_NAME = "RationalWeights"
DEGREES_NAME = "HigherOrderDegrees"
POINT_ID_NAME = "hexmap_point_id"
CELL_ID_NAME = "hexmap_cell_id"


def check_bezier_path(path, what):
    """Refuse a Bézier file name that is not ``.vtu`` (``what``: "read" or "written")."""
    if Path(path).suffix.lower() != ".vtu":
        raise InvalidArgumentError(
            f"{path}: rational Bézier cells can only be {what} as VTK XML .vtu (the legacy "
            ".vtk writer drops the RationalWeights attribute and meshio cannot write it); "
            "give a .vtu file name.")


def share_points(cells, weights, share_tol=1e-12):
    """Split mesh points whose cells give them different weights.

    Parameters
    ----------
    cells : (n, 8) int
        Point ids per cell.
    weights : (n, 8) float, positive
        Weights per cell corner.
    share_tol : float
        Corners of the same point whose weights, sorted, differ from the next by at most
        ``share_tol`` relative share one copy (``0``: only exactly equal weights share).

    Returns
    -------
    copy_cells : (n, 8) int
        Cells as indices into the copies.
    copy_point : (q,) int
        The mesh point of every copy.
    copy_weight : (q,) float
        The weight of every copy (the mean of the corner weights it stands for).

    Copies are numbered by mesh point, then weight (``copy_point`` is sorted).  From
    :data:`COMPILED_MIN_CORNERS` corners with finite weights on, a compiled kernel
    computes the same arrays (where numba is installed).
    """
    return _share(cells, weights, share_tol, np.int64, np.int64)[:3]


def _share(cells, weights, share_tol, cell_type, point_type, points=None):
    """:func:`share_points` with ``copy_cells`` of ``cell_type`` and ``copy_point`` of
    ``point_type`` (int32 where the caller checked that the ids fit: the compiled kernel
    then writes them so, with half the scratch; numpy's path converts), and a fourth
    array: ``points[copy_point]`` where ``points`` is given and the kernel ran (it gathers
    them as it numbers the copies), else None."""
    ids = np.ascontiguousarray(cells, dtype=np.int64).ravel()
    w = np.ascontiguousarray(weights, dtype=np.float64).ravel()
    shared = _share_compiled(ids, w, share_tol, cell_type, point_type, points)
    if shared is None:
        shared = (*_share_numpy(cells, ids, w, share_tol), None)
    copy_cells, copy_point, copy_weight, xyz = shared
    return (copy_cells.astype(cell_type, copy=False).reshape(np.shape(cells)),
            copy_point.astype(point_type, copy=False), copy_weight, xyz)


#: From this many corners on :func:`share_points` runs its compiled twin
#: (:mod:`hexmap.io._kernels`, ~20x faster on 8e6 corners) where numba is there.
COMPILED_MIN_CORNERS = 1 << 16


def _share_compiled(ids, w, share_tol, cell_type=np.int64, point_type=np.int64, points=None):
    """:func:`share_points` by the compiled kernel and the gathered ``points`` (None when
    not given), or None: too few corners, weights that are not all finite (numpy's order of
    NaN is the reference), no numba, or (first use) the kernel not compiled yet and at most
    ``8 * COLD_CELLS`` corners."""
    if len(ids) < COMPILED_MIN_CORNERS or ids.min() < 0 or not np.isfinite(w).all():
        return None
    from hexmap import _kernel_cache
    if len(ids) <= 8 * _kernel_cache.COLD_CELLS and not _kernel_cache.ready(["bezier"]):
        return None                     # first use, a moderate mesh: numpy, no compile
    try:
        from ._kernels import share_points_kernel
    except ImportError:                 # ParaView's Python without numba: numpy
        return None
    from hexmap._validation import kernel_array
    m = len(ids)
    copy_cells, copy_point, copy_weight = (np.empty(m, cell_type), np.empty(m, point_type),
                                           np.empty(m))
    gather = points is not None
    points = kernel_array(points if gather else np.zeros((0, 3)), np.float64)
    xyz = np.empty((m if gather else 0, 3))       # rows past q: never touched, no pages
    q = share_points_kernel(kernel_array(ids, np.int64), kernel_array(w, np.float64),
                            int(ids.max()) + 1, float(share_tol), SMALL_VALENCE, copy_cells,
                            copy_point, copy_weight, points, xyz)
    if q < m:                           # (q == m: no corner shares, per-cell weights)
        copy_point, copy_weight = copy_point[:q].copy(), copy_weight[:q].copy()
    return copy_cells, copy_point, copy_weight, xyz[:q] if gather else None


def _share_numpy(cells, ids, w, share_tol):
    """:func:`share_points` in numpy (the reference of the kernel)."""
    order = point_weight_order(ids, w)
    si, sw = ids[order], w[order]
    new = np.ones(len(si), dtype=bool)
    if len(si) > 1:
        same_point = si[1:] == si[:-1]
        close = (sw[1:] - sw[:-1]) <= share_tol * np.maximum(sw[1:], sw[:-1])
        new[1:] = ~(same_point & close)
    copy_cells = np.empty(len(ids), dtype=np.int64)
    if new.all():                   # no corner shares a copy (per-cell weights): no groups
        copy_cells[order] = np.arange(len(ids))
        return copy_cells.reshape(cells.shape), si, sw
    group = np.cumsum(new) - 1                              # copy index of each sorted slot
    copy_cells[order] = group
    first = np.flatnonzero(new)
    total = np.bincount(group, weights=sw, minlength=len(first))   # left to right, exact
    count = np.diff(np.append(first, len(sw)))                      # (not reduceat: pairwise)
    return copy_cells.reshape(cells.shape), si[first], total / count


#: Points with at most this many corners have them sorted by weight in one (points, k)
#: array; the few with more (poles of shells, fans) go through np.lexsort.
SMALL_VALENCE = 8


def point_weight_order(ids, w):
    """The order of ``np.lexsort((w, ids))`` up to ties of equal ``(id, w)`` (which share
    one copy in :func:`share_points` whatever their order), ~3.5x faster on 8e6 corners.

    A stable sort by point id (whose groups hold a few corners each), then each group's
    weights sorted in one ``(points, k)`` array padded with +inf; groups of more than
    :data:`SMALL_VALENCE` corners are sorted by ``np.lexsort`` on their own.  numpy only
    (``bezier_grid`` also runs in ParaView's Python, where numba may be missing): the
    order of :func:`share_points`' numpy path.
    """
    m = len(ids)
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    n_pts = int(ids.max()) + 1
    counts = np.bincount(ids, minlength=n_pts)
    by_point = np.argsort(ids, kind="stable")
    start = np.zeros(n_pts + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    k = min(int(counts.max()), SMALL_VALENCE)
    small = counts <= k
    # Row p of ``pad`` holds the weights of point p's corners in by_point's order (a boolean
    # mask fills row-major, the order of by_point), then +inf.
    slots = (np.arange(k) < counts[:, None]) & small[:, None]
    pad = np.full((n_pts, k), np.inf)
    in_small = None if small.all() else np.repeat(small, counts)
    pad[slots] = w[by_point] if in_small is None else w[by_point[in_small]]
    ranked = np.argsort(pad, axis=1)                            # +inf padding last
    ranked += start[:-1, None]
    order_small = by_point[ranked[slots]]
    if in_small is None:
        return order_small
    order = np.empty(m, dtype=np.int64)
    order[in_small] = order_small
    big = by_point[~in_small]
    order[~in_small] = big[np.lexsort((w[big], ids[big]))]
    return order


def _gather(arrays, rows, skip):
    """``arrays[name][rows]`` (``rows`` None: the array itself) ready for VTK, except the
    ``skip`` names: new buffers that VTK then keeps without copies (numpy_to_vtk's
    reference), or the array itself (``rows`` None)."""
    return {name: _vtk_ready(arr if rows is None else np.take(np.asarray(arr), rows, axis=0))
            for name, arr in arrays.items() if name not in skip}


def _add_arrays(target, arrays):
    """Add every ``name -> array`` of ``arrays`` to a vtkPointData/vtkCellData, no copies."""
    from vtkmodules.util.numpy_support import numpy_to_vtk
    for name, arr in arrays.items():
        a = numpy_to_vtk(arr, deep=False)
        a.SetName(name)
        target.AddArray(a)


def write_bezier(path, mesh, weights, *, share_tol=1e-12, skip_invalid=False, protect=(),
                 binary=True, compression="zlib", layout=None):
    """Write ``mesh`` with ``weights`` as VTK rational Bézier hexahedra (type 79), atomically.

    Parameters
    ----------
    path : str or Path
        Output ``.vtu`` file (other extensions are refused: see the module docstring).
    mesh : Mesh
        Its hexahedra are written (``other_cells`` are not); point data is copied to every
        copy of a point, cell data is kept.
    weights : (n, 8) float
        Positive weights per cell corner, VTK order (e.g. ``hexahedral_weights(...).weights``).
    share_tol : float
        Relative tolerance under which corner weights of one point count as equal, so the
        point is shared (:func:`share_points`).
    skip_invalid : bool
        Leave out cells whose weights are not all finite and positive (e.g. the NaN weights
        of cells outside Configuration 1) instead of refusing; cell data
        ``hexmap_cell_id`` then gives the mesh file's id of every written cell (it is
        written too where ``mesh.file_ids`` are not ``0..n-1``: other cells in the file).
    protect : iterable of paths
        Inputs that ``path`` must not be (``mesh.source`` is always protected).
    binary : bool
        Appended binary data (default) or ASCII.
    compression : {"zlib", "lz4", "none"}
        Compressor of the binary data (as :func:`hexmap.io.write`).
    layout : BezierLayout, optional
        :func:`bezier_layout` of this ``mesh``, ``weights``, ``share_tol`` and
        ``skip_invalid``, when the caller computed it already (``hexmap weights`` does,
        while it writes its other output, with ``gather=True``: the file's arrays too).

    Returns
    -------
    dict
        ``n_cells`` written, ``n_points`` (copies) written, ``n_mesh_points`` used,
        ``n_duplicated`` mesh points that needed more than one copy, ``n_skipped`` cells.

    Raises
    ------
    InvalidArgumentError (bad path, shapes, weights), OutputExistsError, MeshFormatError.
    """
    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridWriter

    from ._points import _check_compression
    _check_compression(compression)

    from ._atomic import atomic_output

    path = Path(path)
    check_bezier_path(path, "written")
    ug, info = _grid(mesh, weights, share_tol, skip_invalid, layout, written=True)
    writer = vtkXMLUnstructuredGridWriter()
    configure_xml_writer(writer, binary, compression)
    with atomic_output(path, protect=[mesh.source, *protect]) as tmp:
        run_writer(writer, ug, tmp, path)
    return info


class BezierLayout(NamedTuple):
    """Which cells a Bézier file holds and how they share points (:func:`bezier_layout`).

    Attributes
    ----------
    keep : (k,) int
        The mesh cells written.
    copy_cells, copy_point, copy_weight
        :func:`share_points` of those cells, the ids int32 where the file's are
        (:func:`file_arrays`: ``8 k`` copy ids, mesh point ids below 2^31).
    arrays : dict or None
        With ``bezier_layout(..., gather=True)``: the arrays the file holds, gathered
        (:func:`file_arrays`); None otherwise (:func:`write_bezier` gathers them).
    """

    keep: np.ndarray
    copy_cells: np.ndarray
    copy_point: np.ndarray
    copy_weight: np.ndarray
    arrays: dict = None


def bezier_layout(mesh, weights, *, share_tol=1e-12, skip_invalid=False, gather=False):
    """The cells :func:`write_bezier` writes and their point copies, as a
    :class:`BezierLayout` (numpy and the sharing kernel: no VTK, so it can run beside
    another file's writer); parameters and errors those of :func:`write_bezier`.
    ``gather=True`` also gathers the file's arrays (:func:`file_arrays`; the sharing
    kernel writes the copies' coordinates as it numbers them), which :func:`write_bezier`
    then hands VTK as they are."""
    if not isinstance(mesh, Mesh):
        raise InvalidArgumentError(f"`mesh` must be a hexmap.Mesh; got {type(mesh).__name__}.")
    weights = check_weights(weights, mesh.n_cells)
    if not (np.isfinite(share_tol) and share_tol >= 0):
        raise InvalidArgumentError(f"`share_tol` must be a finite number >= 0; got {share_tol}.")
    # every weight finite and > 0 (min and max see NaN): the one pass of the usual case
    fine = weights.size > 0 and weights.min() > 0 and weights.max() < np.inf
    good = None if fine else (np.isfinite(weights) & (weights > 0)).all(axis=1)
    keep = np.arange(mesh.n_cells)
    if good is not None and not good.all():
        bad = np.flatnonzero(~good)
        if not skip_invalid:
            raise InvalidArgumentError(
                f"`weights` must be finite and > 0; {bad.size} cell(s) are not (first ids: "
                f"{bad[:10].tolist()}); fix them or pass skip_invalid=True to leave them out.")
        keep = np.flatnonzero(good)
        if keep.size == 0:
            raise InvalidArgumentError("`weights`: no cell has finite positive weights; "
                                       "nothing to write.")
    every = len(keep) == mesh.n_cells
    cells = mesh.cells if every else mesh.cells[keep]
    # the file's index types (file_arrays): int32 while they fit
    *shared, xyz = _share(cells, weights if every else weights[keep], share_tol,
                          *_index_types(len(keep), mesh.n_points),
                          points=mesh.points if gather else None)
    layout = BezierLayout(keep, *shared)
    return layout._replace(arrays=file_arrays(mesh, layout, points=xyz)) if gather else layout


#: Counts up to which the file's connectivity, offsets and ids are Int32 (VTK reads
#: 32- and 64-bit cell arrays alike; ``read_bezier`` widens them).
INT32_MAX = 2 ** 31 - 1


def _index_types(n_cells, n_points):
    """``(cell_type, point_type)``: the dtypes of the file's connectivity and offsets (copy
    ids, at most ``8 n_cells``) and of ``hexmap_point_id`` (mesh point ids)."""
    return (np.int32 if 8 * n_cells <= INT32_MAX else np.int64,
            np.int32 if n_points <= INT32_MAX else np.int64)


def file_arrays(mesh, layout, *, points=None):
    """The arrays of the Bézier file of ``mesh`` and its :class:`BezierLayout` (numpy only;
    new buffers, but the mesh's cell data itself when every cell is written).

    Returns a dict: ``points (q, 3)``, ``cells (k, 8)`` (copy ids; int32 while ``8 k``
    fits, which bounds ``q`` too, else int64), ``weights (q,)``, ``degrees (k, 3)`` uint8 ones,
    ``point_data`` (the mesh's, copied to every copy, and ``hexmap_point_id``: int32
    below 2^31 mesh points) and ``cell_data`` (the kept rows, and ``hexmap_cell_id``, the
    mesh file's id of each written cell, where cells were left out or the mesh's file ids
    are not ``0..n-1``: other cells before or between the hexahedra).  ``points``: the copies' coordinates when the caller has
    them already (the sharing kernel gathers them), else gathered here."""
    keep, copy_cells, copy_point, copy_weight = layout[:4]
    k = len(copy_cells)
    cell_type, point_type = _index_types(k, mesh.n_points)
    every = len(keep) == mesh.n_cells
    # np.take: the rows gathered 3x faster than by indexing
    point_data = _gather(mesh.point_data, copy_point, skip=(WEIGHTS_NAME, POINT_ID_NAME))
    # (bezier_layout's arrays have these types already: no copies)
    point_data[POINT_ID_NAME] = copy_point.astype(point_type, copy=False)
    cell_data = _gather(mesh.cell_data, None if every else keep,
                        skip=(DEGREES_NAME, CELL_ID_NAME))
    if not every or mesh.renumbered:
        # the file's id of each written cell (what the user's viewer shows for the mesh):
        # written where it is not the Bézier file's own cell index
        cell_data[CELL_ID_NAME] = np.asarray(mesh.file_ids, dtype=np.int64)[keep]
    if points is None:
        points = np.take(np.asarray(mesh.points, dtype=np.float64), copy_point, axis=0)
    return {"points": points,
            "cells": copy_cells.astype(cell_type, copy=False),
            "weights": np.ascontiguousarray(copy_weight, dtype=np.float64),
            "degrees": np.ones((k, 3), dtype=np.uint8),
            "point_data": point_data, "cell_data": cell_data}


def bezier_grid(mesh, weights, *, share_tol=1e-12, skip_invalid=False, layout=None):
    """``mesh`` with ``weights`` as a ``vtkUnstructuredGrid`` of rational Bézier hexahedra.

    What :func:`write_bezier` writes, in memory (``vtkmodules`` only, so it also runs in
    ParaView's Python); the parameters are those of :func:`write_bezier` (``layout``
    included).  The grid's
    cell data shares the buffers of ``mesh.cell_data`` when every cell is written (no
    copies): change those arrays and the grid changes with them.

    Returns
    -------
    grid : vtkUnstructuredGrid
    info : dict
        As :func:`write_bezier` returns.
    """
    return _grid(mesh, weights, share_tol, skip_invalid, layout, written=False)


def _grid(mesh, weights, share_tol, skip_invalid, layout, written):
    """:func:`bezier_grid`; ``written=True`` (a grid written at once and dropped, by
    :func:`write_bezier`): VTK takes the cell buffers as they are, int32 included
    (``cells_to_grid(share_cells=True)``), where a grid handed out gets a 64-bit copy."""
    from vtkmodules.util.numpy_support import numpy_to_vtk

    from ._vtk import cells_to_grid

    if layout is None:
        layout = bezier_layout(mesh, weights, share_tol=share_tol, skip_invalid=skip_invalid,
                               gather=True)
    arrays = layout.arrays if layout.arrays is not None else file_arrays(mesh, layout)
    keep, copy_point = layout.keep, layout.copy_point
    cells = arrays["cells"]
    # Every array below is made for the grid: VTK keeps the numpy buffers (no copies).
    ug = cells_to_grid(arrays["points"], cells, VTK_BEZIER_HEXAHEDRON, share=True,
                       share_cells=written)
    pd, cd = ug.GetPointData(), ug.GetCellData()
    _add_arrays(pd, arrays["point_data"])
    rw = numpy_to_vtk(arrays["weights"], deep=False)
    rw.SetName(WEIGHTS_NAME)
    pd.SetRationalWeights(rw)            # the *active* attribute: the only one VTK honours
    _add_arrays(cd, arrays["cell_data"])
    deg = numpy_to_vtk(arrays["degrees"], deep=False)
    deg.SetName(DEGREES_NAME)
    cd.SetHigherOrderDegrees(deg)
    # copy_point is sorted (copies of a point are consecutive): a new point starts where it
    # changes, and a point is split where its first copy has a second
    change = np.ones(len(copy_point) + 1, dtype=bool)
    np.not_equal(copy_point[1:], copy_point[:-1], out=change[1:-1])
    n_used = int(np.count_nonzero(change[:-1])) if len(copy_point) else 0
    n_split = int(np.count_nonzero(change[:-2] & ~change[1:-1]))
    return ug, {"n_cells": int(len(cells)), "n_points": int(len(copy_point)),
                "n_mesh_points": n_used, "n_duplicated": n_split,
                "n_skipped": int(mesh.n_cells - len(keep))}


def read_bezier(path):
    """Read a ``.vtu`` of degree-(1,1,1) VTK_BEZIER_HEXAHEDRON cells back.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    mesh : Mesh
        Its ``rational_weights`` are the weights below (``cell_kind == "rational"``).
        If the file has ``hexmap_point_id`` (written by :func:`write_bezier`), the copies of
        each mesh point are merged back into one point and ``cells`` index the original
        points; otherwise every file point is a mesh point.  Point and cell data are kept,
        except the arrays this module adds (``RationalWeights``, ``HigherOrderDegrees``,
        ``hexmap_point_id``; ``hexmap_cell_id`` stays, if present, and so does
        ``hexmap_point_id``, one per merged point, where cells were left out and the
        points are renumbered).
    weights : (n, 8) float
        The weights of each cell's corners, VTK order (1 where the file has no active
        ``RationalWeights``: a polynomial Bézier cell).

    Raises
    ------
    MeshFileNotFoundError, InvalidArgumentError (not .vtu), MeshFormatError (cells that are
    not 8-point Bézier hexahedra, degrees other than 1).
    """
    from ._paths import existing_file
    from ._vtk import read_dataset

    check_bezier_path(path, "read")
    path = existing_file(path)
    return grid_to_bezier(read_dataset(path), str(path))


def is_bezier(dataset):
    """True when the VTK dataset has rational Bézier hexahedra (VTK type 79) among its
    cells (then :func:`grid_to_bezier` reads it, or says why it cannot)."""
    from ._vtk import cell_types
    if not dataset.IsA("vtkUnstructuredGrid"):     # structured grids, images: never Bézier
        return False
    return bool((cell_types(dataset) == VTK_BEZIER_HEXAHEDRON).any())


def grid_to_bezier(dataset, source=None):
    """:func:`read_bezier` of a ``vtkUnstructuredGrid`` in memory (``vtkmodules`` only).

    Parameters
    ----------
    dataset : vtkUnstructuredGrid
        Degree-1 VTK_BEZIER_HEXAHEDRON cells only.
    source : str, optional
        Named in messages (a file, a ParaView source).

    Returns
    -------
    mesh, weights
        As :func:`read_bezier`.
    """
    from vtkmodules.util.numpy_support import vtk_to_numpy

    from ._vtk import cell_types, dataset_points, vtk_arrays

    where = source or "the dataset"
    ds = dataset
    types = cell_types(ds)
    vcells = ds.GetCells()
    offsets = vtk_to_numpy(vcells.GetOffsetsArray()).astype(np.int64)
    conn = vtk_to_numpy(vcells.GetConnectivityArray()).astype(np.int64)
    if types.size == 0 or not ((types == VTK_BEZIER_HEXAHEDRON).all()
                               and (np.diff(offsets) == 8).all()):
        found = ", ".join(f"{c} of type {t}" for t, c in zip(*np.unique(types, return_counts=True)))
        raise MeshFormatError(f"{where}: expected only 8-point Bézier hexahedra (VTK type 79, "
                              f"degree 1); found cells: {found or 'none'}.")
    cells = conn.reshape(-1, 8)
    vdeg = ds.GetCellData().GetHigherOrderDegrees()
    if vdeg is not None and not (vtk_to_numpy(vdeg) == 1).all():
        raise MeshFormatError(f"{where}: HigherOrderDegrees is not 1 everywhere; hexmap reads "
                              "degree (1, 1, 1) Bézier hexahedra only.")
    vw = ds.GetPointData().GetRationalWeights()
    n_points = ds.GetNumberOfPoints()
    w_points = np.ones(n_points) if vw is None else vtk_to_numpy(vw).astype(np.float64)
    weights = w_points[cells]
    skip_p = {WEIGHTS_NAME, POINT_ID_NAME}
    if vw is not None:
        skip_p.add(vw.GetName())
    all_point_data = vtk_arrays(ds.GetPointData())
    point_data = {k: v for k, v in all_point_data.items() if k not in skip_p}
    cell_data = {k: v for k, v in vtk_arrays(ds.GetCellData()).items() if k != DEGREES_NAME}
    points = dataset_points(ds)
    ids = all_point_data.get(POINT_ID_NAME)
    if ids is not None:
        ids = np.asarray(ids, dtype=np.int64)
        unique, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
        # Merge only when copies of one id agree in position (a file we wrote).
        if np.array_equal(points[first][inverse.ravel()], points):
            points = points[first]
            cells = inverse.ravel()[cells]
            point_data = {k: v[first] for k, v in point_data.items()}
            if not np.array_equal(unique, np.arange(len(unique))):
                # some mesh points are in no written cell (cells left out: skip_invalid),
                # so the points are renumbered: each one's mesh point id stays, as
                # hexmap_cell_id does for the cells
                point_data[POINT_ID_NAME] = unique
    mesh = Mesh(points, cells, point_data=point_data, cell_data=cell_data, source=source,
                rational_weights=weights)
    return mesh, weights

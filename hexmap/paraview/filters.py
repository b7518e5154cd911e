"""What the ParaView filters compute, as functions of plain VTK datasets.

Each function takes and returns ``vtkmodules`` objects and calls the hexmap core; it imports
neither ParaView nor pyvista nor the pip ``vtk`` package, so :mod:`hexmap.paraview.plugin`
calls it inside ParaView's Python and the tests call it with any VTK.

- :func:`check_grid`: :func:`hexmap.check_mesh` as cell arrays and a field-data summary;
- :func:`weights_grid`: :func:`hexmap.assign_weights` as cell arrays, or the rational Bézier
  grid of the weighted cells (:func:`hexmap.io.bezier.bezier_grid`);
- :func:`probe_grid`: :func:`hexmap.sample` of a hex mesh (linear or rational Bézier) at the
  points of any dataset, with ``valid``, ``cell_id`` and ``stu``.
"""

import json

import numpy as np

from hexmap.errors import InvalidArgumentError
from hexmap.io.bezier import VTK_BEZIER_HEXAHEDRON, bezier_grid
from hexmap.io.vtkgrid import (
    VTK_HEXAHEDRON,
    VTK_VOXEL,
    add_arrays,
    as_unstructured,
    cell_types,
    dataset_points,
    grid_to_mesh,
)
from hexmap.mesh.assign import STRATEGIES, THEOREMS, assign_weights
from hexmap.mesh.check import check_mesh
from hexmap.query.locator import Locator
from hexmap.query.transfer import CELL_ID_NAME, VALID_NAME, sample

#: The per-point array of reference coordinates the probe adds (3 components s, t, u).
STU_NAME = "stu"
#: Field data of :func:`check_grid`: the JSON report and its one-line problems.
REPORT_NAME, PROBLEMS_NAME = "hexmap_report", "hexmap_problems"
#: The strategies offered by the Weights filter ("explicit" needs per-cell input).
WEIGHT_STRATEGIES = tuple(s for s in STRATEGIES if s != "explicit")
#: Scalars of the check report copied to field data (ParaView's Information panel).
SUMMARY_KEYS = ("n_cells", "n_config1_cells", "n_config2_cells", "n_nonplanar_cells",
                "n_nonconvex_cells", "n_inverted_cells", "n_degenerate_cells",
                "n_nonplanar_faces", "n_nonmanifold_faces", "n_inconsistent_faces",
                "n_duplicate_points", "max_warp", "min_margin")


def hex_cell_ids(grid):
    """``(n,) int64``: the ids, in ``grid``, of the cells :func:`grid_to_mesh` reads as the
    mesh's hexahedra (in the mesh's cell order)."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    types = cell_types(grid)
    if (types == VTK_BEZIER_HEXAHEDRON).any():
        return np.arange(len(types))
    sizes = np.diff(vtk_to_numpy(grid.GetCells().GetOffsetsArray()).astype(np.int64))
    return np.flatnonzero(((types == VTK_HEXAHEDRON) | (types == VTK_VOXEL)) & (sizes == 8))


def _scatter(values, ids, n_total):
    """``values (n, ...)`` at rows ``ids`` of an ``(n_total, ...)`` array (NaN / -1 elsewhere)."""
    values = np.asarray(values)
    if len(ids) == n_total:
        return values
    kind_float = values.dtype.kind == "f"
    out = np.full((n_total,) + values.shape[1:], np.nan if kind_float else -1,
                  dtype=values.dtype if kind_float or values.dtype.kind == "i" else np.int64)
    out[ids] = values
    return out


def _copy(dataset):
    """A new dataset of ``dataset``'s type sharing its arrays (arrays added to it are its own)."""
    out = dataset.NewInstance()
    out.ShallowCopy(dataset)
    return out


def _string_array(name, lines):
    from vtkmodules.vtkCommonCore import vtkStringArray
    arr = vtkStringArray()
    arr.SetName(name)
    for line in lines:
        arr.InsertNextValue(line)
    return arr


def check_grid(dataset, quality=True, source=None):
    """:func:`hexmap.check_mesh` of a VTK dataset, as a copy of it with the results attached.

    Parameters
    ----------
    dataset : vtkDataSet
        Hexahedra (linear or rational Bézier; other cells are kept and get NaN / -1).
    quality : bool
        Also VTK's ``scaled_jacobian`` and ``volume`` per cell.
    source : str, optional
        Named in messages.

    Returns
    -------
    vtkUnstructuredGrid
        Cell data: ``status`` (:data:`hexmap.cell.geometry.STATUS_NAMES`), ``config1``,
        ``max_warp``, ``min_margin``, ``theorem`` (2: Theorem 2 applies, 3: Theorem 3, 0:
        neither), ``config2_axis``, ``worst_vertex``, ``worst_face``, ``signed_volume``
        (and the quality measures); field data: the scalars of
        :meth:`CheckReport.to_dict` (``n_config1_cells``, ``max_warp``, ...), ``hexmap_ok``,
        ``hexmap_problems`` (one line each) and ``hexmap_report`` (the whole report as JSON).
    """
    grid = as_unstructured(dataset)
    mesh, _ = grid_to_mesh(grid, source)
    report = check_mesh(mesh, quality=quality)
    arrays = report.cell_arrays()           # theorem included: 2, 3 or 0 per cell
    ids = hex_cell_ids(grid)
    out = _copy(grid)
    add_arrays(out.GetCellData(), {k: _scatter(v, ids, grid.GetNumberOfCells())
                                   for k, v in arrays.items()})
    summary = report.to_dict()
    fd = out.GetFieldData()
    add_arrays(fd, {k: np.array([float(summary[k])]) for k in SUMMARY_KEYS})
    add_arrays(fd, {"hexmap_ok": np.array([int(report.ok)], dtype=np.int32)})
    fd.AddArray(_string_array(PROBLEMS_NAME, report.problems or ["none"]))
    fd.AddArray(_string_array(REPORT_NAME, [json.dumps(summary, default=_json_default)]))
    return out


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def weights_grid(dataset, strategy="closest", theorem="auto", bezier=False, source=None):
    """:func:`hexmap.assign_weights` of a VTK dataset.

    Parameters
    ----------
    dataset : vtkDataSet
        Hexahedra (linear or rational Bézier: then its control net is reweighted).
    strategy : {"closest", "unit", "conforming"}
    theorem : {"auto", "2"}
    bezier : bool
        Return the rational Bézier grid of the cells that have weights (VTK 79, active
        ``RationalWeights``) instead of the input with weight arrays.
    source : str, optional
        Named in messages.

    Returns
    -------
    vtkUnstructuredGrid
        ``bezier=False``: a copy of the input with cell data ``weights`` (8 components, VTK
        corner order), ``alpha_beta_gamma`` (3), ``theorem`` (2, 3 or 0), ``valid``, and
        ``face_mismatch`` with ``strategy="conforming"``.  ``bezier=True``: the Bézier
        cells, cell data ``theorem`` and, where cells were left out or the input has
        other cells (the Bézier grid holds the hexahedra only), ``hexmap_cell_id``: each
        Bézier cell's cell id in the input.
    """
    if strategy not in WEIGHT_STRATEGIES:
        raise InvalidArgumentError(f"`strategy` must be one of {WEIGHT_STRATEGIES}; got "
                                   f"{strategy!r}.")
    if theorem not in THEOREMS:
        raise InvalidArgumentError(f"`theorem` must be one of {THEOREMS}; got {theorem!r}.")
    grid = as_unstructured(dataset)
    mesh, _ = grid_to_mesh(grid, source)
    res = assign_weights(mesh, theorem=theorem, strategy=strategy)
    arrays = {"weights": res.weights, "alpha_beta_gamma": res.alpha_beta_gamma,
              "theorem": res.theorem.astype(np.int32), "valid": res.valid.astype(np.int32)}
    if res.cell_face_mismatch is not None:
        arrays["face_mismatch"] = res.cell_face_mismatch
    if bezier:
        if not res.valid.any():
            raise InvalidArgumentError(
                f"{source or 'the input'}: no cell has birational weights (none is in "
                "Configuration 1 or 2), so there is no rational Bézier output; run hexmap "
                "Check to see why.")
        mesh.cell_data["theorem"] = arrays["theorem"]
        out, _ = bezier_grid(mesh, res.weights, skip_invalid=True)
        return out
    ids = hex_cell_ids(grid)
    out = _copy(grid)
    add_arrays(out.GetCellData(), {k: _scatter(v, ids, grid.GetNumberOfCells())
                                   for k, v in arrays.items()})
    return out


#: VTK's ghost array (point and cell data): which cells / points are ghosts, not a field.
GHOST_NAME = "vtkGhostType"
#: Ghost-cell bits whose cells VTK's probe skips: DUPLICATECELL (owned by another piece, a
#: ghost layer) and HIDDENCELL (blanked), vtkDataSetAttributes.
SKIPPED_GHOST_CELLS = 1 | 32


def _owned_cells(mesh, weights):
    """``mesh`` (and ``weights``) without the cells its ghost array marks as duplicate or
    hidden, as VTK's probe skips them, and without the ghost arrays themselves, which say
    which of the source's cells and points are ghosts: sampled onto a probe's points, a
    point array named vtkGhostType would mark those points as ghosts (or replace the probe's
    own ghost array)."""
    from hexmap.mesh.mesh import Mesh
    ghost = mesh.cell_data.get(GHOST_NAME)
    if GHOST_NAME not in mesh.cell_data and GHOST_NAME not in mesh.point_data:
        return mesh, weights
    point_data = {k: v for k, v in mesh.point_data.items() if k != GHOST_NAME}
    cell_data = {k: v for k, v in mesh.cell_data.items() if k != GHOST_NAME}
    keep = np.ones(mesh.n_cells, dtype=bool)
    if ghost is not None:
        keep = (np.asarray(ghost).reshape(mesh.n_cells, -1)[:, 0].astype(np.int64)
                & SKIPPED_GHOST_CELLS) == 0
    if not keep.any():
        raise InvalidArgumentError(
            f"{mesh.source or 'the source'}: every hexahedron is a ghost cell (vtkGhostType "
            "marks it duplicate or hidden), so no point can be probed; probe the piece that "
            "owns the cells, or remove the ghost cells' flags.")
    out = Mesh(mesh.points, mesh.cells[keep], point_data=point_data,
               cell_data={k: np.asarray(v)[keep] for k, v in cell_data.items()},
               source=mesh.source, file_ids=mesh.file_ids[keep])
    return out, None if weights is None else np.asarray(weights)[keep]


def probe_grid(source_data, probe, outside="none", source=None):
    """Exact probe: ``source_data``'s fields at the points of ``probe``.

    The source's own interpolation is used: trilinear for linear hexahedra (the trilinear
    coordinates, by Newton from the closed form, as VTK interpolates a VTK_HEXAHEDRON), the
    rational basis at the closed-form coordinates for rational Bézier hexahedra (as VTK
    draws a VTK_BEZIER_HEXAHEDRON with its ``RationalWeights``).

    Parameters
    ----------
    source_data : vtkDataSet
        Hexahedra, linear or rational Bézier: exact in Configurations 1 and 2, the
        trilinear fallback elsewhere (``exact`` 0 there, :class:`hexmap.Locator`).  Ghost
        cells marked duplicate or hidden (``vtkGhostType``) are skipped, as VTK's probe
        skips them: a point only they contain is outside.
    probe : vtkDataSet
        Any dataset; its points are probed (a line, a plane, a point cloud, a mesh).
    outside : {"none", "nearest", "error"}
        Points inside no cell: NaN fields (``valid`` 0); the nearest cell's clamped values;
        or an error (:meth:`hexmap.Locator.locate`).
    source : str, optional
        Named in messages.

    Returns
    -------
    vtkDataSet
        A copy of ``probe`` (same type) with point data: every point and cell array of the
        source (float64, NaN outside; integer cell arrays keep their type, 0 outside;
        one named as an added array comes as ``source_<name>``; VTK's ghost array
        ``vtkGhostType`` is not a field and is left out), ``valid`` (uint8, 1
        inside), ``cell_id`` (int64, the source's cell id, other cells counted, as ParaView
        numbers them; -1 outside) and ``stu`` (3 components: the reference coordinates in
        the cell).
    """
    mesh, weights = grid_to_mesh(source_data, source)
    mesh, weights = _owned_cells(mesh, weights)
    coords = "trilinear" if weights is None else "birational"
    pts = dataset_points(probe)
    loc = Locator(mesh, weights=weights)
    # "stu" is the probe's own array: a source field of that name (a dataset hexmap
    # sampled or located before) was replaced by it, as "exact" would have been
    result = sample(mesh, pts, coords=coords, outside=outside, locator=loc,
                    reserved=(STU_NAME,))
    result[CELL_ID_NAME] = mesh.file_cell_ids(result[CELL_ID_NAME])   # the source's own ids
    _, stu = loc.locate(pts, coords=coords, outside=outside)
    out = _copy(probe)
    pd = out.GetPointData()
    add_arrays(pd, result)
    add_arrays(pd, {STU_NAME: stu})
    arr = pd.GetArray(STU_NAME)
    for i, name in enumerate("stu"):
        arr.SetComponentName(i, name)
    pd.SetActiveScalars(next(iter(mesh.point_data), VALID_NAME))
    return out


def deform_grid(obj, source_lattice, target_lattice, inverse=False, outside="keep",
                source=None):
    """Free-form deformation of ``obj``'s points through a lattice pair, exact inverse.

    Parameters
    ----------
    obj : vtkDataSet
        The object (a surface, a volume mesh, a point cloud); image data and rectilinear
        grids come back as unstructured grids (their points move).
    source_lattice, target_lattice : vtkDataSet
        Hexahedral lattices with the same cells (the target is the source with moved
        points), both with planar faces; their ``weights`` cell data is used when it is
        birational (:class:`hexmap.Deformation`).
    inverse : bool
        Map a deformed object back, target -> source, exactly.
    outside : {"keep", "error"}
        Points outside the lattice stay where they are, or raise.
    source : str, optional
        Named in messages.

    Returns
    -------
    vtkDataSet
        A copy of ``obj`` with moved points and a point array ``hexmap_cell_id`` (the
        lattice cell of each point, -1 outside); its arrays are kept, its surface normals
        transformed as ``hexmap deform`` does (:func:`hexmap.io.objects.transform_normals`).
    """
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkPointSet

    from hexmap.query.deform import Deformation
    src, _ = grid_to_mesh(source_lattice, "the source lattice")
    dst, _ = grid_to_mesh(target_lattice, "the target lattice")
    ffd = Deformation(src, dst)
    pts = dataset_points(obj)
    report = {}
    moved = (ffd.inverse if inverse else ffd.forward)(pts, outside=outside, report=report)
    out = _copy(obj) if isinstance(obj, vtkPointSet) else as_unstructured(obj)
    if out is obj:
        out = _copy(obj)
    vpts = vtkPoints()
    vpts.SetData(numpy_to_vtk(np.ascontiguousarray(moved, dtype=np.float64), deep=True))
    out.SetPoints(vpts)
    # a surface's normals, copied, were the old surface's (ParaView shades with them)
    from hexmap.io.objects import transform_normals
    transform_normals(obj, out, ffd, inverse)
    add_arrays(out.GetPointData(), {"hexmap_cell_id": np.asarray(report["cell_ids"])})
    return out

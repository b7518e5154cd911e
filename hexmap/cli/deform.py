"""``hexmap deform OBJECT --lattice SRC --to DST -o OUT``: free-form deformation, exact inverse.

Every point of OBJECT (a surface or volume mesh in any format pyvista reads — .vtp .vtu
.vtk .vts .stl .ply .obj .msh ... — or a point cloud .csv/.npy) is located in the source
lattice SRC (cell and closed-form ``stu``) and mapped through the same cell of the deformed
lattice DST (same cells, points moved; typically both written by ``hexmap lattice``).
``--inverse`` maps a deformed object back exactly through DST's closed-form inverse.  The
object's cells and point/cell data are kept (surface normals — the active normals, arrays
named ``Normals`` — are transformed by the inverse transpose of the deformation's
Jacobian, so they stay normal; cell normals become the moved faces' own, on that
side); a volume mesh is checked for cells the
deformation inverted (``--strict`` refuses to write them).  .csv/.npy objects are streamed
(``--chunk-size`` points at a time).  Exit codes: 0 done, 1 points outside the lattice
(kept in place) or inverted cells, 2 could not run (including lattices with cells outside
Configuration 1, named in the message).
"""

import time
from pathlib import Path

import numpy as np

from hexmap.io.objects import (
    check_object_output,
    object_format_known,
    read_object,
    transform_normals,
    volume_blocks,
    write_object,
)
from hexmap.io.objects import plot_deformation as plot

from ._common import add_chunk_size, add_common, distinct_outputs, dump_json, guard_output, info

_POINT_IN = (".csv", ".npy")
_POINT_OUT = (".csv", ".npy", ".vtp")
#: Face mismatch (log weight) above which the deformation's jumps across lattice faces are
#: worth a note: beyond round-off of logs of O(1) weights.
MISMATCH_NOTE = 1e-9


def add_arguments(parser):
    parser.add_argument("object", metavar="OBJECT",
                        help="object to deform: a mesh or surface file, or points (.csv, .npy)")
    parser.add_argument("--lattice", required=True, metavar="SRC",
                        help="source lattice (hex mesh, e.g. written by hexmap lattice)")
    parser.add_argument("--to", required=True, metavar="DST",
                        help="deformed lattice: SRC's cells with moved points")
    parser.add_argument("-o", "--output", required=True, metavar="OUT",
                        help="deformed object: same kind of file as OBJECT (a mesh may also be "
                             "written as .csv/.npy/.vtp points with its point data)")
    parser.add_argument("--inverse", action="store_true",
                        help="map a deformed OBJECT back (DST -> SRC) exactly")
    parser.add_argument("--outside", choices=("keep", "error"), default="keep",
                        help="points outside the lattice: leave them where they are (keep, "
                             "default; exit code 1) or fail (error)")
    parser.add_argument("--strict", action="store_true",
                        help="refuse to write a volume mesh with cells the deformation "
                             "inverted (exit code 1)")
    parser.add_argument("--plot", metavar="OUT.png",
                        help="render the object and the lattice before and after (off-screen)")
    add_chunk_size(parser)
    add_common(parser)


def _lattice(path):
    import hexmap
    mesh = hexmap.read(path)
    if mesh.other_cells:
        mesh = mesh.__class__(mesh.points, mesh.cells, point_data=mesh.point_data,
                              cell_data=mesh.cell_data, structured_shape=mesh.structured_shape,
                              source=mesh.source)
    return mesh


def run(args):
    import hexmap
    from hexmap.errors import InvalidArgumentError
    from hexmap.query.deform import inverted_cells

    inputs = (args.object, args.lattice, args.to)
    guard_output(args.output, *inputs)
    guard_output(args.plot, *inputs, what="--plot")
    distinct_outputs(("-o", args.output), ("--plot", args.plot))
    if args.plot and not args.plot.lower().endswith(".png"):
        raise InvalidArgumentError(f"--plot {args.plot}: give a .png file name.")
    in_suffix, out_suffix = Path(args.object).suffix.lower(), Path(args.output).suffix.lower()
    if in_suffix in _POINT_IN and out_suffix not in _POINT_OUT:
        raise InvalidArgumentError(f"-o {args.output}: points ({in_suffix}) are written as "
                                   f"points: give a {', '.join(_POINT_OUT)} output.")
    if out_suffix in (".vti", ".vtr"):
        raise InvalidArgumentError(f"-o {args.output}: a deformed grid is no longer regular; "
                                   "write it as .vts (structured grid) or .vtu.")
    if in_suffix not in _POINT_IN and out_suffix not in _POINT_OUT and \
            not object_format_known(args.output):
        raise InvalidArgumentError(f"-o {args.output}: unknown output format "
                                   f"{out_suffix or '(no extension)'!r}; write the object as "
                                   ".vtu, .vtk (any object), .vtp (surfaces) or as points "
                                   f"({', '.join(_POINT_OUT)}).")
    if in_suffix not in _POINT_IN:      # read first: its kind decides what OUT can hold
        ds = read_object(args.object)
        if not _as_points(out_suffix, ds):
            check_object_output(args.output, ds, what="-o")
    t0 = time.perf_counter()
    src, dst = _lattice(args.lattice), _lattice(args.to)
    deformation = hexmap.Deformation(src, dst)
    t_setup = time.perf_counter() - t0
    step = deformation.inverse if args.inverse else deformation.forward
    direction = f"{args.to} -> {args.lattice}" if args.inverse else \
        f"{args.lattice} -> {args.to}"
    report = {"object": args.object, "output": args.output, "lattice": args.lattice,
              "to": args.to, "inverse": args.inverse, "outside_policy": args.outside,
              "lattice_cells": deformation.n_cells,
              "max_face_mismatch": deformation.face_mismatch, "renamed_stale": {},
              "dropped": {"point_data": [], "cell_data": []}}
    t1 = time.perf_counter()
    before_ds = after_ds = None
    if in_suffix in _POINT_IN:
        n_points, n_outside, report["normals_transformed"] = _stream_points(
            args, step, inputs, deformation)
        inverted = {}
    else:
        part = {}
        moved = step(np.asarray(ds.points, dtype=np.float64), outside="keep", report=part)
        n_points, n_outside = part["points"], part["outside"]
        if args.outside == "error" and n_outside:
            _outside_error(args, int(np.flatnonzero(part["cell_ids"] < 0)[0]), ds.points)
        inverted = {}
        before = np.asarray(ds.points, dtype=np.float64)
        blocks = volume_blocks(ds)     # (the cells' connectivity: once)
        for name, conn, ids in blocks:
            bad = inverted_cells(before, moved, [(name, conn)]).get(name, [])
            if len(bad):             # voxels, hexahedra and Bézier hexahedra: one name
                inverted[name] = np.sort(np.r_[inverted.get(name, []), ids[bad]]).astype(
                    np.int64)
        out = ds.copy()
        out.points = moved
        out, rational = _bezier_to_linear(out)
        if blocks:
            report["renamed_stale"] = _keep_stale_as_before(out)
            report["renamed_stale"].update(rational)
        normals, cell_normals = transform_normals(ds, out, deformation, args.inverse)
        report["normals_transformed"] = normals
        report["cell_normals_transformed"] = cell_normals
        if args.strict and inverted:
            _report_inverted(args, inverted)
            info(args, f"--strict: not written ({args.output})")
            report.update(points=n_points, outside=n_outside, written=False,
                          n_inverted_cells={k: len(v) for k, v in inverted.items()},
                          inverted_cells={k: v[:100] for k, v in inverted.items()},
                          seconds={"lattices": t_setup,
                                   "deform_and_io": time.perf_counter() - t1})
            if args.json:
                dump_json(report)
            return 1
        if _as_points(out_suffix, ds):
            from hexmap.io import write_points
            # out's point data: the transformed normals (ds's were written, untransformed)
            write_points(args.output, moved, {k: np.asarray(v) for k, v in
                                              out.point_data.items()}, protect=inputs)
        else:
            write_object(args.output, out, protect=inputs)
            report["dropped"] = _dropped_arrays(args.output, out)
        before_ds, after_ds = ds, out
    t_map = time.perf_counter() - t1
    if args.plot:
        if before_ds is None:
            import pyvista as pv

            from hexmap.io import read_points
            # deformed again in memory: OUT is not there yet (every output of the command
            # appears together, at its end), and a plot shows the whole cloud anyway
            points = read_points(args.object)
            before_ds = pv.PolyData(points)
            after_ds = pv.PolyData(step(points, outside="keep"))
        plot(args.plot, before_ds, after_ds, src, dst, inverse=args.inverse, protect=inputs)
    report.update(points=n_points, outside=n_outside, written=True,
                  n_inverted_cells={k: len(v) for k, v in inverted.items()},
                  inverted_cells={k: v[:100] for k, v in inverted.items()},
                  seconds={"lattices": t_setup, "deform_and_io": t_map})
    if args.json:
        dump_json(report)
    if inverted:
        _report_inverted(args, inverted)
    for where, names in report.get("dropped", {}).items():
        if names:
            info(args, f"warning: the format of {args.output} keeps no "
                       f"{where.replace('_', ' ')}; not written: {', '.join(names)} (write "
                       ".vtu or .vtk to keep them)")
    if report["renamed_stale"]:
        info(args, "note: arrays of the old geometry kept as before_<name> (stale on the "
                   f"moved points): {', '.join(report['renamed_stale'])}")
    jump = max(deformation.face_mismatch.values())
    if jump > MISMATCH_NOTE:
        info(args, f"note: the lattices' weights disagree across shared faces by up to {jump:.1e} "
                   "(log): the deformation jumps slightly across lattice faces; plane "
                   "lattices (hexmap lattice) have none")
    info(args, f"deformed {n_points - n_outside} of {n_points} points ({direction})"
               + (f"; {n_outside} outside the lattice, kept in place" if n_outside else "")
               + f" in {t_map:.3f} s (lattices {t_setup:.3f} s); wrote {args.output}"
               + (f" and {args.plot}" if args.plot else ""))
    return 1 if n_outside or inverted else 0


def _bezier_to_linear(out):
    """``out`` with its 8-point rational Bézier hexahedra (VTK type 79 of degree 1, as
    ``hexmap weights --bezier`` writes them) made linear hexahedra, as :meth:`hexmap.Mesh.moved`
    does: their ``RationalWeights`` are birational weights of the cells before the
    deformation, which would give the moved control points another map than the deformed
    cells'; they are kept as point data ``before_RationalWeights`` (no longer the active
    rational weights) and ``HigherOrderDegrees``, which only Bézier cells read, is dropped.
    Returns ``(grid, {"RationalWeights": new name} or {})``."""
    import pyvista as pv
    if not isinstance(out, pv.UnstructuredGrid):
        return out, {}
    types = np.asarray(out.celltypes)
    bezier = types == 79
    from vtkmodules.util.numpy_support import vtk_to_numpy
    offsets = vtk_to_numpy(out.GetCells().GetOffsetsArray())    # any pyvista version
    if not bezier.any() or (np.diff(offsets)[bezier] != 8).any():
        return out, {}                   # none, or higher-degree cells: left as they are
    from hexmap.mesh.mesh import before_name
    grid = pv.UnstructuredGrid(out.cells, np.where(bezier, 12, types).astype(np.uint8),
                               out.points)
    grid.copy_attributes(out)
    weights = out.GetPointData().GetRationalWeights()
    renamed = {}
    if weights is not None and weights.GetName():
        name = weights.GetName()
        new = before_name(name, grid.point_data.keys())
        grid.point_data[new] = grid.point_data.pop(name)
        renamed[name] = new
    if "HigherOrderDegrees" in grid.cell_data and not (np.asarray(grid.celltypes) >= 68).any():
        grid.cell_data.pop("HigherOrderDegrees")      # no Lagrange or Bézier cell left
    return grid, renamed


#: Surface formats pyvista writes without any point or cell arrays.
_NO_DATA_SURFACES = (".stl", ".obj", ".ply")
#: ... except the active point normals, which these write as the file's vertex normals.
_NORMALS_SURFACES = (".obj", ".ply")


def _dropped_arrays(output, out):
    """``{"point_data": [names], "cell_data": [names]}``: the arrays of the deformed object
    ``out`` that the format of ``output`` does not keep (meshio's writers of Abaqus, medit,
    SU2, ... and pyvista's STL / OBJ / PLY writers drop them without a word), so that the
    run says so, as ``hexmap fix`` does."""
    from hexmap.io import WRITE_FORMATS, keeps_data
    suffix = Path(output).suffix.lower()
    if suffix in _NO_DATA_SURFACES:
        keep_points = keep_cells = False
    elif suffix in WRITE_FORMATS:
        keep_points, keep_cells = keeps_data(output)
    else:
        keep_points = keep_cells = True
    hidden = ["vtkOriginalPointIds", "vtkOriginalCellIds"]
    if suffix in _NORMALS_SURFACES and out.point_data.active_normals_name:
        hidden.append(out.point_data.active_normals_name)   # written as the file's normals
    return {"point_data": [] if keep_points else sorted(k for k in out.point_data.keys()
                                                        if k not in hidden),
            "cell_data": [] if keep_cells else sorted(k for k in out.cell_data.keys()
                                                      if k not in hidden)}


def _as_points(out_suffix, ds):
    """Whether the deformed object ``ds`` is written as points (.csv, .npy; .vtp unless it
    is a surface)."""
    return out_suffix in _POINT_OUT and not (out_suffix == ".vtp" and
                                             type(ds).__name__ == "PolyData")


def _keep_stale_as_before(out):
    """Rename the cell arrays of ``out`` (a volume mesh) that described the geometry before
    the deformation (``hexmap check -o``, ``weights``, ``planarize`` output:
    :data:`hexmap.mesh.mesh.GEOMETRY_CELL_ARRAYS`) to ``before_<name>``, as
    :meth:`hexmap.Mesh.moved` does; returns ``{name: new name}``."""
    from hexmap.mesh.mesh import GEOMETRY_CELL_ARRAYS, before_name
    renamed = {}
    for name in GEOMETRY_CELL_ARRAYS:
        if name in out.cell_data.keys():
            new = before_name(name, out.cell_data.keys())
            out.cell_data[new] = out.cell_data.pop(name)
            renamed[name] = new
    return renamed


def _report_inverted(args, inverted):
    for name, ids in inverted.items():
        info(args, f"warning: {len(ids)} {name} cell(s) inverted by the deformation (first "
                   f"ids: {ids[:10].tolist()}); use a finer lattice or a smaller edit")


def _outside_error(args, row, points, offset=0):
    """``--outside error``: the first point outside the lattice, named with the CLI's flags."""
    from hexmap.errors import InvalidArgumentError
    lattice = args.to if args.inverse else args.lattice
    raise InvalidArgumentError(
        f"{args.object}: point {offset + row} {np.asarray(points[row]).tolist()} is outside the "
        f"lattice {lattice}; use --outside keep to leave such points where they are, or a "
        "larger lattice (hexmap lattice --padding).")


def _normals_columns(columns):
    """``{name: (column names)}`` of a point cloud's normals: the three columns
    ``Normals_0..2`` (any case) that hexmap writes for a surface's ``Normals`` array, or a
    structured ``.npy`` field ``Normals`` of 3 components."""
    found = {}
    for name, values in columns.items():
        if name.lower() == "normals" and np.ndim(values) == 2 and np.shape(values)[1] == 3:
            found[name] = (name,)
    for name in columns:
        if name.lower().endswith("_0") and name[:-2].lower() == "normals":
            parts = tuple(name[:-1] + str(i) for i in range(3))
            if all(p in columns and np.ndim(columns[p]) == 1 for p in parts) and \
                    name[:-2] + "_3" not in columns:
                found[name[:-2]] = parts
    return found


def _stream_points(args, step, inputs, deformation):
    """Deform a .csv/.npy point cloud chunk by chunk; returns (points, outside, the names of
    the normals transformed).  The file's other columns (a CSV header's, a structured
    .npy's fields) come along unchanged, but normals (:func:`_normals_columns`: what a
    surface written as points holds) are transformed by ``J^-T`` as a surface's are."""
    from hexmap.io import PointsWriter, iter_points
    _, chunks = iter_points(args.object, args.chunk_size, columns=True)
    total = outside = 0
    names = []
    with PointsWriter(args.output, protect=inputs) as out:
        for pts, columns in chunks:
            part = {}
            moved = step(pts, outside="keep", report=part)
            if args.outside == "error" and part["outside"]:
                first = int(np.flatnonzero(part["cell_ids"] < 0)[0])
                _outside_error(args, first, pts, offset=total)
            found = _normals_columns(columns)
            if found:
                columns = dict(columns)
                for parts in found.values():
                    old = [np.asarray(columns[p]) for p in parts]
                    n = old[0] if len(parts) == 1 else np.stack(old, axis=1)
                    new = deformation.transform_normals(pts, n.astype(np.float64),
                                                        inverse=args.inverse)
                    for i, p in enumerate(parts):
                        columns[p] = (new if len(parts) == 1 else new[:, i]).astype(old[i].dtype)
            names = sorted(found)
            out.write(moved, columns)
            total += part["points"]
            outside += part["outside"]
    return total, outside, names

"""``hexmap transfer SOURCE TARGET -o OUT``: sample a mesh's fields at another's points.

SOURCE is a hexahedral mesh with point and/or cell data.  TARGET is a mesh (its points;
.vtu/.vts/.vtk/.vti/.vtr/.msh/...), a point cloud (.csv/.npy/.vtp) or a surface
(.vtp/.stl/.ply/.obj: its vertices).  Point data are interpolated the way the source's cells
mean them (``--coords source``, the default: trilinear for linear hexahedra, rational for
rational Bézier ones; ``birational`` / ``trilinear`` force one); cell data (``--cell-fields``,
none unless asked) are taken from the containing cell.  OUT gets them as point data plus
``valid`` (1 inside the source), ``cell_id`` (the source cell, -1 none), ``exact`` (1 where
that cell has a closed-form inverse) and, with ``--outside nearest``, ``distance``.  A source field with one of those names (or x, y, z in a
.csv/.npy OUT, or a TARGET cell array's name in a mesh OUT) is written as ``source_<name>``,
a TARGET point array the output replaces as ``target_<name>``; stderr says so.  A mesh TARGET
is written as a mesh (OUT .vtu/.vts/.vtk/...) or, with a .csv/.npy/.vtp OUT, as its points;
a .vti/.vtr TARGET with an OUT of the same extension is written as the same image /
rectilinear grid; a surface TARGET's polygons are kept in a .vtp/.vtu OUT.  A .npy/.csv
TARGET with a .npy/.csv OUT is streamed in bounded memory (as ``hexmap locate``).  Exit codes
as for ``hexmap locate``.
"""

import time
from pathlib import Path

import numpy as np

from ._common import (
    add_common,
    dump_json,
    guard_output,
    info,
    keeps_point_data,
    known_points,
    read_ahead,
    structured_output,
)
from .locate import (
    Timer,
    add_locate_options,
    build_locator,
    fallback_cells,
    ignored_cells,
    located_counts,
    open_progress,
    outside_error,
    relaxed_warning,
    surface_note,
    suspect_cells,
)

#: TARGET files read as points (not as a mesh), and the OUT files written as points.
_POINT_FORMATS = (".csv", ".npy", ".vtp", ".stl", ".ply", ".obj")
_POINT_OUTPUTS = (".csv", ".npy", ".vtp")
#: Cell data of this name and 8 components (``hexmap weights``' output) is no field.
_WEIGHTS_NAME = "weights"


def _names(text):
    if text is None:
        return None
    return [n for n in text.split(",") if n] if text else []


def _cell_names(text, source, weights_field):
    """``--cell-fields``: none by default, ``all`` every cell array but the cells' weights
    (the ``--weights`` array, an 8-component ``weights``): they describe the source's cells,
    not a field to carry to points."""
    if text is None:
        return []
    if text.strip().lower() == "all":
        return [n for n, v in source.cell_data.items() if n != weights_field and not (
            n == _WEIGHTS_NAME and np.asarray(v).reshape(len(v), -1).shape[1] == 8)]
    return _names(text)


def add_arguments(parser):
    parser.add_argument("source", metavar="SOURCE", help="hexahedral mesh with the fields")
    parser.add_argument("target", metavar="TARGET",
                        help="mesh, point cloud (.csv, .npy, .vtp) or surface (.vtp, .stl, "
                             ".ply, .obj) to sample at")
    parser.add_argument("-o", "--output", metavar="OUT", required=True,
                        help="output: a mesh file for a mesh TARGET (a .vti/.vtr TARGET may be "
                             "written as the same kind of grid), or .csv/.npy/.vtp points "
                             "(.vtu too for a point or surface TARGET; a surface's polygons "
                             "are kept in a .vtp/.vtu)")
    parser.add_argument("--fields", metavar="A,B",
                        help="point data arrays to transfer (default: all; '' for none)")
    parser.add_argument("--cell-fields", metavar="A,B|all",
                        help="cell data arrays to transfer, as point data from the containing "
                             "cell (default: none; 'all': every one but the cells' weights); "
                             "integer arrays stay integer (0 outside)")
    add_locate_options(parser, verb="transfer")
    add_common(parser)


def _say_renamed(args, renamed, target_renamed):
    for old, new in renamed.items():
        info(args, f"transfer: source field {old!r} written as {new!r} ({old!r} is a name the "
                   "output uses)")
    for old, new in target_renamed.items():
        info(args, f"transfer: target point array {old!r} written as {new!r} (a sampled "
                   f"field is named {old!r})")


def _coords_note(args, source, point_fields):
    """The interpolation the run uses, said once when point data are interpolated."""
    if not point_fields:
        return
    why = {"source": f"the source's own ({source.cell_kind} hexahedra)",
           "birational": "--coords birational", "trilinear": "--coords trilinear"}
    basis = "trilinear" if args.coords == "trilinear" else "rational (birational coordinates)"
    info(args, f"point data interpolated {basis}: {why[args.coords_option]}")


def run(args):
    """A point-cloud TARGET (.npy, .csv) written as points (.npy, .csv) is streamed chunk by
    chunk in bounded memory; a mesh TARGET written as points streams its output; a .vtp TARGET
    is read whole and a .vtp OUT written whole; a mesh OUT is written at once."""
    import hexmap
    from hexmap.errors import InvalidArgumentError
    from hexmap.io import PointsWriter, write_like
    from hexmap.io._points import open_points
    from hexmap.query.transfer import (
        CELL_ID_NAME,
        DISTANCE_NAME,
        EXACT_NAME,
        VALID_NAME,
        merge_point_data,
        resolve_coords,
        sample,
    )

    guard_output(args.output, args.source, args.target)
    if args.dask is not None:
        return run_dask(args)
    as_points = Path(args.target).suffix.lower() in _POINT_FORMATS
    out_suffix = Path(args.output).suffix.lower()
    out_points = out_suffix in _POINT_OUTPUTS or (as_points and out_suffix == ".vtu")
    # the policy sample() gets (points outside are reported per point in a point output)
    policy = "none" if args.outside == "error" and out_points else args.outside
    # with "none" sample() takes the Locator's chunks in spatial order (iter_chunks): no
    # scatter back to input order, no per-point flags pass (the notice's kernels)
    args.spatial_chunks = policy == "none"
    if as_points and not out_points:
        raise InvalidArgumentError(f"-o {args.output}: a point-cloud or surface TARGET is "
                                   f"written as points; give a {', '.join(_POINT_OUTPUTS)} or "
                                   ".vtu file.")
    t_suffix = Path(args.target).suffix.lower()
    if not out_points and not (t_suffix in (".vti", ".vtr") and out_suffix == t_suffix):
        # a mesh OUT: refused before any work where its format drops point data (.inp, ...)
        keeps_point_data(args.output, product="the sampled fields")
    timer = Timer()
    polygons = None
    with timer("index"):
        bound = known_points(args.target) if as_points else None   # or a CSV's line bound
        read_ahead(args, "transfer", (args.source, args.target), bound)
        source = hexmap.read(args.source)
        if as_points:
            target = None
            n_points, chunks, polygons = open_points(args.target, args.chunk_size)
        else:
            target = hexmap.read(args.target)
            if not out_points:          # a .vts OUT of a target that is no structured grid
                structured_output(args.output, target)
            n_points, size = target.n_points, args.chunk_size
            chunks = (target.points[a:a + size] for a in range(0, max(n_points, 1), size))
        weights_field = args.weights
        cell_fields = _cell_names(args.cell_fields, source, weights_field)
        info(args, f"{args.source}: {source.n_cells} {source.cell_kind} hexahedra"
                   f"{ignored_cells(source)}, fields "
                   f"{sorted(source.point_data)} / cell {sorted(source.cell_data)}; "
                   f"{args.target}: "
                   + (f"{n_points} points" if n_points is not None else "points streamed from CSV")
                   + surface_note(polygons, args.output))
        names = _names(args.fields)
        args.coords_option = args.coords
        args.coords = resolve_coords(source, args.coords)
        args.point_fields = bool(source.point_data if names is None else names)
        _coords_note(args, source, args.point_fields)
        args.cell_fields = bool(cell_fields)            # which kernels the run will call
        # a streamed CSV's count is not known yet: its lines bound it (the notice then asks
        # only for the kernels the run calls, and a small run imports none)
        loc = build_locator(args, source, args.source, verb="transfer",
                            n_points=n_points if n_points is not None else bound)
        suspect = suspect_cells(args, loc)
    protect = (args.source, args.target)
    # Names the output uses besides the fields: a source field of such a name is renamed.
    reserved = ("x", "y", "z") if out_suffix in (".csv", ".npy") else ()
    if target is not None and not out_points:
        reserved += tuple(target.cell_data)             # no point array named as a cell one
    counts = {"points": 0, "found": 0, "assigned": 0, "unconverged": 0, "approximate": 0,
              "suspect": 0}
    fields, renamed, target_renamed = None, {}, {}
    bar = open_progress(args, n_points, args.target, "transfer")

    def transfer(points, done=0):
        newton = {}
        result = sample(source, points, point_data=_names(args.fields), cell_data=cell_fields,
                        coords=args.coords, outside=policy, locator=loc,
                        chunk_size=args.chunk_size, progress=lambda d: bar(done + d),
                        report=newton, reserved=reserved)
        counts["unconverged"] += newton["unconverged"]
        counts["approximate"] += newton["approximate"]
        renamed.update(newton["renamed"])
        valid = result[VALID_NAME].astype(bool)
        if policy != args.outside and not valid.all():
            first = int(np.flatnonzero(~valid)[0])
            raise outside_error(done + first, points[first])
        counts["points"] += len(points)
        counts["found"] += int(valid.sum())
        cid = result[CELL_ID_NAME]
        counts["assigned"] += int((cid >= 0).sum())
        if suspect is not None:
            counts["suspect"] += int(suspect[cid[cid >= 0]].sum())
        result[CELL_ID_NAME] = source.file_cell_ids(cid)    # written: the file's cell ids
        return result

    try:
        if out_points:
            with PointsWriter(args.output, protect=protect, compression=args.compression,
                              polygons=polygons) as out:
                for points in timer.chunks(chunks):
                    with timer("transfer"):
                        result = transfer(points, counts["points"])
                    with timer("write"):
                        out.write(points, result)
                    fields = fields or list(result)
                closing = time.perf_counter()
            timer.seconds["write"] = timer.seconds.get("write", 0.0) + time.perf_counter() - closing
        else:
            with timer("transfer"):
                result = transfer(target.points)
            fields = list(result)
            with timer("write"):
                merged, target_renamed = merge_point_data(target.point_data, result)
                like = Path(args.target).suffix.lower() in (".vti", ".vtr")
                if like and out_suffix == Path(args.target).suffix.lower():
                    # An image / rectilinear TARGET comes back as the same kind of grid.
                    write_like(args.output, args.target, merged, protect=protect)
                else:
                    hexmap.write(args.output, target.copy(point_data=merged),
                                 overwrite_protect=protect, compression=args.compression)
    finally:
        bar.close()
    _say_renamed(args, renamed, target_renamed)
    sec = timer.seconds
    k = counts["points"]
    added = (VALID_NAME, CELL_ID_NAME, EXACT_NAME, DISTANCE_NAME)
    report = {"points": k, "found": counts["found"],
              "nearest": counts["assigned"] - counts["found"], "outside": k - counts["assigned"],
              "unconverged": counts["unconverged"],
              "exact": counts["assigned"] - counts["approximate"],
              "approximate": counts["approximate"], "fallback_cells": fallback_cells(loc),
              "fields": [n for n in fields if n not in added],
              "renamed": {"source": renamed, "target": target_renamed},
              "source": args.source, "target": args.target, "output": args.output,
              "coords": args.coords, "coords_option": args.coords_option,
              "source_cells": source.cell_kind, "outside_policy": args.outside,
              "seconds": {"read_and_index": sec.get("index", 0.0) + sec.get("read", 0.0),
                          "transfer": sec.get("transfer", 0.0), "write": sec.get("write", 0.0)}}
    if args.json:
        dump_json(report)
    info(args, f"sampled {len(report['fields'])} field(s) at {k} points: "
               f"{report['found']} inside, {report['outside']} outside"
               + _counts(report, args.source)
               + f" in {report['seconds']['transfer']:.3f} s; wrote {args.output}")
    relaxed_warning(args, suspect, counts["suspect"])
    return 1 if report["outside"] or report["unconverged"] else 0


def _counts(report, source_path):
    return located_counts(report, source_path, nearest="from the nearest cell",
                          unconverged="where Newton did not converge", outside=False)


def run_dask(args):
    """``--dask``: sample at .npy / .zarr points chunk by chunk, written as the in-memory
    path writes a .npy (x, y, z, the fields, valid, cell_id) or as a Zarr group."""
    import hexmap
    from hexmap.query import dask as hdask
    from hexmap.query.transfer import (
        CELL_ID_NAME,
        DISTANCE_NAME,
        EXACT_NAME,
        VALID_NAME,
        resolve_coords,
    )

    from . import _dask
    from ._common import tolerances, weights_option
    from .locate import _dask_outside, file_cell_ids
    _dask.check_paths(args.target, args.output)
    _dask_outside(args)
    t0 = time.perf_counter()
    source = hexmap.read(args.source)
    weights = weights_option(args.weights, source)
    cell_fields = _cell_names(args.cell_fields, source, args.weights)
    coords = resolve_coords(source, args.coords)
    points = _dask.read_points(args.target, args.chunk_size)
    lazy = {}
    fields = hdask.sample(source, points, point_data=_names(args.fields), cell_data=cell_fields,
                          coords=coords, outside=args.outside, weights=weights,
                          tol=tolerances(args), strict=args.strict, reserved=("x", "y", "z"),
                          report=lazy)
    _say_renamed(args, lazy["renamed"], {})
    counts = _dask.located_reductions(fields[VALID_NAME], fields[CELL_ID_NAME],
                                      fields[EXACT_NAME], unconverged=lazy["unconverged"],
                                      locator=lazy["locator_info"])
    fields[CELL_ID_NAME] = file_cell_ids(source, fields[CELL_ID_NAME])
    with _dask.scheduler(args.dask):
        got = _dask.write(args.output, _dask.columns(points, fields), reductions=counts,
                          protect=(args.source, args.target))
    seconds = time.perf_counter() - t0
    k = int(points.shape[0])
    found = int(got["found"])
    added = (VALID_NAME, CELL_ID_NAME, EXACT_NAME, DISTANCE_NAME)
    # the keys of the in-memory run's report
    report = {**_dask.located_report(got, k), "unconverged": int(got["unconverged"]),
              "fallback_cells": got["locator"]["fallback_cells"],
              "fields": [n for n in fields if n not in added],
              "renamed": {"source": lazy["renamed"], "target": {}},
              "source": args.source, "target": args.target, "output": args.output,
              "coords": coords, "coords_option": args.coords,
              "source_cells": source.cell_kind, "outside_policy": args.outside,
              "dask": args.dask, "seconds": {"total": seconds}}
    if args.json:
        dump_json(report)
    info(args, f"sampled {len(report['fields'])} field(s) at {k} points with Dask "
               f"({args.dask}): {found} inside, {report['outside']} outside"
               + _counts(report, args.source) + f" in {seconds:.3f} s; wrote {args.output}")
    return 1 if report["outside"] or report["unconverged"] else 0

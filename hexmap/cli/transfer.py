"""``hexmap transfer SOURCE TARGET -o OUT``: sample a mesh's fields at another's points.

SOURCE is a hexahedral mesh with point and/or cell data.  TARGET is a mesh (its points;
.vtu/.vts/.vtk/.vti/.vtr/.msh/...) or a point cloud (.csv/.npy/.vtp).  Point data are
interpolated (rational basis for ``--coords birational``, trilinear for ``trilinear``), cell
data taken from the containing cell; OUT gets them as point data plus ``valid`` (1 inside the
source) and ``cell_id`` (the source cell, -1 none).  A mesh TARGET is written as a mesh (OUT
.vtu/.vts/.vtk/...) or, with a .csv/.npy/.vtp OUT, as its points; a .vti/.vtr TARGET with
an OUT of the same extension is written as the same image / rectilinear grid.  A .npy/.csv
TARGET with a .npy/.csv OUT is streamed in bounded memory (as ``hexmap locate``).  Exit codes
as for ``hexmap locate``.
"""

import time
from pathlib import Path

import numpy as np

from ._common import add_common, dump_json, guard_output, info
from .locate import (
    Timer,
    add_locate_options,
    approximate_note,
    build_locator,
    fallback_cells,
    ignored_cells,
    open_progress,
    outside_error,
    relaxed_warning,
    suspect_cells,
)

_POINT_FORMATS = (".csv", ".npy", ".vtp")


def _names(text):
    if text is None:
        return None
    return [n for n in text.split(",") if n] if text else []


def add_arguments(parser):
    parser.add_argument("source", metavar="SOURCE", help="hexahedral mesh with the fields")
    parser.add_argument("target", metavar="TARGET",
                        help="mesh or point cloud (.csv, .npy, .vtp) to sample at")
    parser.add_argument("-o", "--output", metavar="OUT", required=True,
                        help="output: a mesh file for a mesh TARGET (a .vti/.vtr TARGET may be "
                             "written as the same kind of grid), or .csv/.npy/.vtp points")
    parser.add_argument("--fields", metavar="A,B",
                        help="point data arrays to transfer (default: all; '' for none)")
    parser.add_argument("--cell-fields", metavar="A,B",
                        help="cell data arrays to transfer (default: all; '' for none)")
    add_locate_options(parser)
    add_common(parser)


def run(args):
    """A point-cloud TARGET (.npy, .csv) written as points (.npy, .csv) is streamed chunk by
    chunk in bounded memory; a mesh TARGET written as points streams its output; a .vtp TARGET
    is read whole and a .vtp OUT written whole; a mesh OUT is written at once."""
    import hexmap
    from hexmap.errors import InvalidArgumentError
    from hexmap.io import PointsWriter, iter_points, write_like
    from hexmap.query.transfer import CELL_ID_NAME, EXACT_NAME, VALID_NAME, sample

    guard_output(args.output, args.source, args.target)
    if args.dask is not None:
        return run_dask(args)
    as_points = Path(args.target).suffix.lower() in _POINT_FORMATS
    out_points = Path(args.output).suffix.lower() in _POINT_FORMATS
    if as_points and not out_points:
        raise InvalidArgumentError(f"-o {args.output}: a point-cloud TARGET is written as "
                                   f"points; give a {', '.join(_POINT_FORMATS)} file.")
    timer = Timer()
    with timer("index"):
        source = hexmap.read(args.source)
        if as_points:
            target = None
            n_points, chunks = iter_points(args.target, args.chunk_size)
        else:
            target = hexmap.read(args.target)
            n_points, size = target.n_points, args.chunk_size
            chunks = (target.points[a:a + size] for a in range(0, max(n_points, 1), size))
        weights_field = args.weights
        cell_fields = _names(args.cell_fields)
        if cell_fields is None:
            cell_fields = [n for n in source.cell_data if n != weights_field]
        info(args, f"{args.source}: {source.n_cells} hexahedra{ignored_cells(source)}, fields "
                   f"{sorted(source.point_data)} / cell {sorted(source.cell_data)}; "
                   f"{args.target}: "
                   + (f"{n_points} points" if n_points is not None else "points streamed from CSV"))
        names = _names(args.fields)
        args.point_fields = bool(source.point_data if names is None else names)
        args.cell_fields = bool(cell_fields)            # which kernels the run will call
        loc = build_locator(args, source, args.source, verb="transfer", n_points=n_points)
        suspect = suspect_cells(args, loc)
    protect = (args.source, args.target)
    policy = "none" if args.outside == "error" and out_points else args.outside
    counts = {"points": 0, "found": 0, "assigned": 0, "unconverged": 0, "approximate": 0,
              "suspect": 0}
    fields = None
    bar = open_progress(args, n_points, args.target, "transfer")

    def transfer(points, done=0):
        newton = {}
        result = sample(source, points, point_data=_names(args.fields), cell_data=cell_fields,
                        coords=args.coords, outside=policy, locator=loc,
                        chunk_size=args.chunk_size, progress=lambda d: bar(done + d),
                        report=newton)
        counts["unconverged"] += newton["unconverged"]
        counts["approximate"] += newton["approximate"]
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
            with PointsWriter(args.output, protect=protect, compression=args.compression) as out:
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
                merged = dict(target.point_data)
                merged.update(result)
                like = Path(args.target).suffix.lower() in (".vti", ".vtr")
                if like and Path(args.output).suffix.lower() == Path(args.target).suffix.lower():
                    # An image / rectilinear TARGET comes back as the same kind of grid.
                    write_like(args.output, args.target, merged, protect=protect)
                else:
                    hexmap.write(args.output, target.copy(point_data=merged),
                                 overwrite_protect=protect, compression=args.compression)
    finally:
        bar.close()
    sec = timer.seconds
    k = counts["points"]
    report = {"points": k, "found": counts["found"],
              "nearest": counts["assigned"] - counts["found"], "outside": k - counts["assigned"],
              "unconverged": counts["unconverged"],
              "exact": counts["assigned"] - counts["approximate"],
              "approximate": counts["approximate"], "fallback_cells": fallback_cells(loc),
              "fields": [n for n in fields if n not in (VALID_NAME, CELL_ID_NAME, EXACT_NAME)],
              "source": args.source, "target": args.target, "output": args.output,
              "coords": args.coords, "outside_policy": args.outside,
              "seconds": {"read_and_index": sec.get("index", 0.0) + sec.get("read", 0.0),
                          "transfer": sec.get("transfer", 0.0), "write": sec.get("write", 0.0)}}
    if args.json:
        dump_json(report)
    info(args, f"sampled {len(report['fields'])} field(s) at {k} points: "
               f"{report['found']} inside, {report['outside']} outside"
               + (f", {report['nearest']} from the nearest cell" if report["nearest"] else "")
               + (f", {report['unconverged']} where Newton did not converge"
                  if report["unconverged"] else "")
               + approximate_note(report["approximate"], report["fallback_cells"])
               + f" in {report['seconds']['transfer']:.3f} s; wrote {args.output}")
    relaxed_warning(args, suspect, counts["suspect"])
    return 1 if report["outside"] or report["unconverged"] else 0


def run_dask(args):
    """``--dask``: sample at .npy / .zarr points chunk by chunk, written as the in-memory
    path writes a .npy (x, y, z, the fields, valid, cell_id) or as a Zarr group."""
    import hexmap
    from hexmap.query import dask as hdask
    from hexmap.query.transfer import CELL_ID_NAME, EXACT_NAME, VALID_NAME

    from . import _dask
    from ._common import tolerances, weights_option
    from .locate import _dask_outside, file_cell_ids
    _dask.check_paths(args.target, args.output)
    _dask_outside(args)
    t0 = time.perf_counter()
    source = hexmap.read(args.source)
    weights = weights_option(args.weights, source)
    cell_fields = _names(args.cell_fields)
    if cell_fields is None:
        cell_fields = [n for n in source.cell_data if n != args.weights]
    points = _dask.read_points(args.target, args.chunk_size)
    fields = hdask.sample(source, points, point_data=_names(args.fields), cell_data=cell_fields,
                          coords=args.coords, outside=args.outside, weights=weights,
                          tol=tolerances(args), strict=args.strict)
    fields[CELL_ID_NAME] = file_cell_ids(source, fields[CELL_ID_NAME])
    with _dask.scheduler(args.dask):
        written = _dask.write(args.output, _dask.columns(points, fields),
                              protect=(args.source, args.target))
    seconds = time.perf_counter() - t0
    valid, cid = written[VALID_NAME], written[CELL_ID_NAME]
    k, found, assigned = len(cid), int(valid.astype(bool).sum()), int((cid >= 0).sum())
    report = {"points": k, "found": found, "nearest": assigned - found,
              "outside": k - assigned, "unconverged": 0,
              "fields": [n for n in fields if n not in (VALID_NAME, CELL_ID_NAME, EXACT_NAME)],
              "source": args.source, "target": args.target, "output": args.output,
              "coords": args.coords, "outside_policy": args.outside, "dask": args.dask,
              "seconds": {"total": seconds}}
    if args.json:
        dump_json(report)
    info(args, f"sampled {len(report['fields'])} field(s) at {k} points with Dask "
               f"({args.dask}): {found} inside, {k - assigned} outside in {seconds:.3f} s; "
               f"wrote {args.output}")
    return 1 if report["outside"] else 0

"""``hexmap transfer SOURCE TARGET -o OUT``: sample a mesh's fields at another's points.

SOURCE is a hexahedral mesh with point and/or cell data.  TARGET is a mesh (its points;
.vtu/.vts/.vtk/.vti/.vtr/.msh/...) or a point cloud (.csv/.npy/.vtp).  Point data are
interpolated (rational basis for ``--coords birational``, trilinear for ``trilinear``), cell
data taken from the containing cell; OUT gets them as point data plus ``valid`` (1 inside the
source) and ``cell_id`` (the source cell, -1 none).  A mesh TARGET is written as a mesh (OUT
.vtu/.vts/.vtk/...) or, with a .csv/.npy/.vtp OUT, as its points; a .vti/.vtr TARGET with
an OUT of the same extension is written as the same image / rectilinear grid.  Exit codes as for
``hexmap locate``.
"""

import time
from pathlib import Path

import numpy as np

from hexmap.cli._common import Progress, add_common, dump_json, guard_output, info
from hexmap.cli.locate import add_locate_options, build_locator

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
    import hexmap
    from hexmap.errors import InvalidArgumentError
    from hexmap.io import read_points, write_like, write_points
    from hexmap.transfer import CELL_ID_NAME, VALID_NAME, sample

    guard_output(args.output, args.source, args.target)
    t0 = time.perf_counter()
    source = hexmap.read(args.source)
    as_points = Path(args.target).suffix.lower() in _POINT_FORMATS
    target = read_points(args.target) if as_points else hexmap.read(args.target)
    pts = target if as_points else target.points
    out_points = Path(args.output).suffix.lower() in _POINT_FORMATS
    if as_points and not out_points:
        raise InvalidArgumentError(f"-o {args.output}: a point-cloud TARGET is written as "
                                   f"points; give a {', '.join(_POINT_FORMATS)} file.")
    weights_field = args.weights
    cell_fields = _names(args.cell_fields)
    if cell_fields is None:
        cell_fields = [n for n in source.cell_data if n != weights_field]
    info(args, f"{args.source}: {source.n_cells} hexahedra, fields "
               f"{sorted(source.point_data)} / cell {sorted(source.cell_data)}; "
               f"{args.target}: {len(pts)} points")
    loc = build_locator(args, source)
    t1 = time.perf_counter()
    bar = Progress(len(pts), "transfer", quiet=args.quiet)
    try:
        result = sample(source, pts, point_data=_names(args.fields), cell_data=cell_fields,
                        coords=args.coords, outside=args.outside, locator=loc,
                        chunk_size=args.chunk_size, progress=bar)
    finally:
        bar.close()
    t2 = time.perf_counter()
    protect = (args.source, args.target)
    like = Path(args.target).suffix.lower() in (".vti", ".vtr")
    if out_points:
        write_points(args.output, pts, result, protect=protect)
    elif like and Path(args.output).suffix.lower() == Path(args.target).suffix.lower():
        # An image / rectilinear TARGET comes back as the same kind of grid.
        merged = dict(target.point_data)
        merged.update(result)
        write_like(args.output, args.target, merged, protect=protect)
    else:
        merged = dict(target.point_data)
        merged.update(result)
        hexmap.write(args.output, target.copy(point_data=merged), overwrite_protect=protect)
    t3 = time.perf_counter()
    valid = result[VALID_NAME].astype(bool)
    assigned = int((result[CELL_ID_NAME] >= 0).sum())
    report = {"points": len(pts), "found": int(valid.sum()), "nearest": assigned - int(valid.sum()),
              "outside": len(pts) - assigned,
              "fields": [n for n in result if n not in (VALID_NAME, CELL_ID_NAME)],
              "source": args.source, "target": args.target, "output": args.output,
              "coords": args.coords, "outside_policy": args.outside,
              "seconds": {"read_and_index": t1 - t0, "transfer": t2 - t1, "write": t3 - t2}}
    if args.json:
        dump_json(report)
    info(args, f"sampled {len(report['fields'])} field(s) at {len(pts)} points: "
               f"{report['found']} inside, {report['outside']} outside"
               + (f", {report['nearest']} from the nearest cell" if report["nearest"] else "")
               + f" in {t2 - t1:.3f} s; wrote {args.output}")
    return 1 if report["outside"] else 0

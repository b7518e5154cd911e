"""``hexmap locate MESH POINTS -o OUT``: the cell and reference coordinates of every point.

Reads points from CSV, NPY or a VTK file (.vtp/.vtu/.vtk/.vts: its points), locates them
exactly (face-plane inside test, closed-form inverse; see ``docs/locate.md``) and writes
``cell_id, s, t, u`` (plus ``inside``, and ``distance`` / ``iterations`` / ``converged`` where
they apply) as CSV, NPY or VTP.  Prints a summary (found / outside counts, time) on stderr,
or a JSON report on stdout with ``--json``.  Exit code 0 when every point was located (or
assigned its nearest cell), 1 when some are outside the mesh or Newton did not converge,
2 when the command could not run.
"""

import math
import time

import numpy as np

from hexmap.cli._common import Progress, add_common, dump_json, guard_output, info


def add_locate_options(parser):
    """Options shared by ``locate`` and ``transfer``."""
    parser.add_argument("--coords", choices=("birational", "trilinear"), default="birational",
                        help="reference coordinates: the closed-form birational inverse "
                             "(default) or the ordinary trilinear ones (Newton from the "
                             "birational solution, as VTK cells and Q1 elements use)")
    parser.add_argument("--outside", choices=("none", "nearest", "error"), default="none",
                        help="points inside no cell: cell_id -1 and NaN (none, default), the "
                             "nearest cell with clamped coordinates (nearest), or fail (error)")
    parser.add_argument("--weights", metavar="NAME",
                        help="use the mesh's 8-component cell array NAME as birational weights "
                             "(e.g. 'weights' written by `hexmap weights`); default: computed "
                             "with the 'closest' strategy")
    parser.add_argument("--inside-tol", type=float, metavar="X",
                        help="a point is inside a cell when every face-plane distance is at "
                             "least -X times the cell size (default 1e-10)")
    from hexmap.locate import CHUNK_SIZE
    parser.add_argument("--chunk-size", type=int, default=CHUNK_SIZE, metavar="K",
                        help="points processed per chunk (bounds the temporary memory to "
                             f"~100 bytes per point of a chunk; default {CHUNK_SIZE})")


def build_locator(args, mesh):
    """A :class:`hexmap.locate.Locator` from the shared options."""
    from hexmap import TOL
    from hexmap.errors import InvalidArgumentError
    from hexmap.locate import Locator

    tol = TOL
    if args.inside_tol is not None:
        if not (math.isfinite(args.inside_tol) and args.inside_tol >= 0):
            raise InvalidArgumentError(f"--inside-tol must be a finite number >= 0; got "
                                       f"{args.inside_tol}.")
        tol = TOL.with_(inside=args.inside_tol)
    if args.chunk_size < 1:
        raise InvalidArgumentError(f"--chunk-size must be >= 1; got {args.chunk_size}.")
    weights = None
    if args.weights is not None:
        if args.weights not in mesh.cell_data:
            raise InvalidArgumentError(f"--weights {args.weights}: the mesh has no such cell "
                                       f"array; it has {sorted(mesh.cell_data)}.")
        weights = np.asarray(mesh.cell_data[args.weights], dtype=np.float64)
        if weights.shape != (mesh.n_cells, 8):
            raise InvalidArgumentError(f"--weights {args.weights}: expected shape "
                                       f"({mesh.n_cells}, 8); got {weights.shape}.")
    return Locator(mesh, weights=weights, tol=tol)


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="hexahedral mesh file (.vtu, .vts, .vtk, "
                                                     ".msh, ...)")
    parser.add_argument("points", metavar="POINTS",
                        help="points: .csv (x,y,z columns), .npy ((k, 3) array), or the points "
                             "of a .vtp/.vtu/.vtk/.vts file")
    parser.add_argument("-o", "--output", metavar="OUT", required=True,
                        help="output .csv, .npy or .vtp with cell_id, s, t, u, inside "
                             "(+ distance with --outside nearest, iterations and converged "
                             "with --coords trilinear)")
    add_locate_options(parser)
    add_common(parser)


def run(args):
    import hexmap
    from hexmap.io import read_points, write_points

    guard_output(args.output, args.mesh, args.points)
    t0 = time.perf_counter()
    mesh = hexmap.read(args.mesh)
    points = read_points(args.points)
    info(args, f"{args.mesh}: {mesh.n_cells} hexahedra; {args.points}: {len(points)} points")
    loc = build_locator(args, mesh)
    t1 = time.perf_counter()
    bar = Progress(len(points), "locate", quiet=args.quiet)
    try:
        res = loc.locate(points, coords=args.coords, outside=args.outside,
                         chunk_size=args.chunk_size, progress=bar)
    finally:
        bar.close()
    t2 = time.perf_counter()
    arrays = {"cell_id": res.cell_ids, "s": res.stu[:, 0], "t": res.stu[:, 1],
              "u": res.stu[:, 2], "inside": res.inside.astype(np.uint8)}
    if args.outside == "nearest":
        arrays["distance"] = res.distance
    if args.coords == "trilinear":
        arrays["iterations"] = res.iterations
        arrays["converged"] = res.converged.astype(np.uint8)
    write_points(args.output, points, arrays, protect=(args.mesh, args.points))
    t3 = time.perf_counter()
    summary = res.summary()
    report = dict(summary, mesh=args.mesh, points_file=args.points, output=args.output,
                  coords=args.coords, outside_policy=args.outside,
                  seconds={"read_and_index": t1 - t0, "locate": t2 - t1, "write": t3 - t2},
                  index=loc.stats())
    if args.json:
        dump_json(report)
    info(args, f"located {summary['found']} of {summary['points']} points"
               + (f", {summary['nearest']} assigned to the nearest cell" if summary["nearest"]
                  else "")
               + f", {summary['outside']} outside"
               + (f", {summary['unconverged']} not converged" if summary["unconverged"] else "")
               + f" in {t2 - t1:.3f} s (index and read {t1 - t0:.3f} s); wrote {args.output}")
    return 1 if summary["outside"] or summary["unconverged"] else 0

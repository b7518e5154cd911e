"""``hexmap locate MESH POINTS -o OUT``: the cell and reference coordinates of every point.

Reads points from CSV, NPY, a VTK file (.vtp/.vtu/.vtk/.vts/.vti/.vtr: its points) or a surface
(.stl/.ply/.obj: its vertices), locates them exactly (face-plane inside test, closed-form
inverse; see ``docs/locate.md``) and writes ``cell_id, s, t, u`` (plus ``inside``, and
``distance`` / ``iterations`` / ``converged`` where they apply) as CSV, NPY, VTP or VTU; a
surface's polygons (.vtp/.stl/.ply/.obj POINTS) are kept in a .vtp/.vtu OUT.  Prints a
summary (found / outside counts, time) on stderr, or a JSON report on stdout with ``--json``.  .npy/.csv points and output are streamed
(``--chunk-size`` points at a time, bounded memory); VTK points are read whole and a .vtp
output is written whole.  Exit code 0 when every point was located (or
assigned its nearest cell), 1 when some are outside the mesh or Newton did not converge,
2 when the command could not run.
"""

import time

import numpy as np

from ._common import (
    Progress,
    add_chunk_size,
    add_common,
    compiling_notice,
    dump_json,
    guard_output,
    info,
    kernel_groups,
    known_points,
    points_output,
    read_ahead,
    tolerances,
    weights_option,
)


def add_locate_options(parser, verb="locate"):
    """Options shared by ``locate`` and ``transfer`` (``verb``: its --coords)."""
    if verb == "transfer":
        parser.add_argument("--coords", choices=("source", "birational", "trilinear"),
                            default="source",
                            help="interpolation of point data: the source's own (default: "
                                 "trilinear for linear hexahedra, VTK type 12, as VTK, "
                                 "ParaView and Q1 elements interpolate them; rational with "
                                 "the file's weights for rational Bézier hexahedra, VTK type "
                                 "79), or force the rational basis at the birational "
                                 "coordinates (birational) or the trilinear basis "
                                 "(trilinear); cells are located exactly either way")
    else:
        parser.add_argument("--coords", choices=("birational", "trilinear"),
                            default="birational",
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
    parser.add_argument("--planarity-tol", type=float, metavar="X",
                        help="relative face warp up to which a face counts as planar, for the "
                             "Configuration 1 test of the mesh's cells (default 1e-9). Cells "
                             "beyond it need no relaxing: they use the trilinear map (exact = "
                             "0); a relaxed value that accepts faces warped by more than the "
                             "inside tolerance is warned about")
    parser.add_argument("--strict", action="store_true",
                        help="refuse a mesh with cells outside Configurations 1 and 2, so that "
                             "every answer is exact; default: such cells (warped or non-convex, "
                             "with positive corner Jacobians) use the trilinear map, located by "
                             "Newton as VTK does, and their points get exact = 0")
    parser.add_argument("--compression", choices=("none", "lz4", "zlib"), default="none",
                        help="compressor of a .vtp/.vtu/.vts OUT: none (default: appended raw "
                             "binary, fastest to write and to read), lz4 (~1.6x the time of "
                             "none, ~20%% smaller on located points), zlib (smallest, ~20x "
                             "slower to write)")
    parser.add_argument("--dask", nargs="?", const="local", metavar="SCHEDULER",
                        help="run through Dask (pip install 'hexmap[dask]'): POINTS and OUT "
                             ".npy or .zarr, read and written chunk by chunk (--chunk-size "
                             "points a chunk), each worker building the locator once; "
                             "SCHEDULER: local (default, a LocalCluster), threads, processes, "
                             "synchronous or a scheduler address")
    add_chunk_size(parser)


def ignored_cells(mesh):
    """`` (ignored: 16 tetra, ...)`` when the mesh has non-hexahedral cells, else ``""``:
    points inside those cells are reported outside."""
    counts = dict(mesh.other_cell_counts, **{f"{k} (not read)": v
                                             for k, v in mesh.skipped_cells.items()})
    if not counts:
        return ""
    return (" (ignored, points there count as outside: "
            + ", ".join(f"{v} {k}" for k, v in counts.items()) + ")")


def surface_note(polygons, output):
    """What becomes of a surface input's polygons in ``output`` (for the summary line)."""
    from hexmap.io._points import VTK_POINT_OUTPUTS
    if polygons is None:
        return ""
    if str(output).lower().endswith(VTK_POINT_OUTPUTS):
        return f" (a surface of {len(polygons)} polygons, kept in {output})"
    return (f" (a surface of {len(polygons)} polygons; a {output.rsplit('.', 1)[-1]} file holds "
            "points only: write .vtp or .vtu to keep them)")


def build_locator(args, mesh, path=None, verb="locate", n_points=None):
    """A :class:`hexmap.Locator` from the shared options; errors about the mesh's
    cells or weights name ``path`` (the mesh file).  Says so first when the kernels the
    run needs are not compiled yet."""
    from hexmap.errors import NotBirationalError
    from hexmap.query.locator import Locator

    compiling_notice(args, kernel_groups(args, verb, n_points, mesh.n_cells))

    tol = tolerances(args)
    weights = weights_option(args.weights, mesh)
    if weights is None:                 # rational Bézier cells: their own weights
        weights = mesh.rational_weights
    try:
        return Locator(mesh, weights=weights, tol=tol, strict=args.strict)
    except NotBirationalError as exc:
        if path is None:
            raise
        where = f" (--weights {args.weights})" if args.weights is not None else ""
        hint = (" Without --strict, cells outside Configurations 1 and 2 use the trilinear "
                "map (exact = 0)." if args.strict else "")
        raise NotBirationalError(f"{path}{where}: {exc}{hint}") from None


def fallback_cells(loc):
    """Number of cells of ``loc`` that use the trilinear map (no closed-form inverse)."""
    return int((~loc.exact).sum())


def approximate_note(approximate, n_cells, mesh_path=None):
    """``, N in the M trilinear-fallback cells (exact = 0)`` for the summary line, with
    where to see why (``hexmap check MESH``: which faces, and float32 points if that is
    the cause)."""
    if not n_cells:
        return ""
    why = f"; `hexmap check {mesh_path}` says why" if mesh_path else ""
    return (f", {approximate} in the {n_cells} cell(s) outside Configurations 1 and 2 "
            f"(trilinear map by Newton, exact = 0{why})")


def located_counts(report, mesh_path, nearest="assigned to the nearest cell",
                   unconverged="not converged", outside=True):
    """The summary line's counts from a ``--json`` report: nearest, outside (``outside``),
    unconverged and the fallback cells' note, each where it applies."""
    return ((f", {report['nearest']} {nearest}" if report["nearest"] else "")
            + (f", {report['outside']} outside" if outside else "")
            + (f", {report['unconverged']} {unconverged}" if report["unconverged"] else "")
            + approximate_note(report["approximate"], report["fallback_cells"], mesh_path))


def suspect_cells(args, loc):
    """``(n,) bool``: exact cells accepted as planar only because ``--planarity-tol`` was
    relaxed and whose faces warp by more than the inside tolerance (points near those
    faces may land in the wrong cell), or None when there are none."""
    from hexmap.cell.geometry import cell_geometry
    from hexmap.tolerances import TOL
    if args.planarity_tol is None or args.planarity_tol <= TOL.planarity:
        return None
    cls, _ = cell_geometry(loc.corners, tol=loc.tol)
    # against the Locator's own eps (tol.inside * size, at least its round-off floor): a
    # warp within it puts no point near the face in the wrong cell (far from the origin the
    # warp of rounded coordinates, which check's coordinate_rounding note then suggests
    # accepting with --planarity-tol, was called suspect in every cell)
    mask = loc.exact & (cls.warp_abs.max(axis=1) > loc.eps)
    return mask if mask.any() else None


def relaxed_warning(args, suspect, n_points):
    """Warn (stderr) when a relaxed ``--planarity-tol`` accepted faces warped by more than
    the inside tolerance, with the number of points located in those cells."""
    if suspect is None:
        return
    import sys
    print(f"warning: --planarity-tol {args.planarity_tol:g} accepted {int(suspect.sum())} "
          "cell(s) whose faces warp by more than the inside tolerance of the cell size; "
          f"{n_points} point(s) lie in them and may be placed in the wrong cell or outside "
          "near those faces. Without --planarity-tol those cells use the trilinear map "
          "(exact = 0).", file=sys.stderr)


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="hexahedral mesh file (.vtu, .vts, .vtk, "
                                                     ".msh, ...)")
    parser.add_argument("points", metavar="POINTS",
                        help="points: .csv (x,y,z columns), .npy ((k, 3) array), the points "
                             "of a .vtp/.vtu/.vtk/.vts/.vti/.vtr file or the vertices of a "
                             ".stl/.ply/.obj surface")
    parser.add_argument("-o", "--output", metavar="OUT", required=True,
                        help="output .csv, .npy, .vtp or .vtu with cell_id, s, t, u, inside, "
                             "exact "
                             "(+ distance with --outside nearest, iterations and converged "
                             "with --coords trilinear); a surface's polygons are kept in a "
                             ".vtp/.vtu")
    add_locate_options(parser)
    parser.add_argument("--blocks", type=int, metavar="K",
                        help="with --dask: partition the mesh into K spatial blocks with halos "
                             "and route each chunk's points to their blocks, so that no worker "
                             "holds the whole mesh (same answers; --outside none only)")
    add_common(parser)



def open_progress(args, n_points, path, label):
    """A :class:`Progress` over ``n_points``; for a CSV (count unknown) over its line count,
    counted only when the bar shows."""
    bar = Progress(n_points or 1, label, quiet=args.quiet)
    if n_points is None and bar.enabled:
        with open(path, "rb") as fh:
            bar.total = max(sum(block.count(b"\n") for block in iter(
                lambda: fh.read(1 << 24), b"")), 1)
    return bar


def outside_error(first, point, accept=("nearest", "none")):
    """The ``--outside error`` failure for point ``first`` (its row in the whole input),
    naming the ``--outside`` values of the verb (``accept``) that take such points."""
    from hexmap.errors import InvalidArgumentError
    return InvalidArgumentError(f"point {first} {np.asarray(point).tolist()} is inside no cell "
                                f"(beyond the tolerance); use --outside {' or '.join(accept)} "
                                "to accept such points.")


class Timer:
    """Seconds spent per named phase, summed over chunks: ``with timer("read"): ...``."""

    def __init__(self):
        self.seconds = {}

    def __call__(self, phase):
        import contextlib

        @contextlib.contextmanager
        def timed():
            t = time.perf_counter()
            try:
                yield
            finally:
                self.seconds[phase] = self.seconds.get(phase, 0.0) + time.perf_counter() - t
        return timed()

    def chunks(self, iterator, phase="read"):
        """``iterator``'s items, the time spent producing them counted as ``phase``."""
        while True:
            with self(phase):
                item = next(iterator, None)
            if item is None:
                return
            yield item


def _add_summary(total, part):
    if total is None:
        return dict(part)
    out = {k: total[k] + v for k, v in part.items() if k != "max_iterations"}
    out["max_iterations"] = max(total["max_iterations"], part["max_iterations"])
    return out


def run(args):
    """Stream the points: read a chunk, locate it, append its rows to OUT (.npy and .csv in
    and out keep memory bounded by the chunk; VTK points are read whole, .vtp written whole).
    """
    import hexmap
    from hexmap.io import PointsWriter
    from hexmap.io._points import open_points

    guard_output(args.output, args.mesh, args.points)
    if args.blocks is not None and args.dask is None:
        from hexmap.errors import InvalidArgumentError
        raise InvalidArgumentError("--blocks partitions the mesh for Dask workers; add --dask "
                                   "(or drop --blocks).")
    if args.dask is not None:
        return run_dask(args)
    points_output(args.output)
    timer = Timer()
    with timer("index"):
        bound = known_points(args.points)          # header count, or a CSV's line bound
        read_ahead(args, "locate", (args.mesh, args.points), bound)
        mesh = hexmap.read(args.mesh)
        n_points, chunks, polygons = open_points(args.points, args.chunk_size)
        info(args, f"{args.mesh}: {mesh.n_cells} hexahedra{ignored_cells(mesh)}; "
                   f"{args.points}: "
                   + (f"{n_points} points" if n_points is not None else "points streamed from CSV")
                   + surface_note(polygons, args.output))
        # a streamed CSV's count is not known yet: its lines bound it (the notice then asks
        # only for the kernels the run calls, and a small run imports none)
        loc = build_locator(args, mesh, args.mesh,
                            n_points=n_points if n_points is not None else bound)
        suspect = suspect_cells(args, loc)
    policy = "none" if args.outside == "error" else args.outside   # raised here, row numbered
    summary, done, n_suspect = None, 0, 0
    with PointsWriter(args.output, protect=(args.mesh, args.points),
                      compression=args.compression, polygons=polygons) as out:
        bar = open_progress(args, n_points, args.points, "locate")
        try:
            for points in timer.chunks(chunks):
                with timer("locate"):
                    res = loc.locate(points, coords=args.coords, outside=policy,
                                     chunk_size=args.chunk_size,
                                     progress=lambda d, done=done: bar(done + d))
                if args.outside == "error" and not res.inside.all():
                    first = int(np.flatnonzero(~res.inside)[0])
                    raise outside_error(done + first, points[first])
                arrays = {"cell_id": mesh.file_cell_ids(res.cell_ids),   # the file's ids
                          "s": res.stu[:, 0], "t": res.stu[:, 1],
                          "u": res.stu[:, 2], "inside": res.inside.astype(np.uint8),
                          "exact": res.exact.astype(np.uint8)}
                if suspect is not None:
                    n_suspect += int(suspect[res.cell_ids[res.cell_ids >= 0]].sum())
                if args.outside == "nearest":
                    arrays["distance"] = res.distance
                if args.coords == "trilinear":
                    arrays["iterations"] = res.iterations
                    arrays["converged"] = res.converged.astype(np.uint8)
                with timer("write"):
                    out.write(points, arrays)
                summary = _add_summary(summary, res.summary())
                done += len(points)
        finally:
            bar.close()
        closing = time.perf_counter()
    timer.seconds["write"] = timer.seconds.get("write", 0.0) + time.perf_counter() - closing
    sec = timer.seconds
    t_locate = sec.get("locate", 0.0)
    t_index = sec.get("index", 0.0) + sec.get("read", 0.0)
    report = dict(summary, mesh=args.mesh, points_file=args.points, output=args.output,
                  coords=args.coords, outside_policy=args.outside,
                  fallback_cells=fallback_cells(loc),
                  seconds={"read_and_index": t_index, "locate": t_locate,
                           "write": sec.get("write", 0.0)},
                  index=loc.stats())
    if args.json:
        dump_json(report)
    info(args, f"located {summary['found']} of {summary['points']} points"
               + located_counts(report, args.mesh)
               + f" in {t_locate:.3f} s (index and read {t_index:.3f} s); wrote {args.output}")
    relaxed_warning(args, suspect, n_suspect)
    return 1 if summary["outside"] or summary["unconverged"] else 0


def _dask_outside(args):
    from hexmap.errors import InvalidArgumentError
    blocks = getattr(args, "blocks", None) is not None
    if args.outside == "error":
        raise InvalidArgumentError("--dask: --outside error cannot stop a distributed run at "
                                   "a point; use --outside none (then test `inside`)"
                                   + ("." if blocks else " or nearest."))
    if blocks and args.outside != "none":
        raise InvalidArgumentError(f"--blocks: --outside {args.outside} is not supported on a "
                                   "partitioned mesh (a point's nearest cell may lie in another "
                                   "block); use --outside none and test `inside`, or drop "
                                   "--blocks.")


def file_cell_ids(mesh, cell_ids):
    """The lazy (dask) ``cell_ids`` as the file's ids of ``mesh``'s hexahedra."""
    if not mesh.renumbered:
        return cell_ids
    return cell_ids.map_blocks(mesh.file_cell_ids, dtype=np.int64)


def run_dask(args):
    """``--dask``: the same columns as the in-memory path, computed by Dask chunk by chunk."""
    import hexmap
    from hexmap.query import dask as hdask

    from . import _dask
    _dask.check_paths(args.points, args.output)
    _dask_outside(args)
    t0 = time.perf_counter()
    mesh = hexmap.read(args.mesh)
    weights = weights_option(args.weights, mesh)
    if weights is None:                 # rational Bézier cells: their own weights
        weights = mesh.rational_weights
    points = _dask.read_points(args.points, args.chunk_size)
    lazy = {}
    res = hdask.locate(mesh, points, weights=weights, coords=args.coords, outside=args.outside,
                       tol=tolerances(args), strict=args.strict, blocks=args.blocks,
                       report=lazy)
    arrays = {"cell_id": file_cell_ids(mesh, res["cell_id"]), "s": res["stu"][:, 0],
              "t": res["stu"][:, 1],
              "u": res["stu"][:, 2], "inside": res["inside"].astype(np.uint8),
              "exact": res["exact"].astype(np.uint8)}
    if args.outside == "nearest":
        arrays["distance"] = res["distance"]
    if args.coords == "trilinear":
        arrays["iterations"] = res["iterations"]
        arrays["converged"] = res["converged"].astype(np.uint8)
    counts = _dask.located_reductions(
        res["inside"], res["cell_id"], res["exact"],
        unconverged=((res["cell_id"] >= 0) & ~res["converged"]).sum(),
        max_iterations=_dask.max_or_zero(res["iterations"]), locator=lazy["locator_info"])
    with _dask.scheduler(args.dask):
        got = _dask.write(args.output, _dask.columns(points, arrays), reductions=counts,
                          protect=(args.mesh, args.points))
    seconds = time.perf_counter() - t0
    k = int(points.shape[0])
    found = int(got["found"])
    # the keys of the in-memory run's report (nonfinite: such points are refused, exit 2)
    report = {**_dask.located_report(got, k), "nonfinite": 0,
              "unconverged": int(got["unconverged"]),
              "max_iterations": int(got["max_iterations"]), "mesh": args.mesh,
              "points_file": args.points, "output": args.output, "coords": args.coords,
              "outside_policy": args.outside,
              "fallback_cells": got["locator"]["fallback_cells"],
              "seconds": {"total": seconds}, "index": got["locator"]["index"],
              "dask": args.dask, "blocks": args.blocks}
    if args.json:
        dump_json(report)
    info(args, f"located {found} of {k} points with Dask ({args.dask})"
               + located_counts(report, args.mesh) + f", in {seconds:.3f} s; wrote {args.output}")
    return 1 if report["outside"] or report["unconverged"] else 0

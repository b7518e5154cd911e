"""``hexmap weights MESH -o OUT``: birational weights per cell (Theorem 2), written as cell data.

Cell data written (besides the input's own): ``weights`` (n, 8, VTK corner order),
``alpha_beta_gamma`` (n, 3), ``config1`` (bool), ``status`` (the ``hexmap check`` code),
``trilinear_distance`` (largest distance between the rational and the trilinear map,
relative to the cell's diagonal, sampled on a 5x5x5 grid) and, for ``--strategy
conforming``, ``face_mismatch`` (the largest mismatch over the cell's interior faces).
``--bezier B.vtu`` also writes the cells as VTK rational Bézier hexahedra.

Exit codes: 0 every cell got weights; 1 some cells are outside Configuration 1 and were
marked (``--skip-invalid``: NaN weights, ``config1`` 0); 2 could not run (including cells
outside Configuration 1 without ``--skip-invalid``).
"""

import sys
import time
from pathlib import Path

import numpy as np

from ._common import (
    PhaseProgress,
    add_common,
    compiling_notice,
    distinct_outputs,
    dump_json,
    guard_output,
    keeps_cell_data,
    kernel_groups,
    read_ahead,
    renumbered_note,
    sets_note,
    skipped_note,
    structured_output,
    tolerances,
)

STRATEGIES = ("closest", "unit", "conforming", "explicit")
#: Seconds of each phase on 1e6 cells (``--json`` time_s of ``hexmap weights`` on the
#: 100^3 grid of bench/bench_weights.py --process, 2-core machine at load 1.2-2; the
#: Bézier file: ``write_bezier`` after OUT in the command, its layout made beside OUT's
#: write, 1.25x OUT's write at load ~3.5; only the ratios matter): the bar's shares.  The
#: read includes loading the kernels and VTK's writer, while the file is read ahead.
PHASE_COST = {"read": 1.9, "weights": 1.2, "distances": 0.6, "write": 0.9, "bezier": 1.2}
#: Largest ratio between two --free weights accepted.
MAX_FREE_SPREAD = 1e12


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="mesh file (.vtu, .vts, .vtk, .msh, ...)")
    parser.add_argument("-o", "--output", metavar="OUT.vtu", required=True,
                        help="output mesh with cell data weights, alpha_beta_gamma, config1, "
                             "status, trilinear_distance (and face_mismatch for conforming)")
    parser.add_argument("--strategy", choices=STRATEGIES, default=None,
                        help="how the 4 free weights per cell are chosen: closest (default: "
                             "weights nearest 1 in the log sense), unit (w000 = w100 = w010 = "
                             "w001 = 1), conforming (whole mesh, shared faces parametrized "
                             "alike), explicit (--free or --free-array)")
    parser.add_argument("--free", nargs=4, type=float, metavar=("W000", "W100", "W010", "W001"),
                        help="explicit free weights at VTK corners 0, 1, 3, 4 for every cell "
                             "(implies --strategy explicit)")
    parser.add_argument("--free-array", metavar="NAME",
                        help="explicit free weights per cell from the input's cell data NAME, "
                             "shape (n, 4) (implies --strategy explicit)")
    parser.add_argument("--theorem", choices=("2", "auto"), default="2",
                        help="2 (default): Theorem 2 only (planar convex cells); auto: also "
                             "Theorem 3 for cells with one pair of quadric faces "
                             "(Configuration 2; cell data theorem = 3, quadric_axis; with "
                             "conforming one solve over the cells of both theorems); hexmap "
                             "locate and "
                             "transfer take them with --weights and locate these cells "
                             "exactly (exact = 1)")
    parser.add_argument("--planarity-tol", type=float, default=None, metavar="X",
                        help="relative face warp accepted as planar in the Configuration 1 "
                             "test (default 1e-9; as hexmap check --planarity-tol)")
    parser.add_argument("--skip-invalid", action="store_true",
                        help="mark cells outside Configuration 1 (NaN weights, config1 0) and "
                             "exit 1, instead of refusing")
    parser.add_argument("--bezier", metavar="BEZ.vtu",
                        help="also write the cells as VTK rational Bézier hexahedra (type 79) "
                             "with RationalWeights, for ParaView (.vtu only)")
    parser.add_argument("--share-tol", type=float, default=1e-12, metavar="X",
                        help="--bezier: relative weight difference under which cells share a "
                             "point (default 1e-12)")
    parser.add_argument("--compression", choices=("lz4", "zlib", "none"), default="lz4",
                        help="compressor of OUT and --bezier (.vtu/.vts): lz4 (default; 1e6 "
                             "cells written in 1.3 s against 10 s with zlib), zlib "
                             "(smallest), none")
    parser.add_argument("--samples", type=int, default=5, metavar="K",
                        help="reference points per axis for trilinear_distance (default 5)")
    add_common(parser)


def _strategy(args):
    from hexmap.errors import InvalidArgumentError
    explicit = args.free is not None or args.free_array is not None
    if args.free is not None and args.free_array is not None:
        raise InvalidArgumentError("give --free or --free-array, not both.")
    strategy = args.strategy or ("explicit" if explicit else "closest")
    if strategy == "explicit" and not explicit:
        raise InvalidArgumentError("--strategy explicit needs --free W000 W100 W010 W001 or "
                                   "--free-array NAME.")
    if explicit and strategy != "explicit":
        raise InvalidArgumentError(f"--free/--free-array choose the weights explicitly; they "
                                   f"cannot be combined with --strategy {strategy}.")
    if args.samples < 2:
        raise InvalidArgumentError(f"--samples must be >= 2; got {args.samples}.")
    if not (np.isfinite(args.share_tol) and args.share_tol >= 0):
        raise InvalidArgumentError(f"--share-tol must be a finite number >= 0; got "
                                   f"{args.share_tol}.")
    return strategy


def _free_weights(args, mesh):
    """The ``(4,)`` or ``(n, 4)`` explicit free weights of --free / --free-array, or None."""
    from hexmap.errors import InvalidArgumentError
    if args.free is not None:
        free = np.asarray(args.free, dtype=np.float64)
        if not (np.isfinite(free).all() and (free > 0).all()):
            raise InvalidArgumentError(f"--free weights must be finite and > 0; got "
                                       f"{args.free}.")
        spread = 10.0 ** min(np.log10(free.max()) - np.log10(free.min()), 308.0)
        if spread > MAX_FREE_SPREAD:
            raise InvalidArgumentError(
                f"--free {' '.join(map(str, args.free))}: the largest weight is {spread:.3g} "
                f"times the smallest; at most {MAX_FREE_SPREAD:.0e} (weights count only up to a "
                "common factor, and a wider spread makes the derived weights underflow to 0 "
                "or overflow in double precision) — rescale them to lie near 1.")
        return free
    if args.free_array is None:
        return None
    name = args.free_array
    if name not in mesh.cell_data:
        have = ", ".join(sorted(mesh.cell_data)) or "none"
        raise InvalidArgumentError(f"--free-array {name}: no such cell data in {args.mesh} "
                                   f"(cell data: {have}).")
    free = np.asarray(mesh.cell_data[name], dtype=np.float64).reshape(mesh.n_cells, -1)
    if free.shape[1] != 4:
        raise InvalidArgumentError(f"--free-array {name} must have 4 components per cell "
                                   f"(w000, w100, w010, w001); got {free.shape[1]}.")
    return free


def _refusal(path, cls, bad, theorem3=False, file_ids=None):
    from hexmap.errors import NotBirationalError
    name = (lambda c: c) if file_ids is None else (lambda c: int(file_ids[c]))   # file's ids
    first = ", ".join(f"{name(c)} ({cls.reason(c)})" for c in bad[:3])
    more = f" and {bad.size - 3} more" if bad.size > 3 else ""
    where = ("outside Configurations 1 and 2 (neither Theorem 2 nor Theorem 3 gives "
             "birational weights there)" if theorem3 else
             "outside Configuration 1 (Theorem 2 gives no birational weights there; "
             "--theorem auto also tries Theorem 3)")
    return NotBirationalError(
        f"{path}: {bad.size} of {len(cls.status)} cells {'is' if bad.size == 1 else 'are'} "
        f"{where}: "
        f"cell{'s' if bad.size > 1 else ''} {first}{more}; run `hexmap check {path}` "
        "for details, or pass --skip-invalid to mark them (NaN weights) and go on.")


def _stats(x):
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]                   # a copy of its own: the percentiles reorder it
    if x.size == 0:
        return {"count": 0, "min": None, "max": None, "mean": None, "p50": None, "p95": None}
    out = {"count": int(x.size), "min": float(x.min()), "max": float(x.max()),
           "mean": float(x.mean())}
    p50, p95 = np.percentile(x, [50, 95], overwrite_input=True)
    return dict(out, p50=float(p50), p95=float(p95))


class _Beside:
    """``fn(*args)`` in a thread: :meth:`join` waits for it, :meth:`result` returns its
    value or raises its exception."""

    def __init__(self, fn, *args):
        import threading
        self._value = self._error = None

        def target():
            try:
                self._value = fn(*args)
            except BaseException as exc:       # noqa: BLE001 - raised in the caller's thread
                self._error = exc
        self._thread = threading.Thread(target=target, daemon=True)
        self._thread.start()

    def join(self):
        self._thread.join()

    def result(self):
        self.join()
        if self._error is not None:
            raise self._error
        return self._value


def _side_work(args, out, weights, abg, dist, conf):
    """The report's statistics."""
    stats = {"weights": _stats(weights), "alpha_beta_gamma": {
        k: _stats(abg[:, i]) for i, k in enumerate(("alpha", "beta", "gamma"))},
        "trilinear_distance": _stats(dist)}
    if conf is not None:
        fm = conf.face_mismatch
        order = np.argsort(-np.nan_to_num(fm, nan=-np.inf))[:10]
        stats["face_mismatch"] = dict(_stats(fm), n_interior_faces=int(len(fm)), worst=[
            {"cells": out.file_cell_ids(conf.faces[f]).tolist(), "value": float(fm[f])}
            for f in order
            if np.isfinite(fm[f])])
        stats["point_mismatch"] = _stats(conf.point_mismatch)
        stats["solver_iterations"] = int(conf.iterations)
    return stats


def _bezier_work(args, out, weights):
    """(``--bezier``) the Bézier file's layout and arrays (:func:`bezier_layout`)."""
    from hexmap.io.bezier import bezier_layout
    return bezier_layout(out, weights, share_tol=args.share_tol, skip_invalid=True,
                         gather=True)


def run(args):
    bars = []
    try:
        return _run(args, bars)
    finally:                    # an error: the bar ends where it stands, the clock stops
        for bar in bars:
            bar.stop()


def _run(args, bars):
    import hexmap
    from hexmap.cell.deviation import trilinear_distances
    from hexmap.cell.geometry import STATUS_NAMES
    from hexmap.errors import InvalidArgumentError

    t0 = time.perf_counter()
    strategy = _strategy(args)
    tol = tolerances(args)
    guard_output(args.output, args.mesh)
    keeps_cell_data(args.output, product="the weights")
    if args.bezier:
        from hexmap.io.bezier import check_bezier_path
        guard_output(args.bezier, args.mesh, what="--bezier")
        distinct_outputs(("-o", args.output), ("--bezier", args.bezier))
        check_bezier_path(args.bezier, "written")
        if Path(args.bezier).resolve() == Path(args.output).resolve():
            raise InvalidArgumentError("--bezier and -o name the same file; give two paths.")
    # A bar over the phases, on a terminal only, each its share of the time measured on 1e6
    # cells (PHASE_COST); it moves within the compiled phases, block by block.
    phases = {k: v for k, v in PHASE_COST.items() if args.bezier or k != "bezier"}
    bar = PhaseProgress(phases, "weights", quiet=args.quiet)
    bars.append(bar)
    bar.start("read")
    # The read runs in its isolated child while this process loads the compiled kernels
    # the verb calls (numba and its cache: ~1 s that no longer adds to the read), then
    # the VTK writer of OUT (~0.3 s, otherwise paid at the write).
    read_ahead(args, "weights", (args.mesh,),
               outputs=(args.output,) + ((args.bezier,) if args.bezier else ()))
    mesh = hexmap.read(args.mesh)
    structured_output(args.output, mesh)
    bar.say(args, f"{args.mesh}: {mesh.n_cells} hexahedra, {mesh.n_points} points")
    compiling_notice(args, kernel_groups(args, "weights", n_cells=mesh.n_cells),
                     say=lambda message: bar.say(args, message))
    t_read = time.perf_counter()
    bar.start("weights")

    free = _free_weights(args, mesh)
    try:
        res = hexmap.assign_weights(mesh, theorem=args.theorem, strategy=strategy, free=free,
                                    tol=tol, progress=bar.part)
    except InvalidArgumentError as exc:
        if free is None:
            raise
        flag = "--free" if args.free is not None else f"--free-array {args.free_array}"
        raise InvalidArgumentError(f"{flag}: {exc}") from None
    cls, valid = res.classification, res.valid
    bad = np.flatnonzero(~valid)
    if bad.size and not args.skip_invalid:
        raise _refusal(args.mesh, cls, bad, theorem3=args.theorem == "auto",
                       file_ids=mesh.file_ids)
    if args.bezier and not valid.any():
        raise InvalidArgumentError(
            f"--bezier {args.bezier}: none of the {mesh.n_cells} cells of {args.mesh} got "
            "weights (--skip-invalid marked them all), so the Bézier file would hold no cell; "
            f"drop --bezier, or run `hexmap check {args.mesh}` (and `hexmap planarize`) first.")
    weights, abg, theorem = res.weights, res.alpha_beta_gamma, res.theorem
    t_weights = time.perf_counter()
    bar.start("distances")
    dist = trilinear_distances(mesh, weights, samples=args.samples, progress=bar.part)
    t_dist = time.perf_counter()
    bar.start("write")

    cell_data = dict(mesh.cell_data)
    for stale in ("face_mismatch", "quadric_axis"):    # an earlier run's, not these weights'
        cell_data.pop(stale, None)
    cell_data.update(weights=weights, alpha_beta_gamma=abg, config1=cls.config1.copy(),
                     status=cls.status.astype(np.int8), trilinear_distance=dist,
                     theorem=theorem)
    if args.theorem == "auto":
        cell_data["quadric_axis"] = res.quadric_axis
    report = {"input": args.mesh, "output": args.output, "bezier": args.bezier,
              "strategy": strategy, "n_cells": mesh.n_cells, "n_points": mesh.n_points,
              "n_valid": int(valid.sum()), "n_invalid": int(bad.size),
              "theorem": args.theorem, "n_theorem3": int(np.count_nonzero(theorem == 3)),
              # the cells without weights only (Theorem 3 cells are not Configuration 1:
              # their status is a Theorem 2 failure, but they have weights)
              "invalid_cells": {STATUS_NAMES[int(s)]: mesh.file_cell_ids(
                  bad[cls.status[bad] == s][:100]).tolist()
                  for s in np.unique(cls.status[bad])},
              "weights": None, "alpha_beta_gamma": None, "trilinear_distance": None,
              "samples_per_axis": args.samples}
    conf = res.conforming
    if conf is not None:
        cell_data["face_mismatch"] = res.cell_face_mismatch
    out = mesh.copy(cell_data=cell_data)
    # A Bézier input (``hexmap weights --bezier`` output read back): OUT's cells are linear
    # hexahedra with the new weights as cell data; kept as Bézier cells they carried the
    # input's RationalWeights, which readers (hexmap.read, locate) take over cell data
    # ``weights``.  ``--bezier`` writes the new weights as Bézier cells.
    out.rational_weights = None
    # The report's statistics (percentiles of 8e6 weights) and, with --bezier, the Bézier
    # file's point sharing and gathered arrays (points, ids, ...) are numpy and compiled
    # work, done on the other core while VTK writes (its writer releases the GIL): the
    # Bézier layout beside OUT's write, the statistics beside the Bézier file's (one thread
    # beside each writer: two cores); the main thread keeps the writes (their temporary
    # files, SIGTERM).
    work = (_bezier_work, args, out, weights) if args.bezier else \
        (_side_work, args, out, weights, abg, dist, conf)
    side = _Beside(*work)
    try:
        hexmap.write(args.output, out, overwrite_protect=[args.mesh],
                     compression=args.compression)
    finally:
        side.join()
    first = side.result()               # the statistics, or (--bezier) the Bézier layout
    bar.say(args, f"wrote {args.output}")
    for note in (skipped_note(mesh, args.output), sets_note(mesh, args.output),
                 renumbered_note(out, args.output)):
        if note:
            bar.say(args, note)
    stats, bezier_file = first, None
    if args.bezier:
        bar.start("bezier")
        side = _Beside(_side_work, args, out, weights, abg, dist, conf)
        from hexmap.io.bezier import write_bezier
        try:
            bezier_file = write_bezier(args.bezier, out, weights, share_tol=args.share_tol,
                                       skip_invalid=True, protect=[args.mesh, args.output],
                                       compression=args.compression, layout=first)
        finally:
            side.join()
        stats = side.result()
        bar.say(args, f"wrote {args.bezier}")
    report.update(stats)
    if args.bezier:
        report["bezier_file"] = bezier_file
    bar.close()
    t_end = time.perf_counter()
    report["time_s"] = {"read": t_read - t0, "weights": t_weights - t_read,
                        "trilinear_distance": t_dist - t_weights,
                        "write": t_end - t_dist, "total": t_end - t0}
    if args.json:
        dump_json(report)
    elif not args.quiet:
        sys.stdout.write(summary(report))
    return 1 if bad.size else 0


def _fmt(x):
    return "n/a" if x is None else f"{x:.3g}"


def _line(label, s):
    if not s["count"]:
        return f"  {label:<20} n/a"
    return (f"  {label:<20} min {_fmt(s['min'])}, median {_fmt(s['p50'])}, p95 "
            f"{_fmt(s['p95'])}, max {_fmt(s['max'])}")


def summary(r):
    """The human summary (what ``hexmap weights`` prints on stdout without ``--json``)."""
    lines = [f"hexmap weights {r['input']} (strategy {r['strategy']})",
             f"  cells               {r['n_cells']}: {r['n_valid'] - r['n_theorem3']} "
             f"Configuration 1 (Theorem 2 weights), "
             + (f"{r['n_theorem3']} Configuration 2 (Theorem 3 weights), "
                if r["theorem"] == "auto" else "")
             + f"{r['n_invalid']} without weights (NaN)"]
    for kind, ids in r["invalid_cells"].items():
        lines.append(f"    {kind}: cells {', '.join(map(str, ids[:10]))}"
                     + (" ..." if len(ids) > 10 else ""))
    lines.append(_line("weights", r["weights"]))
    for k in ("alpha", "beta", "gamma"):
        lines.append(_line(k, r["alpha_beta_gamma"][k]))
    lines.append(_line("trilinear distance", r["trilinear_distance"])
                 + f"   (relative to cell diagonal, {r['samples_per_axis']}^3 samples)")
    if "face_mismatch" in r:
        fm = r["face_mismatch"]
        lines.append(_line("face mismatch", fm) + f"   ({fm['n_interior_faces']} interior "
                     "faces, spread of log weight ratio)")
    if "bezier_file" in r:
        b = r["bezier_file"]
        lines.append(f"  bezier              {b['n_cells']} cells, {b['n_points']} points for "
                     f"{b['n_mesh_points']} mesh points ({b['n_duplicated']} split where cell "
                     "weights differ)")
    t = r["time_s"]
    lines.append(f"  time                {t['total']:.3g} s (read {t['read']:.3g}, weights "
                 f"{t['weights']:.3g}, distance {t['trilinear_distance']:.3g}, write "
                 f"{t['write']:.3g})")
    return "\n".join(lines) + "\n"

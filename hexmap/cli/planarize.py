"""``hexmap planarize MESH -o OUT.vtu``: move points until every face is planar and every cell
is in Configuration 1 (:func:`hexmap.planarize`), or refine with ``--split``.

``OUT`` gets point data ``displacement`` and cell data ``max_face_warp``, ``status``; beside
it, ``OUT_faces.vtp`` holds every unique face with ``warp_before`` and ``warp`` (VTK cannot
hold face data on a hexahedral grid).  ``OUT`` is written only when every face reached the
target and every cell is in Configuration 1; otherwise the faces and cells that could not
be brought there are listed (``--partial`` writes the unfinished mesh elsewhere, to look at).
Exit code 0 all planar and Configuration 1, 1 some faces or cells failed, 2 could not run.
"""

import os
import time

import numpy as np

from . import _common


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="hex mesh file (.vtu, .vts, .vtk, .msh, ...)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.vtu",
                        help="planarized mesh; OUT_faces.vtp beside it with per-face warps")
    parser.add_argument("--target", type=float, default=None, metavar="X",
                        help="relative face warp to reach on every face (default 1e-12)")
    parser.add_argument("--method", choices=("newton", "lattice"), default="newton",
                        help="newton (default): Gauss-Newton on the face constraints; "
                             "lattice: refit a structured grid (.vts or 'ijk' point data) to "
                             "a plane lattice")
    parser.add_argument("--split", action="store_true",
                        help="instead of moving points, refine every hexahedron into 48 that "
                             "are planar and convex by construction (exact; point data "
                             "interpolated linearly)")
    parser.add_argument("--max-iter", type=int, default=50, metavar="N",
                        help="Gauss-Newton iterations at most (default 50)")
    parser.add_argument("--local-global", type=int, default=0, metavar="N",
                        help="local/global (Shape-Up) iterations before Gauss-Newton "
                             "(default 0)")
    parser.add_argument("--relax", type=int, default=0, metavar="N",
                        help="after convergence, N closest-point relaxation steps towards the "
                             "input in the --normal-weight metric (default 0)")
    parser.add_argument("--drift", type=int, default=20, metavar="N",
                        help="after convergence, at most N iterations that slide the points "
                             "along the planarity constraints to bring the boundary back to "
                             "the input surface (default 20; 0: none)")
    parser.add_argument("--drift-metric", choices=("surface", "features"), default="surface",
                        help="what that phase measures: surface (default): distance of every "
                             "boundary point from the input boundary surface; features: "
                             "feature-edge points from their input feature lines and corners "
                             "from their input position, the others from the surface")
    parser.add_argument("--min-quality", default="auto", metavar="Q",
                        help="scaled Jacobian floor: 'auto' (default): no cell below 0.7 of "
                             "its input value; a number: no cell below it (cells already "
                             "below stay at least as good); 'off': no floor. Where planarity "
                             "needs it, the floor gives way on the cells it blocked; they "
                             "are listed")
    parser.add_argument("--plot", metavar="OUT.png",
                        help="picture of the boundary before and after (faces by log10 "
                             "relative warp) and of the boundary drift")
    parser.add_argument("--pin", metavar="IDS",
                        help="comma-separated point ids that must not move")
    parser.add_argument("--pin-mask", metavar="NAME",
                        help="point data array: points where it is nonzero do not move")
    parser.add_argument("--pin-boundary", action="store_true",
                        help="pin every boundary point")
    parser.add_argument("--pin-features", action="store_true",
                        help="pin the points of feature edges and corners (see "
                             "--feature-angle)")
    parser.add_argument("--feature-angle", type=float, default=30.0, metavar="DEG",
                        help="boundary edges whose faces meet at more than this many degrees "
                             "are feature edges: their points slide along them (default 30)")
    parser.add_argument("--normal-weight", type=float, default=10.0, metavar="W",
                        help="cost of leaving the input boundary surface relative to sliding "
                             "along it (default 10)")
    parser.add_argument("--partial", metavar="PARTIAL.vtu",
                        help="when not every face or cell gets there, write the unfinished "
                             "mesh here (never to -o)")
    parser.add_argument("--no-mismatch", action="store_true",
                        help="skip the conforming-weights face mismatch of the result")
    _common.add_common(parser)


def _ids(text):
    from hexmap.errors import InvalidArgumentError
    try:
        return np.array([int(t) for t in text.replace(" ", "").split(",") if t], dtype=np.int64)
    except ValueError:
        raise InvalidArgumentError(f"--pin {text!r}: expected comma-separated point ids such as "
                                   "'0,5,17'.") from None


def _min_quality(text):
    from hexmap.errors import InvalidArgumentError
    if text in ("auto", "off"):
        return None if text == "off" else "auto"
    try:
        value = float(text)
    except ValueError:
        value = np.nan
    if not -1 <= value <= 1:
        raise InvalidArgumentError(f"--min-quality {text!r}: expected 'auto', 'off' or a "
                                   "scaled Jacobian in [-1, 1], e.g. 0.3.")
    return value




def _check_pins(args, mesh, pin):
    """--pin ids in range and --pin-mask a point array of the mesh, named by their flags
    (the library's own messages name its arguments, ``pin`` and ``pin_mask``)."""
    from hexmap.errors import InvalidArgumentError
    p = mesh.n_points
    if pin is not None and pin.size and (pin.min() < 0 or pin.max() >= p):
        bad = pin[(pin < 0) | (pin >= p)]
        raise InvalidArgumentError(f"--pin {args.pin}: point id(s) {bad[:5].tolist()} are not in "
                                   f"{args.mesh}, whose points are 0..{p - 1}.")
    if args.pin_mask is None:
        return
    if args.pin_mask not in mesh.point_data:
        raise InvalidArgumentError(f"--pin-mask {args.pin_mask}: not a point data array of "
                                   f"{args.mesh}; it has {sorted(mesh.point_data) or 'none'}.")
    shape = np.shape(mesh.point_data[args.pin_mask])
    if len(shape) != 1:
        raise InvalidArgumentError(f"--pin-mask {args.pin_mask}: expected one value per point; "
                                   f"that array of {args.mesh} has shape {shape}.")


def _check_args(args):
    from hexmap.errors import InvalidArgumentError
    if args.target is not None and not 0 < args.target < 1:
        raise InvalidArgumentError(f"--target {args.target}: expected a relative warp in (0, 1), "
                                   "e.g. 1e-12.")
    if min(args.max_iter, args.local_global, args.relax, args.drift) < 0:
        raise InvalidArgumentError("--max-iter, --local-global, --relax and --drift must be "
                                   ">= 0.")
    if args.plot and not args.plot.lower().endswith(".png"):
        raise InvalidArgumentError(f"--plot {args.plot}: give a .png file name.")
    args.min_quality = _min_quality(args.min_quality)
    if not 0 < args.normal_weight < float("inf"):           # NaN too
        raise InvalidArgumentError(f"--normal-weight {args.normal_weight}: must be a finite "
                                   "number > 0 (default 10).")
    if not 0 <= args.feature_angle <= 180:
        # a dihedral angle: beyond 180 no edge is a feature edge, as if the option were off
        raise InvalidArgumentError(f"--feature-angle {args.feature_angle}: expected degrees "
                                   "in [0, 180] (default 30).")
    if args.split and args.method == "lattice":
        raise InvalidArgumentError("--split and --method lattice exclude each other; choose one.")
    pins = [flag for flag, given in (("--pin", args.pin), ("--pin-mask", args.pin_mask),
                                     ("--pin-boundary", args.pin_boundary),
                                     ("--pin-features", args.pin_features)) if given]
    if pins and args.method == "lattice":
        raise InvalidArgumentError(f"{', '.join(pins)}: --method lattice refits every point "
                                   "to a plane lattice and cannot keep points in place; use "
                                   "the default --method newton to pin points.")
    if args.split:
        ignored = pins + [flag for flag, given in (("--target", args.target is not None),
                                                   ("--plot", args.plot),
                                                   ("--partial", args.partial)) if given]
        if ignored:
            raise InvalidArgumentError(f"{', '.join(ignored)}: not used by --split (it moves no "
                                       "point: every output cell is planar by construction, "
                                       "and OUT is always written); drop "
                                       f"{'it' if len(ignored) == 1 else 'them'}, or run "
                                       "without --split.")


def _write(path, mesh, faces=None, face_arrays=None, protect=()):
    import hexmap
    from hexmap.io.report import faces_path, write_faces
    hexmap.write(path, mesh, overwrite_protect=list(protect))
    if faces is not None:
        write_faces(faces_path(path), mesh.points, faces, face_arrays, protect=protect)


def run_split(args, mesh):
    from hexmap import classify_cells
    from hexmap.meshing.planarsplit import split_to_planar
    t0 = time.perf_counter()
    res = split_to_planar(mesh)
    t_split = time.perf_counter() - t0
    cls = classify_cells(res.mesh.corners)
    ok = bool(cls.config1.all()) and not res.skipped_cells.size
    t0 = time.perf_counter()
    _write(args.output, res.mesh, protect=[args.mesh])
    report = {"ok": ok, "method": "split", "input": args.mesh, "output": args.output,
              "n_cells_before": res.n_cells_before, "n_cells_after": res.n_cells_after,
              "growth": res.growth, "n_points_after": res.mesh.n_points,
              "n_config1_cells": int(cls.config1.sum()),
              "max_warp_after": float(np.nanmax(cls.warp_rel)),
              "skipped_cells": res.skipped_cells[:50].tolist(),
              "n_skipped_cells": int(res.skipped_cells.size),
              "timings_s": {"split": t_split, "write": time.perf_counter() - t0}}
    if args.json:
        _common.dump_json(report)
    _common.info(args, f"split {res.n_cells_before} hexahedra into {res.n_cells_after} "
                       f"({res.growth:.0f}x); Configuration 1: {report['n_config1_cells']}/"
                       f"{res.n_cells_after}; max relative warp {report['max_warp_after']:.1e}")
    if res.skipped_cells.size:
        _common.info(args, f"{res.skipped_cells.size} cell(s) not split (inverted or not "
                           f"star-shaped from their centroid): "
                           f"{res.skipped_cells[:10].tolist()}")
    _common.info(args, f"wrote {args.output}")
    return 0 if ok else 1


def run(args):
    import hexmap
    from hexmap.meshing.planarize import DEFAULT_TARGET, planarize

    _check_args(args)
    _common.mesh_output(args.output)
    _common.mesh_output(args.partial, what="--partial")
    _common.guard_output(args.output, args.mesh)
    _common.guard_output(args.partial, args.mesh, what="--partial")
    _common.guard_output(args.plot, args.mesh, what="--plot")
    if not args.split:                  # OUT_faces.vtp beside -o / --partial
        from hexmap.io.report import faces_path
        for path, flag in ((args.output, "-o"), (args.partial, "--partial")):
            if path is not None:
                _common.guard_output(faces_path(path), args.mesh, what=f"{flag} {path}: its "
                                     "faces file")
    _common.distinct_outputs(("-o", args.output), ("--partial", args.partial),
                             ("--plot", args.plot))
    mesh = hexmap.read(args.mesh)
    if args.split and args.output.lower().endswith(".vts"):
        from hexmap.errors import InvalidArgumentError
        raise InvalidArgumentError(f"-o {args.output}: --split writes an unstructured mesh (48 "
                                   "cells per hexahedron); write .vtu or .vtk instead.")
    _common.structured_output(args.output, mesh)
    _common.structured_output(args.partial, mesh, what="--partial")
    if mesh.other_cells:
        _common.info(args, f"note: {sum(mesh.other_cell_counts.values())} non-hexahedral "
                           f"cell(s) {mesh.other_cell_counts} are kept; their points do not move")
    if args.split:
        return run_split(args, mesh)
    pin = _ids(args.pin) if args.pin else None
    _check_pins(args, mesh, pin)
    bar = _common.Progress(args.max_iter + args.local_global, "planarize", quiet=args.quiet)
    t0 = time.perf_counter()
    res = planarize(mesh, target=args.target or DEFAULT_TARGET, max_iter=args.max_iter,
                    pin=pin, pin_mask=args.pin_mask, pin_boundary=args.pin_boundary,
                    pin_features=args.pin_features, feature_angle=args.feature_angle,
                    method=args.method, local_global=args.local_global,
                    normal_weight=args.normal_weight, relax=args.relax, drift=args.drift,
                    drift_metric=args.drift_metric, min_quality=args.min_quality,
                    progress=lambda it, warp: bar(it))
    bar.close()
    report = res.to_dict()
    timings = report["timings_s"]
    report["max_conforming_face_mismatch"] = None
    if res.ok and not args.no_mismatch:
        t = time.perf_counter()
        report["max_conforming_face_mismatch"] = res.conforming_mismatch()
        timings["conforming_mismatch"] = time.perf_counter() - t
    # every key in every run: None where that output was not asked for or not written
    report.update(input=args.mesh, output=args.output if res.ok else None, partial=None,
                  plot=None)
    report["renamed_stale"] = dict(res.mesh.stale_names)     # the names they were kept as
    face_arrays = {"warp_before": res.warp_before, "warp": res.warp_after}
    t = time.perf_counter()
    if res.ok:
        _write(args.output, res.mesh, res.faces.faces, face_arrays, protect=[args.mesh])
    elif args.partial:
        _write(args.partial, res.mesh, res.faces.faces, face_arrays, protect=[args.mesh])
        report["partial"] = args.partial
    timings["write"] = time.perf_counter() - t
    if args.plot:
        from hexmap.io.report import plot_planarize
        t = time.perf_counter()
        d = res.diagonal if res.diagonal > 0 else 1.0
        plot_planarize(args.plot, mesh.points, res.mesh.points, res.faces.faces,
                       res.faces.boundary, res.warp_before, res.warp_after,
                       res.boundary_drift / d, name=os.path.basename(args.mesh))
        report["plot"] = args.plot
        timings["plot"] = time.perf_counter() - t
    timings["wall"] = time.perf_counter() - t0
    if args.json:
        _common.dump_json(report)
    if not args.quiet:
        import sys
        sys.stderr.write(format_summary(report))
    return 0 if res.ok else 1


def _floor_text(q):
    from hexmap.meshing.planarize import QUALITY_FRACTION
    if q is None:
        return " (no floor)"
    if isinstance(q, str):
        return f" (floor: {QUALITY_FRACTION:g} of each cell's input value)"
    return f" (floor {q:g})"


def _bins(h):
    edges = h["edges"]
    return [f"[{lo:.0e}, {hi:.0e})".replace("inf", " inf") for lo, hi in zip(edges[:-1],
                                                                              edges[1:])]


def format_summary(d):
    """The human-readable summary of a planarize report (``to_dict`` plus CLI fields)."""
    lines = [f"planarize {d['input']}: {d['n_cells']} hexahedra, {d['n_points']} points, "
             f"{d['n_faces']} faces (method {d['method']}, target {d['target']:g})"]
    pts = d["points"]
    lines.append(f"  points: {pts['interior']} interior, {pts['surface']} sliding on the "
                 f"boundary, {pts['feature_edge']} on feature edges, {pts['corner']} "
                 f"feature corners, {pts['fixed']} fixed")
    lines.append("relative warp of faces        before      after")
    hb, ha = d["warp_histogram_before"], d["warp_histogram_after"]
    for label, b, a in zip(_bins(hb), hb["counts"], ha["counts"]):
        if b or a:
            lines.append(f"  {label:<24} {b:>10} {a:>10}")
    lines.append(f"  max                      {d['max_warp_before']:>10.1e} "
                 f"{d['max_warp_after']:>10.1e}")
    cb, ca = d["cells_before"], d["cells_after"]
    lines.append("cells: " + ", ".join(f"{k} {cb[k]} -> {ca[k]}" for k in cb))
    sb, sa = d.get("scaled_jacobian_before"), d.get("scaled_jacobian_after")
    if sb and sa:
        lines.append(f"  scaled Jacobian min {sb['min']:.3f} -> {sa['min']:.3f}, p5 "
                     f"{sb['p5']:.3f} -> {sa['p5']:.3f}, median {sb['p50']:.3f} -> "
                     f"{sa['p50']:.3f}" + _floor_text(d.get("min_quality")))
    lines.append(f"displacement / bbox diagonal: max {d['max_displacement_rel']:.2e}, mean "
                 f"{d['mean_displacement_rel']:.2e}; boundary drift max "
                 f"{d['max_boundary_drift_rel']:.2e}")
    if d.get("n_quality_failed_cells"):
        cells = [c["cell"] for c in d["quality_failed_cells"][:10]]
        lines.append(f"  {d['n_quality_failed_cells']} cell(s) below their scaled-Jacobian "
                     f"floor (planarity needed it): {cells}")
    if d["n_held_points"]:
        lines.append(f"  {d['n_held_points']} point(s) held in place to keep cells convex")
    if d["n_inverted_input"]:
        lines.append(f"  {d['n_inverted_input']} cell(s) inverted or degenerate in the input "
                     f"(not repaired): {d['inverted_input'][:10]}")
    if d.get("max_conforming_face_mismatch") is not None:
        lines.append(f"conforming weights: max face mismatch "
                     f"{d['max_conforming_face_mismatch']:.2e} (log)")
    if d.get("renamed_stale"):
        renamed = d["renamed_stale"]
        lines.append("  arrays of the input geometry kept as before_<name> (stale on the new "
                     "points): " + ", ".join(n if new == f"before_{n}" else f"{n} (as {new})"
                                             for n, new in renamed.items()))
    lines.append("time: " + ", ".join(f"{k} {v:.2f}s" for k, v in d["timings_s"].items()))
    if d["ok"]:
        lines.append(f"result: OK: every face planar to {d['target']:g}, every cell in "
                     f"Configuration 1; wrote {d['output']}")
    else:
        lines.append(f"result: NOT PLANARIZED: {d['n_failed_faces']} face(s) above the target, "
                     f"{d['n_failed_cells']} cell(s) not in Configuration 1; "
                     f"{'wrote the unfinished mesh to ' + d['partial'] if d.get('partial') else 'nothing written'}"
                     + (f" ({d['n_inverted_input']} cell(s) inverted in the input: run `hexmap "
                        "fix` first, it reorders mirrored cells; --split skips inverted cells "
                        "and leaves holes there)" if d["n_inverted_input"] else
                        " (try --split for an exact refinement)"))
        for f in d["failed_faces"][:10]:
            lines.append(f"  face {f['face']} (points {f['points']}, cells {f['cells']}): warp "
                         f"{f['warp']:.2e}: {f['why']}")
        for c in d["failed_cells"][:10]:
            lines.append(f"  cell {c['cell']}: {c['why']}")
    return "\n".join(lines) + "\n"

"""``hexmap check MESH``: planarity of every face, Configuration 1 (Theorem 2) of every cell.

Prints a summary on stdout (or the JSON report with ``--json``); ``-o out.vtu`` writes the
hexahedra with per-cell arrays and, beside it, ``out_faces.vtp`` (every unique face once, as
a quad, with per-face arrays: VTK cannot hold face data on a hexahedral grid); ``--plot``
renders a picture.  Exit code 0 when every cell passes, 1 when problems were found, 2 when
the check could not run.
"""

import os
import sys

import numpy as np

from ._common import (
    Progress,
    add_common,
    dump_json,
    guard_output,
    info,
    keeps_cell_data,
    structured_output,
    tolerances,
)

#: Human names of the status codes in the summary.


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="mesh file (.vtu, .vts, .vtk, .msh, ...)")
    parser.add_argument("-o", "--output", metavar="OUT.vtu",
                        help="write the hexahedra with per-cell arrays (status, config1, "
                             "max_warp, min_margin, scaled_jacobian, volume, ...) to OUT, and "
                             "the faces with per-face arrays (warp, warp_abs, planar, ...) to "
                             "OUT_faces.vtp beside it; non-hexahedral cells are not written")
    parser.add_argument("--plot", metavar="OUT.png",
                        help="render a picture of the mesh with problem cells and nonplanar "
                             "faces highlighted (off-screen)")
    parser.add_argument("--planarity-tol", type=float, metavar="X",
                        help="relative face warp (distance from the best-fit plane over the "
                             "longer diagonal) above which a face is nonplanar (default 1e-9)")
    parser.add_argument("--convexity-tol", type=float, metavar="X",
                        help="relative margin (vertex-plane distance over the cell diagonal) a "
                             "vertex needs to be strictly inside a face plane (default 1e-9)")
    parser.add_argument("--no-quality", action="store_true",
                        help="skip VTK's scaled Jacobian and volume")
    parser.add_argument("--max-listed", type=int, default=100, metavar="K",
                        help="offending ids listed per category in --json (default 100)")
    add_common(parser)


def _tolerances(args):
    from hexmap.errors import InvalidArgumentError
    if args.max_listed < 0:
        raise InvalidArgumentError(f"--max-listed must be >= 0; got {args.max_listed}.")
    return tolerances(args)


def run(args):
    import hexmap
    from hexmap.io.report import faces_path, plot_check, write_check
    from hexmap.mesh.check import check_mesh

    tol = _tolerances(args)
    from hexmap.errors import InvalidArgumentError
    from hexmap.io import WRITE_FORMATS
    outputs = [(args.output, "-o"), (args.output and faces_path(args.output), "-o"),
               (args.plot, "--plot")]
    for path, flag in outputs:
        if path:
            guard_output(path, args.mesh, what=flag)
    if args.output and os.path.splitext(args.output)[1].lower() not in WRITE_FORMATS:
        raise InvalidArgumentError(f"-o {args.output}: unknown output format; give one of "
                                   f"{', '.join(WRITE_FORMATS)} (.vtu for ParaView).")
    keeps_cell_data(args.output, product="the per-cell results")
    if args.plot and not args.plot.lower().endswith(".png"):
        raise InvalidArgumentError(f"--plot {args.plot}: give a .png file name.")
    mesh = hexmap.read(args.mesh)
    structured_output(args.output, mesh)
    info(args, f"{args.mesh}: {mesh.n_cells} hexahedra, {mesh.n_points} points")
    bar = Progress(100, "check", quiet=args.quiet)
    try:
        report = check_mesh(mesh, tol=tol, quality=not args.no_quality, progress=bar)
    finally:
        bar.close()
    if args.json:
        dump_json(report.to_dict(max_listed=args.max_listed))
    else:
        sys.stdout.write(summary(report, args.mesh))
    if args.output:
        write_check(args.output, mesh, report, protect=[args.mesh])
        info(args, f"wrote {args.output} (cells) and {faces_path(args.output)} (faces)")
    if args.plot:
        plot_check(args.plot, mesh, report)
        info(args, f"wrote {args.plot}")
    return 0 if report.ok else 1


# ---- summary ---------------------------------------------------------------------------
def _fmt(x):
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.3g}"


def summary(report, name):
    """The human summary as text (what ``hexmap check`` prints without ``--json``)."""
    d = report.to_dict(max_listed=10, n_worst=5)
    lines = [f"hexmap check {name}"]
    other = ", ".join(f"{v} {k}" for k, v in d["n_other_cells"].items()) or "none"
    lines.append(f"  hexahedra   {d['n_cells']:>10}   other cells (not checked): {other}")
    lines.append(f"  points      {d['n_points']:>10}   duplicate points: {d['n_duplicate_points']}, "
                 f"unreferenced: {d['n_unreferenced_points']}")
    lines.append(f"  faces       {d['n_faces']:>10}   boundary {d['n_boundary_faces']}, interior "
                 f"{d['n_interior_faces']}, non-manifold {d['n_nonmanifold_faces']}")
    t = d["tolerances"]
    lines.append(f"  tolerances  planarity {t['planarity']:g} (relative warp), convexity "
                 f"{t['convexity']:g} (relative margin)")
    lines.append("")
    mf = d["max_warp_face"]
    where = f" (face {mf['face']}, cells {', '.join(map(str, mf['cells']))})" if mf else ""
    lines.append(f"faces: {d['n_nonplanar_faces']} nonplanar, {d['n_degenerate_faces']} "
                 f"degenerate; max relative warp {_fmt(d['max_warp'])}{where}, max absolute "
                 f"warp {_fmt(d['max_warp_abs'])}")
    lines += _histogram(d["warp_histogram"], t["planarity"])
    lines.append("")
    counts = [f"{d['n_config1_cells']} Configuration 1"] + [
        f"{d[f'n_{k}_cells']} {k}" for k in ("nonplanar", "nonconvex", "inverted", "degenerate")]
    lines.append("cells: " + ", ".join(counts))
    if d["n_config2_cells"]:
        lines.append(f"  of the nonplanar cells, {d['n_config2_cells']} satisfy Configuration 2 "
                     "(Theorem 3: birational with one pair of quadric faces)")
    lines.append(f"  smallest vertex-plane margin (relative): {_fmt(d['min_margin'])}")
    q = d["quality"]
    if q:
        sj, vol = q["scaled_jacobian"], q["volume"]
        lines.append(f"  scaled Jacobian (VTK): min {_fmt(sj['min'])}, p5 {_fmt(sj['p5'])}, "
                     f"median {_fmt(sj['p50'])}, max {_fmt(sj['max'])}")
        lines.append(f"  volume (VTK): min {_fmt(vol['min'])}, max {_fmt(vol['max'])}, total "
                     f"{_fmt(vol['total'])}")
    bad = [(k, v) for k, v in d["offending_cells"].items() if v["count"]]
    if bad:
        lines.append("")
        lines.append("cells not in Configuration 1 (first of each kind; those where Theorem 3 "
                     "applies are usable):")
        for kind, entry in bad:
            for cid, why in zip(entry["ids"][:5], entry["reasons"][:5]):
                lines.append(f"  cell {cid:<8} {kind:<11} {why}")
            if entry["count"] > 5:
                lines.append(f"  ... {entry['count'] - 5} more {kind} cells (--json lists "
                             "them)")
    worst = d["worst_cells"]
    lines.append("")
    lines.append("worst cells:")
    for key, label in (("warp", "largest face warp"), ("margin", "smallest margin"),
                       ("scaled_jacobian", "smallest scaled Jacobian")):
        entries = [e for e in worst.get(key) or [] if key != "warp" or e["value"] > 0]
        if entries:
            ids = ", ".join(f"{e['cell']} ({_fmt(e['value'])})" for e in entries[:5])
            lines.append(f"  {label + ':':<26} {ids}")
    lines.append("")
    if d["ok"] and d["n_config2_cells"]:
        lines.append(f"result: OK: every cell is in Configuration 1 ({d['n_config1_cells']}, "
                     f"Theorem 2) or 2 ({d['n_config2_cells']}, Theorem 3)")
    elif d["ok"]:
        lines.append("result: OK: every cell is in Configuration 1 (Theorem 2 applies)")
    else:
        lines.append("result: PROBLEMS FOUND")
        lines += [f"  - {p}" for p in d["problems"]]
    repairs = [f"removes the {d['n_unreferenced_points']} unreferenced points"
               if d["n_unreferenced_points"] else "",
               f"reorders the {d['n_inverted_cells']} mirrored (inverted) cells"
               if d["n_inverted_cells"] else "",
               f"with --merge-duplicates merges the {d['n_duplicate_points']} duplicate points"
               if d["n_duplicate_points"] else ""]
    repairs = [r for r in repairs if r]
    if repairs:
        lines.append(f"repair: `hexmap fix {name} -o OUT` " + ", ".join(repairs))
    return "\n".join(lines) + "\n"


def _edge(x):
    return "0" if x == 0 else f"{x:.0e}".replace("e-0", "e-").replace("e+00", "")


def _histogram(h, planarity, width=40):
    edges, counts = h["edges"], h["counts"]
    top = max(max(counts), 1)
    out = ["relative warp of faces (number of faces per bin):"]
    for lo, hi, c in zip(edges[:-1], edges[1:], counts):
        bar = "#" * int(round(width * c / top)) if c else ""
        if c and not bar:
            bar = "."
        label = f"[{_edge(lo)}, {_edge(hi)})"
        mark = f"   (planarity tolerance {planarity:g} inside)" if lo < planarity < hi else ""
        out.append(f"  {label:<16} {c:>10} {bar}{mark}")
        if hi == planarity:
            out.append(f"  {'-' * 16} planar above, nonplanar below (tolerance {planarity:g})")
    if h["n_degenerate"]:
        out.append(f"  {'degenerate':<16} {h['n_degenerate']:>10}")
    return out

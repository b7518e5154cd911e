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

from ._common import Progress, add_common, dump_json, guard_output, info, tolerances

#: Human names of the status codes in the summary.
_LABELS = {0: "Configuration 1", 1: "nonplanar", 2: "nonconvex", 3: "inverted", 4: "degenerate"}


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


def faces_path(output):
    """The faces file written beside ``-o OUT``: ``OUT`` without extension + ``_faces.vtp``."""
    return os.path.splitext(output)[0] + "_faces.vtp"


def run(args):
    import hexmap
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
    if args.plot and not args.plot.lower().endswith(".png"):
        raise InvalidArgumentError(f"--plot {args.plot}: give a .png file name.")
    mesh = hexmap.read(args.mesh)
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
        write_outputs(args.output, mesh, report, protect=[args.mesh])
        info(args, f"wrote {args.output} (cells) and {faces_path(args.output)} (faces)")
    if args.plot:
        plot(args.plot, mesh, report)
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
    lines.append(f"  points      {d['n_points']:>10}   duplicate points: {d['n_duplicate_points']}")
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
        lines.append("cells not in Configuration 1 (first of each kind):")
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
    if d["ok"]:
        lines.append("result: OK: every cell is in Configuration 1 (Theorem 2 applies)")
    else:
        lines.append("result: PROBLEMS FOUND")
        lines += [f"  - {p}" for p in d["problems"]]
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


# ---- files -----------------------------------------------------------------------------
def write_outputs(output, mesh, report, protect=()):
    """``output``: the hexahedra with :meth:`CheckReport.cell_arrays`; ``faces_path(output)``:
    the unique faces as quads with :meth:`CheckReport.face_arrays` (both atomic)."""
    import pyvista as pv

    import hexmap
    from hexmap.io import atomic_output
    from hexmap.mesh.mesh import Mesh

    cell_data = dict(mesh.cell_data)
    cell_data.update(report.cell_arrays())
    out = Mesh(mesh.points, mesh.cells, point_data=mesh.point_data, cell_data=cell_data,
               structured_shape=mesh.structured_shape, source=mesh.source)
    hexmap.write(output, out, other_cells="drop", overwrite_protect=list(protect))
    faces = report.faces.faces
    quads = np.hstack([np.full((len(faces), 1), 4), faces]).ravel()
    poly = pv.PolyData(mesh.points, faces=quads)
    for name, arr in report.face_arrays().items():
        poly.cell_data[name] = np.asarray(arr)
    with atomic_output(faces_path(output), protect=list(protect)) as tmp:
        poly.save(str(tmp))


def plot(path, mesh, report, window_size=(1200, 900)):
    """Render ``mesh`` off-screen to ``path``: translucent grey outer surface, problem
    cells in red (colour per status), nonplanar faces coloured by log10 relative warp."""
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkLogger

    from hexmap.io import atomic_output, to_pyvista

    pv.OFF_SCREEN = True
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)   # no "bad X server" warning
    grid = to_pyvista(mesh, other_cells="drop")
    grid.cell_data.clear()
    grid.point_data.clear()
    status = np.asarray(report.status)
    pl = pv.Plotter(off_screen=True, window_size=list(window_size))
    pl.set_background("white")
    try:
        surface = grid.extract_surface(algorithm="dataset_surface")
    except TypeError:                              # pyvista without the keyword
        surface = grid.extract_surface()
    clean = not np.any(status != 0)
    # A clean mesh is drawn solid (nothing to see through to); otherwise translucent, so
    # the problem cells inside show.
    pl.add_mesh(surface, color="lightsteelblue", opacity=0.85 if clean else 0.18,
                show_edges=True, edge_color="dimgray" if clean else "gray",
                line_width=1.0 if clean else 0.5)
    legend = [[f"mesh surface ({report.n_cells} cells)", "steelblue"]]
    colors = {1: "darkorange", 2: "purple", 3: "red", 4: "black"}
    for code, color in colors.items():
        ids = np.flatnonzero(status == code)
        if ids.size:
            pl.add_mesh(grid.extract_cells(ids), color=color, opacity=0.55, show_edges=True,
                        edge_color="black")
            legend.append([f"{_LABELS[code]} cells ({ids.size})", color])
    bad_faces = np.flatnonzero(report.face_status == 1)
    if bad_faces.size:
        faces = report.faces.faces[bad_faces]
        poly = pv.PolyData(mesh.points, faces=np.hstack([np.full((len(faces), 1), 4),
                                                         faces]).ravel())
        poly.cell_data["log10 relative warp"] = np.log10(report.face_warp[bad_faces])
        pl.add_mesh(poly, scalars="log10 relative warp", cmap="plasma", show_edges=True,
                    scalar_bar_args={"title": "log10 relative warp", "color": "black",
                                     "vertical": True, "position_x": 0.86,
                                     "position_y": 0.25})
        legend.append([f"nonplanar faces ({bad_faces.size}), by warp", "mediumvioletred"])
    n_ok = int(np.count_nonzero(status == 0))
    verdict = "OK" if report.ok else "problems found"
    title = (f"{os.path.basename(str(mesh.source or ''))}: {n_ok}/{report.n_cells} cells in "
             f"Configuration 1, {bad_faces.size} nonplanar faces ({verdict})")
    pl.add_text(title, position="upper_left", font_size=12, color="black")
    pl.add_legend(labels=legend, bcolor="white", border=True,
                  size=(0.34, 0.045 * len(legend)), loc="lower left", face="rectangle")
    pl.view_isometric()
    pl.camera.zoom(0.9)
    with atomic_output(path) as tmp:
        pl.screenshot(str(tmp))
    pl.close()

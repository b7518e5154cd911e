"""``hexmap mesh INPUT -o OUT.vtu``: a birational hex mesh from a closed surface or a tet mesh;
``hexmap mesh --shell N LAYERS R_IN R_OUT -o OUT.vtu``: a cubed-sphere shell (Theorem 3).

A surface (STL, PLY, OBJ, VTP, OFF) is tetrahedralized with fTetWild and every tetrahedron
split into 4 hexahedra; a volume mesh (``.vtu``, ``.vtk``, ``.msh``, ...) with tetrahedra,
wedges, pyramids and hexahedra is split directly.  The output has cell data ``weights``
(8 per cell, VTK order, Theorem 2), ``scaled_jacobian`` and ``source_cell``.
Exit codes: 0 every cell is in Configuration 1, 1 some are not (their weights are NaN),
2 could not run.
"""

import time

import numpy as np

from . import _common

#: Percentiles of the scaled Jacobian reported.
PERCENTILES = (1, 5, 25, 50)


def add_arguments(parser):
    parser.add_argument("input", metavar="INPUT", nargs="?",
                        help="closed triangle surface (STL/PLY/OBJ/VTP/OFF) or volume mesh "
                             "(.vtu/.vtk/.msh: tets, wedges, pyramids, hexes); not with --shell")
    parser.add_argument("--shell", nargs=4, metavar=("N", "LAYERS", "R_IN", "R_OUT"),
                        help="instead of INPUT: a cubed-sphere shell, N x N cells per cube "
                             "face, LAYERS radial layers between radii R_IN and R_OUT; its "
                             "cells are in Configuration 2 (Theorem 3 weights, cell data "
                             "theorem, quadric_axis), but for odd N those mirror-symmetric "
                             "across a panel's mid-plane, whose faces are planar "
                             "(Configuration 1, Theorem 2)")
    parser.add_argument("--projection", choices=("equiangular", "gnomonic"),
                        default="equiangular", help="cube face -> sphere map of --shell "
                                                    "(default equiangular)")
    parser.add_argument("--radial", choices=("geometric", "linear"), default="geometric",
                        help="spacing of the --shell radii (default geometric)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT",
                        help="output hex mesh (.vtu recommended)")
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--edge-length", type=float, metavar="L",
                      help="target tet edge length, absolute (surface input)")
    size.add_argument("--edge-length-rel", type=float, metavar="R",
                      help="target tet edge length relative to the bounding-box diagonal "
                           "(default 0.05)")
    parser.add_argument("--epsilon", type=float, default=1e-3, metavar="E",
                        help="fTetWild envelope, relative to the bounding-box diagonal "
                             "(default 1e-3)")
    parser.add_argument("--no-optimize", action="store_true",
                        help="skip fTetWild's quality optimisation (much faster, worse tets)")
    parser.add_argument("--threads", type=int, default=0, metavar="N",
                        help="fTetWild threads (default 0: all cores)")
    parser.add_argument("--open", choices=("error", "warn"), default="error",
                        help="open or non-manifold surface: refuse (default) or warn and let "
                             "fTetWild guess the inside")
    parser.add_argument("--weights", choices=("closest", "unit", "conforming"),
                        default="closest", help="free-weight strategy (default closest)")
    parser.add_argument("--tets-out", metavar="TETS.vtu",
                        help="also write the tetrahedra (fTetWild output is not deterministic: "
                             "keep them to reproduce a run)")
    _common.add_common(parser)


def _quality_summary(sj):
    return {"min": float(sj.min()), "max": float(sj.max()), "mean": float(sj.mean()),
            **{f"p{q}": float(np.percentile(sj, q)) for q in PERCENTILES}}


def _shell_numbers(values):
    from hexmap.errors import InvalidArgumentError
    try:
        n, layers, r_in, r_out = int(values[0]), int(values[1]), float(values[2]), float(values[3])
    except ValueError:
        raise InvalidArgumentError(f"--shell {' '.join(values)}: give N LAYERS R_IN R_OUT "
                                   "(two integers, two numbers), e.g. --shell 8 4 0.55 1") from None
    # named by the flag here (the library's refusal named its own `n`, `layers`, radii)
    if n < 1 or layers < 1 or not (0 < r_in < r_out < float("inf")):
        raise InvalidArgumentError(f"--shell {' '.join(values)}: N and LAYERS must be integers "
                                   ">= 1 and 0 < R_IN < R_OUT, e.g. --shell 8 4 0.55 1.")
    return n, layers, r_in, r_out


def _tet_options(args):
    """Refuse, before reading the input, fTetWild options it would refuse after (named
    there by its library arguments, `epsilon`, `edge_length`): named by their flags."""
    from hexmap.errors import InvalidArgumentError
    for flag, value in (("--epsilon", args.epsilon), ("--edge-length", args.edge_length),
                        ("--edge-length-rel", args.edge_length_rel)):
        if value is not None and not 0 < value < float("inf"):
            raise InvalidArgumentError(f"{flag} {value}: must be a finite number > 0.")
    if args.threads < 0:
        raise InvalidArgumentError(f"--threads {args.threads}: must be >= 0 (0: all cores).")


def _mesh_outputs(args):
    """Refuse, before any meshing (fTetWild may take minutes), the outputs the run could
    not write at its end: an -o format hexmap does not write, one that drops the weights
    (Abaqus, ...: the mesh was written without them, exit 0), a .vts (the hex mesh is
    unstructured), and a --tets-out that is not .vtu/.vtk (an unexpected ValueError)."""
    from hexmap.errors import InvalidArgumentError
    _common.keeps_cell_data(args.output, product="the weights")
    if args.output.lower().endswith(".vts"):
        raise InvalidArgumentError(f"-o {args.output}: a .vts file holds a structured grid and "
                                   "hexmap mesh builds an unstructured mesh; write .vtu or "
                                   ".vtk instead.")
    if args.tets_out is not None and not args.tets_out.lower().endswith((".vtu", ".vtk")):
        raise InvalidArgumentError(f"--tets-out {args.tets_out}: the tetrahedra are written "
                                   "as VTK; give a .vtu or .vtk file name.")


def run_shell(args):
    """``--shell``: cubed sphere, Theorem 3 weights (conforming if asked), written."""
    from hexmap.io import write
    from hexmap.mesh.assign import assign_weights
    from hexmap.mesh.quality import cell_quality
    from hexmap.meshing.shell import cubed_sphere

    _common.guard_output(args.output)
    _mesh_outputs(args)
    n, layers, r_in, r_out = _shell_numbers(args.shell)
    t0 = time.perf_counter()
    mesh = cubed_sphere(n, layers, r_in, r_out, projection=args.projection, radial=args.radial)
    assigned = assign_weights(mesh, theorem="auto", strategy=args.weights)
    sj = cell_quality(mesh, ("scaled_jacobian",))["scaled_jacobian"]
    mesh.cell_data.update(weights=assigned.weights, theorem=assigned.theorem,
                          quadric_axis=assigned.quadric_axis, scaled_jacobian=sj)
    write(args.output, mesh)
    counts = np.bincount(assigned.theorem, minlength=4)
    mismatch = None if assigned.conforming is None else float(
        np.nanmax(assigned.conforming.face_mismatch, initial=0.0))
    report = {"output": args.output, "shell": {"n": n, "layers": layers, "r_inner": r_in,
                                               "r_outer": r_out, "projection": args.projection,
                                               "radial": args.radial},
              "n_cells": mesh.n_cells, "n_points": mesh.n_points,
              "n_theorem2_cells": int(counts[2]), "n_theorem3_cells": int(counts[3]),
              "n_invalid_cells": int(counts[0]), "weights": args.weights,
              "max_face_mismatch": mismatch, "scaled_jacobian": _quality_summary(sj),
              "time_s": time.perf_counter() - t0}
    if args.json:
        _common.dump_json(report)
    _common.info(args, f"cubed-sphere shell: {mesh.n_cells} hexahedra, {mesh.n_points} points; "
                       f"Theorem 3: {counts[3]}, Theorem 2: {counts[2]}, neither: {counts[0]}"
                       + ("" if mismatch is None else f"; max face mismatch {mismatch:.2e}"))
    return 0 if counts[0] == 0 else 1


def run(args):
    from hexmap.errors import InvalidArgumentError
    from hexmap.io import is_surface_file, write, write_tets
    from hexmap.mesh.assign import assign_weights
    from hexmap.mesh.quality import cell_quality
    from hexmap.meshing import tetmesh

    if (args.input is None) == (args.shell is None):
        raise InvalidArgumentError("give INPUT (a surface or volume mesh) or --shell N LAYERS "
                                   "R_IN R_OUT, not both and not neither.")
    if args.shell is not None:
        return run_shell(args)
    _common.guard_output(args.output, args.input)
    _common.guard_output(args.tets_out, args.input, what="--tets-out")
    _common.distinct_outputs(("-o", args.output), ("--tets-out", args.tets_out))
    _mesh_outputs(args)
    _tet_options(args)
    t_start = time.perf_counter()
    if is_surface_file(args.input):
        import warnings
        _common.info(args, f"meshing {args.input} with fTetWild ...")
        with warnings.catch_warnings(record=True) as caught:
            # --open warn: the library's SurfaceWarning, as one diagnostic line (-q: none)
            # instead of Python's warning with the source file and line
            warnings.simplefilter("always", tetmesh.SurfaceWarning)
            res = tetmesh.surface_to_hexes(args.input, edge_length=args.edge_length,
                                           edge_length_rel=args.edge_length_rel,
                                           epsilon=args.epsilon, optimize=not args.no_optimize,
                                           threads=args.threads, open_surface=args.open)
        for w in caught:
            if issubclass(w.category, tetmesh.SurfaceWarning):
                _common.info(args, f"warning: {args.input}: {w.message}")
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    else:
        if args.edge_length is not None or args.edge_length_rel is not None:
            _common.info(args, "note: --edge-length applies to surface input only; ignored")
        res = tetmesh.volume_to_hexes(args.input)
    mesh, timings = res.mesh, dict(res.timings)

    t0 = time.perf_counter()
    assigned = assign_weights(mesh, theorem="2", strategy=args.weights)
    weights, valid, cls = assigned.weights, assigned.valid, assigned.classification
    mismatch = None if assigned.conforming is None else assigned.conforming.face_mismatch
    timings["weights"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sj = cell_quality(mesh, ("scaled_jacobian",))["scaled_jacobian"]
    timings["quality"] = time.perf_counter() - t0
    mesh.cell_data["weights"] = weights
    mesh.cell_data["scaled_jacobian"] = sj
    mesh.cell_data["config1"] = cls.config1.astype(np.int8)

    t0 = time.perf_counter()
    write(args.output, mesh)
    if args.tets_out:
        write_tets(args.tets_out, res.tet_points, res.tet_cells, protect=[args.input])
    timings["write"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start

    n_bad = int((~valid).sum())
    report = {
        "input": args.input, "output": args.output,
        "n_tets": int(len(res.tet_cells)), "n_cells": mesh.n_cells, "n_points": mesh.n_points,
        "n_kept_hexes": int(np.sum(mesh.cell_data["source_cell"] < 0)),
        "n_nonconforming_faces": res.n_nonconforming,
        "n_config1_cells": int(cls.config1.sum()), "n_invalid_cells": n_bad,
        "max_warp": float(np.nanmax(cls.warp_rel)),
        "scaled_jacobian": _quality_summary(sj),
        "weights": args.weights,
        "max_face_mismatch": None if mismatch is None or not len(mismatch)
        else float(np.max(mismatch)),
        "timings_s": timings,
    }
    if res.surface is not None:
        report["surface"] = res.surface._asdict()
        report["surface"]["closed"] = res.surface.closed
    if args.json:
        _common.dump_json(report)
    q = report["scaled_jacobian"]
    _common.info(args, f"{report['n_tets']} tets -> {mesh.n_cells} hexahedra, "
                       f"{mesh.n_points} points; Configuration 1: {report['n_config1_cells']}/"
                       f"{mesh.n_cells}; max relative warp {report['max_warp']:.2e}")
    _common.info(args, f"scaled Jacobian: min {q['min']:.3f}, p1 {q['p1']:.3f}, "
                       f"p5 {q['p5']:.3f}, median {q['p50']:.3f}")
    if res.n_nonconforming:
        _common.info(args, f"warning: {res.n_nonconforming} hexahedron face(s) meet a split "
                           "wedge/pyramid and are not conforming")
    if report["max_face_mismatch"] is not None:
        _common.info(args, f"conforming weights: max face mismatch "
                           f"{report['max_face_mismatch']:.2e} (log)")
    _common.info(args, "time: " + ", ".join(f"{k} {v:.2f}s" for k, v in timings.items()))
    if n_bad:
        _common.info(args, f"{n_bad} cell(s) are not in Configuration 1 (weights NaN): "
                           f"first ids {np.flatnonzero(~valid)[:10].tolist()}")
    _common.info(args, f"wrote {args.output}")
    return 1 if n_bad else 0

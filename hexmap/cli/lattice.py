"""``hexmap lattice``: build, edit and refit plane lattices for free-form deformation.

Build around an object::

    hexmap lattice --around OBJECT --shape NX NY NZ [--padding F] [--rotate pca|AX AY AZ]
                   [--edits EDITS.json] -o lattice.vtu [--bezier lattice_bezier.vtu]

Refit a lattice whose points were moved freely (and optionally edit it)::

    hexmap lattice --refit MOVED.vtu [--edits EDITS.json] -o OUT.vtu [--bezier B.vtu]

Edits file: ``{"edits": [{"family": "i", "index": 2, "offset": 0.1, "tilt": [0.05, 0, 0]}]}``
(offsets in length units; tilt added to the unit normal).  Output: a structured hex mesh
with point data ``ijk``, ``weights`` (shared, one per point) and, for ``--refit``,
``refit_displacement``; cell data ``weights (n, 8)``.  Exit codes: 0 success, 2 could not
run (including edits that fold the lattice).
"""

import json
import os
import time

import numpy as np

from . import _common


def add_arguments(parser):
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--around", metavar="OBJECT",
                     help="object (surface, mesh or point file) to fit the lattice around")
    src.add_argument("--refit", metavar="MESH",
                     help="structured lattice (.vts, or written by hexmap lattice) whose points "
                          "were moved freely: fit one plane per grid surface")
    parser.add_argument("--shape", type=int, nargs=3, metavar=("NX", "NY", "NZ"),
                        help="cells along each lattice axis (with --around)")
    parser.add_argument("--padding", type=float, default=None, metavar="F",
                        help="padding on every side, fraction of the object's extent "
                             "(default 0.1)")
    parser.add_argument("--rotate", nargs="+", metavar="R",
                        help="'pca' (object's principal axes) or three angles in degrees "
                             "(extrinsic x y z); default axis-aligned")
    parser.add_argument("--edits", metavar="EDITS.json",
                        help="plane edits to apply (JSON: {\"edits\": [{family, index, offset, "
                             "tilt}, ...]})")
    parser.add_argument("-o", "--output", required=True, metavar="OUT",
                        help="output lattice (.vtu or .vts)")
    parser.add_argument("--bezier", metavar="OUT_BEZIER.vtu",
                        help="also write the lattice as one rational Bezier volume "
                             "(VTK type 79, shared points)")
    _common.add_common(parser)


def _rotate_arg(values):
    from hexmap.errors import InvalidArgumentError
    if not values:
        return None
    if len(values) == 1 and values[0].lower() == "pca":
        return "pca"
    try:
        angles = [float(v) for v in values]
    except ValueError:
        angles = []
    if len(angles) != 3:
        raise InvalidArgumentError(f"--rotate takes 'pca' or three angles in degrees; got "
                                   f"{' '.join(values)}.")
    return angles


def _object_points(path):
    from hexmap.errors import MeshFileNotFoundError
    from hexmap.io import read_points
    if not os.path.exists(path):
        raise MeshFileNotFoundError(f"{path}: object file not found; check the path.")
    if path.lower().endswith((".csv", ".npy", ".vtp", ".vtu", ".vtk", ".vts")):
        return read_points(path)
    from hexmap.io import read_vtk
    data = read_vtk(path)
    return np.asarray(data.points, dtype=np.float64)


def _read_edits(path):
    from hexmap.errors import InvalidArgumentError, MeshFileNotFoundError
    if not os.path.exists(path):
        raise MeshFileNotFoundError(f"{path}: edits file not found.")
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except json.JSONDecodeError as exc:
        raise InvalidArgumentError(f"{path}: not valid JSON ({exc}).") from None
    edits = data.get("edits") if isinstance(data, dict) else data
    if not isinstance(edits, list):
        raise InvalidArgumentError(f"{path}: expected {{\"edits\": [...]}} or a list of edits.")
    return edits


def run(args):
    from hexmap.errors import InvalidArgumentError, InvalidMeshError
    from hexmap.io import read, write
    from hexmap.meshing import lattice as hl

    inputs = [args.around, args.refit, args.edits]
    _common.guard_output(args.output, *inputs)
    _common.keeps_cell_data(args.output, product="the conforming weights")
    _common.guard_output(args.bezier, *inputs, what="--bezier")
    _common.distinct_outputs(("-o", args.output), ("--bezier", args.bezier))
    t0 = time.perf_counter()
    # every key in every mode (None / 0 where it does not apply): docs/meshing.md
    report = {"object_points": None, "refit": None, "n_edits": 0}
    moved = None
    if args.around:
        if args.shape is None:
            raise InvalidArgumentError("--around needs --shape NX NY NZ (cells per axis).")
        if min(args.shape) < 1:
            raise InvalidArgumentError(f"--shape {' '.join(map(str, args.shape))}: give 3 cell "
                                       "counts >= 1, e.g. --shape 4 4 4.")
        padding = 0.1 if args.padding is None else args.padding
        if not (np.isfinite(padding) and padding >= 0):
            raise InvalidArgumentError(f"--padding {args.padding}: give a fraction >= 0 of the "
                                       "object's extent, e.g. 0.1.")
        rotate = _rotate_arg(args.rotate)
        points = _object_points(args.around)
        lat = hl.PlaneLattice.around(points, args.shape, padding=padding, rotate=rotate)
        report["object_points"] = len(points)
    else:
        ignored = [flag for flag, given in (("--shape", args.shape is not None),
                                            ("--padding", args.padding is not None),
                                            ("--rotate", args.rotate)) if given]
        if ignored:
            _common.info(args, f"note: {'/'.join(ignored)} {'is' if len(ignored) == 1 else 'are'}"
                               " ignored with --refit (the lattice keeps its own cells)")
        mesh = read(args.refit)
        shape, grid = hl.lattice_structure(mesh)
        lat, moved, rms = hl.refit(grid, shape)
        report["refit"] = {"max_displacement": float(moved.max()),
                           "mean_displacement": float(moved.mean()),
                           "max_plane_rms": float(max(r.max() for r in rms))}
    base, edits = lat, []
    if args.edits:
        edits = _read_edits(args.edits)
        try:
            lat = lat.apply_edits(edits)
        except InvalidArgumentError as exc:         # the file it is in
            raise InvalidArgumentError(f"--edits {args.edits}: {exc}") from None
        report["n_edits"] = len(edits)
    try:
        cls = lat.check()
    except InvalidMeshError as exc:
        raise _which_folds(exc, base, edits, args) from None
    out = lat.to_mesh()
    if moved is not None:
        out.point_data["refit_displacement"] = moved
    # Conforming weights (Theorem 2 per cell, shared per point); the closed form
    # |det(normals)| is exact, the least-squares solver confirms the mismatch is round-off.
    mismatch = _conforming_mismatch(out)
    write(args.output, out)
    bezier_file = None
    if args.bezier:
        from hexmap.io.bezier import write_bezier
        bezier_file = write_bezier(args.bezier, out, out.cell_data["weights"])
    report.update({
        "output": args.output, "bezier": args.bezier, "bezier_file": bezier_file,
        "shape": list(lat.shape),
        "n_cells": out.n_cells, "n_points": out.n_points,
        "n_config1_cells": int(cls.config1.sum()),
        "max_warp": float(np.nanmax(cls.warp_rel)),
        "max_face_mismatch": mismatch,
        "time_s": time.perf_counter() - t0,
    })
    if args.json:
        _common.dump_json(report)
    _common.info(args, f"lattice {lat.shape}: {out.n_cells} cells, {out.n_points} points, "
                       f"all in Configuration 1; max relative warp {report['max_warp']:.1e}")
    if report["refit"] is not None:
        r = report["refit"]
        _common.info(args, f"refit moved vertices by max {r['max_displacement']:.3g}, mean "
                           f"{r['mean_displacement']:.3g} (point data refit_displacement)")
    if mismatch is not None:
        _common.info(args, f"shared weights: max face mismatch {mismatch:.1e} (log)")
    _common.info(args, f"wrote {args.output}" + (f" and {args.bezier}" if args.bezier else ""))
    return 0


def _which_folds(exc, base, edits, args):
    """The check's error naming what folds the lattice: the refitted lattice itself, or the
    first edit of the file after which it is folded (the message blamed "the plane edits"
    even with no edits, and named no edit of a list)."""
    from hexmap.cell.geometry import classify_cells
    from hexmap.errors import InvalidMeshError
    from hexmap.tolerances import TOL
    cls = classify_cells(base.points[base.cells], tol=TOL) if np.isfinite(base.points).all() \
        else None
    if cls is None or not cls.config1.all():
        if args.refit:
            why = base._folded(cls) if cls is not None else "some vertices are at infinity"
            return InvalidMeshError(f"{args.refit}: the lattice refitted to its points is "
                                    f"folded before any edit: {why}; move its points so that "
                                    "no cell is inverted, then refit")
        return exc
    lat = base
    for e, edit in enumerate(edits):
        lat = lat.apply_edits([edit])
        try:
            lat.check()
        except InvalidMeshError as step:
            return InvalidMeshError(f"--edits {args.edits}: edit {e} {json.dumps(edit)} folds "
                                    f"the lattice: {step}")
    return exc


def _conforming_mismatch(mesh):
    """Max face mismatch of the lattice's weights over its interior faces."""
    from hexmap.mesh.conforming import face_mismatches
    _, mismatch = face_mismatches(mesh.cells, mesh.cell_data["weights"], faces=mesh.faces)
    return float(mismatch.max()) if len(mismatch) else 0.0

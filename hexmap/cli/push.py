"""``hexmap push MESH FIELD TARGET -o OUT``: a parametric field evaluated at physical points.

FIELD lives in MESH's parametric space: a ``.vti`` over index space (as ``hexmap pull``
writes it, or any image whose coordinates are ``I + s, J + t, K + u``) or per-cell samples
``.npz`` (arrays ``(n, M, M, M, ...)``).  Each TARGET point is located exactly in MESH
(closed-form inverse) and the field interpolated trilinearly in parametric space.  TARGET
is a point cloud (.csv/.npy/.vtp: OUT .csv/.npy/.vtp), a mesh (OUT a mesh file, or points)
or a ``.vti`` image / ``.vtr`` rectilinear grid (OUT of the same kind: the same grid with
the fields).  OUT has the fields plus
``valid`` and ``cell_id``.  Exit codes: 0 every point inside MESH, 1 some outside (NaN),
2 could not run.
"""

from pathlib import Path

import numpy as np

from ._common import (
    add_common,
    dump_json,
    guard_output,
    info,
    keeps_point_data,
    structured_output,
)
from .parametric import add_space_options, build_space

_POINTS = (".csv", ".npy", ".vtp")


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="hexahedral mesh (the parametrisation)")
    parser.add_argument("field", metavar="FIELD",
                        help="parametric field: .vti over index space, or .npz per-cell samples")
    parser.add_argument("target", metavar="TARGET",
                        help="where to evaluate: points (.csv, .npy, .vtp), a mesh, or a "
                             ".vti / .vtr grid")
    parser.add_argument("-o", "--output", metavar="OUT", required=True,
                        help="points file, mesh file, or the same kind of grid for a "
                             ".vti / .vtr TARGET")
    parser.add_argument("--fields", metavar="A,B", help="fields to push (default: all)")
    add_space_options(parser)
    add_common(parser)


def read_parametric_field(path):
    from hexmap.errors import MeshFileNotFoundError, MeshFormatError
    from hexmap.io.image import read_image
    suffix = Path(path).suffix.lower()
    if suffix == ".vti":
        return read_image(path)
    if suffix == ".npz":
        if not Path(path).exists():
            raise MeshFileNotFoundError(f"{path}: field file not found; check the path.")
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files if k != "valid"}
        except ValueError as exc:
            raise MeshFormatError(f"{path}: not a readable .npz file ({exc}).") from exc
    raise MeshFormatError(f"{path}: a parametric field is a .vti (index space) or .npz "
                          "(per-cell samples) file.")


def _pushed(space, field, pts, names):
    """``space.push`` with ``cell_id`` as the file's cell ids (``Mesh.file_ids``)."""
    res = space.push(field, pts, names=names)
    if "cell_id" in res:
        res["cell_id"] = space.mesh.file_cell_ids(res["cell_id"])
    return res


def run(args):
    import hexmap
    from hexmap.errors import InvalidArgumentError
    from hexmap.io import read_points, write_like, write_points
    from hexmap.query.transfer import merge_point_data

    inputs = (args.mesh, args.field, args.target)
    guard_output(args.output, *inputs)
    t_suffix, o_suffix = Path(args.target).suffix.lower(), Path(args.output).suffix.lower()
    like = t_suffix in (".vti", ".vtr") and o_suffix == t_suffix   # the same grid back
    if t_suffix not in _POINTS and o_suffix not in _POINTS and not like:
        # a mesh OUT: refused before any work where its format drops point data (.inp, ...)
        keeps_point_data(args.output, product="the pushed fields")
    if t_suffix in _POINTS and o_suffix not in _POINTS:
        raise InvalidArgumentError(f"-o {args.output}: points are written as .csv, .npy or "
                                   ".vtp.")
    names = [n for n in args.fields.split(",") if n] if args.fields else None
    space = build_space(args, args.mesh)
    field = read_parametric_field(args.field)
    if isinstance(field, hexmap.RegularGrid) and space.shape is None:
        raise InvalidArgumentError(f"{args.field}: an index-space image needs a structured "
                                   f"mesh, and {args.mesh} is not one; pull per-cell samples "
                                   "(hexmap pull ... -o OUT.npz) and push those.")
    if isinstance(field, dict) and "valid" in (names or []):
        names.remove("valid")
    if isinstance(field, hexmap.RegularGrid) and names is None:
        names = [n for n in field.point_data if n != "valid"]
    renamed = {}
    if t_suffix in _POINTS:
        pts = read_points(args.target)
        res = _pushed(space, field, pts, names)
        write_points(args.output, pts, res, protect=inputs)
    elif like:
        # an image or rectilinear grid TARGET comes back as the same kind of grid, as in
        # hexmap transfer; its own arrays are kept, as target_<name> where a pushed one
        # has the name
        if t_suffix == ".vti":
            from hexmap.io.image import read_image
            img = read_image(args.target)
            pts, own = img.points, dict(img.point_data or {})
        else:
            grid = hexmap.read(args.target)
            pts, own = grid.points, dict(grid.point_data)
        res = _pushed(space, field, pts, names)
        merged, renamed = merge_point_data(own, res)
        write_like(args.output, args.target, merged, protect=inputs)
    else:
        mesh = hexmap.read(args.target)
        if o_suffix not in _POINTS:     # a .vts OUT of a target that is no structured grid
            structured_output(args.output, mesh)
        pts = mesh.points
        res = _pushed(space, field, pts, names)
        if o_suffix in _POINTS:
            write_points(args.output, pts, res, protect=inputs)
        else:
            merged, renamed = merge_point_data(mesh.point_data, res)
            hexmap.write(args.output, mesh.copy(point_data=merged), overwrite_protect=inputs)
    for old, new in renamed.items():
        info(args, f"push: target point array {old!r} written as {new!r} (a pushed field, or "
                   f"an array the output adds, is named {old!r})")
    outside = int(len(pts) - res["valid"].sum())
    if args.json:
        dump_json({"mesh": args.mesh, "field": args.field, "target": args.target,
                   "output": args.output, "points": len(pts), "outside": outside,
                   "renamed": {"target": renamed}})
    info(args, f"pushed {len(res) - 2} field(s) to {len(pts)} points"
               + (f", {outside} outside {args.mesh} (NaN)" if outside else "")
               + f"; wrote {args.output}")
    return 1 if outside else 0

"""``hexmap pull MESH FIELD -o OUT``: a physical field sampled on a grid in parametric space.

FIELD is a physical field: a hexahedral mesh with point/cell data (interpolated as by
``hexmap transfer``) or a ``.vti`` image such as a CT volume (trilinear).  It is sampled at
the images of a regular grid in MESH's parametric space (exact forward map):

- OUT ``.vti``: an image over index space ``[0, NI] x [0, NJ] x [0, NK]`` with
  ``--samples-per-cell M`` intervals per cell edge (spacing ``1/M``): the "straightened"
  volume (structured meshes only);
- OUT ``.npz``: per-cell reference samples, one array ``(n, M, M, M, ...)`` per field at
  ``stu = (a, b, c) / (M - 1)``, ``M >= 2``.

Samples whose image lies outside FIELD are NaN (``valid`` 0).  Exit codes: 0 all samples
inside FIELD, 1 some outside, 2 could not run.
"""

from pathlib import Path

import numpy as np

from ._common import add_common, dump_json, guard_output, info
from .parametric import add_space_options, build_space


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="hexahedral mesh whose parametric space "
                                                     "is sampled")
    parser.add_argument("field", metavar="FIELD",
                        help="physical field: a hex mesh with point/cell data, or a .vti image")
    parser.add_argument("-o", "--output", metavar="OUT", required=True,
                        help=".vti (grid over index space) or .npz (per-cell samples)")
    parser.add_argument("--samples-per-cell", type=int, default=4, metavar="M",
                        help="intervals per cell edge for .vti, points per cell edge for .npz "
                             "(default 4)")
    parser.add_argument("--fields", metavar="A,B", help="fields to pull (default: all)")
    add_space_options(parser)
    add_common(parser)


def read_field(path):
    """A physical field file: a RegularGrid for .vti, else a hex Mesh."""
    import hexmap
    from hexmap.io.image import read_image
    return read_image(path) if Path(path).suffix.lower() == ".vti" else hexmap.read(path)


def save_npz(path, arrays, protect):
    from hexmap.io import atomic_output
    with atomic_output(path, protect=protect) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


def run(args):
    from hexmap.errors import InvalidArgumentError
    from hexmap.io.image import write_image

    guard_output(args.output, args.mesh, args.field)
    suffix = Path(args.output).suffix.lower()
    if suffix not in (".vti", ".npz"):
        raise InvalidArgumentError(f"-o {args.output}: give .vti (index-space grid) or .npz "
                                   "(per-cell samples).")
    least = 1 if suffix == ".vti" else 2     # intervals per edge / points per edge
    if args.samples_per_cell < least:
        raise InvalidArgumentError(
            f"--samples-per-cell {args.samples_per_cell}: give an integer >= {least} for a "
            f"{suffix} output ({'intervals' if least == 1 else 'points'} per cell edge).")
    names = [n for n in args.fields.split(",") if n] if args.fields else None
    space = build_space(args, args.mesh)
    if suffix == ".vti" and space.shape is None:
        raise InvalidArgumentError(f"-o {args.output}: {args.mesh} is not a structured grid, so "
                                   "it has no index space; write per-cell samples instead "
                                   "(-o OUT.npz).")
    field = read_field(args.field)
    protect = (args.mesh, args.field)
    if suffix == ".vti":
        grid = space.pull(field, to="index", samples_per_cell=args.samples_per_cell,
                          names=names)
        values = grid.point_data
        ok = np.all([np.isfinite(v.reshape(len(v), -1)).all(axis=1) for v in values.values()],
                    axis=0) if values else np.ones(grid.n_points, bool)
        grid.point_data["valid"] = ok.astype(np.uint8)
        write_image(args.output, grid, protect=protect)
        n, n_fields = grid.n_points, len(values) - 1
    else:
        samples = space.pull(field, to="cells", samples_per_cell=args.samples_per_cell,
                             names=names)
        m = args.samples_per_cell
        ok = np.all([np.isfinite(v.reshape(v.shape[:4] + (-1,))).all(axis=-1)
                     for v in samples.values()], axis=0) if samples else \
            np.ones((space.n_cells, m, m, m), bool)
        samples["valid"] = ok.astype(np.uint8)
        save_npz(args.output, samples, protect)
        n, n_fields = ok.size, len(samples) - 1
    bad = int(n - ok.sum())
    if args.json:
        dump_json({"mesh": args.mesh, "field": args.field, "output": args.output,
                   "samples": n, "outside": bad, "index_shape": space.shape})
    info(args, f"pulled {n_fields} field(s) at {n} "
               f"parametric samples" + (f", {bad} outside {args.field} (NaN)" if bad else "")
               + f"; wrote {args.output}")
    return 1 if bad else 0

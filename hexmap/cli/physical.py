"""``hexmap physical MESH PARAMS -o OUT``: physical points of parametric coordinates.

PARAMS holds ``cell_id, s, t, u`` or index coordinates ``I_s, J_t, K_u`` (structured
meshes), as ``hexmap parametric`` writes them (.csv, .npy, .vtp; see
:func:`hexmap.cli.parametric.iter_params`); .npy/.csv are streamed (``--chunk-size``).  Each row goes through its cell's rational
trilinear map.  OUT (.csv/.npy/.vtp) has the points, the parameters and ``valid`` (0 where
the cell is -1 or the index coordinates are beyond ``[0, N]``: those points are NaN).
Exit codes: 0 every row mapped, 1 some invalid, 2 could not run.
"""

import numpy as np

from ._common import (
    add_chunk_size,
    add_common,
    dump_json,
    guard_output,
    info,
    points_output,
)
from .parametric import INDEX_COLUMNS, add_space_options, build_space, iter_params


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="hexahedral mesh file")
    parser.add_argument("params", metavar="PARAMS",
                        help="parametric points: cell_id,s,t,u or I_s,J_t,K_u (.csv, .npy, .vtp)")
    parser.add_argument("-o", "--output", metavar="OUT", required=True,
                        help="output points .csv, .npy or .vtp")
    add_space_options(parser)
    add_chunk_size(parser, "rows")
    add_common(parser)


def _id_range(mesh):
    return f"{mesh.file_ids.min()}..{mesh.file_ids.max()}, not every one"


def run(args):
    """Streams .npy/.csv parameters to .npy/.csv output in bounded memory."""
    from hexmap.errors import InvalidArgumentError
    from hexmap.io import PointsWriter

    guard_output(args.output, args.mesh, args.params)
    points_output(args.output)
    kind, chunks = iter_params(args.params, args.chunk_size)
    space = build_space(args, args.mesh)
    if kind == "index" and space.shape is None:
        raise InvalidArgumentError(f"{args.params} holds index coordinates, but {args.mesh} is "
                                   "not a structured grid; give cell_id, s, t, u instead.")
    total = bad = 0
    with PointsWriter(args.output, protect=(args.mesh, args.params)) as out:
        for cell_ids, params in chunks:
            rows = None
            if cell_ids is not None and len(cell_ids):
                rows = space.mesh.hex_index(cell_ids)      # cell_id: the file's ids
                if ((rows < -1).any() or cell_ids.min() < -1) and not space.mesh.renumbered:
                    raise InvalidArgumentError(
                        f"{args.params}: cell_id must lie in -1..{space.n_cells - 1}; got "
                        f"{cell_ids.min()}..{cell_ids.max()}.")
                if (rows < -1).any() or cell_ids.min() < -1:
                    first = int(cell_ids[np.flatnonzero((rows < -1) | (cell_ids < -1))[0]])
                    raise InvalidArgumentError(
                        f"{args.params}: cell_id {first} is not a hexahedron of {args.mesh} "
                        f"(its hexahedra have file cell ids {_id_range(space.mesh)}, -1 for "
                        "none); give the ids `hexmap parametric` wrote.")
            elif cell_ids is not None:
                rows = cell_ids
            points = space.to_physical(params, cell_ids=rows)
            valid = np.isfinite(points).all(axis=1)
            names = ("s", "t", "u") if cell_ids is not None else INDEX_COLUMNS
            arrays = dict(zip(names, params.T))
            if cell_ids is not None:
                arrays = {"cell_id": cell_ids, **arrays}
            arrays["valid"] = valid.astype(np.uint8)
            out.write(points, arrays)
            total += len(points)
            bad += int((~valid).sum())
    if args.json:
        dump_json({"mesh": args.mesh, "params_file": args.params, "output": args.output,
                   "points": total, "invalid": bad})
    info(args, f"mapped {total - bad} of {total} parametric points"
               + (f", {bad} invalid (NaN)" if bad else "") + f"; wrote {args.output}")
    return 1 if bad else 0

"""``hexmap parametric MESH POINTS -o OUT``: parametric coordinates of physical points.

For each point: ``cell_id, s, t, u`` (the containing cell and the closed-form birational
inverse) and, for a structured mesh (``.vts``, a lattice written by ``hexmap lattice``, or
a mesh whose connectivity is a grid), the index coordinates ``I_s, J_t, K_u`` =
``(I + s, J + t, K + u)``.  Points are read and written as by ``hexmap locate`` (.csv/.npy
streamed in ``--chunk-size`` chunks, VTK files whole); OUT also has ``inside``.
``hexmap physical`` reads OUT back.  Exit codes: 0 every point located, 1 some outside the
mesh, 2 could not run.
"""

import numpy as np

from ._common import (
    add_chunk_size,
    add_common,
    dump_json,
    guard_output,
    info,
    points_output,
    weights_option,
)

#: Column names of the index coordinates in files.
INDEX_COLUMNS = ("I_s", "J_t", "K_u")


def add_space_options(parser):
    """Options shared by parametric, physical, pull and push."""
    parser.add_argument("--weights", metavar="NAME",
                        help="the mesh's 8-component cell array NAME as birational weights; "
                             "default: its cell array 'weights' if birational (as hexmap "
                             "lattice and hexmap weights write), else conforming weights "
                             "(cells agree on shared faces)")
    parser.add_argument("--no-grid", action="store_true",
                        help="cell coordinates only: do not look for a grid structure")
    parser.add_argument("--strict", action="store_true",
                        help="refuse a mesh with cells outside Configurations 1 and 2; "
                             "default: those cells use the trilinear map (Newton), their "
                             "points get exact = 0")


def build_space(args, path):
    """A :class:`hexmap.ParametricSpace` of the mesh file ``path`` from the shared options;
    errors name the file."""
    import hexmap
    from hexmap.errors import NotBirationalError

    mesh = hexmap.read(path)
    weights = weights_option(args.weights, mesh, path)
    weights = "auto" if weights is None else weights
    try:
        return hexmap.ParametricSpace(mesh, weights=weights,
                                      grid=False if args.no_grid else None,
                                      strict=args.strict)
    except NotBirationalError as exc:
        if str(exc).startswith(str(path)):
            raise
        raise NotBirationalError(f"{path}: {exc}") from None


def add_arguments(parser):
    parser.add_argument("mesh", metavar="MESH", help="hexahedral mesh file")
    parser.add_argument("points", metavar="POINTS",
                        help="points: .csv, .npy, or the points of a "
                        ".vtp/.vtu/.vtk/.vts/.vti/.vtr file")
    parser.add_argument("-o", "--output", metavar="OUT", required=True,
                        help="output .csv, .npy or .vtp with cell_id, s, t, u, inside, exact (and "
                             "I_s, J_t, K_u for a structured mesh)")
    parser.add_argument("--outside", choices=("none", "error"), default="none",
                        help="points inside no cell: cell_id -1 and NaN (none, default) or fail")
    add_space_options(parser)
    add_chunk_size(parser)
    add_common(parser)


def run(args):
    from hexmap.io import PointsWriter, iter_points

    from .locate import outside_error

    guard_output(args.output, args.mesh, args.points)
    points_output(args.output)
    space = build_space(args, args.mesh)
    _, chunks = iter_points(args.points, args.chunk_size)
    done = outside = 0
    with PointsWriter(args.output, protect=(args.mesh, args.points)) as out:
        for pts in chunks:
            res = space.to_parametric(pts)
            if args.outside == "error" and not res.inside.all():
                first = int(np.flatnonzero(~res.inside)[0])
                raise outside_error(done + first, pts[first], accept=("none",))
            arrays = {"cell_id": space.mesh.file_cell_ids(res.cell_ids),   # the file's ids
                      "s": res.stu[:, 0], "t": res.stu[:, 1],
                      "u": res.stu[:, 2], "inside": res.inside.astype(np.uint8),
                      "exact": res.exact.astype(np.uint8)}
            if res.index is not None:
                arrays.update(zip(INDEX_COLUMNS, res.index.T))
            out.write(pts, arrays)
            done += len(pts)
            outside += int((~res.inside).sum())
    report = {"mesh": args.mesh, "points_file": args.points, "output": args.output,
              "points": done, "found": done - outside, "outside": outside,
              "index_shape": list(space.shape) if space.shape else None,
              "max_face_mismatch": space.face_mismatch}
    if args.json:
        dump_json(report)
    grid = f"index space {space.shape}" if space.shape else "cell coordinates only (no grid)"
    info(args, f"{args.mesh}: {space.n_cells} cells, {grid}; located {done - outside} of "
               f"{done} points, {outside} outside; wrote {args.output}")
    return 1 if outside else 0


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def iter_params(path, chunk_size=1 << 20):
    """Parametric points from a file, in chunks: ``(kind, chunks)``.

    Columns ``cell_id, s, t, u`` (``kind == "cell"``) or ``I_s, J_t, K_u`` (``"index"``), by
    name in a .csv header, .npy structured array (what ``hexmap parametric`` writes) or .vtp
    point data; a plain ``(k, 3)`` .npy or 3-column .csv holds index coordinates, a
    ``(k, 4)`` one ``cell_id, s, t, u``.  ``chunks`` yields ``(cell_ids or None, params
    (m, 3))``; .npy files are memory-mapped and .csv files parsed ``chunk_size`` lines at a
    time (bounded memory), .vtp files read whole.
    """
    import itertools
    from pathlib import Path

    from hexmap.errors import MeshFileNotFoundError, MeshFormatError
    p = Path(path)
    if not p.exists():
        raise MeshFileNotFoundError(f"{path}: parameters file not found; check the path.")
    suffix = p.suffix.lower()
    cell_names, index_names = ("cell_id", "s", "t", "u"), INDEX_COLUMNS

    def kind_of(names):
        if all(n in names for n in cell_names):
            return "cell", cell_names
        if all(n in names for n in index_names):
            return "index", index_names
        raise MeshFormatError(f"{path}: found columns {sorted(names)}; expected cell_id, s, "
                              f"t, u or {', '.join(index_names)}.")

    if suffix == ".npy":
        try:
            arr = np.load(p, mmap_mode="r", allow_pickle=False)
        except ValueError as exc:
            raise MeshFormatError(f"{path}: not a readable .npy file ({exc}).") from exc
        if arr.dtype.names:
            kind, names = kind_of(arr.dtype.names)
            table = lambda a, b: np.column_stack([arr[n][a:b] for n in names])  # noqa: E731
        elif arr.ndim == 2 and arr.shape[1] in (3, 4):
            kind = "index" if arr.shape[1] == 3 else "cell"
            table = lambda a, b: np.asarray(arr[a:b], dtype=np.float64)          # noqa: E731
        else:
            raise MeshFormatError(f"{path}: expected a structured array or a (k, 3) / (k, 4) "
                                  f"array; got {arr.dtype} {arr.shape}.")
        n = len(arr)
        tables = (table(a, min(a + chunk_size, n)) for a in range(0, max(n, 1), chunk_size))
    elif suffix == ".csv":
        with open(p, encoding="utf-8") as fh:
            head = fh.readline().strip()
        names = [h.strip() for h in head.lstrip("#").split(",")]
        has_header = any(n in names for n in ("cell_id", *index_names)) or \
            not all(_is_number(n) for n in names if n)   # a header, not one of ours
        if has_header:
            kind, wanted = kind_of(names)
            cols = [names.index(n) for n in wanted]
        else:
            width = len(head.split(","))
            if width not in (3, 4):
                raise MeshFormatError(f"{path}: expected 3 (I_s, J_t, K_u) or 4 (cell_id, s, t, "
                                      f"u) columns without a header; got {width}.")
            kind, cols = ("index" if width == 3 else "cell"), list(range(width))

        def csv_tables():
            with open(p, encoding="utf-8") as fh:
                if has_header:
                    fh.readline()
                row = 1 if has_header else 0
                while True:
                    lines = list(itertools.islice(fh, chunk_size))
                    if not lines:
                        return
                    try:
                        t = np.loadtxt(lines, delimiter=",", ndmin=2)
                    except ValueError as exc:
                        raise MeshFormatError(f"{path}: a row after line {row} is not numbers "
                                              f"({exc}).") from None
                    row += len(lines)
                    if t.size:
                        yield t[:, cols]
        tables = csv_tables()
    elif suffix == ".vtp":
        from hexmap.io import read_vtk
        data = read_vtk(p)
        kind, names = kind_of(list(data.point_data.keys()))
        tables = iter([np.column_stack([np.asarray(data.point_data[n]) for n in names])])
    else:
        raise MeshFormatError(f"{path}: parameters are read from .csv, .npy or .vtp; got "
                              f"{suffix or 'no extension'}.")

    def chunks():
        for t in tables:
            t = np.asarray(t, dtype=np.float64).reshape(-1, 4 if kind == "cell" else 3)
            if kind == "index":
                yield None, t
                continue
            cid = t[:, 0]
            ok = np.isfinite(cid)
            if not np.array_equal(cid[ok], np.round(cid[ok])) or not ok.all():
                raise MeshFormatError(f"{path}: column cell_id must hold integers (-1 for "
                                      "none).")
            yield cid.astype(np.int64), np.ascontiguousarray(t[:, 1:])
    return kind, chunks()

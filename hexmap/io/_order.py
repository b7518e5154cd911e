"""The order in which a mesh's cells are written: the file's own (``Mesh.file_ids`` and
``Mesh.other_file_ids``), so that a read-write round trip keeps every cell's id."""

import numpy as np


def written_blocks(mesh, other_cells="keep", by_type=False, sources=False):
    """``[(meshio type name, (m, k) int64 connectivity, rows), ...]``: the cells of ``mesh``
    in ascending file id, consecutive cells of one block grouped; ``rows`` are the
    hexahedra's rows of ``mesh.cells`` (for their cell data), None for other cells.

    With ``other_cells="drop"`` only the hexahedra are written, in file order.  A mesh
    numbered as hexmap numbers new meshes (hexahedra first) gives the blocks as they are.
    ``by_type=True``: one block per cell type (in the order types first appear, each in
    ascending file id), for formats that store cells by type (MED, SU2, MDPA): the
    file ids of the written file then follow that grouping.
    ``sources=True``: each item has a fourth entry, ``[(k, rows), ...]``: the block ``k`` of
    ``mesh.other_cells`` and its rows that the written block's cells are (empty for
    hexahedra), for :func:`block_cell_data` to write their ``mesh.other_cell_data``.
    """
    blocks = [("hexahedron", mesh.cells, mesh.file_ids, -1)]
    if other_cells == "keep":
        blocks += [(t, c, ids, k) for k, ((t, c), ids) in enumerate(zip(
            mesh.other_cells, mesh.other_file_ids)) if len(c)]
    ids = np.concatenate([b[2] for b in blocks])
    order = np.argsort(ids, kind="stable")
    out = []
    if np.array_equal(order, np.arange(len(order))):
        for t, c, _, k in blocks:
            rows = np.arange(len(c))
            out.append((t, c, rows if k < 0 else None, [] if k < 0 else [(k, rows)]))
    else:
        which = np.concatenate([np.full(len(b[1]), i) for i, b in enumerate(blocks)])[order]
        row = np.concatenate([np.arange(len(b[1])) for b in blocks])[order]
        cuts = np.flatnonzero(np.diff(which)) + 1
        for start, stop in zip(np.r_[0, cuts], np.r_[cuts, len(order)]):
            t, conn, _, k = blocks[which[start]]
            rows = row[start:stop]
            out.append((t, conn[rows], rows if k < 0 else None, [] if k < 0 else [(k, rows)]))
    out = _grouped(out) if by_type else out
    return out if sources else [b[:3] for b in out]


def _grouped(blocks):
    """``blocks`` merged into one per type (first appearance order)."""
    names = list(dict.fromkeys(b[0] for b in blocks))
    out = []
    for name in names:
        mine = [b for b in blocks if b[0] == name]
        conn = np.concatenate([b[1] for b in mine])
        rows = None if mine[0][2] is None else np.concatenate([b[2] for b in mine])
        out.append((name, conn, rows, [p for b in mine for p in b[3]]))
    return out


def block_cell_data(arr, blocks, name=None, other=None):
    """Per written block, the rows of the hexahedra's cell data ``arr`` (n, ...); for other
    cells their rows of ``other`` (``mesh.other_cell_data``: the file's values, such as a
    Gmsh boundary's ``gmsh:physical`` tags) where it has ``name`` in a shape and dtype
    ``arr`` can take (``blocks`` from :func:`written_blocks` with ``sources=True``), else
    fill rows (NaN for floats, 0 otherwise)."""
    arr = np.asarray(arr)
    fill = np.nan if arr.dtype.kind == "f" else 0
    out = []
    shaped = {}                 # other block k -> its rows shaped like arr (once per block:
    for block in blocks:        # a mesh of alternating types writes one run per cell)
        conn, rows = block[1], block[2]
        if rows is not None:
            out.append(arr[rows])
            continue
        pieces = block[3] if len(block) > 3 and other is not None else []
        for k, _ in pieces:
            if k not in shaped:
                shaped[k] = _like(other[k][name], arr) if name in other[k] else None
        values = [shaped[k] for k, _ in pieces]
        if pieces and all(v is not None for v in values):
            out.append(np.concatenate([v[r] for v, (_, r) in zip(values, pieces)])
                       .astype(arr.dtype, copy=False))
        else:
            out.append(np.full((len(conn),) + arr.shape[1:], fill, dtype=arr.dtype))
    return out


def _like(values, arr):
    """``values`` (m, ...) in the row shape of ``arr`` (a written array may be flattened to
    ``(n, -1)``), or None when they do not fit it or its dtype."""
    values = np.asarray(values)
    width = int(np.prod(arr.shape[1:], dtype=np.int64))
    if values.ndim == 0 or values.size != len(values) * width or not np.can_cast(
            values.dtype, arr.dtype, "same_kind"):
        return None
    return values.reshape((len(values),) + arr.shape[1:])

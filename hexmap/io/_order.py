"""The order in which a mesh's cells are written: the file's own (``Mesh.file_ids`` and
``Mesh.other_file_ids``), so that a read-write round trip keeps every cell's id."""

import numpy as np


def written_blocks(mesh, other_cells="keep", by_type=False):
    """``[(meshio type name, (m, k) int64 connectivity, rows), ...]``: the cells of ``mesh``
    in ascending file id, consecutive cells of one block grouped; ``rows`` are the
    hexahedra's rows of ``mesh.cells`` (for their cell data), None for other cells.

    With ``other_cells="drop"`` only the hexahedra are written, in file order.  A mesh
    numbered as hexmap numbers new meshes (hexahedra first) gives the blocks as they are.
    ``by_type=True``: one block per cell type (in the order types first appear, each in
    ascending file id), for formats that store cells by type (MED, SU2, MDPA): the
    file ids of the written file then follow that grouping.
    """
    blocks = [("hexahedron", mesh.cells, mesh.file_ids, True)]
    if other_cells == "keep":
        blocks += [(t, c, ids, False) for (t, c), ids in zip(mesh.other_cells,
                                                            mesh.other_file_ids) if len(c)]
    ids = np.concatenate([b[2] for b in blocks])
    order = np.argsort(ids, kind="stable")
    if np.array_equal(order, np.arange(len(order))):
        return [(t, c, np.arange(len(c)) if is_hex else None) for t, c, _, is_hex in blocks]
    which = np.concatenate([np.full(len(b[1]), i) for i, b in enumerate(blocks)])[order]
    row = np.concatenate([np.arange(len(b[1])) for b in blocks])[order]
    cuts = np.flatnonzero(np.diff(which)) + 1
    out = []
    for start, stop in zip(np.r_[0, cuts], np.r_[cuts, len(order)]):
        t, conn, _, is_hex = blocks[which[start]]
        rows = row[start:stop]
        out.append((t, conn[rows], rows if is_hex else None))
    return _grouped(out) if by_type else out


def _grouped(blocks):
    """``blocks`` merged into one per type (first appearance order)."""
    names = list(dict.fromkeys(t for t, _, _ in blocks))
    out = []
    for name in names:
        mine = [b for b in blocks if b[0] == name]
        conn = np.concatenate([c for _, c, _ in mine])
        rows = None if mine[0][2] is None else np.concatenate([r for _, _, r in mine])
        out.append((name, conn, rows))
    return out


def block_cell_data(arr, blocks):
    """Per written block, the rows of the hexahedra's cell data ``arr`` (n, ...), fill rows
    (NaN for floats, 0 otherwise) for other cells."""
    arr = np.asarray(arr)
    fill = np.nan if arr.dtype.kind == "f" else 0
    return [arr[rows] if rows is not None else
            np.full((len(conn),) + arr.shape[1:], fill, dtype=arr.dtype)
            for _, conn, rows in blocks]

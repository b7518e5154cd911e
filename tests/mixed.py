"""Mixed meshes (tetrahedra, wedges, pyramids before and between hexahedra) for the file-id
and corpus tests.

Not a test module; ``conftest.py`` puts this folder on ``sys.path`` (``import mixed``).

:func:`mixed_blocks` gives points and an ordered list of ``(meshio type, connectivity)``
blocks: the file's cell ids are positions in their concatenation.  The hexahedra form a
``2 x 2 x 3`` box grid on ``[0, 2] x [0, 2] x [0, 3]``; the other cells lie beside it (x >= 3),
so a point at a hexahedron's centroid is inside that hexahedron only.
"""

import numpy as np

from hexmap.mesh.grid import grid_cells, grid_points

SHAPE = (2, 2, 3)
#: VTK cell type of each meshio name used here.
VTK_TYPES = {"hexahedron": 12, "tetra": 10, "wedge": 13, "pyramid": 14}


def mixed_blocks():
    """``points (p, 3)``, ``blocks [(type, (m, k) int64), ...]`` in file order."""
    pts = grid_points(SHAPE, bounds=((0, 2), (0, 2), (0, 3)))
    hexes = grid_cells(SHAPE)
    extra = np.array([[3, 0, 0], [4, 0, 0], [3, 1, 0], [3, 0, 1],        # a tetrahedron
                      [4, 1, 0], [3.5, 0.5, 1],                          # pyramid apex etc.
                      [3, 0, 2], [4, 0, 2], [3, 1, 2],                   # a wedge
                      [3, 0, 3], [4, 0, 3], [3, 1, 3]], dtype=float)
    base = len(pts)
    pts = np.vstack([pts, extra])
    e = base + np.arange(len(extra))
    tet = np.array([[e[0], e[1], e[2], e[3]]])
    pyramid = np.array([[e[0], e[1], e[4], e[2], e[5]]])
    wedge = np.array([[e[6], e[7], e[8], e[9], e[10], e[11]]])
    blocks = [("tetra", tet), ("pyramid", pyramid), ("hexahedron", hexes[:3]),
              ("wedge", wedge), ("hexahedron", hexes[3:7]), ("tetra", tet),
              ("pyramid", pyramid), ("hexahedron", hexes[7:])]
    return pts, blocks


def hex_file_ids(blocks):
    """``(n,)``: the file id of each hexahedron (in hexahedron order)."""
    ids, start = [], 0
    for t, c in blocks:
        if t == "hexahedron":
            ids.append(np.arange(start, start + len(c)))
        start += len(c)
    return np.concatenate(ids)


def to_pyvista(points, blocks, cell_data=None):
    """A ``pyvista.UnstructuredGrid`` with the cells in block order."""
    import pyvista as pv
    flat = np.concatenate([np.hstack([np.full((len(c), 1), c.shape[1]), c]).ravel()
                           for _, c in blocks])
    types = np.concatenate([np.full(len(c), VTK_TYPES[t], np.uint8) for t, c in blocks])
    grid = pv.UnstructuredGrid(flat, types, np.asarray(points, dtype=float))
    for name, arr in (cell_data or {}).items():
        grid.cell_data[name] = arr
    return grid


def to_meshio(points, blocks, cell_data=None):
    import meshio
    return meshio.Mesh(points, [(t, c) for t, c in blocks], cell_data=cell_data or {})


def vtk_containing_cells(grid, points):
    """VTK's answer: the id of the cell of ``grid`` containing each point (-1 none)."""
    return np.asarray(grid.find_containing_cell(np.asarray(points, dtype=float)))


def hex_centroids(mesh):
    """(n, 3) centroids of a hexmap mesh's hexahedra, in hexahedron order."""
    return mesh.corners.mean(axis=1)

"""The reference cube as data: corner order, faces, edges, and the VTK permutations.

hexmap stores every hexahedron in VTK_HEXAHEDRON (cell type 12) point order.  Corner
``v`` of a cell sits at the reference point ``IJK[v] = (i, j, k)`` of the unit cube::

            7 -------- 6            (i, j, k) of each VTK corner
           /|         /|            0: (0,0,0)   4: (0,0,1)
          / |        / |            1: (1,0,0)   5: (1,0,1)
         4 -------- 5  |            2: (1,1,0)   6: (1,1,1)
         |  3 ------|- 2            3: (0,1,0)   7: (0,1,1)
      u  | /  t     | /
      ^  |/  /      |/
      |  0 -------- 1 --> s

The six faces are named after the plane symbols of the paper: ``sigma0`` (s = 0),
``sigma1`` (s = 1), ``tau0`` (t = 0), ``tau1`` (t = 1), ``nu0`` (u = 0), ``nu1`` (u = 1).
Each face lists its 4 corners in cyclic order, counter-clockwise seen from outside (the
VTK convention), so the right-hand normal of a positively oriented cell points outward.

VTK_VOXEL (cell type 11) orders its corners lexicographically with ``i`` fastest;
``VOXEL_TO_HEX`` reorders a voxel's connectivity into hexahedron order.  This module is
the only definition of these orders, and ``hexmap.io`` the only package that applies
them to files.  The numpy functions and their compiled twins (``_kernels``) read the same
arrays from here, so the two paths cannot drift apart.
"""

import numpy as np

#: (8, 3) int: reference coordinates (i, j, k) of VTK corner v.
IJK = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
     [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.int64)

#: (2, 2, 2) int: VTK corner index of reference corner (i, j, k).
IJK_TO_VTK = np.empty((2, 2, 2), dtype=np.int64)
IJK_TO_VTK[IJK[:, 0], IJK[:, 1], IJK[:, 2]] = np.arange(8)

#: Face names, in the order used by every (n, 6, ...) array in hexmap.
FACE_NAMES = ("sigma0", "sigma1", "tau0", "tau1", "nu0", "nu1")

#: (6,) int: the reference axis (0 = s, 1 = t, 2 = u) normal to each face.
FACE_AXIS = np.array([0, 0, 1, 1, 2, 2], dtype=np.int64)

#: (6,) int: the side (0 or 1) of each face along its axis.
FACE_SIDE = np.array([0, 1, 0, 1, 0, 1], dtype=np.int64)

#: (6, 4) int: corners of each face, counter-clockwise seen from outside the cell.
FACES = np.array(
    [[0, 4, 7, 3],   # sigma0: i = 0
     [1, 2, 6, 5],   # sigma1: i = 1
     [0, 1, 5, 4],   # tau0:   j = 0
     [3, 7, 6, 2],   # tau1:   j = 1
     [0, 3, 2, 1],   # nu0:    k = 0
     [4, 5, 6, 7]],  # nu1:    k = 1
    dtype=np.int64)

#: (6,) int: index of the opposite face (sigma0 <-> sigma1, ...).
OPPOSITE_FACE = np.array([1, 0, 3, 2, 5, 4], dtype=np.int64)

#: (12, 2) int: the cell's edges as pairs of VTK corners.
EDGES = np.array(
    [[0, 1], [3, 2], [4, 5], [7, 6],   # along s
     [0, 3], [1, 2], [4, 7], [5, 6],   # along t
     [0, 4], [1, 5], [2, 6], [3, 7]],  # along u
    dtype=np.int64)

#: (8,) int: hexahedron corner v is voxel corner VOXEL_TO_HEX[v].
VOXEL_TO_HEX = np.array([0, 1, 3, 2, 4, 5, 7, 6], dtype=np.int64)

#: (8, 3) int: for corner v, the three faces that do NOT contain it (sigma, tau, nu).
FACES_NOT_CONTAINING = np.stack(
    [2 * 0 + (1 - IJK[:, 0]), 2 * 1 + (1 - IJK[:, 1]), 2 * 2 + (1 - IJK[:, 2])], axis=1)

#: (8, 3) int: for corner v, the three faces that contain it (sigma, tau, nu).
FACES_CONTAINING = np.stack(
    [2 * 0 + IJK[:, 0], 2 * 1 + IJK[:, 1], 2 * 2 + IJK[:, 2]], axis=1)

#: (8, 3) int: the VTK corners next to corner v along s, t and u.
CORNER_NEIGHBOURS = np.stack([IJK_TO_VTK[1 - IJK[:, 0], IJK[:, 1], IJK[:, 2]],
                              IJK_TO_VTK[IJK[:, 0], 1 - IJK[:, 1], IJK[:, 2]],
                              IJK_TO_VTK[IJK[:, 0], IJK[:, 1], 1 - IJK[:, 2]]], axis=1)

#: (8,) float: (-1)^(i + j + k), the sign of the determinant D at corner v in
#: Configuration 1.
CORNER_SIGNS = (1 - 2 * (IJK.sum(axis=1) % 2)).astype(np.float64)

#: (4, 2) int: the main diagonals (corner v to its opposite); the longest is the cell size
#: every relative tolerance refers to.
MAIN_DIAGONALS = np.array([[0, 6], [1, 7], [2, 4], [3, 5]], dtype=np.int64)

#: (6, 4) int: the cell split along the 0-6 diagonal into 6 tetrahedra, each positively
#: oriented for the unit cube (signed volumes).
DIAGONAL_TETS = np.array([[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6],
                          [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]], dtype=np.int64)

#: Cell classification codes (``geometry.classify_cells`` and its compiled twin).
CONFIG1 = 0        #: planar faces, strictly convex: Theorem 2 applies
NONPLANAR = 1      #: some face is not planar within tolerance
NONCONVEX = 2      #: planar, but some vertex is not strictly inside a face plane
INVERTED = 3       #: negative orientation (mirror image of a valid cell)
DEGENERATE = 4     #: a face or the cell has (near) zero size


def _check():
    # Every face's corners share the face's (axis, side) coordinate.
    for f in range(6):
        assert np.all(IJK[FACES[f], FACE_AXIS[f]] == FACE_SIDE[f])
    assert sorted(IJK_TO_VTK.ravel().tolist()) == list(range(8))


_check()

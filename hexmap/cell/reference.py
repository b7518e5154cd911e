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
the only definition of these orders: ``io.py`` is the only place that applies them.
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


def _check():
    # Every face's corners share the face's (axis, side) coordinate.
    for f in range(6):
        assert np.all(IJK[FACES[f], FACE_AXIS[f]] == FACE_SIDE[f])
    assert sorted(IJK_TO_VTK.ravel().tolist()) == list(range(8))


_check()

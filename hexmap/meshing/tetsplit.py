"""Split tetrahedra (and wedges, pyramids) into hexahedra with exactly planar faces.

Barycentric split of a tetrahedron ``(a, b, c, d)``: each vertex ``a`` gets the hexahedron
spanned by ``a``, the midpoints of its three edges, the centroids of its three faces and
the tetrahedron's centroid.  In barycentric coordinates ``lambda`` the hexahedron of ``a``
is ``{lambda_a >= lambda_b, lambda_a >= lambda_c, lambda_a >= lambda_d}``: the tetrahedron
cut by three half-spaces, so its faces are exactly planar and it is convex -- every cell is
in Configuration 1 (``docs/theory.md``, "Meshes").  Its corners in VTK_HEXAHEDRON order are::

    0: a          1: m_ab       3: m_ac       4: m_ad          (i, j, k) axes along ab, ac, ad
    2: f_abc      5: f_abd      7: f_acd      6: centroid

so the cell is positively oriented exactly when ``det(b - a, c - a, d - a) > 0``; the three
other vertices are taken in an even permutation of ``(a, b, c, d)`` for each vertex.

New points are shared: an edge midpoint or face centroid is created once, from its sorted
vertex ids, so neighbouring tetrahedra share them and the hexahedral mesh is conforming.
Output points: the input points (same ids, so point data of the input vertices carries
over), then one midpoint per edge, one centroid per face, one centroid per tetrahedron:
``q = p + E + F + T``.

Wedges and pyramids are first cut into tetrahedra with the *minimal-vertex-index* rule
(every quadrilateral face is cut along the diagonal through its smallest global vertex id;
Dompierre et al. 1999), so neighbours cut shared quadrilaterals the same way and the result
stays conforming; then every tetrahedron is split as above.
"""

import numpy as np

from hexmap._validation import check_connectivity
from hexmap.errors import InvalidArgumentError, InvalidMeshError
from hexmap.mesh.topology import unique_rows

#: (4, 4) int: for each tet vertex, the tet re-listed from it in an even permutation.
_CORNER_ORDER = np.array([[0, 1, 2, 3], [1, 2, 0, 3], [2, 0, 1, 3], [3, 0, 2, 1]])

#: (6, 2) int: tet edges as local vertex pairs.
_TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])

#: (4, 3) int: tet faces as local vertex triples.
_TET_FACES = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])


def tet_volumes(points, tets):
    """``(p, 3)`` points, ``(m, 4)`` tets -> ``(m,)`` signed volumes ``det(b-a, c-a, d-a) / 6``."""
    x = points[tets]
    return np.einsum("mi,mi->m", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]),
                     x[:, 3] - x[:, 0]) / 6.0



def _flat_mask(points, t):
    """``(finite, flat)`` per tet of ``t``: every coordinate finite, and flat by
    :data:`FLAT_TET` in units of the tet's own size (no overflow near 1e308, no underflow
    near 1e-300)."""
    x = points[t]
    finite = np.isfinite(x).all(axis=(1, 2))
    e = x[:, 1:] - x[:, :1]                                # edges from vertex 0
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        e = e / np.abs(e).max(axis=(1, 2))[:, None, None]
        det = np.einsum("mi,mi->m", np.cross(e[:, 0], e[:, 1]), e[:, 2])
    return finite, finite & ~(np.abs(det) > FLAT_TET)


def _refuse_flat(points, tets, kind="tet", per=1):
    """InvalidMeshError naming the first tet of ``tets`` with a NaN or infinite coordinate,
    else the first flat one (:data:`FLAT_TET`), if any: as the ``kind`` (``"tet"``,
    ``"wedge"``, ``"pyramid"``) that tets ``per * i .. per * i + per - 1`` came from.  In
    blocks: no ``(m, 4, 3)`` temporary of the whole mesh."""
    first_bad = first_flat = None
    n_flat = 0
    for a in range(0, len(tets), _FLAT_BLOCK):
        finite, flat = _flat_mask(points, tets[a:a + _FLAT_BLOCK])
        if first_bad is None and not finite.all():
            first_bad = a + int(np.flatnonzero(~finite)[0])
        if first_flat is None and flat.any():
            first_flat = a + int(np.flatnonzero(flat)[0])
        n_flat += int(np.count_nonzero(flat))

    def where(q):
        return f"{kind} {q // per}" + ("" if per == 1 else f" (its tet {q % per})")
    if first_bad is not None:
        raise InvalidMeshError(
            f"{where(first_bad)} has a point with a NaN or infinite coordinate (vertices "
            f"{tets[first_bad].tolist()}); fix or remove that point first.")
    if n_flat:
        raise InvalidMeshError(
            f"{n_flat} of the {len(tets)} tetrahedra"
            + ("" if per == 1 else f" that the {kind}s are cut into")
            + f" are flat (no volume: a repeated vertex or four coplanar points), the first "
            f"from {where(first_flat)} with vertices {tets[first_flat].tolist()}; their "
            f"hexahedra would be flat too.  Remove such {kind}s from the mesh (or re-mesh "
            "it), then split.")


def positively_oriented(points, tets):
    """A copy of ``tets (m, 4)`` with vertices 2 and 3 swapped where the signed volume
    (:func:`tet_volumes`) over ``points (p, 3)`` is negative."""
    tets = np.array(tets, dtype=np.int64)
    flip = tet_volumes(points, tets) < 0
    tets[flip, 2], tets[flip, 3] = tets[flip, 3], tets[flip, 2].copy()
    return tets


#: A tetrahedron is flat (a repeated vertex, four coplanar points: its hexahedra would have
#: no volume) when ``|det(b - a, c - a, d - a)| <= FLAT_TET * s^3``, ``s`` the largest
#: coordinate difference from ``a``: ``6 |volume|`` in units of its own size.  Well-shaped
#: tetrahedra have ratios ~0.1-1, a mesher's slivers ~1e-3.
FLAT_TET = 1e-12

#: Tetrahedra per block of that test (bounded temporaries).
_FLAT_BLOCK = 1 << 16


def tets_to_hexes(points, tets, flat="error"):
    """Split every tetrahedron into 4 hexahedra (module docstring), conforming.

    Parameters
    ----------
    points : (p, 3) float
    tets : (m, 4) int
        Tetrahedra in any orientation (negatively oriented ones are flipped first).
    flat : {"error", "keep"}
        A flat tetrahedron (:data:`FLAT_TET`) raises :class:`InvalidMeshError` naming it, or
        is split like the others (``"keep"``: for averaging other values than coordinates
        over the same entities).

    Returns
    -------
    points : (q, 3) float
        ``q = p + E + F + m``: the input points unchanged, then edge midpoints
        ``(x_a + x_b) / 2``, face centroids ``(x_a + x_b + x_c) / 3`` and tet centroids
        (each shared entity once).
    cells : (4 m, 8) int
        Hexahedra in VTK_HEXAHEDRON order, positively oriented; cells ``4 t .. 4 t + 3``
        come from tet ``t`` (its vertices 0..3 in that order).
    """
    points, tets = check_connectivity(points, tets, 4, "tets")
    if flat not in ("error", "keep"):
        raise InvalidArgumentError(f"`flat` must be 'error' or 'keep'; got {flat!r}.")
    p, m = len(points), len(tets)
    if flat == "error":
        _refuse_flat(points, tets)
    tets = positively_oriented(points, tets)

    edges, edge_of = unique_rows(np.sort(tets[:, _TET_EDGES], axis=2).reshape(-1, 2))
    faces, face_of = unique_rows(np.sort(tets[:, _TET_FACES], axis=2).reshape(-1, 3))
    n_e, n_f = len(edges), len(faces)
    new_points = np.concatenate([
        points,
        points[edges].mean(axis=1),
        points[faces].mean(axis=1),
        points[tets].mean(axis=1)])
    edge_id = p + edge_of.reshape(m, 6)
    face_id = p + n_e + face_of.reshape(m, 4)
    centre = p + n_e + n_f + np.arange(m)

    # Global id of the entity spanned by a set of local vertices.
    edge_lut = np.full((4, 4), -1)
    edge_lut[_TET_EDGES[:, 0], _TET_EDGES[:, 1]] = np.arange(6)
    edge_lut = np.maximum(edge_lut, edge_lut.T)
    face_lut = {tuple(f): i for i, f in enumerate(_TET_FACES)}

    cells = np.empty((m, 4, 8), dtype=np.int64)
    for v, (a, b, c, d) in enumerate(_CORNER_ORDER):
        def face(*vs):
            return face_id[:, face_lut[tuple(sorted(vs))]]
        cells[:, v, 0] = tets[:, a]
        cells[:, v, 1] = edge_id[:, edge_lut[a, b]]
        cells[:, v, 3] = edge_id[:, edge_lut[a, c]]
        cells[:, v, 4] = edge_id[:, edge_lut[a, d]]
        cells[:, v, 2] = face(a, b, c)
        cells[:, v, 5] = face(a, b, d)
        cells[:, v, 7] = face(a, c, d)
        cells[:, v, 6] = centre
    return new_points, cells.reshape(4 * m, 8)


#: (6, 6) int: symmetries of the VTK wedge (0 1 2 bottom, 3 4 5 top; 0-3, 1-4, 2-5 edges),
#: row r puts local vertex r at position 0.
_WEDGE_SYM = np.array([[0, 1, 2, 3, 4, 5], [1, 2, 0, 4, 5, 3], [2, 0, 1, 5, 3, 4],
                       [3, 4, 5, 0, 1, 2], [4, 5, 3, 1, 2, 0], [5, 3, 4, 2, 0, 1]])


def wedges_to_tets(wedges):
    """``(m, 6) int`` VTK wedges -> ``(3 m, 4) int`` tets, minimal-vertex-index rule.

    The wedge is rotated so its smallest id is local vertex 0; the quad face ``1 2 5 4``
    opposite to it is cut along the diagonal through its smallest id.  Orientation of the
    tets is not fixed here (:func:`tets_to_hexes` does it).
    """
    w = np.asarray(wedges, dtype=np.int64)
    w = np.take_along_axis(w, _WEDGE_SYM[np.argmin(w, axis=1)], axis=1)
    cut15 = np.minimum(w[:, 1], w[:, 5]) < np.minimum(w[:, 2], w[:, 4])
    a = w[:, [0, 1, 2, 5, 0, 1, 5, 4, 0, 4, 5, 3]].reshape(-1, 3, 4)
    b = w[:, [0, 1, 2, 4, 0, 4, 2, 5, 0, 4, 5, 3]].reshape(-1, 3, 4)
    return np.where(cut15[:, None, None], a, b).reshape(-1, 4)


def pyramids_to_tets(pyramids):
    """``(m, 5) int`` VTK pyramids (base 0 1 2 3, apex 4) -> ``(2 m, 4) int`` tets.

    The base is cut along the diagonal through its smallest id.
    """
    y = np.asarray(pyramids, dtype=np.int64)
    cut02 = np.minimum(y[:, 0], y[:, 2]) < np.minimum(y[:, 1], y[:, 3])
    a = y[:, [0, 1, 2, 4, 0, 2, 3, 4]].reshape(-1, 2, 4)
    b = y[:, [0, 1, 3, 4, 1, 2, 3, 4]].reshape(-1, 2, 4)
    return np.where(cut02[:, None, None], a, b).reshape(-1, 4)


def cells_to_hexes(points, tets=None, wedges=None, pyramids=None, hexes=None):
    """Turn a mixed tet/wedge/pyramid/hex mesh into hexahedra with planar faces.

    Tetrahedra are split into 4 hexahedra each; wedges (into 3 tets) and pyramids (into 2)
    by the minimal-vertex-index rule first, so the result is conforming among them.
    Hexahedra are kept as they are (check them with :func:`hexmap.classify_cells`); a quad
    face a hexahedron shares with a wedge or pyramid is not conforming afterwards (the
    neighbour's side is cut into 6 quads): ``n_nonconforming`` counts such faces.

    Parameters
    ----------
    points : (p, 3) float
    tets : (m, 4) int, optional
    wedges : (m, 6) int, optional
    pyramids : (m, 5) int, optional
    hexes : (m, 8) int, optional

    Returns
    -------
    points : (q, 3) float
    cells : (n, 8) int
        Kept hexahedra first, then the split cells.
    n_nonconforming : int
    """
    points = check_connectivity(points, np.zeros((0, 4), dtype=np.int64), 4, "tets")[0]
    blocks = [np.zeros((0, 4), dtype=np.int64)]
    if tets is not None and len(tets):
        blocks.append(check_connectivity(points, tets, 4, "tets")[1])
        _refuse_flat(points, blocks[-1], "tet")
    if wedges is not None and len(wedges):
        blocks.append(wedges_to_tets(check_connectivity(points, wedges, 6, "wedges")[1]))
        _refuse_flat(points, blocks[-1], "wedge", 3)
    if pyramids is not None and len(pyramids):
        blocks.append(pyramids_to_tets(check_connectivity(points, pyramids, 5, "pyramids")[1]))
        _refuse_flat(points, blocks[-1], "pyramid", 2)
    # each block checked above, named by its own cells
    new_points, split = tets_to_hexes(points, np.concatenate(blocks), flat="keep")
    if hexes is None or not len(hexes):
        return new_points, split, 0
    hexes = check_connectivity(points, hexes, 8, "hexes")[1]
    from hexmap.cell.reference import FACES
    hex_quads = np.sort(hexes[:, FACES].reshape(-1, 4), axis=1)
    others = [np.zeros((0, 4), dtype=np.int64)]
    if wedges is not None and len(wedges):
        others.append(np.sort(np.asarray(wedges)[:, [[0, 1, 4, 3], [1, 2, 5, 4], [2, 0, 3, 5]]]
                              .reshape(-1, 4), axis=1))
    if pyramids is not None and len(pyramids):
        others.append(np.sort(np.asarray(pyramids)[:, :4], axis=1))
    others = np.concatenate(others)
    _, inv = unique_rows(np.concatenate([hex_quads, others]))
    in_hex = np.zeros(inv.max() + 1, dtype=bool)
    in_hex[inv[:len(hex_quads)]] = True
    n_nonconforming = int(np.unique(inv[len(hex_quads):][in_hex[inv[len(hex_quads):]]]).size)
    return new_points, np.concatenate([hexes, split]), n_nonconforming

"""Tests for hexmap.meshing.tetsplit: planar convex hexahedra, conforming, correct counts."""

import numpy as np
import pytest
from scipy.spatial import Delaunay

from hexmap.cell import geometry
from hexmap.cell.reference import FACES
from hexmap.errors import InvalidArgumentError, InvalidMeshError
from hexmap.meshing.tetsplit import (
    cells_to_hexes,
    pyramids_to_tets,
    tet_volumes,
    tets_to_hexes,
    wedges_to_tets,
)

#: Face warp that counts as round-off, in units of ``eps * max |coordinate|``: the new
#: corners are averages of 2-4 points, so each carries about one ulp of the coordinates'
#: magnitude (measured: 0.4); 8 leaves an order of magnitude of margin.
ROUNDOFF_ULPS = 8

#: Relative agreement of volume sums; cells of size ~0.1 in the unit cube, ~1e3 flops.
VOLUME_RTOL = 1e-12


def delaunay_mesh(n_points=60, seed=0, offset=0.0):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(size=(n_points, 3)) + offset
    tri = Delaunay(pts - offset)
    tets = tri.simplices.astype(np.int64)
    vol = tet_volumes(pts, tets)
    return pts, tets[np.abs(vol) > 1e-9]


def sorted_faces(cells):
    return np.sort(cells[:, FACES].reshape(-1, 4), axis=1)


def counts(points, tets):
    edges = np.unique(np.sort(tets[:, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]],
                              axis=2).reshape(-1, 2), axis=0)
    faces = np.unique(np.sort(tets[:, [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]],
                              axis=2).reshape(-1, 3), axis=0)
    return len(edges), len(faces)


@pytest.mark.parametrize("offset", [0.0, 1e6])
def test_split_is_planar_convex_config1(offset):
    pts, tets = delaunay_mesh(offset=offset)
    new_pts, cells = tets_to_hexes(pts, tets)
    corners = new_pts[cells]
    warp, _ = geometry.planarity_residuals(corners - corners[:, :1])
    assert np.nanmax(warp) < ROUNDOFF_ULPS * np.finfo(float).eps * np.abs(new_pts).max()
    cls = geometry.classify_cells(corners)
    assert np.all(cls.status == geometry.CONFIG1), np.unique(cls.status, return_counts=True)
    if offset == 0:   # far from the origin the volumes themselves lose digits
        # The 4 hexes fill the tet exactly (to round-off of sums of a few products).
        vol = geometry.signed_volumes(corners - corners[:, :1]).reshape(-1, 4).sum(axis=1)
        np.testing.assert_allclose(vol, np.abs(tet_volumes(pts, tets)), rtol=VOLUME_RTOL)


def test_point_count_and_conformity():
    pts, tets = delaunay_mesh(n_points=80, seed=1)
    new_pts, cells = tets_to_hexes(pts, tets)
    n_e, n_f = counts(pts, tets)
    assert len(new_pts) == len(pts) + n_e + n_f + len(tets)
    assert cells.shape == (4 * len(tets), 8)
    # No duplicate points.
    assert len(np.unique(new_pts, axis=0)) == len(new_pts)
    # Every quad face is shared by at most two cells; boundary quads are exactly 3 per
    # boundary triangle, the rest shared by exactly two.
    _, mult = np.unique(sorted_faces(cells), axis=0, return_counts=True)
    tri = np.sort(tets[:, [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]], axis=2).reshape(-1, 3)
    _, tri_mult = np.unique(tri, axis=0, return_counts=True)
    assert set(mult.tolist()) <= {1, 2}
    assert np.sum(mult == 1) == 3 * np.sum(tri_mult == 1)


def test_negative_tets_are_flipped():
    pts, tets = delaunay_mesh(seed=2)
    flipped = tets[:, [0, 1, 3, 2]]
    _, cells = tets_to_hexes(pts, flipped)
    new_pts, _ = tets_to_hexes(pts, flipped)
    vol = geometry.signed_volumes(new_pts[cells])
    assert np.all(vol > 0)


def test_single_tet_corners():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    new_pts, cells = tets_to_hexes(pts, np.array([[0, 1, 2, 3]]))
    assert len(new_pts) == 4 + 6 + 4 + 1
    np.testing.assert_array_equal(new_pts[cells[0, 0]], [0, 0, 0])
    np.testing.assert_allclose(new_pts[cells[0, 6]], [0.25, 0.25, 0.25])
    np.testing.assert_allclose(new_pts[cells[0, 1]], [0.5, 0, 0])


def test_wedges_and_pyramids_conforming():
    # A 2x1x1 block: one cube cut into 2 wedges, next to one cube cut into 6 pyramids? Keep
    # it simple: a column of wedges over a triangulated square, plus a pyramid on top.
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                    [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1], [0.5, 0.5, 1.6]], float)
    wedges = np.array([[0, 1, 2, 4, 5, 6], [0, 2, 3, 4, 6, 7]])
    pyramids = np.array([[4, 5, 6, 7, 8]])
    tets = np.concatenate([wedges_to_tets(wedges), pyramids_to_tets(pyramids)])
    assert np.all(np.abs(tet_volumes(pts, tets)) > 1e-12)
    np.testing.assert_allclose(np.abs(tet_volumes(pts, tets)).sum(), 1 + 1 / 3 * 0.6)
    new_pts, cells, nonconf = cells_to_hexes(pts, wedges=wedges, pyramids=pyramids)
    assert nonconf == 0
    cls = geometry.classify_cells(new_pts[cells])
    assert np.all(cls.config1)
    _, mult = np.unique(sorted_faces(cells), axis=0, return_counts=True)
    assert set(mult.tolist()) <= {1, 2}
    # Shared quad 0-2-6-4 between the two wedges is cut the same way: the boundary of the
    # split mesh has 6 quads per boundary triangle and nothing else.
    tri = np.sort(tets[:, [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]], axis=2).reshape(-1, 3)
    _, tri_mult = np.unique(tri, axis=0, return_counts=True)
    assert np.sum(mult == 1) == 3 * np.sum(tri_mult == 1)


def test_hexes_kept_and_nonconforming_counted():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                    [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1], [0.5, 0.5, 1.6]], float)
    hexes = np.array([[0, 1, 2, 3, 4, 5, 6, 7]])
    new_pts, cells, nonconf = cells_to_hexes(pts, pyramids=np.array([[4, 5, 6, 7, 8]]),
                                             hexes=hexes)
    assert nonconf == 1
    np.testing.assert_array_equal(cells[0], hexes[0])
    assert len(cells) == 1 + 8


def test_validation_errors():
    pts = np.zeros((4, 3))
    with pytest.raises(InvalidArgumentError, match=r"`tets` must have shape \(m, 4\)"):
        tets_to_hexes(pts, np.zeros((2, 3), dtype=int))
    with pytest.raises(InvalidArgumentError, match="outside 0..3"):
        tets_to_hexes(pts, np.array([[0, 1, 2, 9]]))
    with pytest.raises(InvalidArgumentError, match=r"`points` must have shape \(p, 3\)"):
        tets_to_hexes(np.zeros((4, 2)), np.array([[0, 1, 2, 3]]))
    with pytest.raises(InvalidArgumentError, match="integer point ids"):
        tets_to_hexes(pts, np.array([[0.0, 1, 2, 3]]))


def test_flat_tets_are_refused_with_their_id():
    # a repeated vertex, four coplanar points, all four points equal: the split would give
    # hexahedra of no volume without a word; a sliver (ratio 1e-6) is a real tet and is split
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0.3, 0.3, 1e-6]],
                 dtype=float)
    good = [0, 1, 2, 3]
    for flat in ([0, 1, 1, 3], [0, 1, 2, 4], [0, 0, 0, 0]):
        with pytest.raises(InvalidMeshError, match=rf"1 of the 2 tetrahedra are flat .* the "
                                                   rf"first from tet 1 with vertices "
                                                   rf"\[{', '.join(map(str, flat))}\]"):
            tets_to_hexes(p, np.array([good, flat]))
        q, c = tets_to_hexes(p, np.array([good, flat]), flat="keep")    # averaging only
        assert c.shape == (8, 8)
    q, c = tets_to_hexes(p, np.array([good, [0, 1, 4, 5]]))
    assert (geometry.signed_volumes(q[c]) > 0).all()
    with pytest.raises(InvalidArgumentError, match="`flat` must be 'error' or 'keep'"):
        tets_to_hexes(p, np.array([good]), flat="drop")
    with pytest.raises(InvalidMeshError, match="are flat"):        # through the mixed split
        cells_to_hexes(p, tets=np.array([[0, 1, 2, 4]]))
    # named by the cell it came from: a flat pyramid after a good tet and wedge (the tets of
    # the three blocks are split together, the message counts in the pyramid's own)
    w = np.array([[2, 0, 0], [3, 0, 0], [2, 1, 0], [2, 0, 1], [3, 0, 1], [2, 1, 1]], float)
    y = np.array([[5, 0, 0], [6, 0, 0], [6, 1, 0], [5, 1, 0], [5.5, 0.5, 0]])
    mixed = np.vstack([p[:4], w, y])
    with pytest.raises(InvalidMeshError, match=r"2 of the 2 tetrahedra that the pyramids are "
                                               r"cut into are flat .* from pyramid 0 \(its tet "
                                               r"0\) .* Remove such pyramids"):
        cells_to_hexes(mixed, tets=[[0, 1, 2, 3]], wedges=[[4, 5, 6, 7, 8, 9]],
                       pyramids=[[10, 11, 12, 13, 14]])
    # a NaN point is named as that, not as a flat tet
    with pytest.raises(InvalidMeshError, match=r"tet 0 has a point with a NaN or infinite"):
        tets_to_hexes(np.r_[p[:3], [[0, 0, np.nan]]], np.array([good]))
    # well-shaped tets at any scale: the test is in units of the tet's own size
    for scale in (1e-110, 1e103, 1e150):
        assert tets_to_hexes(p * scale, np.array([good]))[1].shape == (4, 8)


def test_split_cells_are_perspective_boxes_and_weights_conform():
    # The 4 edges of a split hexahedron along s meet at tet vertex b (t: c, u: d), so each
    # cell is a perspective image of a cube; per-cell weights then already agree on faces.
    pts, tets = delaunay_mesh(seed=3)
    neg = tet_volumes(pts, tets) < 0
    tets[neg] = tets[neg][:, [0, 1, 3, 2]]     # as tets_to_hexes orients them
    new_pts, cells = tets_to_hexes(pts, tets)
    x = new_pts[cells].reshape(-1, 4, 8, 3)
    t = pts[tets]
    b = np.repeat(t[:, None], 4, axis=1)[:, np.arange(4)[:, None], [[1, 2, 3], [2, 0, 3],
                                                                    [0, 1, 3], [0, 2, 1]]]
    for axis, (lo, hi) in enumerate([([0, 3, 4, 7], [1, 2, 5, 6]), ([0, 1, 4, 5], [3, 2, 7, 6]),
                                     ([0, 1, 3, 2], [4, 5, 7, 6])]):
        apex = b[:, :, axis][:, :, None]                 # (m, 4, 1, 3)
        d1, d2 = x[:, :, hi] - x[:, :, lo], apex - x[:, :, lo]
        cross = np.linalg.norm(np.cross(d1, d2), axis=-1)
        scale = np.linalg.norm(d1, axis=-1) * np.linalg.norm(d2, axis=-1)
        assert np.max(cross / scale) < 1e-12
    import hexmap.cell.weights as hw
    import hexmap.mesh.conforming as conf
    w = hw.hexahedral_weights(new_pts[cells]).weights
    _, mismatch = conf.face_mismatches(cells, w)
    assert mismatch.max() < 1e-10          # log-weight round-off over ~1e3 cells

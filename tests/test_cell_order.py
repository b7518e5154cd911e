"""The Locator's internal cell order (cells renumbered along a Z-order curve): invisible.

A Locator built with its rows reordered (``_order=True``; the default from
``ORDER_MIN_CELLS`` cells) gives bit for bit what the one in the mesh's order
(``_order=False``) gives: cell ids (the lowest *public* id on shared faces, edges and
vertices), ``stu``, ``inside``, ``distance``, ``exact``, Newton's answers, the nearest cells
(ties too), ``iter_chunks``' chunks, ``sample``'s fields, and refusals name the user's
cells.
"""

import numpy as np
import pytest

import hexmap
from hexmap.errors import NotBirationalError
from hexmap.meshing.samples import box_grid, projective_grid
from hexmap.meshing.shell import cubed_sphere
from hexmap.query.locator import (
    ORDER_MIN_CELLS,
    ORDER_SPREAD,
    ORDER_WINDOW,
    Locator,
    _order_spread,
)

from .test_fallback import warped_grid
from .test_locate import tet_split_mesh

FIELDS = ("cell_ids", "stu", "inside", "distance", "exact", "iterations", "converged",
          "finite")


def _pair(mesh, **kw):
    ordered = Locator(mesh, engine="numba", _order=True, **kw)
    plain = Locator(mesh, engine="numba", _order=False, **kw)
    assert ordered._perm is not None and plain._perm is None
    assert not (ordered._perm == np.arange(mesh.n_cells)).all()
    return ordered, plain


def _same(a, b):
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _shared_points(mesh, rng, k=1500):
    """Mesh vertices, edge midpoints and face centres (shared by up to 8 cells), random
    points in and around the mesh's box, and NaN / infinite points."""
    c = mesh.corners
    edge = 0.5 * (c[:, [0, 1, 2, 3, 4, 5, 6, 7, 0, 1, 2, 3]]
                  + c[:, [1, 2, 3, 0, 5, 6, 7, 4, 4, 5, 6, 7]]).reshape(-1, 3)
    face = 0.25 * (c[:, [0, 4, 0, 1]] + c[:, [1, 5, 3, 2]] + c[:, [2, 6, 7, 6]]
                   + c[:, [3, 7, 4, 5]]).reshape(-1, 3)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = np.concatenate([mesh.points, rng.choice(edge, k), rng.choice(face, k),
                          rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), (3 * k, 3))])
    pts = pts[rng.permutation(len(pts))]
    pts[:3] = [[np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf]]
    return pts


MESHES = {
    "box": lambda: box_grid((9, 8, 7)),
    "projective": lambda: projective_grid((8, 7, 6), seed=2)[0],
    "tetsplit": lambda: tet_split_mesh(120, seed=3),
    "fallback": lambda: warped_grid((7, 7, 7)),
    "theorem3": lambda: cubed_sphere(4, 3),
}


@pytest.mark.parametrize("name", sorted(MESHES))
def test_reordered_locator_gives_the_same_bits(name):
    mesh = MESHES[name]()
    ordered, plain = _pair(mesh)
    rng = np.random.default_rng(7)
    pts = _shared_points(mesh, rng)
    np.testing.assert_array_equal(ordered.exact, plain.exact)
    np.testing.assert_array_equal(ordered._others, plain._others)
    np.testing.assert_array_equal(ordered.qrec, plain.qrec)
    # the rows are the same rows, moved
    np.testing.assert_array_equal(ordered.rec, plain.rec[ordered._perm])
    np.testing.assert_array_equal(ordered.planes, plain.planes)
    for coords in ("birational", "trilinear"):
        for outside in ("none", "nearest"):
            got = ordered.locate(pts, coords=coords, outside=outside)
            want = plain.locate(pts, coords=coords, outside=outside)
            _same(got, want)
    few = pts[:200]                                 # the serial kernel's path
    _same(ordered.locate(few), plain.locate(few))
    # the shared entities are found in several cells: the lowest public id won
    res = plain.locate(pts)
    with np.errstate(divide="ignore", invalid="ignore"):    # the fallback cells' maps
        numpy_ref = Locator(mesh, engine="numpy").locate(pts)
    np.testing.assert_array_equal(res.cell_ids, numpy_ref.cell_ids)
    assert (res.cell_ids >= 0).sum() > 1000
    assert not res.finite[:3].any()


def test_ties_on_shared_entities_go_to_the_lowest_public_id():
    # A box grid's vertices, edges and faces are in up to 8 cells; after the reordering
    # the internal rows of those cells are in another order (the Z-order's), so the
    # kernel's rule must compare public ids.
    mesh = box_grid((6, 6, 6))
    ordered, plain = _pair(mesh)
    inner = mesh.points[((mesh.points > 0) & (mesh.points < 1)).all(axis=1)]
    got = ordered.locate(inner)
    # a vertex of 8 cells: the lowest id is the cell whose corner 6 it is
    corner6 = {tuple(p): c for c, p in enumerate(mesh.corners[:, 6])}
    want = np.array([corner6[tuple(p)] for p in inner])
    np.testing.assert_array_equal(got.cell_ids, want)
    # the internal order is not the public one among those cells
    assert (np.diff(ordered._perm) < 0).any()
    _same(got, plain.locate(inner))


def test_nearest_ties_and_far_points_reordered():
    grid = box_grid((5, 4, 3), bounds=((0, 5), (0, 4), (0, 3)))      # unit cells
    ordered, plain = _pair(grid)
    xs = np.arange(-0.5, 6.0, 0.5)
    below = np.array([(a, b, -d) for a in xs for b in xs for d in (0.25, 1.0, 4.0)])
    far = np.array([[1e200, 0, 0], [-1e300, 1e300, 0]])
    pts = np.concatenate([below, far])
    _same(ordered.locate(pts, outside="nearest"), plain.locate(pts, outside="nearest"))


def test_chunks_transfer_and_deform_reordered():
    mesh, _ = projective_grid((7, 6, 5), seed=1)
    f = mesh.points @ np.array([1.0, -2.0, 0.5]) + 0.1 * mesh.points[:, 0] ** 2
    src = hexmap.Mesh(mesh.points, mesh.cells, point_data={"f": f},
                      cell_data={"id": np.arange(mesh.n_cells) * 3,
                                 "g": np.arange(mesh.n_cells) * 0.5})
    ordered, plain = _pair(src)
    rng = np.random.default_rng(3)
    pts = _shared_points(src, rng, 800)[3:]
    for a, b in zip(ordered.iter_chunks(pts, chunk_size=1000),
                    plain.iter_chunks(pts, chunk_size=1000)):
        assert a.rows == b.rows
        np.testing.assert_array_equal(a.order, b.order)
        for x, y in zip(a[2:], b[2:]):
            np.testing.assert_array_equal(x, y)
    for coords in ("source", "birational"):
        for outside in ("none", "nearest"):
            got = hexmap.sample(src, pts, cell_data=["id", "g"], coords=coords,
                                outside=outside, locator=ordered)
            want = hexmap.sample(src, pts, cell_data=["id", "g"], coords=coords,
                                 outside=outside, locator=plain)
            assert got.keys() == want.keys()
            for k in got:
                np.testing.assert_array_equal(got[k], want[k], err_msg=k)
            found = got["cell_id"] >= 0
            np.testing.assert_array_equal(got["id"][found], 3 * got["cell_id"][found])


def test_given_weights_and_refusals_name_public_cells():
    mesh = warped_grid((7, 7, 7))
    w = Locator(mesh, engine="numba", _order=False).weights     # 1 in fallback cells
    ordered, plain = _pair(mesh, weights=w)
    pts = _shared_points(mesh, np.random.default_rng(4), 500)
    _same(ordered.locate(pts), plain.locate(pts))
    np.testing.assert_array_equal(ordered.weights, plain.weights)
    with pytest.raises(NotBirationalError) as got:
        Locator(mesh, engine="numba", strict=True, _order=True)
    with pytest.raises(NotBirationalError) as want:
        Locator(mesh, engine="numba", strict=True, _order=False)
    assert str(got.value) == str(want.value)


def test_order_only_where_the_mesh_order_is_not_local_4_bytes_a_cell():
    small = box_grid((10, 10, 10))
    rng = np.random.default_rng(2)
    shuffled = hexmap.Mesh(small.points, small.cells[rng.permutation(small.n_cells)])
    assert Locator(shuffled, engine="numba")._perm is None          # below ORDER_MIN_CELLS
    assert Locator(shuffled)._perm is None                          # the numpy build
    n = round(ORDER_MIN_CELLS ** (1 / 3)) + 1
    big = box_grid((n, n, n))
    assert Locator(big, engine="numba")._perm is None               # its own order: local
    lo, h = big.points.min(axis=0), 1.0 / n
    assert _order_spread(big.points, big.cells, lo, h, ORDER_WINDOW) < 4
    shuffled = hexmap.Mesh(big.points, big.cells[rng.permutation(big.n_cells)])
    assert _order_spread(shuffled.points, shuffled.cells, lo, h, ORDER_WINDOW) > \
        ORDER_SPREAD * big.n_cells / ORDER_WINDOW
    loc = Locator(shuffled, engine="numba")
    assert loc._perm is not None
    mem = loc.memory()
    assert mem["order"] == 4 * big.n_cells
    assert "prows" not in mem and "rank" not in mem    # built on first use only
    plain = Locator(shuffled, engine="numba", _order=False)
    assert sum(mem.values()) - sum(plain.memory().values()) == 4 * big.n_cells
    pts = rng.uniform(-0.1, 1.1, (5000, 3))
    _same(loc.locate(pts, outside="nearest"), plain.locate(pts, outside="nearest"))
    assert loc.memory()["prows"] == 256 * big.n_cells  # the nearest search's public rows
    # a mesh already in the curve's order keeps its rows where they are
    again = hexmap.Mesh(shuffled.points, shuffled.cells[loc._perm])
    assert Locator(again, engine="numba", _order=True)._perm is None

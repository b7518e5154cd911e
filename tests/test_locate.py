"""Tests for hexmap.query.locator: brute-force oracles, shared entities, outside/NaN/empty input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import Delaunay

import hexmap
from hexmap import TOL
from hexmap.cell.reference import EDGES, FACES
from hexmap.errors import InvalidArgumentError, NotBirationalError
from hexmap.mesh import Mesh
from hexmap.mesh.grid import grid_points
from hexmap.meshing.samples import (
    apply_homography,
    box_grid,
    homography_denominators,
    projective_grid,
)
from hexmap.meshing.tetsplit import tet_volumes, tets_to_hexes
from hexmap.query.locator import Locator, locate

#: stu agreement between two evaluations of the same closed form (kernel vs numpy, or the
#: exact projective oracle): ~10 flops on O(1) values, so a few ulps; 1e-12 is the documented
#: round-trip target and leaves a 1000x margin.
STU_TOL = 1e-12

#: stu agreement when the mesh sits at 1e6: coordinates carry 1e6 * 2.2e-16 = 2e-10 absolute
#: error, cells are ~0.3 wide, so ~1e-9 relative; 1e-8 leaves a 10x margin.
OFFSET_STU_TOL = 1e-8


def brute_force(loc, points):
    """Lowest id among all cells whose six face distances are >= -tol.inside * size."""
    x = points[:, None, :] - loc.maps.origin[None]                       # (k, n, 3)
    S = loc.maps.planes[None, :, :, 0] + np.einsum("nfi,kni->knf", loc.maps.planes[..., 1:], x)
    inside = (S >= -TOL.inside * loc.maps.size[None, :, None]).all(axis=2)
    found = inside.any(axis=1)
    return np.where(found, np.argmax(inside, axis=1), -1)


def tet_split_mesh(n_points=40, seed=0):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(size=(n_points, 3))
    tets = Delaunay(pts).simplices.astype(np.int64)
    vol = np.abs(tet_volumes(pts, tets))
    tets = tets[vol > 1e-3 * vol.max()]
    p, c = tets_to_hexes(pts, tets)
    return Mesh(p, c)


def graded_grid():
    # Cell sizes from 1e-3 to 0.3 along x: several index levels.
    xs = np.concatenate([[0.0], np.cumsum(1e-3 * 1.6 ** np.arange(13))])
    return box_grid((len(xs) - 1, 3, 2), spacing=[xs, np.linspace(0, 1, 4), np.linspace(0, 1, 3)])


def sample_points(mesh, rng, k=400):
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pad = 0.05 * (hi - lo)
    return rng.uniform(lo - pad, hi + pad, size=(k, 3))


MESHES = {
    "projective": lambda: projective_grid((4, 3, 5), seed=3)[0],
    "tetsplit": lambda: tet_split_mesh(),
    "graded": graded_grid,
}


@pytest.mark.parametrize("name", list(MESHES))
def test_matches_brute_force(name):
    mesh = MESHES[name]()
    loc = Locator(mesh)
    rng = np.random.default_rng(1)
    pts = np.vstack([sample_points(mesh, rng), mesh.points,
                     mesh.corners[:, FACES].mean(axis=2).reshape(-1, 3),
                     mesh.corners[:, EDGES].mean(axis=2).reshape(-1, 3)])
    res = loc.locate(pts)
    want = brute_force(loc, pts)
    np.testing.assert_array_equal(res.cell_ids, want)
    f = want >= 0
    stu = loc.maps.inverse(pts[f], cell_ids=want[f])
    assert np.abs(res.stu[f] - stu).max() <= STU_TOL
    assert np.isnan(res.stu[~f]).all()
    # The numpy engine gives the same answer.
    cid, stu2 = Locator(mesh, engine="numpy").locate(pts)
    np.testing.assert_array_equal(cid, want)
    assert np.nanmax(np.abs(stu2 - res.stu)) <= STU_TOL


def test_projective_grid_exact_oracle():
    shape = (5, 4, 3)
    mesh, h = projective_grid(shape, seed=7)
    weights = homography_denominators(h, grid_points(shape))[mesh.cells]
    loc = Locator(mesh, weights=weights)
    rng = np.random.default_rng(2)
    y = rng.uniform(size=(2000, 3))
    cid, stu = loc.locate(apply_homography(h, y))
    ijk = np.floor(y * shape).astype(np.int64)
    np.testing.assert_array_equal(cid, ijk[:, 0] + shape[0] * (ijk[:, 1] + shape[1] * ijk[:, 2]))
    assert np.abs(stu - (y * shape - ijk)).max() <= STU_TOL


def test_shared_vertices_edges_faces_lowest_id_and_boundary_inside():
    mesh, _ = projective_grid((3, 3, 3), seed=1)
    loc = Locator(mesh)
    # Every mesh vertex (interior ones are shared by up to 8 cells, boundary ones are on the
    # mesh boundary) is inside, and gets the lowest id of the cells containing it.
    cid, stu = loc.locate(mesh.points)
    assert (cid >= 0).all()
    owners = np.full(mesh.n_points, mesh.n_cells)
    np.minimum.at(owners, mesh.cells.ravel(), np.repeat(np.arange(mesh.n_cells), 8))
    np.testing.assert_array_equal(cid, owners)
    # The reference coordinates of a vertex are a corner of the cube.
    assert np.abs(stu - np.round(stu)).max() <= STU_TOL


def test_tolerance_is_relative_to_cell_size():
    mesh = box_grid((2, 1, 1), bounds=((0, 2), (0, 1), (0, 1)))
    size = np.sqrt(3.0)
    loc = Locator(mesh)
    just_in = [[-0.5 * TOL.inside * size, 0.5, 0.5]]
    out = [[-10 * TOL.inside * size, 0.5, 0.5]]
    assert loc.locate(just_in).cell_ids[0] == 0
    assert loc.locate(out).cell_ids[0] == -1
    # Scaling everything by 1e-6 changes nothing.
    small = Mesh(mesh.points * 1e-6, mesh.cells)
    assert Locator(small).locate(np.array(just_in) * 1e-6).cell_ids[0] == 0
    assert Locator(small).locate(np.array(out) * 1e-6).cell_ids[0] == -1


def test_outside_policies():
    mesh = box_grid((2, 2, 2))
    loc = Locator(mesh)
    pts = np.array([[0.3, 0.3, 0.3], [1.5, 0.25, 0.25], [-1.0, -1.0, -1.0]])
    res = loc.locate(pts)
    np.testing.assert_array_equal(res.cell_ids, [0, -1, -1])
    assert np.isnan(res.stu[1:]).all() and np.isnan(res.distance[1:]).all()
    assert res.distance[0] == 0 and res.summary()["outside"] == 2
    near = loc.locate(pts, outside="nearest")
    np.testing.assert_array_equal(near.cell_ids, [0, 1, 0])
    np.testing.assert_array_equal(near.inside, [True, False, False])
    np.testing.assert_allclose(near.stu[1], [1.0, 0.5, 0.5], atol=STU_TOL)
    np.testing.assert_allclose(near.distance[1:], [0.5, np.sqrt(3)], rtol=1e-12)
    assert near.summary()["nearest"] == 2
    with pytest.raises(InvalidArgumentError, match="point 1 .* inside no cell"):
        loc.locate(pts, outside="error")


def test_empty_and_nan_points():
    loc = Locator(box_grid((2, 2, 2)))
    cid, stu = loc.locate(np.zeros((0, 3)))
    assert cid.shape == (0,) and stu.shape == (0, 3)
    pts = np.array([[0.2, 0.2, 0.2], [np.nan, 0.2, 0.2], [0.2, np.inf, 0.2]])
    res = loc.locate(pts, outside="nearest")
    np.testing.assert_array_equal(res.cell_ids, [0, -1, -1])
    np.testing.assert_array_equal(res.finite, [True, False, False])
    assert res.summary()["nonfinite"] == 2
    with pytest.raises(InvalidArgumentError, match="point 1 .* NaN or infinite"):
        loc.locate(pts, outside="error")
    cid, _ = Locator(box_grid((2, 2, 2)), engine="numpy").locate(pts)
    np.testing.assert_array_equal(cid, [0, -1, -1])


def test_huge_offset():
    mesh, h = projective_grid((3, 3, 3), seed=4)
    rng = np.random.default_rng(5)
    pts = apply_homography(h, rng.uniform(size=(500, 3)))
    cid, stu = Locator(mesh).locate(pts)
    shift = np.array([1e6, -2e6, 3e6])
    cid2, stu2 = Locator(Mesh(mesh.points + shift, mesh.cells)).locate(pts + shift)
    inner = np.abs(stu - 0.5).max(axis=1) < 0.5 - 1e-6        # away from shared faces
    np.testing.assert_array_equal(cid[inner], cid2[inner])
    assert np.abs(stu[inner] - stu2[inner]).max() <= OFFSET_STU_TOL


@pytest.mark.parametrize(("scale", "offset"), [(1.0, 1e6), (1e-3, 1e4)])
def test_boundary_and_shared_faces_far_from_the_origin(scale, offset):
    # Cells 0.25 wide at 1e6 from the origin: an ulp there (1.2e-10) is 4.7e-10 of a cell,
    # more than the inside tolerance (1e-10 of the diagonal), so points computed on the
    # mesh boundary and rounded fell outside every cell (4% of them) and points on shared
    # faces went to the higher id; the tolerance is now at least a few ulps of the cells'
    # coordinates.  Cells 2.5e-4 wide at 1e4: the rounding warps some faces beyond the
    # planarity tolerance, and those cells take the trilinear fallback, whose stu
    # tolerance gets the same floor.
    shape = np.array([6, 5, 4])
    mesh, h = projective_grid(tuple(shape), seed=3, strength=0.6)
    rng = np.random.default_rng(9)
    g = rng.integers(0, shape + 1, (3000, 3)).astype(float)      # lattice vertices, then
    for k, free in enumerate(rng.integers(0, 4, len(g))):         # edges, faces, interiors
        for a in rng.permutation(3)[:free]:
            g[k, a] += rng.random() if g[k, a] < shape[a] else 0.0
    on_boundary = ((g == 0) | (g == shape)).any(axis=1)
    assert on_boundary.sum() > 1000
    pts = apply_homography(h, g / shape)
    cid = Locator(mesh).locate(pts).cell_ids
    assert (cid >= 0).all()
    shift = np.array([1.0, -1.0, 1.0]) * offset
    far = Mesh(mesh.points * scale + shift, mesh.cells)
    for engine in ("numpy", "auto"):
        loc = Locator(far, engine=engine)
        assert loc.exact.all() == (scale == 1.0)
        np.testing.assert_array_equal(loc.locate(pts * scale + shift).cell_ids, cid)


def test_chunking_does_not_change_results():
    mesh = tet_split_mesh(seed=3)
    loc = Locator(mesh)
    pts = sample_points(mesh, np.random.default_rng(6), k=300)
    a = loc.locate(pts)
    done = []
    b = loc.locate(pts, chunk_size=7, progress=done.append)
    np.testing.assert_array_equal(a.cell_ids, b.cell_ids)
    np.testing.assert_array_equal(a.stu, b.stu)
    assert done[-1] == 300 and len(done) == 43


def test_trilinear_newton():
    mesh, h = projective_grid((3, 3, 3), seed=2)
    loc = Locator(mesh)
    pts = apply_homography(h, np.random.default_rng(3).uniform(size=(500, 3)))
    res = loc.locate(pts, coords="trilinear")
    assert res.converged.all() and 1 <= res.iterations.max() <= 6
    # The trilinear map at the returned coordinates gives the point back.
    from hexmap.cell.mapping import bernstein
    back = np.einsum("kv,kvi->ki", bernstein(res.stu), mesh.corners[res.cell_ids])
    assert np.abs(back - pts).max() <= 1e-13 * loc.size.max() * 10
    # On parallelepipeds both coordinate systems coincide.
    box = box_grid((2, 3, 2))
    q = np.random.default_rng(4).uniform(size=(200, 3))
    r1 = Locator(box).locate(q, coords="trilinear")
    r2 = Locator(box).locate(q)
    assert np.abs(r1.stu - r2.stu).max() <= STU_TOL
    np.testing.assert_array_equal(r2.iterations, 0)


def test_trilinear_newton_converges_on_ill_conditioned_faces():
    # Face centres of a tet split with thin cells: there det J of the trilinear map is small
    # (1e-6 of size^3 at the worst), and the step's round-off noise (~3e-14) exceeds
    # NEWTON_STEP_TOL while the residual is 0.  Such points are solved and must be reported
    # converged (they were reported as 20 iterations, unconverged).
    from hexmap.cell.mapping import bernstein
    pts = np.random.default_rng(0).uniform(size=(200, 3))
    p, c = tets_to_hexes(pts, Delaunay(pts).simplices.astype(np.int64))
    mesh = Mesh(p, c)
    loc = Locator(mesh)
    q = mesh.corners[:, FACES].mean(axis=2).reshape(-1, 3)
    res = loc.locate(q, coords="trilinear")
    assert (res.cell_ids >= 0).all()
    assert res.converged.all() and res.iterations.max() <= 8
    back = np.einsum("kv,kvi->ki", bernstein(res.stu), mesh.corners[res.cell_ids])
    assert (np.linalg.norm(back - q, axis=1) / loc.size[res.cell_ids]).max() <= 1e-13


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1))
def test_invariant_under_affine_maps(seed):
    rng = np.random.default_rng(seed)
    mesh, h = projective_grid((2, 2, 2), seed=seed % 1000)
    pts = apply_homography(h, rng.uniform(0.02, 0.98, size=(50, 3)))
    a = np.eye(3) + 0.3 * rng.standard_normal((3, 3))
    if np.linalg.det(a) < 0.2:
        a[:, 0] *= -1 if np.linalg.det(a) < 0 else 1
        if np.linalg.det(a) < 0.2:
            return
    b = rng.standard_normal(3) * 10
    cid, stu = Locator(mesh).locate(pts)
    cid2, stu2 = Locator(Mesh(mesh.points @ a.T + b, mesh.cells)).locate(pts @ a.T + b)
    keep = np.abs(stu - 0.5).max(axis=1) < 0.5 - 1e-6
    np.testing.assert_array_equal(cid[keep], cid2[keep])
    assert np.abs(stu[keep] - stu2[keep]).max() <= 1e-9


def test_one_shot_and_weights_attribute():
    mesh = box_grid((2, 2, 2))
    cid, stu = locate(mesh, [[0.75, 0.75, 0.75]])
    assert cid[0] == 7 and np.allclose(stu, 0.5, atol=STU_TOL)
    assert hexmap.Locator(mesh).weights.shape == (8, 8)
    st_ = Locator(mesh).stats()
    assert st_["index_bytes_per_cell"] > 0 and st_["total_bytes_per_cell"] > 0


def test_validation():
    mesh = box_grid((1, 1, 1))
    loc = Locator(mesh)
    with pytest.raises(InvalidArgumentError, match=r"`points` must have shape \(k, 3\)"):
        loc.locate(np.zeros((3, 2)))
    with pytest.raises(InvalidArgumentError, match="`points` must be numeric"):
        loc.locate(np.array([["a", "b", "c"]]))
    with pytest.raises(InvalidArgumentError, match="`coords` must be one of"):
        loc.locate(np.zeros((1, 3)), coords="linear")
    with pytest.raises(InvalidArgumentError, match="`outside` must be one of"):
        loc.locate(np.zeros((1, 3)), outside="nan")
    for bad in (0, 2.5, "64", True, np.nan, 2**70, 1e30):
        with pytest.raises(InvalidArgumentError, match="`chunk_size` must be a whole number"):
            loc.locate(np.zeros((1, 3)), chunk_size=bad)
    for bad in (-1, 0, 1.5, None, 10**30):  # a Newton limit: -1 ran no iteration before
        with pytest.raises(InvalidArgumentError, match="`max_iter` must be a whole number"):
            loc.locate(np.zeros((1, 3)), coords="trilinear", max_iter=bad)
        with pytest.raises(InvalidArgumentError, match="`max_iter` must be a whole number"):
            next(loc.iter_chunks(np.zeros((1, 3)), max_iter=bad))
    for size, it in ((1e3, np.int32(5)), (np.int64(7), np.array(4)), (np.array(3), 6.0)):
        res = loc.locate(np.full((1, 3), 0.5), coords="trilinear", chunk_size=size, max_iter=it)
        assert res.cell_ids[0] == 0 and res.converged[0]
    with pytest.raises(InvalidArgumentError, match="`engine` must be"):
        Locator(mesh, engine="gpu")
    with pytest.raises(InvalidArgumentError, match=r"`weights` must have shape \(1, 8\)"):
        Locator(mesh, weights=np.ones((1, 4)))
    with pytest.raises(InvalidArgumentError, match="`mesh` must be a hexmap.Mesh"):
        Locator(np.zeros((2, 3)))
    w = np.ones((1, 8))
    w[0, 6] = 5.0
    with pytest.raises(NotBirationalError):
        Locator(mesh, weights=w)
    bent = mesh.points.copy()
    bent[6] += [0.3, 0.2, 0.1]                    # three faces no longer planar
    with pytest.raises(NotBirationalError, match="outside Configurations 1 and 2"):
        Locator(Mesh(bent, mesh.cells), strict=True)
    assert Locator(Mesh(bent, mesh.cells)).maps.theorem.tolist() == [1]     # trilinear
    # One warped face (sigma1) and parallel edges along s: Configuration 2, so Theorem 3.
    bent = mesh.points.copy()
    bent[6] += [0.3, 0.0, 0.0]
    loc = Locator(Mesh(bent, mesh.cells))
    assert loc.maps.theorem.tolist() == [3] and loc.maps.axis.tolist() == [0]


def test_sparse_level_is_hashed_and_correct():
    # Two clusters of small cells 100 apart plus one big cell: the small cells' level is
    # sparse in its bounding box, so it is stored hashed.
    parts = [box_grid((2, 2, 2), bounds=((o, o + 0.2),) * 3) for o in (0.0, 100.0)]
    parts.append(box_grid((1, 1, 1), bounds=((45.0, 55.0),) * 3))
    points, cells, off = [], [], 0
    for m in parts:
        points.append(m.points)
        cells.append(m.cells + off)
        off += m.n_points
    mesh = Mesh(np.vstack(points), np.vstack(cells))
    loc = Locator(mesh)
    assert loc.index.hashed.any()
    rng = np.random.default_rng(8)
    pts = np.vstack([rng.uniform(-0.05, 0.25, (300, 3)), rng.uniform(99.95, 100.25, (300, 3)),
                     rng.uniform(44, 56, (300, 3)), mesh.points])
    want = brute_force(loc, pts)
    np.testing.assert_array_equal(loc.locate(pts).cell_ids, want)
    np.testing.assert_array_equal(Locator(mesh, engine="numpy").locate(pts).cell_ids, want)


def entries_visited(loc, pts):
    """Mean entries a point's bins hold, over every level (what the kernel iterates)."""
    ix, total = loc.index, 0
    for L in range(len(ix.bin_size)):
        i = np.floor((pts - ix.grid_origin) / ix.bin_size[L]).astype(np.int64) - ix.lo[L]
        ok = ((i >= 0) & (i < ix.dims[L])).all(axis=1)
        key = i[:, 0] + ix.dims[L, 0] * (i[:, 1] + ix.dims[L, 1] * i[:, 2])
        if ix.hashed[L]:
            keys = ix.keys[ix.key_off[L]:ix.key_off[L + 1]]
            pos = np.minimum(np.searchsorted(keys, key), len(keys) - 1)
            ok &= keys[pos] == key
            key = pos
        g = ix.bin_off[L] + np.where(ok, key, 0)
        total += np.where(ok, ix.start[g + 1] - ix.start[g], 0).sum()
    return total / len(pts)


def test_thin_cells_go_to_finer_levels(monkeypatch):
    """A box grid of geometric spacing (slabs and needles, 60x aspect): in bins of their
    longest side the thin cells shared each bin with every thin cell beside it, so a point
    iterated ~10x more entries than it tested cells.  Thin cells now take the finest level
    at which their box spans <= ANISO_ENTRIES bins: fewer cells tested, the same answers
    (both rules, both engines, brute force), a few more entries per cell."""
    from hexmap.query import index as hidx
    xs = np.concatenate([[0.0], np.cumsum(1.15 ** np.arange(30))])
    mesh = box_grid((30, 30, 30), spacing=[xs / xs[-1]] * 3)
    rng = np.random.default_rng(5)
    cells = rng.integers(0, mesh.n_cells, 20000)
    corners = mesh.corners[cells]
    w = rng.uniform(0.01, 0.99, (len(cells), 3))
    pts = corners[:, 0] + w * (corners[:, 6] - corners[:, 0])
    new = Locator(mesh, engine="numba")
    st_new = new.stats()                        # before any locate: no workspace
    got = new.locate(pts).cell_ids
    tested_new = new.last_tests.mean()
    monkeypatch.setattr(hidx, "ANISO_ENTRIES", 0.0)
    old = Locator(mesh, engine="numba")
    st_old = old.stats()
    np.testing.assert_array_equal(old.locate(pts).cell_ids, got)
    np.testing.assert_array_equal(got, cells)
    assert tested_new < 0.75 * old.last_tests.mean()
    assert entries_visited(new, pts) < 0.3 * entries_visited(old, pts)
    assert st_new["entries_per_cell"] > st_old["entries_per_cell"]
    assert st_new["total_bytes_per_cell"] < 300
    sub = np.concatenate([pts[:100], mesh.points[::300]])       # brute force: ~1 s
    np.testing.assert_array_equal(new.locate(sub).cell_ids, brute_force(new, sub))
    monkeypatch.undo()
    np.testing.assert_array_equal(Locator(mesh, engine="numpy").locate(sub).cell_ids,
                                  new.locate(sub).cell_ids)


def test_thin_cells_of_one_size_get_bins_finer_than_theirs(monkeypatch):
    """Needles all of one size (a 40 x 40 x 2 box grid) made one level, whose bins of the
    needles' length held every needle column beside a point's: their level may now be
    finer than any cell's own (the level grid's base moves down)."""
    from hexmap.query import index as hidx
    mesh = box_grid((40, 40, 2))
    rng = np.random.default_rng(2)
    cells = rng.integers(0, mesh.n_cells, 5000)
    c = mesh.corners[cells]
    pts = c[:, 0] + rng.uniform(0.01, 0.99, (len(cells), 3)) * (c[:, 6] - c[:, 0])
    new = Locator(mesh, engine="numba")
    monkeypatch.setattr(hidx, "ANISO_ENTRIES", 0.0)
    old = Locator(mesh, engine="numba")
    assert new.index.bin_size.max() < old.index.bin_size.min()
    np.testing.assert_array_equal(new.locate(pts).cell_ids, cells)
    np.testing.assert_array_equal(old.locate(pts).cell_ids, cells)
    assert entries_visited(new, pts) < 0.5 * entries_visited(old, pts)
    sub = np.concatenate([pts[:300], mesh.points[::13]])
    np.testing.assert_array_equal(new.locate(sub).cell_ids, brute_force(new, sub))


@pytest.mark.parametrize("offset", [1e5, 1e9])
def test_hashed_level_far_apart_keeps_every_cell(offset):
    # Two 4^3 box grids far apart: a hashed level of ~1e17 bins (keys beyond 2^53, which
    # float arithmetic would round) and of ~6e28 (keys that wrap around int64, whose
    # entries then hold the whole bin): every cell's centre and corners are found in the
    # compiled engine as in the numpy engine and by brute force.
    g = box_grid((4, 4, 4))
    mesh = Mesh(np.concatenate([g.points, g.points + offset]),
                np.concatenate([g.cells, g.cells + g.n_points]))
    loc = Locator(mesh, engine="numba")
    assert loc.index.hashed.all()
    pts = np.concatenate([mesh.corners.mean(axis=1), mesh.points])
    got = loc.locate(pts).cell_ids
    np.testing.assert_array_equal(got[:mesh.n_cells], np.arange(mesh.n_cells))
    np.testing.assert_array_equal(got, brute_force(loc, pts))
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(got, Locator(mesh, engine="numpy").locate(pts).cell_ids)


@pytest.mark.parametrize("inside", [1e-6, 2e-6])
def test_hashed_level_of_more_bins_than_int64_counts(inside):
    # Two 4^3 grids 1e9 apart with --inside-tol 1e-6: ~2e28 bins in the level, whose int64
    # product in the kernels (and np.prod in the numpy build) wrapped to a negative count
    # that was taken for a dense level: "ValueError: negative dimensions not allowed" from
    # deep inside the index build, in both engines.
    g = box_grid((4, 4, 4))
    mesh = Mesh(np.concatenate([g.points, g.points + 1e9]),
                np.concatenate([g.cells, g.cells + g.n_points]))
    tol = TOL.with_(inside=inside)
    centres = mesh.corners.mean(axis=1)
    for engine in ("numba", "numpy"):
        loc = Locator(mesh, engine=engine, tol=tol)
        assert loc.index.hashed.all()
        np.testing.assert_array_equal(loc.locate(centres).cell_ids, np.arange(mesh.n_cells))
        assert (loc.locate(mesh.points).cell_ids >= 0).all()


def test_nearest_engines_agree_far_from_the_origin():
    # The numpy reference engine's polytope distance took eps = tol.inside * size, without
    # the round-off floor the inside test and the compiled nearest search use: a point
    # 3e-9 beyond one face of a grid at 1e6 and 5e-10 beyond the next (a projection within
    # the floor, 8.9e-10, of the face) got 3.062e-9 (the edge's distance) in engine="numpy"
    # and 3.027e-9 in the others
    g = box_grid((4, 4, 4))
    far = Mesh(g.points / (g.points.max() - g.points.min()) + 1e6, g.cells)
    hi, lo = far.points.max(axis=0), far.points.min(axis=0)
    pts = np.array([[hi[0] + 3e-9, hi[1] + 5e-10, (lo[2] + hi[2]) / 2 + 0.01]])
    res = [Locator(far, engine=e).locate(pts, outside="nearest") for e in ("numpy", "numba")]
    assert res[0].cell_ids[0] == res[1].cell_ids[0]
    np.testing.assert_allclose(res[0].distance, res[1].distance, rtol=1e-12)


def test_nearest_of_points_very_far_away():
    # ~1e13 mesh sizes away and beyond, the rounding of the face values outweighed the
    # slack of the face-plane bound of the numpy pair search (the "auto" engine's below
    # 4096 cells): every cell of a point could be bounded beyond the distance its own
    # seeds gave, the point had no pair left and Locator.locate(outside="nearest") failed
    # with "shape mismatch: value array of shape (194,)"; the numpy reference engine's
    # ball (d0 + R, R lost to rounding) could miss the centroid that gave d0: IndexError,
    # or an infinite distance.  Every engine now gives the distance of the brute force.
    from hexmap.cell.geometry import polytope_distances
    mesh, _ = projective_grid((4, 3, 3), seed=3, strength=0.5)
    locs = [Locator(mesh, engine=e) for e in ("numpy", "auto", "numba")]
    rng = np.random.default_rng(0)
    for far in (1e8, 1e12, 1e14, 1e16, 1e17, 1e20, 1e100, 1e153):
        d = rng.standard_normal((200, 3))
        pts = d / np.linalg.norm(d, axis=1)[:, None] * far
        o = locs[0].origin
        n = mesh.n_cells
        x = np.repeat(pts, n, axis=0) - np.tile(o, (len(pts), 1))
        c = np.tile(np.arange(n), len(pts))
        brute = polytope_distances(x, mesh.corners[c] - o[c][:, None], locs[0].planes[c],
                                   locs[0].eps[c])[0].reshape(len(pts), n).min(axis=1)
        for loc in locs:
            res = loc.locate(pts, outside="nearest")
            assert (res.cell_ids >= 0).all() and not res.inside.any()
            np.testing.assert_allclose(res.distance, brute, rtol=1e-12)


def test_nearest_is_the_exact_nearest_cell():
    # Oracle: a graded box grid moved rigidly; the distance from a point to an axis-aligned
    # box is |max(lo - y, 0, y - hi)| in the box frame, and rigid motions keep distances.
    from scipy.spatial.transform import Rotation

    from hexmap.meshing import samples
    rng = np.random.default_rng(11)
    spacing = [np.cumsum(np.r_[0, rng.uniform(0.05, 1.0, n)]) for n in (5, 4, 3)]
    grid = samples.box_grid((5, 4, 3), spacing=spacing)
    rot = Rotation.random(random_state=3).as_matrix()
    shift = np.array([10.0, -3.0, 7.0])
    mesh = hexmap.Mesh(grid.points @ rot.T + shift, grid.cells)
    lo, hi = grid.corners.min(axis=1), grid.corners.max(axis=1)          # (n, 3) boxes
    span = grid.points.max(axis=0) - grid.points.min(axis=0)
    y = grid.points.min(axis=0) - 0.5 * span + 2.0 * span * rng.random((400, 3))
    gap = np.maximum(np.maximum(lo[None] - y[:, None], 0.0), y[:, None] - hi[None])
    exact = np.sqrt((gap ** 2).sum(axis=2))                                # (k, n)
    outside = exact.min(axis=1) > 1e-9
    y = y[outside]
    exact = exact[outside]
    res = hexmap.Locator(mesh).locate(y @ rot.T + shift, outside="nearest")
    assert not res.inside.any()
    np.testing.assert_allclose(res.distance, exact.min(axis=1), rtol=1e-12, atol=1e-12)
    best = exact.min(axis=1)
    picked = exact[np.arange(len(y)), res.cell_ids]
    np.testing.assert_allclose(picked, best, rtol=1e-12, atol=1e-12)   # a nearest cell
    # the returned coordinates are the nearest point of that cell
    foot = hexmap.forward(mesh.corners[res.cell_ids], hexmap.Locator(mesh).weights[res.cell_ids],
                          res.stu)
    np.testing.assert_allclose(np.linalg.norm(foot - (y @ rot.T + shift), axis=1), best,
                               rtol=1e-9, atol=1e-9)


def _nearest_meshes():
    from hexmap.meshing.shell import cubed_sphere
    rng = np.random.default_rng(5)
    warped = box_grid((5, 4, 3))
    pts = warped.points + rng.normal(scale=0.03, size=warped.points.shape)   # faces warped
    yield "projective", projective_grid((5, 4, 3), seed=2)[0]
    yield "theorem3", cubed_sphere(3, 2)
    yield "fallback", Mesh(pts, warped.cells)


@pytest.mark.parametrize("name,mesh", list(_nearest_meshes()), ids=lambda v: v if
                         isinstance(v, str) else "")
def test_nearest_equals_brute_force(name, mesh):
    # Oracle: every cell measured (numpy polytope distances, all point-cell pairs), the
    # smallest distance, ties to the lowest id; near, far (1e3 mesh sizes) and grouped
    # points (clusters that share candidate lists), and points in the Theorem 3 gaps.
    loc = Locator(mesh)
    if name == "fallback":
        assert not loc.exact.all()
    rng = np.random.default_rng(7)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    span = hi - lo
    clusters = mesh.points[rng.integers(0, mesh.n_points, 30)][:, None] \
        + 0.05 * span * rng.normal(size=(30, 20, 3))
    pts = np.vstack([rng.uniform(lo - span, hi + span, (400, 3)),
                     rng.uniform(lo - 1e3 * span, hi + 1e3 * span, (40, 3)),
                     clusters.reshape(-1, 3)])
    res = loc.locate(pts, outside="nearest")
    out = ~res.inside
    assert out.sum() > 300
    y = pts[out]
    k, n = len(y), loc.n_cells
    d, _ = loc._polytope(np.repeat(y, n, axis=0), np.tile(np.arange(n), k))
    d = d.reshape(k, n)
    best = d.min(axis=1)
    got = res.cell_ids[out]
    np.testing.assert_allclose(res.distance[out], best, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(d[np.arange(k), got], best, rtol=1e-11, atol=1e-13)
    # where the nearest cell is unique beyond round-off it is the one returned (Theorem 3
    # cells' bounding polytopes overlap their neighbours': ties within round-off abound)
    second = np.partition(d, 1, axis=1)[:, 1]
    unique = second > best * (1 + 1e-9) + 1e-12
    assert unique.mean() > 0.25
    np.testing.assert_array_equal(got[unique], d.argmin(axis=1)[unique])
    # the k-d tree reference (numpy engine) agrees (ties within round-off aside)
    ref = Locator(mesh, engine="numpy").locate(y[unique], outside="nearest")
    np.testing.assert_array_equal(ref.cell_ids, got[unique])
    np.testing.assert_allclose(ref.stu, res.stu[out][unique], rtol=1e-9, atol=1e-12)
    # points so far that distances lose every digit or overflow: a result, no error
    huge = np.array([[1e17, 0.0, 0.0], [-1e17, 1e17, 0.5], [1e160, 0.0, 0.0],
                     [1e300, -1e300, 1e300]])
    r = loc.locate(huge, outside="nearest")
    assert (r.cell_ids >= 0).all() and np.isfinite(r.stu).all()
    assert np.isfinite(r.distance[:2]).all()


def _merged(*meshes):
    """One mesh of several, points at the same place merged (so their faces match)."""
    pts = np.vstack([m.points for m in meshes])
    cells = np.vstack([m.cells + sum(x.n_points for x in meshes[:i])
                       for i, m in enumerate(meshes)])
    uniq, inv = np.unique(np.round(pts, 12), axis=0, return_inverse=True)
    return Mesh(uniq, inv.ravel()[cells])


def _hidden_cell_meshes():
    # meshes with cells that no point outside can be nearest to, and the joins where the
    # rule that leaves them out (cells with no vertex on an exposed face) must not
    rng = np.random.default_rng(11)
    grid = box_grid((8, 8, 8))
    centre = grid.corners.mean(axis=1)
    cavity = (np.abs(centre - 0.5) < 0.125).all(axis=1)                # 2 x 2 x 2 hole
    yield "cavity", Mesh(grid.points, grid.cells[~cavity]), 0.5
    warped = grid.points.copy()
    inner = (np.abs(warped - 0.5) < 0.2).all(axis=1)
    warped[inner] += rng.normal(scale=0.02, size=(inner.sum(), 3))      # fallback cells
    yield "warped inside", Mesh(warped, grid.cells), None
    # a hanging-node join: one cell of side 1 against 2 x 2 cells of side 1/2 (its face
    # x = 1 is not matched by theirs), inside a block of cells
    fine = box_grid((4, 4, 4), bounds=((0.0, 1.0), (0.0, 1.0), (0.0, 1.0)))
    coarse = box_grid((2, 2, 2), bounds=((1.0, 3.0), (0.0, 2.0), (-0.5, 1.5)))
    yield "hanging nodes", _merged(fine, coarse), None
    # an inner cell twice, and two blocks that overlap without sharing points
    twice = int(np.flatnonzero((np.abs(centre - 0.4375) < 0.01).all(axis=1))[0])
    yield "duplicate cell", Mesh(grid.points, np.vstack([grid.cells, grid.cells[twice:twice + 1]])), \
        grid.corners[twice].mean(axis=0)
    other = box_grid((4, 4, 4), bounds=((0.3, 1.3), (0.2, 1.2), (0.1, 1.1)))
    yield "overlap", Mesh(np.vstack([grid.points, other.points]),
                          np.vstack([grid.cells, other.cells + grid.n_points])), None


@pytest.mark.parametrize("name,mesh,hole", list(_hidden_cell_meshes()),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_nearest_search_leaves_out_only_cells_that_cannot_be_nearest(name, mesh, hole):
    # The box-tree search holds only the cells with a vertex on an exposed face (and
    # fallback cells); against every cell measured (ties within round-off aside) on points
    # around the mesh, far away, in the cavity, and just outside the joins.
    loc = Locator(mesh, engine="numba")
    tree = loc._near_tree()
    assert len(tree.cells) < loc.n_cells                      # inside cells left out
    if name in ("cavity", "warped inside"):
        assert len(tree.cells) < 0.8 * loc.n_cells
    kept = np.zeros(loc.n_cells, bool)
    kept[tree.cells] = True
    assert kept[loc._curved()].all() and (name != "warped inside" or loc._curved().any())
    rng = np.random.default_rng(3)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    span = hi - lo
    pts = [rng.uniform(lo - 0.3 * span, hi + 0.3 * span, (1500, 3)),
           rng.uniform(lo - 1e3 * span, hi + 1e3 * span, (40, 3)),
           mesh.points[rng.integers(0, mesh.n_points, 300)]
           + rng.uniform(-0.04, 0.04, (300, 3))]
    if hole is not None:
        pts.append(hole + rng.uniform(-0.12, 0.12, (300, 3)))
    if name == "hanging nodes":         # beside the join, where the blocks' sides step
        pts.append(rng.uniform([0.8, -0.2, -0.7], [1.2, 2.2, 1.7], (600, 3)))
    pts = np.vstack(pts)
    res = loc.locate(pts, outside="nearest")
    out = ~res.inside
    assert out.sum() > 300
    if hole is not None:                # points in the cavity or inside the doubled cell
        assert (~res.inside[-300:]).sum() > (50 if name == "cavity" else -1)
    y = pts[out]
    got = res.cell_ids[out]
    # every (point, cell) pair bounded and measured in numpy, with the kernel's bits
    # (Locator._nearest_pairs, no tree): the same cells, distances and stu
    want = loc._nearest_pairs(y)
    np.testing.assert_array_equal(got, want[0])
    np.testing.assert_array_equal(res.distance[out], want[2])
    np.testing.assert_array_equal(res.stu[out], want[1])
    # and every cell measured (numpy polytope distances) on a sample of them
    y, got = y[::4], got[::4]
    k, n = len(y), loc.n_cells
    d, _ = loc._polytope(np.repeat(y, n, axis=0), np.tile(np.arange(n), k))
    d = d.reshape(k, n)
    best = d.min(axis=1)
    np.testing.assert_allclose(d[np.arange(k), got], best, rtol=1e-11, atol=1e-13)
    second = np.partition(d, 1, axis=1)[:, 1]
    unique = second > best * (1 + 1e-9) + 1e-12
    assert unique.mean() > 0.2
    np.testing.assert_array_equal(got[unique], d.argmin(axis=1)[unique])
    # the search over every cell (no candidates) gives the same cells and distances
    y = pts[out]
    full = Locator(mesh, engine="numba")
    full._near_candidates = lambda: None
    r = full.locate(y, outside="nearest")
    np.testing.assert_array_equal(r.cell_ids, res.cell_ids[out])
    np.testing.assert_array_equal(r.distance, res.distance[out])


def test_nearest_candidates_keep_cells_that_touch_the_boundary_along_an_edge():
    # An L-shaped block: the cell diagonal to its reentrant edge has every face covered but
    # touches the boundary along that edge, so it can be a nearest cell (in a tie, where
    # the cells around such an edge span less than a half-turn) and is kept; a cell that
    # touches no exposed face is left out.
    big = box_grid((6, 6, 5), bounds=((0.0, 6.0), (0.0, 6.0), (0.0, 5.0)))
    c = big.corners.mean(axis=1)
    big = Mesh(big.points, big.cells[~((c[:, 0] > 3) & (c[:, 1] > 3))])
    c = big.corners.mean(axis=1)
    ids = Locator(big, engine="numba")._near_candidates()
    diag = np.flatnonzero((np.abs(c - [2.5, 2.5, 2.5]) < 0.1).all(axis=1))
    far_inside = np.flatnonzero((np.abs(c - [1.5, 1.5, 2.5]) < 0.1).all(axis=1))
    assert diag[0] in ids and far_inside[0] not in ids


def test_nearest_tree_takes_the_candidates_once_enough_points_are_searched():
    # A few points search a tree of every cell (the candidates' sort would cost more than
    # it saves); once NEAR_SUBSET_POINTS per cell have been searched, the tree is rebuilt
    # on the candidates, once; the answers do not change.
    from hexmap.query import locator as L
    grid = box_grid((10, 10, 10))
    loc = Locator(grid, engine="numba")
    rng = np.random.default_rng(2)
    few = rng.uniform(1.1, 1.5, (20, 3))
    first = loc.locate(few, outside="nearest")
    assert len(loc._near.cells) == 1000
    many = rng.uniform(-0.5, 1.5, (int(L.NEAR_SUBSET_POINTS * 1000) + 400, 3))
    loc.locate(many, outside="nearest")
    tree = loc._near
    assert len(tree.cells) == 1000 - 8 ** 3
    again = loc.locate(few, outside="nearest")
    assert loc._near is tree
    np.testing.assert_array_equal(again.cell_ids, first.cell_ids)
    np.testing.assert_array_equal(again.distance, first.distance)
    np.testing.assert_array_equal(again.stu, first.stu)


def test_nearest_tree_of_a_large_mesh_takes_the_candidates_at_once(monkeypatch):
    # From NEAR_SUBSET_CELLS cells the candidates' sort pays for itself in the smaller
    # tree's build: the first search builds the tree on them, whatever its point count
    from hexmap.query import locator as L
    monkeypatch.setattr(L, "NEAR_SUBSET_CELLS", 1000)
    loc = Locator(box_grid((10, 10, 10)), engine="numba")
    res = loc.locate(np.array([[1.2, 0.5, 0.5], [-3.0, 2.0, 0.1]]), outside="nearest")
    assert len(loc._near.cells) == 1000 - 8 ** 3
    np.testing.assert_allclose(res.distance, [0.2, np.hypot(3.0, 1.0)])


def test_nearest_candidates_of_a_grid_are_its_boundary_cells():
    # k^3 cells: the 1 - (1 - 2/k)^3 with a vertex on the boundary; a mesh given by
    # corners (no shared points, nothing to match) keeps every cell
    grid = box_grid((9, 9, 9))
    loc = Locator(grid, engine="numba")
    ids = loc._near_candidates()
    centre = grid.corners.mean(axis=1)
    ring = (np.abs(centre - 0.5) > 0.5 - 1 / 9).any(axis=1)
    np.testing.assert_array_equal(ids, np.flatnonzero(ring))
    assert len(ids) == 9 ** 3 - 7 ** 3
    assert Locator(grid.corners, engine="numba")._near_candidates() is None


def test_small_job_never_imports_numba():
    # Issue 13's warm first call: Locator + locate of a small mesh in a new process takes
    # the numpy path (engine="auto"), so numba's import and cache load (1-1.5 s) are not
    # paid; the answer is the kernels' (checked here, in a process that has them).
    import subprocess
    import sys
    script = ("import sys, numpy as np, hexmap\n"
              "from hexmap.meshing.samples import projective_grid\n"
              "mesh, _ = projective_grid((10, 10, 10))\n"
              "lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)\n"
              "pts = np.random.default_rng(0).uniform(lo, hi, (200, 3))\n"
              "res = hexmap.Locator(mesh).locate(pts)\n"
              "np.save(sys.argv[1], np.column_stack([res.cell_ids, res.stu]))\n"
              "print(sorted(m for m in ('numba', 'scipy', 'vtk', 'pyvista') if m in sys.modules))\n")
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        out = f"{tmp}/r.npy"
        run = subprocess.run([sys.executable, "-c", script, out], capture_output=True,
                             text=True, timeout=300)
        assert run.returncode == 0, run.stderr[-2000:]
        assert run.stdout.split() == ["[]"]
        got = np.load(out)
    mesh, _ = projective_grid((10, 10, 10))
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = np.random.default_rng(0).uniform(lo, hi, (200, 3))
    want = Locator(mesh).locate(pts)                 # this process: the kernels, same index
    assert (want.cell_ids >= 0).sum() > 40 and (want.cell_ids < 0).sum() > 40
    np.testing.assert_array_equal(got[:, 0], want.cell_ids)
    np.testing.assert_allclose(got[:, 1:], want.stu, rtol=0, atol=1e-13, equal_nan=True)


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_nearest_ties_go_to_the_lowest_id(engine):
    # Points below the shared vertices, edges and faces of a box grid's bottom cells are
    # exactly as far from each cell that shares the feature (integer coordinates: no
    # round-off): the lowest id must win, whichever tied cell the search met first (the
    # previous point's cell seeds the next point's bound; a cluster shares one candidate
    # list).  Scattered points around the grid, against every cell measured.
    grid = box_grid((3, 3, 2), bounds=((0, 3), (0, 3), (0, 2)))     # unit cells
    loc = Locator(grid, engine=engine)
    rng = np.random.default_rng(12)
    xs = np.arange(0.0, 3.5, 0.5)                  # vertices, edge midpoints, face centres
    xy = np.array([(a, b) for a in xs for b in xs])
    below = [np.column_stack([xy, np.full(len(xy), -depth)]) for depth in (0.25, 0.5, 2.0, 7.0)]
    below = np.vstack(below)
    clusters = np.repeat(below[:12], 30, axis=0) + rng.uniform(-1e-3, 1e-3, (360, 3))
    scattered = rng.uniform(-3.0, 6.0, (400, 3))
    pts = np.vstack([below, below[::-1], clusters, scattered])[rng.permutation(
        2 * len(below) + len(clusters) + len(scattered))]
    res = loc.locate(pts, outside="nearest")
    out = ~res.inside
    y = pts[out]
    k, n = len(y), loc.n_cells
    d, _ = loc._polytope(np.repeat(y, n, axis=0), np.tile(np.arange(n), k))
    d = d.reshape(k, n)
    want = d.argmin(axis=1)                        # the first smallest: the lowest id
    ties = (d == d.min(axis=1)[:, None]).sum(axis=1)
    assert (ties > 1).sum() >= 192                 # 2 or 4 cells share the nearest point
    np.testing.assert_array_equal(res.cell_ids[out], want)
    np.testing.assert_allclose(res.distance[out], d.min(axis=1), rtol=1e-12, atol=0)


@pytest.mark.parametrize("outside", ["none", "nearest"])
def test_compiled_flags_equal_numpy_flags(outside):
    # The flags of LocateResult come from one compiled pass (chunk_flags) for chunks of
    # more than SERIAL_POINTS points, from numpy otherwise and on the numpy engine: the
    # same arrays, on inside, outside and non-finite points, several chunks, warped
    # (fallback) cells included.
    from hexmap.query.locator import SERIAL_POINTS
    m = box_grid((5, 5, 5))
    pts = m.points.copy()
    inner = (pts > 1e-9).all(axis=1) & (pts < 1 - 1e-9).all(axis=1) & (pts[:, 0] < 0.5)
    pts[inner] += np.random.default_rng(3).normal(scale=0.02, size=pts[inner].shape)
    mesh = Mesh(pts, m.cells)
    rng = np.random.default_rng(4)
    q = rng.uniform(-0.2, 1.2, (3 * SERIAL_POINTS + 7, 3))
    q[:30] = mesh.points[rng.integers(0, mesh.n_points, 30)]     # ties on shared vertices
    q[40, 0], q[41, 1], q[1000, 2] = np.nan, np.inf, -np.inf
    fast = Locator(mesh, engine="numba")
    assert not fast.exact.all()
    slow = Locator(mesh, engine="numpy")
    for chunk in (len(q), SERIAL_POINTS + 3, SERIAL_POINTS // 2):
        a = fast.locate(q, outside=outside, chunk_size=chunk)
        b = slow.locate(q, outside=outside, chunk_size=chunk)
        for name in ("cell_ids", "inside", "finite", "exact", "converged", "iterations"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        np.testing.assert_allclose(a.distance, b.distance, rtol=0, atol=1e-12, equal_nan=True)
        assert not a.finite[[40, 41, 1000]].any() and a.finite.sum() == len(q) - 3
        assert (a.distance[a.inside] == 0).all()
        if outside == "none":
            assert np.isnan(a.distance[~a.inside]).all()
            assert not a.exact[~a.inside].any()
        assert (a.exact == (a.cell_ids >= 0) & fast.exact[a.cell_ids]).all()


def test_collapsed_hexahedron_refusal_says_what_it_likely_is():
    """A wedge stored as a hexahedron (two corner pairs repeated, as Gmsh / Abaqus exports
    write prism layers) is refused with what it likely is and the way out."""
    mesh = box_grid((3, 3, 1))
    cells = mesh.cells.copy()
    cells[0, 1], cells[0, 5] = cells[0, 2], cells[0, 6]
    with pytest.raises(NotBirationalError, match="cells 0 .*degenerate.*wedge or "
                                                 "pyramid stored as a hexahedron"):
        Locator(Mesh(mesh.points, cells))

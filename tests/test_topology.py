"""topology.unique_faces: counts on grids, cyclic order, neighbours, non-manifold faces."""

import numpy as np
import pytest

from hexmap.cell import reference as ref
from hexmap.errors import InvalidArgumentError
from hexmap.mesh.topology import exposed_faces, unique_faces
from hexmap.meshing import samples


def expected_faces(ni, nj, nk):
    """Faces of an NI x NJ x NK grid: (NI+1) NJ NK faces normal to i, and so on."""
    total = (ni + 1) * nj * nk + ni * (nj + 1) * nk + ni * nj * (nk + 1)
    boundary = 2 * (nj * nk + ni * nk + ni * nj)
    return total, boundary


@pytest.mark.parametrize("shape", [(1, 1, 1), (2, 1, 1), (3, 4, 5), (7, 2, 3)])
def test_face_counts_on_grids(shape):
    faces = unique_faces(samples.grid_cells(shape))
    total, boundary = expected_faces(*shape)
    assert faces.n_faces == total
    assert int(faces.boundary.sum()) == boundary
    assert int(faces.interior.sum()) == total - boundary
    assert faces.nonmanifold.size == 0
    assert not faces.same_direction.any()
    assert np.array_equal(np.bincount(faces.n_face_cells, minlength=3),
                          [0, boundary, total - boundary])


def test_faces_match_their_cells():
    cells = samples.grid_cells((3, 4, 5))
    faces = unique_faces(cells)
    fc, fl = faces.face_cells, faces.face_local
    # faces[f] is the first cell's face, in reference.FACES order.
    assert np.array_equal(faces.faces, cells[fc[:, 0, None], ref.FACES[fl[:, 0]]])
    # cell_faces inverts (face_cells, face_local).
    assert np.array_equal(faces.cell_faces[fc[:, 0], fl[:, 0]], np.arange(faces.n_faces))
    two = fc[:, 1] >= 0
    assert np.array_equal(faces.cell_faces[fc[two, 1], fl[two, 1]], np.flatnonzero(two))
    assert np.all(fc[two, 0] < fc[two, 1])
    assert np.all(fl[~two, 1] == -1)
    # In a grid, neighbours across sigma1 / tau1 / nu1 are +1, +NI, +NI*NJ and see the
    # face as sigma0 / tau0 / nu0.
    step = {1: 1, 3: 3, 5: 12}
    for local, d in step.items():
        sel = two & (fl[:, 0] == local)
        assert np.all(fc[sel, 1] - fc[sel, 0] == d)
        assert np.all(fl[sel, 1] == local - 1)


def test_same_set_in_reverse_order_from_the_neighbour():
    cells = samples.grid_cells((2, 1, 1))
    faces = unique_faces(cells)
    f = int(np.flatnonzero(faces.face_cells[:, 1] >= 0)[0])
    c1, l1 = faces.face_cells[f, 1], faces.face_local[f, 1]
    theirs = cells[c1, ref.FACES[l1]]
    assert set(theirs) == set(faces.faces[f])
    # Reverse cyclic order: some rotation of the reversed quad equals ours.
    rev = theirs[::-1]
    assert any(np.array_equal(np.roll(rev, k), faces.faces[f]) for k in range(4))


def test_nonmanifold_and_inconsistent_faces_are_reported():
    cells = samples.grid_cells((2, 1, 1))
    # A third cell, a copy of cell 1, also sits on the face cells 0 and 1 share.
    third = cells[1].copy()
    cells3 = np.vstack([cells, third])
    faces = unique_faces(cells3)
    assert faces.nonmanifold.size == 1           # the face of cells 0, 1 and 2
    assert int(faces.same_direction.sum()) == 5  # cell 2 repeats cell 1's other 5 faces
    shared = int(np.flatnonzero(faces.n_face_cells == 3)[0])
    assert list(faces.cells_of_face(shared)) == [0, 1, 2]
    # Cell 1 listed top-first: opposite orientation, its face with cell 0 runs the same way.
    flipped = cells.copy()
    flipped[1] = flipped[1][[4, 5, 6, 7, 0, 1, 2, 3]]
    faces = unique_faces(flipped)
    assert int(faces.same_direction.sum()) == 1


def test_exposed_faces():
    # Covered: exactly two cells, opposite directions; everything else is exposed. On a
    # grid the exposed faces are its boundary; a repeated cell exposes all its faces and
    # the face it shares (three cells); a flipped cell exposes the face it shares.
    cells = samples.grid_cells((3, 2, 2))
    rows = exposed_faces(cells)
    faces = unique_faces(cells)
    boundary = faces.boundary
    want = np.sort(6 * faces.face_cells[boundary, 0] + faces.face_local[boundary, 0])
    np.testing.assert_array_equal(rows, want)
    assert len(rows) == 2 * (3 * 2 + 3 * 2 + 2 * 2)
    two = samples.grid_cells((2, 1, 1))
    np.testing.assert_array_equal(exposed_faces(np.vstack([two, two[1]])), np.arange(18))
    flipped = two.copy()
    flipped[1] = flipped[1][[4, 5, 6, 7, 0, 1, 2, 3]]
    assert len(exposed_faces(flipped)) == 12                  # the shared face twice
    assert len(exposed_faces(two)) == 10
    assert exposed_faces(np.zeros((0, 8), int)).shape == (0,)
    # uint64 ids past 2^31 (numpy's keys were float64 there) and the compiled keys: the same
    mixed = np.vstack([samples.grid_cells((4, 3, 3)), two[1:] + 100])
    want = exposed_faces(mixed)
    np.testing.assert_array_equal(exposed_faces(mixed.astype(np.uint64) + 2 ** 31), want)
    with pytest.raises(InvalidArgumentError, match=r"shape \(n, 8\)"):
        exposed_faces(np.zeros((3, 4), dtype=int))


def test_ids_do_not_need_to_be_dense():
    rng = np.random.default_rng(3)
    cells = samples.grid_cells((3, 2, 2))
    perm = rng.permutation(10_000_000)[: cells.max() + 1]
    a, b = unique_faces(cells), unique_faces(perm[cells])
    assert a.n_faces == b.n_faces
    assert np.array_equal(np.sort(a.n_face_cells), np.sort(b.n_face_cells))
    mine = np.sort(perm[a.faces[a.cell_faces]], axis=-1)
    theirs = np.sort(b.faces[b.cell_faces], axis=-1)
    assert np.array_equal(mine, theirs)


@pytest.mark.parametrize("bad, match", [
    (np.zeros((3, 4), dtype=int), r"shape \(n, 8\)"),
    (np.zeros((3, 8)), "integer"),
])
def test_validation(bad, match):
    with pytest.raises(InvalidArgumentError, match=match):
        unique_faces(bad)


def test_compiled_faces_equal_numpy(monkeypatch):
    """From COMPILED_MIN_CELLS cells the keys come from a numba kernel (``face_keys``): the
    same keys and directions, and so the same Faces bit for bit, on a grid, on cells in a random order with mirrored and
    repeated cells (same-direction and non-manifold faces) and on ids up to ~3e9."""
    from hexmap._validation import kernel_array
    from hexmap.cell import geometry
    from hexmap.mesh import _face_kernels as fk
    from hexmap.mesh import topology

    rng = np.random.default_rng(7)
    grid = samples.grid_cells((6, 5, 4))
    mixed = grid[rng.permutation(len(grid))]
    mixed = np.vstack([mixed, mixed[:7][:, [4, 5, 6, 7, 0, 1, 2, 3]], mixed[7:10]])
    big = mixed.astype(np.int64) * 14_000_000 + 17                 # ids near 2.9e9
    for cells in (grid, mixed, big):
        base = int(cells.max()) + 1
        k_hi, k_lo = np.empty(6 * len(cells), np.int64), np.empty(6 * len(cells), np.int64)
        direction = np.empty(6 * len(cells), bool)
        fk.face_keys(kernel_array(cells, np.int64), base, k_hi, k_lo, direction)
        want = topology._sorted_keys(cells[:, ref.FACES].reshape(-1, 4), base)
        for got, w in zip((k_hi, k_lo, direction), want):
            np.testing.assert_array_equal(got, w)
        a = unique_faces(cells)                                       # numpy below the size
        monkeypatch.setattr(geometry, "compiled_for", lambda n, min_cells=None: True)
        b = unique_faces(cells)
        monkeypatch.undo()
        for name in ("faces", "face_cells", "face_local", "cell_faces", "n_face_cells",
                     "same_direction"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.nonmanifold.size and a.same_direction.any()


def test_compiled_exposed_faces_equal_numpy(monkeypatch):
    # exposed_faces from the face_keys kernel (COMPILED_MIN_CELLS cells on) and in numpy
    from hexmap.cell import geometry
    rng = np.random.default_rng(4)
    grid = samples.grid_cells((5, 4, 3))
    cells = np.vstack([grid[rng.permutation(len(grid))], grid[:3],
                       grid[3:5][:, [4, 5, 6, 7, 0, 1, 2, 3]]])
    out = []
    for compiled in (False, True):
        monkeypatch.setattr(geometry, "compiled_for", lambda n, min_cells=None: compiled)
        out.append(exposed_faces(cells))
    np.testing.assert_array_equal(out[0], out[1])
    assert 0 < len(out[0]) < 6 * len(cells)

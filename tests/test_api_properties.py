"""Property tests of the library's entry points on hostile arrays: every dtype, shape,
empty and non-contiguous input gives the right answer or an InvalidArgumentError, never
another exception (Hypothesis, seeded, few examples)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import hexmap
from hexmap.errors import HexmapError
from hexmap.meshing.samples import box_grid

MESH = box_grid((2, 2, 2))
LOCATOR = hexmap.Locator(MESH)
SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])

DTYPES = st.sampled_from([np.float64, np.float32, np.float16, np.int64, np.int32, np.uint8,
                          np.bool_, np.complex128, np.object_, "U3"])


@seed(15)
@SETTINGS
@given(data=st.data(), dtype=DTYPES,
       shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5))
def test_locate_any_array_is_answered_or_refused(data, dtype, shape):
    if dtype in (np.object_, "U3"):
        pts = np.full(shape, "a" if dtype == "U3" else None, dtype=dtype)
    else:
        pts = data.draw(hnp.arrays(dtype, shape))
    valid = (pts.ndim == 2 and pts.shape[1] == 3 and pts.dtype.kind in "fiu")
    try:
        result = LOCATOR.locate(pts)
    except HexmapError:
        # refused: only an array that is not real numbers of shape (k, 3)
        assert not valid, (dtype, shape)
        return
    assert valid, (dtype, shape)                     # answered: a real (k, 3) array
    ids = np.asarray(result.cell_ids)
    assert ids.shape == (len(pts),)
    ref = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    finite = np.isfinite(ref).all(axis=1)
    inside = finite & (ref >= 0).all(axis=1) & (ref <= 1).all(axis=1)
    assert (ids[~finite] == -1).all()
    assert (ids[inside] >= 0).all()


@seed(16)
@SETTINGS
@given(k=st.integers(0, 40), step=st.integers(1, 3), order=st.sampled_from("CF"),
       offset=st.floats(0.01, 0.98))
def test_noncontiguous_points_locate_as_their_copy(k, step, order, offset):
    rng = np.random.default_rng(k)
    base = np.asarray(rng.uniform(0, 1, (k * step, 6)), order=order)
    view = base[::step, ::2]                      # strided in both axes
    copy = np.ascontiguousarray(view)
    a, b = LOCATOR.locate(view), LOCATOR.locate(copy)
    assert np.array_equal(a.cell_ids, b.cell_ids)
    assert np.array_equal(a.stu, b.stu, equal_nan=True)


@pytest.mark.parametrize("points", [np.zeros((0, 3)), np.zeros((0, 3), np.float32),
                                    np.zeros((0, 3), np.int64)])
def test_empty_points(points):
    result = LOCATOR.locate(points)
    assert len(result.cell_ids) == 0


@seed(17)
@SETTINGS
@given(cells=hnp.arrays(np.int64, st.tuples(st.integers(0, 3), st.integers(0, 9)),
                        elements=st.integers(-30, 30)))
def test_mesh_of_any_cells_is_built_or_refused(cells):
    try:
        mesh = hexmap.Mesh(MESH.points, cells)
    except HexmapError:
        return
    assert mesh.cells.shape[1] == 8
    assert (mesh.cells >= 0).all() and (mesh.cells < MESH.n_points).all()


@pytest.mark.parametrize("entry", [hexmap.check_mesh, lambda m: hexmap.fix_mesh(m),
                                   hexmap.Locator, hexmap.assign_weights])
def test_other_mesh_objects_are_refused_with_the_conversion(entry, tmp_path):
    # A pyvista dataset, a meshio or scikit-fem mesh or a path where a hexmap.Mesh goes:
    # check_mesh / fix_mesh raised AttributeError, Locator ValueError / TypeError,
    # assign_weights IndexError (found by QA sweep 2).
    import meshio
    import pyvista as pv
    import skfem
    path = str(tmp_path / "m.vtu")
    hexmap.write(path, MESH)
    cases = {"from_pyvista": pv.read(path), "from_meshio": meshio.read(path),
             "from_skfem": skfem.MeshHex(), r"hexmap.read\(path\)": path}
    for fix, obj in cases.items():
        with pytest.raises(hexmap.InvalidArgumentError, match=f"`mesh` must be.*{fix}"):
            entry(obj)


@pytest.mark.parametrize("tol", [1e-9, None, "1e-9"])
def test_tol_must_be_tolerances(tol):
    # a bare number (or None) as `tol` ended in "AttributeError: 'float' object has no
    # attribute 'degenerate'" from deep inside the classifier
    from hexmap.meshing.samples import projective_grid
    mesh, _ = projective_grid((2, 2, 2), seed=1)
    corners = mesh.corners
    weights = hexmap.hexahedral_weights(corners).weights
    calls = [lambda: hexmap.hexahedral_weights(corners, tol=tol),
             lambda: hexmap.is_birational(corners, weights, tol=tol),
             lambda: hexmap.inverse(corners, weights, corners.mean(axis=1), tol=tol),
             lambda: hexmap.classify_cells(corners, tol=tol),
             lambda: hexmap.face_planes(corners, tol=tol),
             lambda: hexmap.check_mesh(mesh, tol=tol),
             lambda: hexmap.assign_weights(mesh, tol=tol),
             lambda: hexmap.fix_mesh(mesh, tol=tol),
             lambda: hexmap.Locator(mesh, tol=tol),
             lambda: hexmap.locate(mesh, np.zeros((1, 3)), tol=tol),
             lambda: hexmap.classify_config2(corners, tol=tol),
             lambda: hexmap.quadric_weights(corners, tol=tol)]
    for call in calls:
        with pytest.raises(hexmap.InvalidArgumentError, match="`tol` must be a hexmap.Tolerances"):
            call()

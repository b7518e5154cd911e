"""hexmap meshes to and from scikit-fem and meshio objects: node orders and data."""

import meshio
import numpy as np
import pytest
import skfem
import skfem.io.meshio as skfem_meshio

import hexmap
from hexmap.meshing.samples import projective_grid


def skfem_mesh():
    m = skfem.MeshHex.init_tensor(np.linspace(0, 1, 4), np.linspace(0, 2, 3), [0, 0.4, 1.0])
    return m


def test_from_skfem_matches_scikit_fems_own_vtk_order():
    m = skfem_mesh()
    mesh = hexmap.io.from_skfem(m)
    np.testing.assert_array_equal(mesh.cells, skfem_meshio.to_meshio(m).cells_dict["hexahedron"])
    assert hexmap.check_mesh(mesh, quality=False).ok
    back = hexmap.io.to_skfem(mesh)
    np.testing.assert_array_equal(back.t, m.t)
    np.testing.assert_array_equal(back.p, m.p)


def test_skfem_order_taken_as_vtk_is_refused_with_the_fix():
    m = skfem_mesh()
    with pytest.raises(hexmap.NotBirationalError, match="hexmap.io.from_skfem"):
        hexmap.Locator(hexmap.Mesh(m.p.T, m.t.T))


def test_skfem_and_hexmap_interpolate_alike():
    # A Q1 field: scikit-fem's own probes and hexmap's trilinear sample agree.
    m = skfem_mesh()
    basis = skfem.Basis(m, skfem.ElementHex1())
    u = basis.project(lambda x: 1 + x[0] * x[1] - 2 * x[2] ** 2)
    pts = np.random.default_rng(0).uniform([0, 0, 0], [1, 2, 1], (200, 3))
    want = basis.probes(pts.T) @ u
    mesh = hexmap.io.from_skfem(m, point_data={"u": u})
    got = hexmap.sample(mesh, pts, coords="trilinear")["u"]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_from_skfem_of_a_mirrored_mesh_is_right_handed():
    # m + m.mirrored(...) (scikit-fem's own way to build meshes) has left-handed cells,
    # which scikit-fem solves on; from_skfem read them as inverted and sample refused them
    m = skfem.MeshHex.init_tensor(np.linspace(0, 1, 3), np.linspace(0, 2, 3),
                                  np.linspace(0, 1, 4))
    mm = m + m.mirrored((1, 0, 0)) + m.mirrored((0, 0, 1), (0, 0, 1.0))
    basis = skfem.Basis(mm, skfem.ElementHex1())
    u = mm.p[0] ** 2 + np.sin(mm.p[1]) + mm.p[2]
    mesh = hexmap.io.from_skfem(mm, point_data={"u": u[basis.nodal_dofs[0]]})
    assert hexmap.check_mesh(mesh, quality=False).ok
    assert np.array_equal(np.sort(mesh.cells, axis=1), np.sort(mm.t.T, axis=1))
    pts = np.random.default_rng(0).uniform(mm.p.min(axis=1), mm.p.max(axis=1), (300, 3))
    res = hexmap.sample(mesh, pts, coords="trilinear")
    ok = res["valid"].astype(bool)
    assert ok.sum() > 150
    assert np.array_equal(res["cell_id"][ok], mm.element_finder()(*pts[ok].T))
    assert np.allclose(res["u"][ok], basis.probes(pts[ok].T) @ u, rtol=0, atol=1e-12)


def test_meshio_round_trip_keeps_data_and_other_cells():
    grid, _ = projective_grid((2, 2, 1), seed=3)
    mesh = hexmap.Mesh(grid.points, grid.cells, point_data={"t": grid.points[:, 0]},
                       cell_data={"m": np.arange(grid.n_cells, dtype=np.int32)},
                       other_cells=[("triangle", [[0, 1, 3]])])
    m = hexmap.io.to_meshio(mesh)
    assert isinstance(m, meshio.Mesh)
    assert [c.type for c in m.cells] == ["hexahedron", "triangle"]
    back = hexmap.io.from_meshio(m)
    np.testing.assert_array_equal(back.cells, mesh.cells)
    np.testing.assert_array_equal(back.point_data["t"], mesh.point_data["t"])
    np.testing.assert_array_equal(back.cell_data["m"], mesh.cell_data["m"])
    assert back.other_cell_counts == {"triangle": 1}
    assert hexmap.io.to_meshio(mesh, other_cells="drop").cells[-1].type == "hexahedron"


def test_from_meshio_refuses_cell_data_of_different_shapes_per_block():
    # hexahedron blocks with (n,) and (n, 1) rows of one array: a bare numpy ValueError
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                       [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
    hexes = np.arange(8)[None]
    m = meshio.Mesh(points, [("hexahedron", hexes), ("hexahedron", hexes)],
                    cell_data={"b": [np.ones(1), np.ones((1, 1))]})
    with pytest.raises(hexmap.MeshFormatError, match=r"'b' has rows of different shapes"):
        hexmap.io.from_meshio(m)
    m.cell_data = {"b": [np.ones((1, 2)), np.zeros((1, 2))]}
    assert hexmap.io.from_meshio(m).cell_data["b"].tolist() == [[1, 1], [0, 0]]


def test_to_meshio_bool_cell_data_is_writable(tmp_path):
    # bool point data became uint8 but bool cell data stayed bool, and meshio.write of the
    # meshio.Mesh that to_meshio gave failed with a bare KeyError: dtype('bool')
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                       [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float)
    mesh = hexmap.Mesh(points, [list(range(8))], cell_data={"ok": np.array([True])},
                       point_data={"b": np.ones(8, dtype=bool)})
    m = hexmap.io.to_meshio(mesh)
    assert m.cell_data["ok"][0].dtype == np.uint8 and m.point_data["b"].dtype == np.uint8
    meshio.write(tmp_path / "m.vtu", m)
    assert meshio.read(tmp_path / "m.vtu").cell_data["ok"][0].tolist() == [1]


def test_only_quadratic_hexahedra_are_named_as_such():
    # "no hexahedra found (cells: 1 hexahedron27); hexmap needs hexahedral cells" said
    # a mesh of hexahedra had none
    points = np.random.default_rng(0).uniform(size=(27, 3))
    m = meshio.Mesh(points, [("hexahedron27", np.arange(27)[None])])
    with pytest.raises(hexmap.InvalidMeshError, match="hexahedron27 cells are higher-order"):
        hexmap.io.from_meshio(m)
    with pytest.raises(hexmap.InvalidMeshError, match="hexahedron27 cells are higher-order"):
        hexmap.io.from_pyvista(hexmap.io.to_pyvista(hexmap.io.from_meshio(
            meshio.Mesh(points, [("hexahedron", np.arange(8)[None]),
                                 ("hexahedron27", np.arange(27)[None])])), other_cells="keep")
            .extract_cells([1]))
    m = meshio.Mesh(points, [("tetra", np.arange(4)[None])])
    with pytest.raises(hexmap.InvalidMeshError, match=r"hexahedral cells\.$"):
        hexmap.io.from_meshio(m)


def test_adapter_validators():
    with pytest.raises(hexmap.InvalidArgumentError, match="scikit-fem MeshHex"):
        hexmap.io.from_skfem(skfem.MeshTet())


def test_from_skfem_refuses_quadratic_and_dg_meshes():
    # MeshHex2 has t of shape (8, n) but p holds its 27 nodes a cell: taken as it was, the
    # mid-nodes were unreferenced points and a curved mesh lost its geometry silently.
    for m in (skfem.MeshHex2().refined(1),
              skfem.MeshHex1DG.periodic(skfem.MeshHex().refined(1), [0], [1])):
        with pytest.raises(hexmap.InvalidArgumentError, match="linear hexahedra.*MeshHex1"):
            hexmap.io.from_skfem(m)
    m = skfem.MeshHex2().refined(1)
    mesh = hexmap.io.from_skfem(skfem.MeshHex1(m.p[:, :m.nvertices], m.t))   # the fix it names
    assert hexmap.check_mesh(mesh, quality=False).ok and mesh.n_points == 27
    with pytest.raises(hexmap.InvalidArgumentError, match="must be a meshio.Mesh"):
        hexmap.io.from_meshio(object())
    with pytest.raises(hexmap.InvalidArgumentError, match="must be a hexmap.Mesh"):
        hexmap.io.to_meshio(object())
    with pytest.raises(hexmap.InvalidArgumentError, match=r"must be a hexmap.Mesh; got str\. "
                                                          r"Read the file first: hexmap\.read"):
        hexmap.io.to_skfem("mesh.vtu")                     # was an AttributeError
    grid, _ = projective_grid((1, 1, 1))
    with pytest.raises(hexmap.InvalidArgumentError, match="`other_cells` must be"):
        hexmap.io.to_meshio(grid, other_cells="all")


def test_meshio_conversions_do_not_share_arrays():
    # to_meshio / from_meshio shared points and point data: m.points *= 1000 (a unit
    # change) moved the hexmap.Mesh under its cached corners (found by QA sweep 2).
    grid, _ = projective_grid((2, 2, 1), seed=3)
    mesh = hexmap.Mesh(grid.points, grid.cells, point_data={"t": grid.points[:, 0].copy()})
    points, corners = mesh.points.copy(), mesh.corners.copy()
    m = hexmap.io.to_meshio(mesh)
    m.points *= 1000
    m.point_data["t"][:] = 0
    np.testing.assert_array_equal(mesh.points, points)
    np.testing.assert_array_equal(mesh.point_data["t"], grid.points[:, 0])
    back = hexmap.io.from_meshio(m)
    m.points[:] = 0
    m.cells[0].data[:] = 0
    np.testing.assert_array_equal(back.points, points * 1000)
    np.testing.assert_array_equal(back.cells, mesh.cells)
    np.testing.assert_array_equal(mesh.corners, corners)


def test_to_skfem_warns_of_points_no_hexahedron_uses(tmp_path):
    """A mixed mesh's points that only its other cells use become scikit-fem nodes with no
    element (a singular FE system there): the conversion keeps them, so node i stays point
    i, and says so with the fix; a hexahedra-only mesh converts without a word."""
    import warnings
    mesh, _ = projective_grid((2, 2, 2), seed=0)
    pts = np.vstack([mesh.points, [[5.0, 5.0, 5.0], [5.0, 6.0, 5.0], [6.0, 5.0, 5.0],
                                   [5.0, 5.0, 6.0]]])
    n = len(mesh.points)
    mixed = meshio.Mesh(pts, [("hexahedron", mesh.cells), ("tetra", [[n, n + 1, n + 2, n + 3]])])
    meshio.write(tmp_path / "mixed.vtu", mixed)
    read = hexmap.read(tmp_path / "mixed.vtu")
    with pytest.warns(UserWarning, match=r"4 of 31 points are used by no hexahedron.*"
                                         r"remove_unused_nodes"):
        sk = hexmap.io.to_skfem(read)
    assert sk.p.shape[1] == 31
    np.testing.assert_array_equal(sk.remove_unused_nodes().p.T, mesh.points)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        hexmap.io.to_skfem(mesh)

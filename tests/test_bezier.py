"""Tests of hexmap.io.bezier: VTK rational Bézier hexahedra, checked against VTK's own
evaluation of the written cells, point sharing, data carried, refusals."""

import os

import numpy as np
import pytest
import vtk

import hexmap
from hexmap.errors import InvalidArgumentError, MeshFormatError, OutputExistsError
from hexmap.io.bezier import read_bezier, share_points, write_bezier
from hexmap.mesh import Mesh
from hexmap.meshing.samples import box_grid, projective_grid

#: VTK evaluates the rational map in global coordinates with its own operation order; on
#: unit-sized meshes the two evaluations agree to a few ulps of the coordinates.
EVAL_RTOL = 1e-12
#: Explicit free weights far from 1: the rational map then differs from the trilinear one
#: by about 20% of the cell diagonal, ten orders of magnitude above EVAL_RTOL.
FREE = np.array([1.0, 3.0, 0.4, 2.5])


def read_vtk(path):
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    return reader.GetOutput()


def vtk_evaluate(grid, stu):
    """``(n, k, 3)`` VTK's ``EvaluateLocation`` of every cell at the ``(n, k, 3)`` ``stu``."""
    out = np.empty(stu.shape)
    x = [0.0, 0.0, 0.0]
    basis = [0.0] * 8
    sub = vtk.reference(0)
    for c in range(grid.GetNumberOfCells()):
        cell = grid.GetCell(c)
        assert cell.GetClassName() == "vtkBezierHexahedron"
        for k, p in enumerate(stu[c]):
            cell.EvaluateLocation(sub, list(p), x, basis)
            out[c, k] = x
    return out


def mesh_and_weights(kind, shape=(3, 2, 2), seed=1):
    mesh, _ = projective_grid(shape, seed=seed, strength=0.5)
    if kind == "conforming":
        w = hexmap.conforming_weights(mesh.points, mesh.cells).weights
    elif kind == "explicit":
        w = hexmap.hexahedral_weights(mesh.corners, free=FREE).weights
    else:
        w = hexmap.hexahedral_weights(mesh.corners, strategy=kind).weights
    return mesh, w


@pytest.mark.parametrize("kind", ["closest", "conforming", "explicit"])
def test_vtk_evaluation_matches_forward(tmp_path, kind):
    mesh, w = mesh_and_weights(kind)
    path = tmp_path / "b.vtu"
    write_bezier(path, mesh, w)
    grid = read_vtk(path)
    assert grid.GetNumberOfCells() == mesh.n_cells
    assert all(grid.GetCellType(i) == 79 for i in range(mesh.n_cells))
    rng = np.random.default_rng(7)
    k = 25
    stu = rng.random((mesh.n_cells, k, 3))
    stu[:, 0] = 0.0            # a corner
    stu[:, 1] = [1.0, 0.5, 0.0]   # an edge midpoint
    got = vtk_evaluate(grid, stu)
    rows = np.repeat(np.arange(mesh.n_cells), k)
    want = hexmap.forward(mesh.corners[rows], w[rows], stu.reshape(-1, 3)).reshape(got.shape)
    scale = np.abs(mesh.points).max()
    assert np.abs(got - want).max() <= EVAL_RTOL * scale
    if kind == "explicit":
        # VTK must be honouring the weights: ignoring them would be off by far more.
        tri = hexmap.forward(mesh.corners[rows], np.ones((len(rows), 8)),
                             stu.reshape(-1, 3)).reshape(got.shape)
        assert np.abs(tri - want).max() > 1e6 * EVAL_RTOL * scale


def test_file_has_active_rational_weights(tmp_path):
    mesh, w = mesh_and_weights("explicit")
    path = tmp_path / "b.vtu"
    write_bezier(path, mesh, w)
    head = path.read_bytes()[:4000].decode("latin1")
    assert '<PointData RationalWeights="RationalWeights"' in head
    assert 'HigherOrderDegrees="HigherOrderDegrees"' in head
    grid = read_vtk(path)
    assert grid.GetPointData().GetRationalWeights() is not None
    degrees = grid.GetCellData().GetHigherOrderDegrees()
    assert degrees is not None and degrees.GetNumberOfComponents() == 3


def test_conforming_weights_share_every_point(tmp_path):
    mesh, w = mesh_and_weights("conforming", shape=(3, 3, 2))
    info = write_bezier(tmp_path / "b.vtu", mesh, w)
    assert info["n_points"] == mesh.n_points and info["n_duplicated"] == 0
    assert read_vtk(tmp_path / "b.vtu").GetNumberOfPoints() == mesh.n_points


def brute_force_copies(cells, weights, tol):
    """Number of point copies: per point, distinct weights (chained within ``tol``)."""
    total = 0
    for p in np.unique(cells):
        ws = np.sort(weights[cells == p])
        total += 1 + sum(b - a > tol * max(a, b) for a, b in zip(ws[:-1], ws[1:]))
    return total


@pytest.mark.parametrize("tol", [0.0, 1e-12, 1e-3, 1.0])
def test_closest_weights_duplicate_where_they_disagree(tmp_path, tol):
    mesh, w = mesh_and_weights("closest", shape=(3, 3, 2))
    info = write_bezier(tmp_path / "b.vtu", mesh, w, share_tol=tol)
    assert info["n_points"] == brute_force_copies(mesh.cells, w, tol)
    if tol <= 1e-12:
        assert info["n_points"] > mesh.n_points      # per-cell weights disagree on a grid
    if tol == 1.0:
        assert info["n_points"] == mesh.n_points     # relative difference is always < 1
    assert read_vtk(tmp_path / "b.vtu").GetNumberOfPoints() == info["n_points"]


def test_share_points_maps_back():
    rng = np.random.default_rng(3)
    cells = rng.integers(0, 10, (6, 8))
    w = rng.choice([1.0, 2.0, 2.0 + 1e-15], size=(6, 8))
    copy_cells, copy_point, copy_weight = share_points(cells, w, 1e-12)
    assert np.array_equal(copy_point[copy_cells], cells)
    np.testing.assert_allclose(copy_weight[copy_cells], w, rtol=1e-12)


def test_round_trip_keeps_data(tmp_path):
    mesh, w = mesh_and_weights("closest")
    rng = np.random.default_rng(5)
    pd = {"temperature": rng.random(mesh.n_points), "velocity": rng.random((mesh.n_points, 3))}
    cd = {"material": np.arange(mesh.n_cells, dtype=np.int32), "flag": np.ones(mesh.n_cells, bool)}
    mesh = Mesh(mesh.points, mesh.cells, point_data=pd, cell_data=cd)
    path = tmp_path / "b.vtu"
    write_bezier(path, mesh, w)
    grid = read_vtk(path)
    from vtkmodules.util.numpy_support import vtk_to_numpy
    ids = vtk_to_numpy(grid.GetPointData().GetArray("hexmap_point_id"))
    temp = vtk_to_numpy(grid.GetPointData().GetArray("temperature"))
    assert np.array_equal(temp, pd["temperature"][ids])     # duplicated with the points
    back, wb = read_bezier(path)
    assert np.array_equal(back.cells, mesh.cells)
    assert np.array_equal(back.points, mesh.points)
    np.testing.assert_allclose(wb, w, rtol=1e-12)
    assert np.array_equal(back.point_data["temperature"], pd["temperature"])
    assert np.array_equal(back.point_data["velocity"], pd["velocity"])
    assert np.array_equal(back.cell_data["material"], cd["material"])
    assert np.array_equal(back.cell_data["flag"], cd["flag"].astype(np.uint8))
    assert "RationalWeights" not in back.point_data and "HigherOrderDegrees" not in back.cell_data


def test_skip_invalid_leaves_cells_out(tmp_path):
    mesh, w = mesh_and_weights("closest")
    w = w.copy()
    w[[2, 5]] = np.nan
    with pytest.raises(InvalidArgumentError, match=r"finite and > 0.*\[2, 5\].*skip_invalid"):
        write_bezier(tmp_path / "b.vtu", mesh, w)
    info = write_bezier(tmp_path / "b.vtu", mesh, w, skip_invalid=True)
    assert info["n_cells"] == mesh.n_cells - 2 and info["n_skipped"] == 2
    back, wb = read_bezier(tmp_path / "b.vtu")
    kept = back.cell_data["hexmap_cell_id"]
    assert np.array_equal(kept, np.setdiff1d(np.arange(mesh.n_cells), [2, 5]))
    np.testing.assert_allclose(back.points[back.cells], mesh.corners[kept], rtol=0)
    np.testing.assert_allclose(wb, w[kept], rtol=1e-12)


def test_points_of_left_out_cells_keep_their_mesh_ids(tmp_path):
    # Cell 0 left out: its corner point 0 is in no written cell, the points read back are
    # renumbered, and hexmap_point_id (the only way back to the mesh's points) was dropped
    mesh, w = mesh_and_weights("closest")
    w = w.copy()
    w[0] = np.nan
    write_bezier(tmp_path / "b.vtu", mesh, w, skip_invalid=True)
    back, _ = read_bezier(tmp_path / "b.vtu")
    pid, cid = back.point_data["hexmap_point_id"], back.cell_data["hexmap_cell_id"]
    assert back.n_points == mesh.n_points - 1 and 0 not in pid
    np.testing.assert_array_equal(pid[back.cells], mesh.cells[cid])
    np.testing.assert_array_equal(back.points, mesh.points[pid])
    write_bezier(tmp_path / "all.vtu", mesh, mesh_and_weights("closest")[1])
    assert "hexmap_point_id" not in read_bezier(tmp_path / "all.vtu")[0].point_data


def test_refusals(tmp_path):
    mesh, w = mesh_and_weights("closest")
    with pytest.raises(InvalidArgumentError, match=r"\.vtu"):
        write_bezier(tmp_path / "b.vtk", mesh, w)
    with pytest.raises(InvalidArgumentError, match=r"shape \(12, 8\)"):
        write_bezier(tmp_path / "b.vtu", mesh, w[:, :4])
    with pytest.raises(InvalidArgumentError, match="share_tol"):
        write_bezier(tmp_path / "b.vtu", mesh, w, share_tol=-1.0)
    with pytest.raises(InvalidArgumentError, match="hexmap.Mesh"):
        write_bezier(tmp_path / "b.vtu", mesh.points, w)
    with pytest.raises(InvalidArgumentError, match="no cell"):
        write_bezier(tmp_path / "b.vtu", mesh, np.full_like(w, np.nan), skip_invalid=True)
    assert not any(tmp_path.iterdir())            # nothing written, no temporary left
    src = tmp_path / "in.vtu"
    hexmap.write(src, mesh)
    read = hexmap.read(src)
    before = src.read_bytes()
    with pytest.raises(OutputExistsError, match="input"):
        write_bezier(src, read, w)
    assert src.read_bytes() == before
    with pytest.raises(InvalidArgumentError, match=r"\.vtu"):
        read_bezier(tmp_path / "in.vtk")
    with pytest.raises(MeshFormatError, match="Bézier hexahedra"):
        read_bezier(src)                           # ordinary hexahedra (type 12)
    assert sorted(os.listdir(tmp_path)) == ["in.vtu"]


def test_box_weights_one_and_ascii(tmp_path):
    mesh = box_grid((2, 1, 1))
    w = np.ones((mesh.n_cells, 8))
    info = write_bezier(tmp_path / "b.vtu", mesh, w, binary=False)
    assert info["n_points"] == mesh.n_points
    back, wb = read_bezier(tmp_path / "b.vtu")
    assert np.array_equal(wb, w) and np.array_equal(back.cells, mesh.cells)


def test_write_keeps_rational_cells(tmp_path):
    # A mesh read from a Bézier file written back: its weights are kept in a .vtu and never
    # dropped silently in a format that cannot hold them.
    mesh, _ = projective_grid((3, 2, 2), seed=4)
    w = hexmap.hexahedral_weights(mesh.corners).weights
    write_bezier(tmp_path / "b.vtu", mesh, w)
    rat = hexmap.read(tmp_path / "b.vtu")
    assert rat.cell_kind == "rational"
    hexmap.write(tmp_path / "again.vtu", rat)
    back = hexmap.read(tmp_path / "again.vtu")
    assert back.cell_kind == "rational"
    np.testing.assert_array_equal(back.rational_weights, rat.rational_weights)
    with pytest.raises(MeshFormatError, match="only .vtu keeps them"):
        hexmap.write(tmp_path / "b.msh", rat)
    assert not (tmp_path / "b.msh").exists()
    hexmap.write(tmp_path / "b.msh", rat, rational="drop")
    assert hexmap.read(tmp_path / "b.msh").cell_kind == "linear"


def _lexsort_share(cells, weights, share_tol):
    """share_points as it was written before point_weight_order: np.lexsort, bincounts."""
    ids, w = cells.ravel(), weights.ravel()
    order = np.lexsort((w, ids))
    si, sw = ids[order], w[order]
    new = np.ones(len(si), dtype=bool)
    new[1:] = ~((si[1:] == si[:-1])
                & ((sw[1:] - sw[:-1]) <= share_tol * np.maximum(sw[1:], sw[:-1])))
    group = np.cumsum(new) - 1
    copy_cells = np.empty(len(ids), dtype=np.int64)
    copy_cells[order] = group
    q = int(group[-1]) + 1
    return (copy_cells.reshape(cells.shape), si[new],
            np.bincount(group, weights=sw, minlength=q) / np.bincount(group, minlength=q))


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_share_points_equals_lexsort_reference(seed, compiled, monkeypatch):
    # Points of 1..8 corners and, for odd seeds, one point in every cell (the np.lexsort
    # branch of point_weight_order, the argsort branch of the kernel); repeated, near-equal
    # and distinct weights; the result must be the reference's to the bit (copies, their
    # points and mean weights), by the numpy path and by the compiled one.
    from hexmap.io import bezier
    from hexmap.io.bezier import point_weight_order
    monkeypatch.setattr(bezier, "COMPILED_MIN_CORNERS", 0 if compiled else 10 ** 12)
    rng = np.random.default_rng(seed)
    n, p = int(rng.integers(20, 200)), int(rng.integers(30, 300))
    cells = rng.integers(0, p, (n, 8))
    if seed % 2:
        cells[:, 0] = 7
    w = rng.choice([1.0, 1.0 + 1e-13, 1.5, 2.0, 0.75], (n, 8))
    w = w * (1 + (seed % 3) * rng.uniform(0, 1e-9, (n, 8)))
    ids, flat = cells.ravel(), w.ravel()
    order = point_weight_order(ids, flat)
    ref = np.lexsort((flat, ids))
    assert np.array_equal(ids[order], ids[ref]) and np.array_equal(flat[order], flat[ref])
    for tol in (0.0, 1e-12, 1e-8, 1.0):
        got, want = share_points(cells, w, tol), _lexsort_share(cells, w, tol)
        for g, x in zip(got, want):
            assert np.array_equal(g, x)


def test_cli_bezier_reads_back_as_the_plain_output(tmp_path):
    # hexmap weights --bezier: the Bézier file read back has the plain output's points,
    # cells and weights, bit for bit, and its cell data.
    from hexmap.cli.main import main
    mesh, _ = projective_grid((5, 4, 3), seed=2)
    src, out, bez = tmp_path / "in.vtu", tmp_path / "w.vtu", tmp_path / "b.vtu"
    hexmap.write(src, mesh)
    assert main(["weights", str(src), "-o", str(out), "--bezier", str(bez), "-q"]) == 0
    plain = hexmap.read(out)
    back, w = read_bezier(bez)
    assert np.array_equal(back.points, plain.points)
    assert np.array_equal(back.cells, plain.cells)
    assert np.array_equal(w, plain.cell_data["weights"].reshape(-1, 8))
    for name in ("alpha_beta_gamma", "trilinear_distance", "status"):
        assert np.array_equal(back.cell_data[name], plain.cell_data[name])


def _file_arrays_of(path):
    """Connectivity, offsets (int64), points, weights, degrees and point ids as VTK reads
    them from ``path``, and the XML type names of the cell and degree arrays."""
    from vtkmodules.util.numpy_support import vtk_to_numpy as v2n
    grid = read_vtk(path)
    cells = grid.GetCells()
    got = {"conn": v2n(cells.GetConnectivityArray()).astype(np.int64),
           "offsets": v2n(cells.GetOffsetsArray()).astype(np.int64),
           "points": v2n(grid.GetPoints().GetData()),
           "weights": v2n(grid.GetPointData().GetRationalWeights()),
           "degrees": v2n(grid.GetCellData().GetHigherOrderDegrees()).astype(np.int64),
           "ids": v2n(grid.GetPointData().GetArray("hexmap_point_id")).astype(np.int64)}
    head = path.read_bytes()[:6000].decode("latin1")
    types = {name: head.split(f'Name="{name}"')[0].rsplit('type="', 1)[1].split('"')[0]
             for name in ("connectivity", "offsets", "HigherOrderDegrees", "hexmap_point_id")}
    return got, types


def test_compact_types_read_as_the_wide_ones(tmp_path, monkeypatch):
    # The file's connectivity and offsets are Int32 while the counts fit and its degrees
    # UInt8; VTK reads the same cells, points, weights and degrees as from the Int64 file
    # written beyond 2^31 (INT32_MAX lowered here), and read_bezier the same mesh.
    from hexmap.io import bezier
    mesh, w = mesh_and_weights("closest", shape=(3, 3, 2))
    small, wide = tmp_path / "small.vtu", tmp_path / "wide.vtu"
    write_bezier(small, mesh, w)
    monkeypatch.setattr(bezier, "INT32_MAX", 8 * mesh.n_cells - 1)
    write_bezier(wide, mesh, w)
    a, types_a = _file_arrays_of(small)
    b, types_b = _file_arrays_of(wide)
    assert types_a == {"connectivity": "Int32", "offsets": "Int32", "HigherOrderDegrees": "UInt8",
                       "hexmap_point_id": "Int32"}
    assert types_b["connectivity"] == types_b["offsets"] == "Int64"
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert (a["degrees"] == 1).all() and a["degrees"].shape == (mesh.n_cells, 3)
    for path in (small, wide):
        back, wb = read_bezier(path)
        np.testing.assert_array_equal(back.cells, mesh.cells)
        np.testing.assert_array_equal(back.points, mesh.points)
        np.testing.assert_array_equal(wb, read_bezier(small)[1])


def test_gathered_layout_writes_the_same_file(tmp_path):
    # bezier_layout(gather=True) (hexmap weights, beside its other write) and write_bezier
    # gathering the arrays itself give the same bytes; the in-memory grid (64-bit cells,
    # copied) has the cells, points and weights of the file.
    from vtkmodules.util.numpy_support import vtk_to_numpy as v2n

    from hexmap.io.bezier import bezier_grid, bezier_layout
    mesh, w = mesh_and_weights("closest", shape=(3, 3, 2))
    mesh = mesh.copy(point_data={"t": np.arange(mesh.n_points, dtype=float)},
                     cell_data={"c": np.arange(mesh.n_cells)})
    w[2] = np.nan
    layout = bezier_layout(mesh, w, skip_invalid=True, gather=True)
    assert layout.arrays["cells"].dtype == np.int32
    write_bezier(tmp_path / "a.vtu", mesh, w, skip_invalid=True, layout=layout)
    write_bezier(tmp_path / "b.vtu", mesh, w, skip_invalid=True)
    assert (tmp_path / "a.vtu").read_bytes() == (tmp_path / "b.vtu").read_bytes()
    grid, info = bezier_grid(mesh, w, skip_invalid=True)
    got, _ = _file_arrays_of(tmp_path / "a.vtu")
    np.testing.assert_array_equal(v2n(grid.GetCells().GetConnectivityArray()), got["conn"])
    np.testing.assert_array_equal(v2n(grid.GetPoints().GetData()), got["points"])
    np.testing.assert_array_equal(v2n(grid.GetPointData().GetRationalWeights()), got["weights"])
    back, _ = read_bezier(tmp_path / "a.vtu")
    np.testing.assert_array_equal(back.cell_data["hexmap_cell_id"],
                                  np.delete(np.arange(mesh.n_cells), 2))
    used = np.unique(np.delete(mesh.cells, 2, axis=0))       # the points left in the file
    np.testing.assert_array_equal(back.point_data["t"], mesh.point_data["t"][used])
    assert info["n_skipped"] == 1


def test_cli_preloads_the_bezier_writer(tmp_path, monkeypatch):
    # hexmap weights --bezier on a large mesh imports the writers of both outputs while
    # the read runs ahead (read_ahead's outputs), the --bezier one too (here: OUT is .vtk,
    # whose legacy writer is another VTK module than the .vtu's).
    from hexmap.cli import _common
    from hexmap.cli.main import main
    from hexmap.io import _vtk
    seen = []
    monkeypatch.setattr(_common, "kernel_groups", lambda *a, **k: ["weights"])
    monkeypatch.setattr(_common, "load_kernels", lambda groups: None)
    monkeypatch.setattr(_vtk, "preload_writer", seen.append)
    mesh, _ = projective_grid((3, 2, 2), seed=2)
    src, out, bez = tmp_path / "in.vtu", tmp_path / "w.vtk", tmp_path / "b.vtu"
    hexmap.write(src, mesh)
    assert main(["weights", str(src), "-o", str(out), "--bezier", str(bez), "-q"]) == 0
    assert [str(p) for p in seen] == [str(out), str(bez)]


@pytest.mark.parametrize("compiled", [False, True])
def test_layout_ids_are_int32_and_the_values_of_share_points(compiled, monkeypatch):
    # bezier_layout's copy ids are int32 (the file's type), from the kernel or numpy, with
    # the values of share_points (int64).
    from hexmap.io import bezier
    monkeypatch.setattr(bezier, "COMPILED_MIN_CORNERS", 0 if compiled else 10 ** 12)
    mesh, w = mesh_and_weights("closest", shape=(4, 3, 3))
    w[::4] = np.round(w[::4], 1)                                 # some points shared
    layout = bezier.bezier_layout(mesh, w)
    want = share_points(mesh.cells, w)
    assert layout.copy_cells.dtype == layout.copy_point.dtype == np.int32
    assert want[0].dtype == want[1].dtype == np.int64
    for got, ref in zip(layout[1:4], want):
        np.testing.assert_array_equal(got, ref)
    gathered = bezier.bezier_layout(mesh, w, gather=True)
    for got, ref in zip(gathered[:4], layout):
        np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(gathered.arrays["points"], mesh.points[want[1]])
    assert gathered.arrays["points"].flags.c_contiguous

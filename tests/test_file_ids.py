"""Cell ids are the file's ids (issue 10): a mixed mesh whose tetrahedra, pyramids and
wedges come before and between the hexahedra gets, in every output and message, the cell
ids VTK / ParaView give the same file, not hexahedron counts."""

import json

import meshio
import numpy as np
import pytest
from mixed import (
    hex_centroids,
    hex_file_ids,
    mixed_blocks,
    to_meshio,
    to_pyvista,
    vtk_containing_cells,
)

import hexmap
from hexmap.cli.main import main

FORMATS = [".vtu", ".vtk", ".msh", ".med"]


def _write_source(path, points, blocks, cell_data=None):
    """Write the mixed mesh with VTK (.vtu/.vtk) or meshio, not with hexmap; return the
    reference grid VTK/ParaView sees for the file."""
    import pyvista as pv
    if path.suffix in (".vtu", ".vtk"):
        to_pyvista(points, blocks, cell_data).save(str(path))
        return pv.read(str(path))
    if path.suffix == ".med":          # MED stores one section per type
        blocks = _by_type(blocks)
    m = to_meshio(points, blocks, {k: [v[a:b] for a, b in _bounds(blocks)]
                                   for k, v in (cell_data or {}).items()})
    if path.suffix == ".msh":
        meshio.write(str(path), m, file_format="gmsh22", binary=True)
    else:
        pytest.importorskip("h5py")
        meshio.write(str(path), m)
    return pv.from_meshio(meshio.read(str(path)))    # what ParaView shows through meshio


def _by_type(blocks):
    names = list(dict.fromkeys(t for t, _ in blocks))
    return [(n, np.concatenate([c for t, c in blocks if t == n])) for n in names]


def _bounds(blocks):
    ends = np.cumsum([len(c) for _, c in blocks])
    return list(zip(np.r_[0, ends[:-1]], ends))


@pytest.fixture(params=FORMATS)
def mixed_file(request, tmp_path):
    points, blocks = mixed_blocks()
    path = tmp_path / f"mixed{request.param}"
    ref = _write_source(path, points, blocks)
    return path, ref


def test_read_records_the_file_ids(mixed_file):
    path, ref = mixed_file
    mesh = hexmap.read(path)
    types = np.asarray(ref.celltypes)
    assert mesh.renumbered or path.suffix == ".med"     # meshio reads MED's hexahedra first
    np.testing.assert_array_equal(mesh.file_ids, np.flatnonzero(types == 12))
    # every hexahedron is the file's cell of that id, corner for corner
    for i, fid in enumerate(mesh.file_ids):
        np.testing.assert_allclose(ref.get_cell(int(fid)).points, mesh.corners[i])
    others = np.sort(np.concatenate(mesh.other_file_ids))
    np.testing.assert_array_equal(others, np.flatnonzero(types != 12))


def test_locate_cell_id_is_vtk_cell_id(mixed_file, tmp_path):
    """Regression: cell_id counted hexahedra only (ANSYS sector: hexmap 48, file 50)."""
    path, ref = mixed_file
    mesh = hexmap.read(path)
    pts = hex_centroids(mesh)
    np.save(tmp_path / "p.npy", pts)
    assert main(["locate", str(path), str(tmp_path / "p.npy"), "-o",
                 str(tmp_path / "o.npy"), "--quiet"]) == 0
    got = np.load(tmp_path / "o.npy")["cell_id"]
    want = vtk_containing_cells(ref, pts)
    np.testing.assert_array_equal(got, want)
    assert (got != np.arange(mesh.n_cells)).any() or path.suffix == ".med"


def _mixed_file(tmp_path):
    """A mixed .vtu (hexahedra among other cells) with a point field ``f``: its path, the
    pyvista grid, and the hexahedra's centroids."""
    points, blocks = mixed_blocks()
    path = tmp_path / "m.vtu"
    grid = to_pyvista(points, blocks)
    grid.point_data["f"] = points[:, 0]
    grid.save(str(path))
    return path, grid, hex_centroids(hexmap.read(path))


def test_transfer_cell_id_is_vtk_cell_id(tmp_path):
    path, grid, pts = _mixed_file(tmp_path)
    np.save(tmp_path / "p.npy", np.vstack([pts, [[50.0, 50.0, 50.0]]]))
    main(["transfer", str(path), str(tmp_path / "p.npy"), "-o", str(tmp_path / "o.npy"),
          "--quiet"])
    got = np.load(tmp_path / "o.npy")["cell_id"]
    np.testing.assert_array_equal(got[:-1], vtk_containing_cells(grid, pts))
    assert got[-1] == -1


def test_parametric_and_physical_speak_file_ids(tmp_path):
    points, blocks = mixed_blocks()
    path = tmp_path / "m.vtu"
    to_pyvista(points, blocks).save(str(path))
    mesh = hexmap.read(path)
    pts = hex_centroids(mesh)
    np.save(tmp_path / "p.npy", pts)
    assert main(["parametric", str(path), str(tmp_path / "p.npy"), "-o",
                 str(tmp_path / "q.npy"), "--quiet"]) == 0
    q = np.load(tmp_path / "q.npy")
    np.testing.assert_array_equal(q["cell_id"], mesh.file_ids)
    assert main(["physical", str(path), str(tmp_path / "q.npy"), "-o",
                 str(tmp_path / "x.npy"), "--quiet"]) == 0
    x = np.load(tmp_path / "x.npy")
    np.testing.assert_allclose(np.stack([x["x"], x["y"], x["z"]], axis=1), pts, atol=1e-12)
    bad = q.copy()
    bad["cell_id"][0] = 0                       # file cell 0 is a tetrahedron
    np.save(tmp_path / "bad.npy", bad)
    assert main(["physical", str(path), str(tmp_path / "bad.npy"), "-o",
                 str(tmp_path / "y.npy"), "--quiet"]) == 2


def _inverted_source(tmp_path, suffix=".vtu"):
    """The mixed mesh with hexahedron 4 (file cell 7) mirrored."""
    points, blocks = mixed_blocks()
    blocks = [(t, c.copy()) for t, c in blocks]
    t, c = blocks[4]                    # hexahedra 3..6; hexahedron 4 is its row 1
    c[1] = c[1][[4, 5, 6, 7, 0, 1, 2, 3]]
    path = tmp_path / f"inv{suffix}"
    _write_source(path, points, blocks)
    return path, int(hex_file_ids(blocks)[4])


@pytest.mark.parametrize("suffix", [".vtu", ".msh"])
def test_check_names_file_ids(tmp_path, capsys, suffix):
    path, fid = _inverted_source(tmp_path, suffix)
    assert fid == 7
    rc = main(["check", str(path), "--json", "--no-quality", "-o", str(tmp_path / "c.vtu")])
    assert rc == 1
    d = json.loads(capsys.readouterr().out)
    assert d["offending_cells"]["inverted"]["ids"] == [fid]
    assert d["worst_cells"]["margin"][0]["cell"] == fid
    assert set(d["nonplanar_faces"]["cells"][0] if d["nonplanar_faces"]["cells"] else []) \
        <= set(hexmap.read(path).file_ids.tolist()) | {-1}
    import pyvista as pv
    cells = pv.read(str(tmp_path / "c.vtu"))
    np.testing.assert_array_equal(cells.cell_data["file_cell_id"], hexmap.read(path).file_ids)
    faces = pv.read(str(tmp_path / "c_faces.vtp"))
    assert set(np.unique(faces.cell_data["cell0"])) <= set(hexmap.read(path).file_ids)
    main(["check", str(path), "--no-quality"])
    text = capsys.readouterr().out
    assert f"cell {fid} " in text and "inverted" in text


def test_refusals_name_file_ids(tmp_path, capsys):
    path, fid = _inverted_source(tmp_path)
    assert main(["weights", str(path), "-o", str(tmp_path / "w.vtu"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"cell {fid} (" in err, err
    with pytest.raises(hexmap.errors.NotBirationalError, match=rf"cells {fid} \("):
        hexmap.Locator(hexmap.read(path))


def test_round_trip_keeps_the_file_order(tmp_path):
    points, blocks = mixed_blocks()
    n = sum(len(c) for _, c in blocks)
    src = tmp_path / "a.vtu"
    to_pyvista(points, blocks, {"tag": np.arange(n)}).save(str(src))
    mesh = hexmap.read(src)
    import pyvista as pv
    for suffix in (".vtu", ".vtk", ".msh"):
        out = tmp_path / f"b{suffix}"
        hexmap.write(out, mesh)
        back = hexmap.read(out)
        np.testing.assert_array_equal(back.file_ids, mesh.file_ids)
        np.testing.assert_array_equal(back.cell_data["tag"], mesh.file_ids)
        if suffix != ".msh":
            np.testing.assert_array_equal(pv.read(str(out)).celltypes, pv.read(str(src)).celltypes)


def test_translation_helpers():
    mesh = hexmap.Mesh(np.eye(8, 3) + np.arange(8)[:, None], [list(range(8))] * 2,
                       file_ids=[3, 1], other_cells=[("vertex", [[0], [1]])],
                       other_file_ids=[[0, 2]])
    assert mesh.renumbered
    assert mesh.file_cell_ids(np.array([0, 1, -1])).tolist() == [3, 1, -1]
    assert mesh.hex_index(np.array([3, 1, 0, -1, 9])).tolist() == [0, 1, -2, -1, -2]
    assert mesh.copy().file_ids.tolist() == [3, 1]
    with pytest.raises(hexmap.errors.InvalidMeshError, match="distinct"):
        hexmap.Mesh(mesh.points, mesh.cells, file_ids=[2, 2])
    plain = hexmap.Mesh(mesh.points, mesh.cells)
    assert not plain.renumbered and plain.file_cell_ids([1, -1]).tolist() == [1, -1]


def test_writers_that_cannot_keep_mixed_cells(tmp_path):
    """Regressions found with the corpus: meshio's Tecplot writer stored tetrahedra and wedges
    as degenerate bricks (read back as hexahedra, silently), MED refused interleaved cell
    types, and meshio's AVS-UCD reader failed on mixed files with cell data."""
    points, blocks = mixed_blocks()
    n = sum(len(c) for _, c in blocks)
    to_pyvista(points, blocks, {"tag": np.arange(n) * 1.0}).save(str(tmp_path / "m.vtu"))
    mesh = hexmap.read(tmp_path / "m.vtu")
    with pytest.raises(hexmap.errors.MeshFormatError, match="tecplot writer .* cannot store"):
        hexmap.write(tmp_path / "m.dat", mesh)
    hexmap.write(tmp_path / "m.dat", mesh, other_cells="drop")
    assert hexmap.read(tmp_path / "m.dat").n_cells == mesh.n_cells
    hexmap.write(tmp_path / "m.avs", mesh)
    back = hexmap.read(tmp_path / "m.avs")
    np.testing.assert_array_equal(back.file_ids, mesh.file_ids)
    np.testing.assert_array_equal(back.cell_data["tag"], mesh.file_ids)
    pytest.importorskip("h5py")
    hexmap.write(tmp_path / "m.med", mesh)                 # one block per type
    back = hexmap.read(tmp_path / "m.med")
    assert back.other_cell_counts == mesh.other_cell_counts
    np.testing.assert_allclose(np.sort(back.cell_data["tag"]), np.sort(mesh.cell_data["tag"]))


def test_dask_runs_write_file_ids(tmp_path):
    pytest.importorskip("dask")
    path, grid, pts = _mixed_file(tmp_path)
    np.save(tmp_path / "p.npy", pts)
    want = vtk_containing_cells(grid, pts)
    for verb in ("locate", "transfer"):
        out = tmp_path / f"{verb}.npy"
        assert main([verb, str(path), str(tmp_path / "p.npy"), "-o", str(out), "-q",
                     "--dask", "threads", "--chunk-size", "5"]) == 0
        np.testing.assert_array_equal(np.load(out)["cell_id"], want, err_msg=verb)


def test_pyvista_accessor_and_probe_give_dataset_cell_ids():
    pytest.importorskip("pyvista")
    import hexmap.pyvista_accessor  # noqa: F401  (registers dataset.hexmap)
    from hexmap.paraview import filters
    points, blocks = mixed_blocks()
    grid = to_pyvista(points, blocks)
    grid.point_data["f"] = points[:, 1]
    mesh = hexmap.io.from_pyvista(grid)
    pts = hex_centroids(mesh)
    want = vtk_containing_cells(grid, pts)
    import pyvista as pv
    probed = filters.probe_grid(grid, pv.PolyData(pts))
    np.testing.assert_array_equal(pv.wrap(probed).point_data["cell_id"], want)
    np.testing.assert_array_equal(grid.hexmap.locate(pts).point_data["cell_id"], want)


def test_file_cell_ids_refuses_what_is_not_a_hexahedron_index():
    # Mesh.file_cell_ids([3]) of a one-cell mesh gave 3 and ([0.7]) gave 0 without a word
    # (IndexError when renumbered) (found by QA sweep 2).
    for file_ids in (None, [5]):
        m = hexmap.Mesh(np.eye(8, 3), [list(range(8))], file_ids=file_ids)
        for bad in ([3], [0.7], [1, 0]):
            with pytest.raises(hexmap.InvalidArgumentError, match="integer hexahedron indices"):
                m.file_cell_ids(bad)
        assert m.file_cell_ids([0, -1]).tolist() == [5 if file_ids else 0, -1]
        assert m.file_cell_ids(np.zeros(0, np.int64)).shape == (0,)
        with pytest.raises(hexmap.InvalidArgumentError, match="`file_ids` must be integer"):
            m.hex_index([0.7])
        assert m.hex_index([5 if file_ids else 0, -3, 9]).tolist() == [0, -1, -2]
        assert m.hex_index([]).shape == (0,)


def test_bezier_file_maps_its_cells_to_file_ids(tmp_path):
    # The Bézier file holds the hexahedra only; its cell data hexmap_cell_id names each
    # one's cell in the user's file (what ParaView shows there), also when no cell is left
    # out, and the cells left out (skip_invalid) are missing from it
    points, blocks = mixed_blocks()
    path = tmp_path / "m.vtu"
    to_pyvista(points, blocks).save(str(path))
    mesh = hexmap.read(path)
    assert mesh.renumbered
    bez = tmp_path / "b.vtu"
    assert main(["weights", str(path), "-o", str(tmp_path / "w.vtu"), "--bezier", str(bez),
                 "--quiet"]) == 0
    back, _ = hexmap.io.bezier.read_bezier(bez)
    np.testing.assert_array_equal(back.cell_data["hexmap_cell_id"], mesh.file_ids)
    np.testing.assert_allclose(back.points[back.cells], mesh.corners)
    w = hexmap.hexahedral_weights(mesh.corners).weights.copy()
    w[4] = np.nan
    hexmap.io.bezier.write_bezier(tmp_path / "s.vtu", mesh, w, skip_invalid=True)
    back, _ = hexmap.io.bezier.read_bezier(tmp_path / "s.vtu")
    np.testing.assert_array_equal(back.cell_data["hexmap_cell_id"], np.delete(mesh.file_ids, 4))

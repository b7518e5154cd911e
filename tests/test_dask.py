"""hexmap.dask: Dask arrays of points give the in-memory answers bit for bit."""

import numpy as np
import pytest

import hexmap
from hexmap.meshing.samples import projective_grid

da = pytest.importorskip("dask.array")
distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def case():
    mesh, _ = projective_grid((4, 3, 3), seed=2)
    mesh = mesh.copy(point_data={"f": mesh.points @ np.array([1.0, -2.0, 0.5])},
                     cell_data={"c": np.arange(mesh.n_cells, dtype=np.float64)})
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = np.random.default_rng(5).uniform(lo - 0.1, hi + 0.1, (3000, 3))
    return mesh, pts


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as cl:
        yield cl


def test_locate_and_sample_on_two_worker_processes(case, client):
    mesh, pts = case
    dpts = da.from_array(pts, chunks=(700, 3))                 # 5 chunks, uneven last
    got = hexmap.dask.locate(mesh, dpts, outside="nearest")
    cell_ids, stu = got
    cell_ids, stu, inside = client.compute([cell_ids, stu, got["inside"]], sync=True)
    want = hexmap.Locator(mesh).locate(pts, outside="nearest")
    assert (~want.inside).sum() > 100
    np.testing.assert_array_equal(cell_ids, want.cell_ids)
    np.testing.assert_array_equal(stu, want.stu)
    np.testing.assert_array_equal(inside, want.inside)
    fields = client.compute(hexmap.dask.sample(mesh, dpts), sync=True)
    ref = hexmap.sample(mesh, pts)
    assert set(fields) == set(ref)
    for name in ref:
        np.testing.assert_array_equal(fields[name], ref[name], err_msg=name)


@pytest.mark.parametrize("blocks", [4, (2, 2, 2)])
def test_partitioned_mesh_gives_the_whole_mesh_answers(blocks, client):
    # A mesh split into >= 4 spatial blocks with halos: each task holds one block's
    # locator, and every point (shared vertices and faces included) gets the answer of the
    # whole mesh, bit for bit, on two worker processes and on the threaded scheduler.
    from hexmap.query.partition import MeshPartition
    mesh, _ = projective_grid((10, 8, 6), seed=3)
    rng = np.random.default_rng(2)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = rng.uniform(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo), (6000, 3))
    pts[:300] = mesh.points[rng.integers(0, mesh.n_points, 300)]       # ties on vertices
    part = MeshPartition(mesh, blocks)
    st = part.stats()
    assert st["blocks"] >= 4 and st["max_cells_per_block"] < mesh.n_cells
    assert 0 < st["halo_fraction"] < 1
    want = hexmap.Locator(mesh).locate(pts)
    dpts = da.from_array(pts, chunks=(1500, 3))
    got = hexmap.dask.locate(mesh, dpts, blocks=blocks)
    keys = ["cell_id", "stu", "inside", "exact"]
    for vals in (client.compute([got[k] for k in keys], sync=True),
                 da.compute(*[got[k] for k in keys], scheduler="threads")):
        np.testing.assert_array_equal(vals[0], want.cell_ids)
        np.testing.assert_array_equal(vals[1], want.stu)
        np.testing.assert_array_equal(vals[2], want.inside)
        np.testing.assert_array_equal(vals[3], want.exact)
    # every point's block holds every cell that contains it
    blk = part.block_of(pts)
    f = want.cell_ids >= 0
    assert all(c in set(part.cells[b]) for b, c in zip(blk[f][:500], want.cell_ids[f][:500]))
    with pytest.raises(hexmap.errors.InvalidArgumentError, match="outside='none' is"):
        hexmap.dask.locate(mesh, dpts, blocks=blocks, outside="nearest")


def test_blocks_take_the_whole_mesh_determinant_path(monkeypatch):
    # Below COMPILED_MIN_CELLS cells the corner determinants come from numpy, above from the
    # compiled kernel (equal to round-off only): blocks smaller than the threshold of a mesh
    # above it must still take the compiled path, or stu differs in the last bit.
    from hexmap.cell import weights as hw
    monkeypatch.setattr(hw, "COMPILED_MIN_CELLS", 300)
    mesh, _ = projective_grid((10, 8, 6), seed=3)              # 480 cells, blocks < 300
    pts = np.random.default_rng(4).uniform(mesh.points.min(axis=0), mesh.points.max(axis=0),
                                           (4000, 3))
    want = hexmap.Locator(mesh).locate(pts)
    got = hexmap.dask.locate(mesh, da.from_array(pts, chunks=(1000, 3)), blocks=8)
    stu = da.compute(got["stu"], scheduler="synchronous")[0]
    np.testing.assert_array_equal(stu, want.stu)


def test_block_cache_budget(case, monkeypatch):
    # A budget of 0 MB keeps one block locator per process: answers unchanged.
    from hexmap.query import dask as hd
    mesh, pts = case
    monkeypatch.setenv("HEXMAP_DASK_BLOCK_CACHE_MB", "0")
    hd._BLOCK_LOCATORS.clear()
    got = hexmap.dask.locate(mesh, da.from_array(pts, chunks=(1000, 3)), blocks=(2, 2, 1))
    cell_ids = da.compute(got["cell_id"], scheduler="synchronous")[0]
    np.testing.assert_array_equal(cell_ids, hexmap.Locator(mesh).locate(pts).cell_ids)
    assert len(hd._BLOCK_LOCATORS) == 1
    monkeypatch.setenv("HEXMAP_DASK_BLOCK_CACHE_MB", "lots")
    with pytest.raises(hexmap.errors.InvalidArgumentError, match="HEXMAP_DASK_BLOCK_CACHE_MB"):
        hd.block_cache_bytes()


def test_refuses_bad_arguments(case):
    mesh, pts = case
    with pytest.raises(hexmap.errors.InvalidArgumentError, match="`outside` must be"):
        hexmap.dask.locate(mesh, pts, outside="error")
    with pytest.raises(hexmap.errors.InvalidArgumentError, match=r"shape \(k, 3\)"):
        hexmap.dask.locate(mesh, da.zeros((10, 2)))
    with pytest.raises(hexmap.errors.InvalidArgumentError, match="no arrays"):
        hexmap.dask.sample(mesh, pts, point_data=["nope"])


@pytest.mark.parametrize("out_suffix", [".npy", ".zarr"])
def test_cli_dask_matches_the_in_memory_run(case, tmp_path, out_suffix):
    pytest.importorskip("zarr")
    from hexmap.cli.main import main
    mesh, pts = case
    mesh_path, pts_path = tmp_path / "m.vtu", tmp_path / "p.npy"
    hexmap.write(mesh_path, mesh)
    np.save(pts_path, pts)
    for verb in ("locate", "transfer"):
        plain, dasked = tmp_path / f"{verb}.npy", tmp_path / f"{verb}_dask{out_suffix}"
        assert main([verb, str(mesh_path), str(pts_path), "-o", str(plain), "-q"]) == 1
        assert main([verb, str(mesh_path), str(pts_path), "-o", str(dasked), "-q",
                     "--dask", "threads", "--chunk-size", "700"]) == 1
        want = np.load(plain)
        if out_suffix == ".npy":
            got = np.load(dasked)
            assert got.dtype == want.dtype
            for name in want.dtype.names:          # field by field: NaN equals NaN
                np.testing.assert_array_equal(got[name], want[name], err_msg=name)
        else:
            import zarr
            group = zarr.open(str(dasked), mode="r")
            for name in want.dtype.names:
                np.testing.assert_array_equal(np.asarray(group[name]), want[name],
                                              err_msg=name)


def test_cli_dask_blocks(case, tmp_path, capsys):
    from hexmap.cli.main import main
    mesh, pts = case
    hexmap.write(tmp_path / "m.vtu", mesh)
    np.save(tmp_path / "p.npy", pts)
    args = ["locate", str(tmp_path / "m.vtu"), str(tmp_path / "p.npy"), "-q"]
    assert main(args + ["-o", str(tmp_path / "a.npy")]) == 1
    assert main(args + ["-o", str(tmp_path / "b.npy"), "--dask", "threads", "--blocks", "4",
                        "--chunk-size", "700"]) == 1
    want, got = np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy")
    for name in want.dtype.names:
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    capsys.readouterr()
    assert main(args + ["-o", str(tmp_path / "c.npy"), "--blocks", "4"]) == 2
    assert "add --dask" in capsys.readouterr().err


def test_cli_dask_refuses_other_formats(case, tmp_path, capsys):
    from hexmap.cli.main import main
    mesh, pts = case
    mesh_path = tmp_path / "m.vtu"
    hexmap.write(mesh_path, mesh)
    np.savetxt(tmp_path / "p.csv", pts, delimiter=",")
    assert main(["locate", str(mesh_path), str(tmp_path / "p.csv"), "-o",
                 str(tmp_path / "o.npy"), "--dask", "threads"]) == 2
    assert "must be a .npy or .zarr" in capsys.readouterr().err


def test_complex_field_is_refused_when_the_graph_is_built():
    # hexmap.dask.sample of a complex field: the real part came back (found by QA sweep 2).
    import dask.array as da

    import hexmap.dask
    from hexmap.meshing.samples import box_grid
    mesh = box_grid((2, 2, 2))
    mesh = mesh.copy(point_data={"z": mesh.points[:, 0] * 1j})
    with pytest.raises(hexmap.InvalidArgumentError, match="source point data 'z' has dtype"):
        hexmap.dask.sample(mesh, da.zeros((4, 3), chunks=(2, 3)))


def test_other_mesh_objects_are_refused_when_the_graph_is_built(tmp_path):
    # hexmap.dask.locate of a pyvista grid or a path built a graph that failed in the
    # workers; sample raised AttributeError 'cell_kind' (found by QA sweep 2).
    import dask.array as da
    import pyvista as pv

    import hexmap.dask
    from hexmap.meshing.samples import box_grid
    path = str(tmp_path / "m.vtu")
    hexmap.write(path, box_grid((2, 2, 2)))
    points = da.zeros((4, 3), chunks=(2, 3))
    for obj, fix in ((pv.read(path), "from_pyvista"), (path, r"hexmap.read\(path\)")):
        for f in (hexmap.dask.locate, hexmap.dask.sample):
            with pytest.raises(hexmap.InvalidArgumentError, match=f"`mesh` must be.*{fix}"):
                f(obj, points)


def test_cli_dask_zarr_output_is_not_left_partial(tmp_path, capsys):
    """An error part way through a --dask run (here an unreadable chunk of the Zarr
    points) leaves no partial .zarr OUT and no temporary folder (the group used to be
    written in place, column by column)."""
    zarr = pytest.importorskip("zarr")
    from hexmap.cli.main import main
    mesh, _ = projective_grid((3, 3, 3), seed=1)
    mesh_path = tmp_path / "m.vtu"
    hexmap.write(mesh_path, mesh)
    pts = zarr.create_array(str(tmp_path / "p.zarr"), shape=(400, 3), chunks=(100, 3),
                            dtype="f8")
    pts[:] = np.random.default_rng(0).uniform(0, 1, (400, 3))
    (tmp_path / "p.zarr" / "c" / "3" / "0").write_bytes(b"not a chunk")
    out = tmp_path / "out.zarr"
    assert main(["locate", str(mesh_path), str(tmp_path / "p.zarr"), "-o", str(out), "-q",
                 "--dask", "synchronous", "--chunk-size", "100"]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.vtu", "p.zarr"]
    # the error names the file and the rows of the bad chunk, not zarr's bare error
    err = capsys.readouterr().err
    assert "p.zarr: rows 300-399 cannot be read" in err and "corrupt or truncated" in err
    assert "unexpected" not in err


def test_cli_dask_refuses_nonfinite_points_as_the_in_memory_run(tmp_path, capsys):
    """A NaN point is refused with --dask as without it (the file and its row named, exit
    2, no OUT); it used to be located as 'outside' with exit 1."""
    from hexmap.cli.main import main
    mesh, _ = projective_grid((3, 3, 3), seed=1)
    mesh_path, pts_path = tmp_path / "m.vtu", tmp_path / "p.npy"
    hexmap.write(mesh_path, mesh)
    pts = np.random.default_rng(0).uniform(0, 1, (20, 3))
    pts[7, 1] = np.nan
    np.save(pts_path, pts)
    for out in ("o.npy", "o.zarr"):
        capsys.readouterr()
        assert main(["transfer" if out.endswith("zarr") else "locate", str(mesh_path),
                     str(pts_path), "-o", str(tmp_path / out), "-q", "--dask",
                     "synchronous", "--chunk-size", "3"]) == 2
        assert "p.npy: 1 point(s) have NaN or infinite coordinates (first rows: [7])" \
            in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.vtu", "p.npy"]


def test_cli_dask_npy_out_with_a_process_scheduler(tmp_path):
    """--dask processes (and local, the default: worker processes) wrote a .npy OUT of
    zeros with exit 0: the memory map of OUT was pickled to the workers as a copy.  The
    chunks are now written into the file itself, whichever the scheduler."""
    from hexmap.cli.main import main
    mesh, _ = projective_grid((3, 3, 3), seed=1)
    mesh_path, pts_path = tmp_path / "m.vtu", tmp_path / "p.npy"
    hexmap.write(mesh_path, mesh)
    np.save(pts_path, np.random.default_rng(0).uniform(-0.2, 1.2, (50, 3)))
    plain, dasked = tmp_path / "a.npy", tmp_path / "b.npy"
    assert main(["locate", str(mesh_path), str(pts_path), "-o", str(plain), "-q"]) == 1
    assert main(["locate", str(mesh_path), str(pts_path), "-o", str(dasked), "-q",
                 "--dask", "processes", "--chunk-size", "16"]) == 1
    a, b = np.load(plain), np.load(dasked)
    assert a["inside"].sum() > 0
    for name in a.dtype.names:
        np.testing.assert_array_equal(a[name], b[name])

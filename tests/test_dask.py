"""hexmap.dask: Dask arrays of points give the in-memory answers bit for bit."""

import os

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
    report = {}
    fields, info = client.compute([hexmap.dask.sample(mesh, dpts, report=report),
                                   report["locator_info"]], sync=True)
    ref = hexmap.sample(mesh, pts)
    assert set(fields) == set(ref)
    for name in ref:            # computed by the workers (a dict subclass was not computed)
        assert isinstance(fields[name], np.ndarray), name
        np.testing.assert_array_equal(fields[name], ref[name], err_msg=name)
    assert info["fallback_cells"] == 0 and info["index"]["levels"] >= 1
    (again,) = da.compute(hexmap.dask.sample(mesh, dpts), scheduler="synchronous")
    assert all(isinstance(v, np.ndarray) for v in again.values())


@pytest.mark.parametrize(("scale", "offset"), [(1.0, 1e6), (1e-3, 1e4)])
def test_partition_halo_reaches_as_far_as_the_round_off_floor(scale, offset):
    # Far from the origin the Locator's eps is at least INSIDE_ULPS ulps of the cells'
    # coordinates (and, in trilinear-fallback cells, that times size * |J^-1|), but the
    # partition's halo (cell_reach) still grew the cells by tol.inside * size: a point
    # inside a cell by that floor could be routed to a block without the cell, and
    # hexmap.dask.locate(blocks=) gave it -1 where the in-memory Locator gave the cell.
    from hexmap.meshing.samples import apply_homography
    from hexmap.query.partition import MeshPartition
    shape = np.array([6, 5, 4])
    mesh, h = projective_grid(tuple(shape), seed=3, strength=0.6)
    shift = np.array([1.0, -1.0, 1.0]) * offset
    far = hexmap.Mesh(mesh.points * scale + shift, mesh.cells)
    loc = hexmap.Locator(far)
    rng = np.random.default_rng(0)
    g = rng.integers(0, shape + 1, (200000, 3)).astype(float)
    for a in range(3):
        m = (rng.random(len(g)) < 0.6) & (g[:, a] < shape[a])
        g[m, a] += rng.random(m.sum())
    base = apply_homography(h, g / shape) * scale + shift
    for blocks in (8, 64):
        part = MeshPartition(far, blocks)
        member = np.zeros((part.n_blocks, far.n_cells), dtype=bool)
        for i, c in enumerate(part.cells):
            member[i, c] = True
        for k in (0.5, 2, 10):
            pts = base + rng.uniform(-1, 1, base.shape) * loc.eps.max() * k
            cid = loc.locate(pts).cell_ids
            b = part.block_of(pts)
            inside = np.flatnonzero(cid >= 0)
            assert (b[inside] >= 0).all()
            assert member[b[inside], cid[inside]].all(), (blocks, k)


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
    keys = ["cell_id", "stu", "inside", "exact", "iterations", "converged"]
    for vals in (client.compute([got[k] for k in keys], sync=True),
                 da.compute(*[got[k] for k in keys], scheduler="threads")):
        np.testing.assert_array_equal(vals[0], want.cell_ids)
        np.testing.assert_array_equal(vals[1], want.stu)
        np.testing.assert_array_equal(vals[2], want.inside)
        np.testing.assert_array_equal(vals[3], want.exact)
        np.testing.assert_array_equal(vals[4], want.iterations)
        np.testing.assert_array_equal(vals[5], want.converged)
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


def test_locate_result_is_computed_by_dask_compute(case, client):
    # hexmap.dask.locate returns a dict (that unpacks as cell_id, stu); dask.compute(result)
    # gave it back uncomputed, lazy arrays inside (Dask traverses plain dicts only)
    import dask
    mesh, pts = case
    res = hexmap.dask.locate(mesh, da.from_array(pts, chunks=(700, 3)), outside="nearest")
    ref = hexmap.Locator(mesh).locate(pts, outside="nearest")
    (got,) = dask.compute(res, scheduler="threads")
    assert type(got) is dict and set(got) == set(res.keys())
    for name, want in (("cell_id", ref.cell_ids), ("stu", ref.stu), ("distance", ref.distance),
                       ("inside", ref.inside)):
        assert isinstance(got[name], np.ndarray)
        np.testing.assert_array_equal(got[name], want)
    np.testing.assert_array_equal(res.compute(scheduler="threads")["stu"], ref.stu)
    cell_id, stu = res                              # still unpacks, still lazy
    assert isinstance(cell_id, da.Array) and isinstance(stu, da.Array)
    a, b = dask.compute(res["cell_id"], res, scheduler="threads")
    np.testing.assert_array_equal(a, b["cell_id"])
    on_workers = client.compute(res).result()                 # two worker processes
    assert type(on_workers) is dict
    np.testing.assert_array_equal(on_workers["stu"], ref.stu)


def test_locate_result_computes_its_current_fields(case):
    # the dict's dask graph was made once and kept: a field replaced, added or deleted
    # after a first compute was ignored by the next one (the old values, silently)
    import copy

    import dask
    mesh, pts = case
    res = hexmap.dask.locate(mesh, da.from_array(pts, chunks=(700, 3)))
    first = res.compute(scheduler="synchronous")
    res["cell_id"] = res["cell_id"] + 1
    res["twice"] = 2 * res["distance"]
    del res["iterations"]
    (got,) = dask.compute(res, scheduler="synchronous")
    assert set(got) == set(first) - {"iterations"} | {"twice"}
    np.testing.assert_array_equal(got["cell_id"], first["cell_id"] + 1)
    twin = copy.copy(res)
    twin["cell_id"] = twin["cell_id"] - 1
    np.testing.assert_array_equal(twin.compute(scheduler="synchronous")["cell_id"],
                                  first["cell_id"])
    np.testing.assert_array_equal(res.compute(scheduler="synchronous")["cell_id"],
                                  first["cell_id"] + 1)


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
    # --outside error with --blocks suggested '--outside ... or nearest', which --blocks then
    # refused in the library's words (`blocks`, outside='none'); both name the flags now
    blocked = args + ["-o", str(tmp_path / "d.npy"), "--dask", "threads", "--blocks", "4"]
    assert main(blocked + ["--outside", "error"]) == 2
    err = capsys.readouterr().err
    assert "use --outside none" in err and "nearest" not in err
    assert main(blocked + ["--outside", "nearest"]) == 2
    err = capsys.readouterr().err
    assert "--blocks: --outside nearest is not supported" in err and "drop --blocks" in err
    assert not (tmp_path / "d.npy").exists()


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


@pytest.mark.parametrize("dtype", [complex, object, bool])
def test_non_numeric_points_are_refused_as_in_memory(case, dtype):
    # complex points lost their imaginary part (a ComplexWarning in the chunks) and object
    # points were taken as floats, where hexmap.sample / Locator.locate refuse them
    mesh, pts = case
    with pytest.raises(hexmap.InvalidArgumentError, match="must be numeric"):
        hexmap.sample(mesh, pts[:10].astype(dtype))
    for points in (da.from_array(pts[:10].astype(dtype), chunks=(5, 3)), pts[:10].astype(dtype)):
        with pytest.raises(hexmap.InvalidArgumentError, match="must be numeric"):
            hexmap.dask.sample(mesh, points)
        with pytest.raises(hexmap.InvalidArgumentError, match="must be numeric"):
            hexmap.dask.locate(mesh, points)
    masked = np.ma.masked_array(pts[:4], mask=np.eye(4, 3, dtype=bool))
    with pytest.raises(hexmap.InvalidArgumentError, match="masked array"):
        hexmap.dask.locate(mesh, masked)


def test_one_field_name_as_a_string_is_one_field(case):
    # point_data="f" went through list(), so "temperature" was looked up letter by letter
    import dask
    mesh, pts = case
    mesh = mesh.copy(point_data={"ff": mesh.point_data["f"]}, cell_data={"cc": mesh.cell_data["c"]})
    got = dask.compute(hexmap.dask.sample(mesh, pts[:50], point_data="ff", cell_data="cc"),
                       scheduler="sync")[0]
    expected = hexmap.sample(mesh, pts[:50], point_data="ff", cell_data="cc")
    assert set(got) == set(expected)
    for name in expected:
        assert np.array_equal(got[name], expected[name], equal_nan=True), name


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


WARPED = __import__("pathlib").Path(__file__).resolve().parents[1] / "data" / "warped.vtu"
#: the counts of a --json report that --dask must give as the in-memory run does
REPORT_COUNTS = {
    "locate": ("points", "found", "nearest", "exact", "approximate", "outside", "nonfinite",
               "unconverged", "max_iterations", "fallback_cells"),
    "transfer": ("points", "found", "nearest", "outside", "unconverged", "exact",
                 "approximate", "fallback_cells", "fields", "renamed", "coords")}


@pytest.mark.parametrize("verb", ["locate", "transfer"])
@pytest.mark.parametrize("out_suffix", [".npy", ".zarr"])
def test_cli_dask_report_and_columns_equal_the_in_memory_run(verb, out_suffix, tmp_path,
                                                             capsys):
    """--dask --json has the in-memory report's keys and counts (it lacked exact,
    approximate, fallback_cells, index, ... and transfer said unconverged 0 whatever
    Newton did), and --coords trilinear writes its iterations and converged columns too:
    on data/warped.vtu, 24 of whose cells take the trilinear fallback, with a source field
    named x (renamed source_x as in the in-memory run)."""
    import json
    if out_suffix == ".zarr":
        zarr = pytest.importorskip("zarr")
    from hexmap.cli.main import main
    mesh = hexmap.read(WARPED)
    mesh = mesh.copy(point_data={"x": mesh.points[:, 0].copy(), "f": mesh.points @ [1, 2, 3]})
    mesh_path, pts_path = tmp_path / "w.vtu", tmp_path / "p.npy"
    hexmap.write(mesh_path, mesh)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    np.save(pts_path, np.random.default_rng(3).uniform(lo - 0.05, hi + 0.05, (2500, 3)))
    extra = ["--coords", "trilinear"] if verb == "locate" else ["--coords", "trilinear",
                                                                "--outside", "nearest"]
    reports = []
    for out, more in ((tmp_path / "a.npy", []),
                      (tmp_path / f"b{out_suffix}", ["--dask", "threads", "--chunk-size",
                                                     "600"])):
        capsys.readouterr()
        code = main([verb, str(mesh_path), str(pts_path), "-o", str(out), "--json", "-q"]
                    + extra + more)
        reports.append((code, json.loads(capsys.readouterr().out)))
    (code_a, a), (code_b, b) = reports
    assert code_a == code_b
    assert set(a) - {"seconds"} <= set(b)
    for key in REPORT_COUNTS[verb]:
        assert b[key] == a[key], key
    assert a["fallback_cells"] == 24 and a["approximate"] > 0
    if verb == "locate":
        assert a["max_iterations"] > 0 and b["index"]["total_bytes_per_cell"] > 0
    else:
        assert a["renamed"]["source"] == {"x": "source_x"} and a["nearest"] > 0
    want = np.load(tmp_path / "a.npy")
    if out_suffix == ".npy":
        got = np.load(tmp_path / "b.npy")
        assert got.dtype == want.dtype
        cols = {name: got[name] for name in got.dtype.names}
    else:
        group = zarr.open(str(tmp_path / "b.zarr"), mode="r")
        cols = {name: np.asarray(group[name]) for name in group.array_keys()}
        assert set(cols) == set(want.dtype.names)
    if verb == "locate":
        assert {"iterations", "converged"} <= set(want.dtype.names)
    for name in want.dtype.names:
        np.testing.assert_array_equal(cols[name], want[name], err_msg=name)


def test_cli_dask_blocks_report_counts_each_fallback_cell_once(tmp_path, capsys):
    """With --blocks the report's fallback_cells counts the mesh's cells (a halo cell in
    two blocks counts once), index lists each block's stats, and --coords trilinear gives
    the in-memory run's columns, iterations and converged included."""
    import json

    from hexmap.cli.main import main
    mesh = hexmap.read(WARPED)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    pts = np.random.default_rng(4).uniform(lo - 0.05, hi + 0.05, (2000, 3))
    np.save(tmp_path / "p.npy", pts)
    run = ["locate", str(WARPED), str(tmp_path / "p.npy"), "--json", "-q", "--coords",
           "trilinear"]
    reports = []
    for out, more in (("a.npy", []), ("b.npy", ["--dask", "threads", "--blocks", "4",
                                                 "--chunk-size", "500"])):
        capsys.readouterr()
        reports.append((main(run + ["-o", str(tmp_path / out)] + more),
                        json.loads(capsys.readouterr().out)))
    (code_a, a), (code_b, b) = reports
    assert code_a == code_b and b["fallback_cells"] == a["fallback_cells"] == 24
    assert len(b["index"]["blocks"]) >= 4
    for key in REPORT_COUNTS["locate"]:
        assert b[key] == a[key], key
    want, got = np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy")
    assert want.dtype == got.dtype and want["iterations"].max() > 0
    for name in want.dtype.names:
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)


def test_cli_dask_replaces_an_existing_zarr_out_but_no_other_folder(case, tmp_path,
                                                                   capsys):
    """A .zarr OUT that exists is replaced whole once the new one is written (it was
    refused as 'is a folder'); a .zarr folder that is not a Zarr store, or one holding the
    input, is refused."""
    zarr = pytest.importorskip("zarr")
    from hexmap.cli.main import main
    mesh, pts = case
    mesh_path, pts_path = tmp_path / "m.vtu", tmp_path / "p.npy"
    hexmap.write(mesh_path, mesh)
    np.save(pts_path, pts[:500])
    out = tmp_path / "o.zarr"
    run = ["locate", str(mesh_path), str(pts_path), "-o", str(out), "-q", "--dask",
           "synchronous"]
    assert main(run) == 1
    group = zarr.open(str(out), mode="r+")
    group["cell_id"][:] = -7                     # a stale answer that must go
    group.create_array("stale", shape=(3,), dtype="f8")
    assert main(run) == 1
    group = zarr.open(str(out), mode="r")
    assert "stale" not in group and (np.asarray(group["cell_id"]) >= -1).all()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.vtu", "o.zarr", "p.npy"]
    # the folder's usual mode, as a file's (mkdtemp's 0700 stayed on the store)
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask
    folder = tmp_path / "notes.zarr"
    folder.mkdir()
    (folder / "mine.txt").write_text("keep")
    capsys.readouterr()
    assert main(run[:4] + [str(folder)] + run[5:]) == 2
    assert "is a folder but not a Zarr store" in capsys.readouterr().err
    assert (folder / "mine.txt").read_text() == "keep"
    # points read from an array inside the OUT group: refused, the input kept
    inner = zarr.open(str(out), mode="r+")
    inner.create_array("pts", data=pts[:50])
    assert main(["locate", str(mesh_path), str(out / "pts"), "-o", str(out), "-q",
                 "--dask", "synchronous"]) == 2
    assert "holds the input" in capsys.readouterr().err
    assert np.asarray(zarr.open(str(out / "pts"), mode="r")).shape == (50, 3)
    # OUT inside the input store: a group written into the input, refused
    inside = out / "pts" / "res.zarr"
    assert main(["locate", str(mesh_path), str(out / "pts"), "-o", str(inside), "-q",
                 "--dask", "synchronous"]) == 2
    assert "lies inside the input" in capsys.readouterr().err and not inside.exists()
    # a plain file named .zarr, and a link to a store: refused, both kept
    (tmp_path / "f.zarr").write_text("mine")
    (tmp_path / "link.zarr").symlink_to(out)
    for name, why in (("f.zarr", "is a file, not a Zarr store"),
                      ("link.zarr", "is a symbolic link")):
        assert main(run[:4] + [str(tmp_path / name)] + run[5:]) == 2
        assert why in capsys.readouterr().err
    assert (tmp_path / "f.zarr").read_text() == "mine" and (tmp_path / "link.zarr").is_symlink()
    # a 0-d .npy: refused as such (was "unexpected IndexError ... a bug")
    np.save(tmp_path / "one.npy", np.float64(3.0))
    assert main(["locate", str(mesh_path), str(tmp_path / "one.npy"), "-o",
                 str(tmp_path / "o1.npy"), "-q", "--dask", "synchronous"]) == 2
    assert "holds a single value, not points" in capsys.readouterr().err


@pytest.mark.parametrize("structured", [False, True])
def test_cli_dask_points_graph_carries_no_points(tmp_path, structured):
    """The .npy points enter the graph as a reader of the file, not as an array: a memory
    map in the graph was pickled whole (the client sent 48 MB to the scheduler for 2e6
    points, and would send all of a 1e9-point file).  Plain (k, 3) and structured x, y, z
    files read the same rows."""
    import pickle

    from hexmap.cli import _dask
    pts = np.random.default_rng(1).uniform(0, 1, (100_000, 3))
    path = tmp_path / "p.npy"
    if structured:
        rec = np.zeros(len(pts), dtype=[("x", "f8"), ("cell_id", "i8"), ("y", "f8"),
                                        ("z", "f8")])
        rec["x"], rec["y"], rec["z"] = pts.T
        np.save(path, rec)
    else:
        np.save(path, pts)
    arr = _dask.read_points(path, 10_000)
    assert len(pickle.dumps(arr)) < 20_000 < pts.nbytes
    # as a worker gets it: unpickled, the reader opens the file again
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(arr)).compute(
        scheduler="synchronous"), pts)
    np.testing.assert_array_equal(arr[5:17, 1:].compute(scheduler="synchronous"), pts[5:17, 1:])


def test_cli_dask_structured_points_without_xyz_are_refused(tmp_path, capsys):
    from hexmap.cli.main import main
    mesh, _ = projective_grid((2, 2, 2), seed=1)
    hexmap.write(tmp_path / "m.vtu", mesh)
    np.save(tmp_path / "p.npy", np.zeros(5, dtype=[("a", "f8"), ("b", "f8")]))
    np.save(tmp_path / "q.npy", np.zeros((5, 2), dtype=[("x", "f8"), ("y", "f8"),
                                                        ("z", "f8")]))
    for name in ("p.npy", "q.npy"):
        capsys.readouterr()
        assert main(["locate", str(tmp_path / "m.vtu"), str(tmp_path / name), "-o",
                     str(tmp_path / "o.npy"), "--dask", "synchronous"]) == 2
        assert "must be 1-d with fields x, y, z" in capsys.readouterr().err

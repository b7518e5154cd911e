"""In-process tests of ``hexmap locate`` and ``hexmap transfer``: exit codes and files."""

import json

import numpy as np
import pytest

import hexmap
from hexmap.cli.main import main
from hexmap.io import read_points
from hexmap.meshing.samples import apply_homography, projective_grid


@pytest.fixture()
def files(tmp_path):
    mesh, h = projective_grid((3, 3, 3), seed=2)
    mesh = mesh.copy(point_data={"f": 2 * mesh.points[:, 0] + 1},
                     cell_data={"c": np.arange(mesh.n_cells) * 1.0})
    hexmap.write(tmp_path / "m.vtu", mesh)
    pts = apply_homography(h, np.random.default_rng(0).uniform(size=(40, 3)))
    np.savetxt(tmp_path / "p.csv", pts, delimiter=",", header="x,y,z", comments="")
    np.save(tmp_path / "p.npy", pts)
    out = pts.copy()
    out[0] = [50.0, 50.0, 50.0]
    np.save(tmp_path / "q.npy", out)
    return tmp_path, mesh, pts


@pytest.mark.parametrize("ext", [".csv", ".npy", ".vtp"])
def test_locate_formats(files, ext, capsys):
    d, mesh, pts = files
    rc = main(["locate", str(d / "m.vtu"), str(d / "p.csv"), "-o", str(d / f"o{ext}"), "--json"])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["found"] == 40 and report["outside"] == 0
    want, stu = hexmap.locate(mesh, pts)
    if ext == ".npy":
        rec = np.load(d / "o.npy")
    elif ext == ".csv":
        rec = np.genfromtxt(d / "o.csv", delimiter=",", names=True)
    else:
        import pyvista as pv
        rec = pv.read(d / "o.vtp").point_data
    # Every format carries the located cells and coordinates, not just the points (the
    # .csv and .vtp outputs were only checked for their points).
    np.testing.assert_array_equal(rec["cell_id"], want)
    np.testing.assert_allclose(np.stack([rec["s"], rec["t"], rec["u"]], 1), stu, atol=1e-15)
    np.testing.assert_array_equal(rec["inside"], 1)
    np.testing.assert_allclose(read_points(d / f"o{ext}"), pts, atol=1e-15)


def test_locate_outside_trilinear_and_exit_codes(files, capsys):
    d, mesh, pts = files
    args = ["locate", str(d / "m.vtu"), str(d / "q.npy")]
    assert main(args + ["-o", str(d / "o.csv"), "-q"]) == 1
    assert capsys.readouterr().err == ""
    assert main(args + ["-o", str(d / "o.csv"), "--outside", "nearest", "--coords", "trilinear",
                        "-q"]) == 0
    header = (d / "o.csv").read_text().splitlines()[0]
    assert header == "x,y,z,cell_id,s,t,u,inside,exact,distance,iterations,converged"
    assert main(args + ["-o", str(d / "o.csv"), "--outside", "error"]) == 2
    assert "inside no cell" in capsys.readouterr().err
    assert main(args + ["-o", str(d / "q.npy")]) == 2            # never overwrite an input
    assert main(args + ["-o", str(d / "o.csv"), "--weights", "nope"]) == 2
    assert "no such cell array" in capsys.readouterr().err
    assert main(args + ["-o", str(d / "o.csv"), "--inside-tol", "-1"]) == 2
    assert main(args + ["-o", str(d / "o.csv"), "--chunk-size", "0"]) == 2


@pytest.mark.parametrize("verb", ["locate", "transfer"])
def test_non_configuration_1_mesh_is_refused_naming_the_file(files, verb, capsys):
    # data/warped.vtu: 24 nonplanar cells.  The one-line refusal names the mesh file (a
    # transfer reads two meshes), the cells and what to run.
    from pathlib import Path
    d, _, pts = files
    warped = Path(__file__).resolve().parents[1] / "data" / "warped.vtu"
    assert main([verb, str(warped), str(d / "p.npy"), "-o", str(d / "w.npy"), "--strict"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"{warped}: 24 of 125 cell(s) are not usable: outside Configurations 1 and 2" in err
    assert "cells 0 (face" in err and "Without --strict" in err
    assert "hexmap check" in err and not (d / "w.npy").exists()
    # Without --strict the 24 cells take the trilinear map: an answer, flagged exact = 0.
    assert main([verb, str(warped), str(d / "p.npy"), "-o", str(d / "w.npy"), "--json"]) in (0, 1)
    report = json.loads(capsys.readouterr().out)
    assert report["fallback_cells"] == 24 and "approximate" in report


def test_transfer_points_and_mesh(files, capsys):
    d, mesh, pts = files
    rc = main(["transfer", str(d / "m.vtu"), str(d / "p.npy"), "-o", str(d / "t.npy"), "-q"])
    assert rc == 0
    rec = np.load(d / "t.npy")
    np.testing.assert_allclose(rec["f"], 2 * pts[:, 0] + 1, atol=1e-12)
    assert rec["valid"].all()
    assert "c" not in rec.dtype.names                   # cell arrays only when asked
    rc = main(["transfer", str(d / "m.vtu"), str(d / "p.npy"), "-o", str(d / "t.npy"), "-q",
               "--cell-fields", "all"])
    rec = np.load(d / "t.npy")
    np.testing.assert_array_equal(rec["c"], rec["cell_id"])
    rc = main(["transfer", str(d / "m.vtu"), str(d / "m.vtu"), "-o", str(d / "t.vtu"),
               "--fields", "f", "--cell-fields", "", "--coords", "trilinear", "--json"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["fields"] == ["f"]
    got = hexmap.read(d / "t.vtu")
    np.testing.assert_allclose(got.point_data["f"], 2 * got.points[:, 0] + 1, atol=1e-12)
    # Points are written as points: a .vts cannot hold them (a .vtu can, as vertex cells).
    assert main(["transfer", str(d / "m.vtu"), str(d / "p.npy"), "-o", str(d / "t.vts")]) == 2
    assert main(["transfer", str(d / "m.vtu"), str(d / "q.npy"), "-o", str(d / "t.csv"),
                 "-q"]) == 1


def test_transfer_exit_code_reports_unconverged_newton(files, monkeypatch, capsys):
    d, _, _ = files
    real = hexmap.Locator._trilinear

    def failing(self, *args):
        out, it, conv = real(self, *args)
        conv[0] = False
        return out, it, conv

    args = ["transfer", str(d / "m.vtu"), str(d / "p.npy"), "-o", str(d / "t.npy"),
            "--coords", "trilinear", "--json"]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["unconverged"] == 0
    monkeypatch.setattr(hexmap.Locator, "_trilinear", failing)
    assert main(args) == 1
    out = capsys.readouterr()
    assert json.loads(out.out)["unconverged"] == 1
    assert "1 where Newton did not converge" in out.err


def test_transfer_to_image_data_keeps_the_grid(tmp_path, capsys):
    # The pyvista `sample` use case: a .vti target comes back as a .vti with the fields.
    import pyvista as pv
    mesh, _ = projective_grid((4, 4, 3), seed=5)
    mesh.point_data["f"] = mesh.points @ [1.0, 2.0, -1.0] + 0.5
    hexmap.write(tmp_path / "src.vtu", mesh)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    image = pv.ImageData(dimensions=(9, 8, 7), spacing=tuple((hi - lo) / [8, 7, 6]),
                         origin=tuple(lo))
    image.save(str(tmp_path / "target.vti"))
    code = main(["transfer", str(tmp_path / "src.vtu"), str(tmp_path / "target.vti"),
                 "-o", str(tmp_path / "out.vti"), "-q"])
    assert code in (0, 1)
    out = pv.read(str(tmp_path / "out.vti"))
    assert isinstance(out, pv.ImageData) and out.dimensions == image.dimensions
    valid = out.point_data["valid"].astype(bool)
    assert valid.any() and not valid.all()
    exact = out.points[valid] @ [1.0, 2.0, -1.0] + 0.5
    assert np.abs(out.point_data["f"][valid] - exact).max() <= 1e-12   # affine: exact
    assert (out.point_data["cell_id"][~valid] == -1).all()


# -- streaming: chunked reads and writes give the in-memory results in bounded memory --------

LOCATE_FLAGS = [[], ["--outside", "nearest", "--coords", "trilinear"]]


@pytest.mark.parametrize("flags", LOCATE_FLAGS)
@pytest.mark.parametrize("src", ["p.csv", "q.npy"])
@pytest.mark.parametrize("ext", [".csv", ".npy", ".vtp"])
def test_locate_streams_the_in_memory_result(files, src, ext, flags):
    # Chunks of 7 points (40 points: 6 chunks, the last short) write the bytes that
    # write_points writes for the whole result at once (what `hexmap locate` wrote before it
    # streamed).
    from hexmap.io import write_points
    d, mesh, _ = files
    codes = [main(["locate", str(d / "m.vtu"), str(d / src), "-o", str(d / f"{name}{ext}"),
                   "-q", "--chunk-size", size] + flags)
             for name, size in (("small", "7"), ("big", "1048576"))]
    assert codes[0] == codes[1] == (1 if src == "q.npy" and not flags else 0)
    pts = read_points(d / src)
    res = hexmap.Locator(mesh).locate(pts, coords="trilinear" if flags else "birational",
                                      outside="nearest" if flags else "none")
    arrays = {"cell_id": res.cell_ids, "s": res.stu[:, 0], "t": res.stu[:, 1],
              "u": res.stu[:, 2], "inside": res.inside.astype(np.uint8),
              "exact": res.exact.astype(np.uint8)}
    if flags:
        arrays.update(distance=res.distance, iterations=res.iterations,
                      converged=res.converged.astype(np.uint8))
    write_points(d / f"want{ext}", pts, arrays)
    if ext == ".vtp":
        import pyvista as pv
        got, want = pv.read(d / f"small{ext}"), pv.read(d / f"want{ext}")
        np.testing.assert_array_equal(got.points, want.points)
        for name in arrays:
            np.testing.assert_array_equal(got.point_data[name], want.point_data[name])
    else:
        want = (d / f"want{ext}").read_bytes()
        assert (d / f"small{ext}").read_bytes() == want == (d / f"big{ext}").read_bytes()


@pytest.mark.parametrize("target", ["p.npy", "p.csv", "m.vtu"])
@pytest.mark.parametrize("ext", [".csv", ".npy"])
def test_transfer_streams_the_in_memory_result(files, tmp_path, target, ext):
    from hexmap.io import write_points
    d, mesh, _ = files
    vec = mesh.copy(point_data={"f": mesh.point_data["f"], "v": mesh.points * [1.0, -2.0, 3.0]})
    hexmap.write(d / "mv.vtu", vec)
    outs = []
    for size in ("7", "1048576"):
        out = d / f"t{size}{ext}"
        assert main(["transfer", str(d / "mv.vtu"), str(d / target), "-o", str(out), "-q",
                     "--chunk-size", size]) == 0
        outs.append(out.read_bytes())
    pts = hexmap.read(d / target).points if target == "m.vtu" else read_points(d / target)
    write_points(d / f"want{ext}", pts, hexmap.sample(vec, pts, cell_data=[]))
    assert outs[0] == outs[1] == (d / f"want{ext}").read_bytes()


def test_streaming_errors_name_the_row_and_leave_no_file(files, capsys):
    d, mesh, pts = files
    far = pts.copy()
    far[30] = [50.0, 50.0, 50.0]
    np.save(d / "far.npy", far)
    for verb in ("locate", "transfer"):
        out = d / f"{verb}.npy"
        assert main([verb, str(d / "m.vtu"), str(d / "far.npy"), "-o", str(out),
                     "--outside", "error", "--chunk-size", "7"]) == 2
        assert "point 30 [50.0, 50.0, 50.0] is inside no cell" in capsys.readouterr().err
    bad = (d / "p.csv").read_text().splitlines()
    bad[25] = "nan,0,0"                                 # data row 24 (line 1 is the header)
    (d / "bad.csv").write_text("\n".join(bad) + "\n")
    assert main(["locate", str(d / "m.vtu"), str(d / "bad.csv"), "-o", str(d / "x.csv"),
                 "--chunk-size", "7"]) == 2
    assert "1 point(s) have NaN or infinite coordinates (first rows: [24])" in \
        capsys.readouterr().err
    (d / "bad.csv").write_text("x,y,z\n" + "1,2,3\n" * 9 + "1,2\n")
    assert main(["locate", str(d / "m.vtu"), str(d / "bad.csv"), "-o", str(d / "x.csv"),
                 "--chunk-size", "4"]) == 2
    assert "not numeric or has a different number of columns (in lines 10-11" in \
        capsys.readouterr().err
    assert main(["locate", str(d / "m.vtu"), str(d / "p.npy"), "-o", str(d / "x.txt")]) == 2
    assert "unknown points output format '.txt'" in capsys.readouterr().err
    left = [p.name for p in d.iterdir() if p.name.startswith(("x", "locate", "transfer", "."))]
    assert left == []                                   # no output, no temporary file


@pytest.mark.parametrize("text", ["x,y,z\n0.1,0.2,0.3,9\n1,2,3,4\n", "id,x,y,z\n7,0,1,2,3\n"])
def test_csv_rows_must_match_the_header(files, text, capsys):
    # Rows wider than the header were read by the header's positions: x, y, z taken from
    # the wrong fields, a silently wrong answer.
    d, _, _ = files
    (d / "h.csv").write_text(text)
    assert main(["locate", str(d / "m.vtu"), str(d / "h.csv"), "-o", str(d / "o.csv")]) == 2
    assert "the header names" in capsys.readouterr().err
    assert not (d / "o.csv").exists()


@pytest.mark.parametrize("ext", [".csv", ".npy"])
def test_locate_empty_points(files, ext, capsys):
    d, mesh, _ = files
    src = d / f"empty{ext}"
    if ext == ".csv":
        src.write_text("# no points\nx,y,z\n")
    else:
        np.save(src, np.zeros((0, 3)))
    assert main(["locate", str(d / "m.vtu"), str(src), "-o", str(d / "o.npy"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["points"] == 0
    rec = np.load(d / "o.npy")
    assert rec.shape == (0,) and rec.dtype.names == ("x", "y", "z", "cell_id", "s", "t", "u",
                                                     "inside", "exact")


@pytest.mark.parametrize("layout", ["plain", "fortran", "int32", "fields"])
def test_iter_points_npy_layouts(tmp_path, layout):
    from hexmap.io import iter_points
    pts = np.random.default_rng(4).standard_normal((11, 3))
    arr = {"plain": pts, "fortran": np.asfortranarray(pts),
           "int32": (pts * 100).astype(np.int32)}.get(layout)
    if layout == "fields":
        arr = np.zeros(11, dtype=[("id", "i4"), ("z", "f4"), ("x", "f8"), ("y", "f8")])
        arr["x"], arr["y"], arr["z"] = pts.T
    np.save(tmp_path / "p.npy", arr)
    n, chunks = iter_points(tmp_path / "p.npy", 4)
    chunks = list(chunks)
    assert n == 11 and [len(c) for c in chunks] == [4, 4, 3]
    np.testing.assert_array_equal(np.concatenate(chunks), read_points(tmp_path / "p.npy"))


@pytest.mark.parametrize("content, match", [
    (np.zeros((4, 2)), r"\(k, 3\) numeric array; got shape \(4, 2\)"),
    (np.zeros((4, 3), dtype="U3"), r"\(k, 3\) numeric array"),
    ("truncated", "shorter than its header says: 9 rows of 24 bytes"),
])
def test_iter_points_npy_errors(tmp_path, content, match):
    from hexmap.errors import MeshFormatError
    from hexmap.io import iter_points
    path = tmp_path / "p.npy"
    if isinstance(content, str):
        np.save(path, np.zeros((9, 3)))
        path.write_bytes(path.read_bytes()[:-30])
    else:
        np.save(path, content)
    with pytest.raises(MeshFormatError, match=rf"p\.npy: .*{match}"):
        iter_points(path, 4)
    with pytest.raises(hexmap.errors.InvalidArgumentError, match="`chunk_size` must be >= 1"):
        iter_points(tmp_path / "p.npy", 0)


def test_points_writer_fixes_the_columns_and_is_atomic(tmp_path):
    from hexmap.errors import InvalidArgumentError, OutputExistsError
    from hexmap.io import PointsWriter
    path = tmp_path / "o.npy"
    with pytest.raises(InvalidArgumentError, match="every chunk needs the same"):
        with PointsWriter(path) as out:
            out.write(np.zeros((2, 3)), {"a": np.zeros(2)})
            out.write(np.zeros((2, 3)), {"a": np.zeros(2, dtype=np.int64)})
    assert list(tmp_path.iterdir()) == []
    np.save(path, np.ones((1, 3)))
    with pytest.raises(OutputExistsError):
        with PointsWriter(path, protect=[path]):
            pass
    with PointsWriter(path) as out:              # replaces an output, not an input
        out.write(np.zeros((2, 3)))
    np.testing.assert_array_equal(np.load(path), np.zeros((2, 3)))


def test_locate_streaming_memory_is_bounded(tmp_path):
    # 2e6 points in chunks of 1e5: the in-memory path would hold >= 250 MB (points,
    # results, output records); streaming holds a few chunks.  Measured in a fresh process
    # whose peak RSS (VmHWM) is reset after warming up (Linux clear_refs).
    import subprocess
    import sys
    from pathlib import Path
    if not Path("/proc/self/clear_refs").exists():
        pytest.skip("needs Linux /proc/self/clear_refs to reset the peak RSS")
    script = f"""
import re, numpy as np, hexmap
from hexmap.cli.main import main
from hexmap.meshing.samples import apply_homography, projective_grid
d = {str(tmp_path)!r}
mesh, h = projective_grid((3, 3, 3), seed=2)
hexmap.write(d + "/m.vtu", mesh)
big = np.lib.format.open_memmap(d + "/big.npy", mode="w+", dtype=np.float64, shape=(2000000, 3))
for a in range(0, 2000000, 100000):
    big[a:a + 100000] = apply_homography(h, np.random.default_rng(a).uniform(size=(100000, 3)))
big.flush(); del big
# JIT load: more points than SMALL_POINTS, so that the warm-up loads the kernels (a smaller
# job on this small mesh runs in numpy and numba's import would count in the peak below)
np.save(d + "/warm.npy", apply_homography(h, np.random.default_rng(0).uniform(size=(5000, 3))))
main(["locate", d + "/m.vtu", d + "/warm.npy", "-o", d + "/warm_out.npy", "-q"])
def kb(key):
    return int(re.search(key + r":\\s+(\\d+)", open("/proc/self/status").read()).group(1))
open("/proc/self/clear_refs", "w").write("5")
base = kb("VmRSS")
rc = main(["locate", d + "/m.vtu", d + "/big.npy", "-o", d + "/out.npy", "-q",
           "--chunk-size", "100000"])
print(rc, kb("VmHWM") - base)
"""
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    rc, grown_kb = map(int, run.stdout.split())
    assert rc == 0
    print(f"peak RSS grew by {grown_kb} kB")
    assert grown_kb < 80_000, f"peak RSS grew by {grown_kb} kB"
    assert np.load(tmp_path / "out.npy", mmap_mode="r").shape == (2000000,)


def test_locate_says_which_cells_it_ignores(tmp_path, capsys):
    from pathlib import Path
    # A mixed mesh: points in its tets/wedges/pyramids are outside; the summary says why.
    data = Path(__file__).resolve().parents[1] / "data"
    code = main(["locate", str(data / "mixed.vtu"), str(data / "points.csv"),
                 "-o", str(tmp_path / "out.csv")])
    assert code in (0, 1)
    err = capsys.readouterr().err
    assert "ignored, points there count as outside: 16 tetra, 32 wedge, 16 pyramid" in err


def test_planarity_tol_for_meshes_far_from_the_origin(tmp_path, capsys):
    # A Delaunay tet split moved to 1e6: rounding the coordinates there warps sliver faces
    # beyond the default 1e-9 (relative).  Such a cell with one warped pair is in
    # Configuration 2, so Theorem 3 locates it; --planarity-tol accepts it as Theorem 2,
    # and both give the same cells.
    from scipy.spatial import Delaunay
    rng = np.random.default_rng(0)
    p = rng.random((200, 3))
    pts, cells = hexmap.tets_to_hexes(p, Delaunay(p).simplices)
    hexmap.write(tmp_path / "far.vtu", hexmap.Mesh(pts + 1e6, cells))
    np.save(tmp_path / "q.npy", p[:50] * 0.9 + 0.05 + 1e6)
    args = ["locate", str(tmp_path / "far.vtu"), str(tmp_path / "q.npy"),
            "-o", str(tmp_path / "out.npy"), "-q"]
    assert main(args) == 0
    theorem3 = np.load(tmp_path / "out.npy")
    assert main(args + ["--planarity-tol", "1e-6"]) == 0
    relaxed = np.load(tmp_path / "out.npy")
    np.testing.assert_array_equal(theorem3["cell_id"], relaxed["cell_id"])
    for c in "stu":
        np.testing.assert_allclose(theorem3[c], relaxed[c], rtol=0, atol=1e-6)
    assert main(args + ["--planarity-tol", "-1"]) == 2


def test_relaxed_planarity_warns_only_beyond_the_locators_eps(tmp_path, capsys):
    # A planar projective grid of 0.25 cells at 1e8: rounding its coordinates warps faces
    # by ~3e-8, below the Locator's eps there (its round-off floor, 8.9e-8), and hexmap
    # check suggests --planarity-tol 1e-6 for it; the relaxed-tolerance warning compared
    # the warp with tol.inside * size instead and called all 64 cells suspect
    mesh, _ = projective_grid((4, 4, 4), seed=3)
    far = hexmap.Mesh(mesh.points / np.ptp(mesh.points) + 1e8, mesh.cells)
    assert hexmap.check_mesh(far).coordinate_rounding["suggested_planarity"] == 1e-6
    hexmap.write(tmp_path / "far.vtu", far)
    np.save(tmp_path / "q.npy", far.corners.mean(axis=1))
    args = ["locate", str(tmp_path / "far.vtu"), str(tmp_path / "q.npy"),
            "-o", str(tmp_path / "out.npy"), "--planarity-tol", "1e-6"]
    capsys.readouterr()
    assert main(args) == 0
    assert "warning" not in capsys.readouterr().err
    # a warp beyond eps still warns (the same mesh near the origin, warped)
    rng = np.random.default_rng(1)
    near = hexmap.Mesh(mesh.points + rng.normal(0, 1e-8, mesh.points.shape), mesh.cells)
    hexmap.write(tmp_path / "near.vtu", near)
    np.save(tmp_path / "q.npy", near.corners.mean(axis=1))
    args[1] = str(tmp_path / "near.vtu")
    assert main(args) == 0
    assert "accepted" in capsys.readouterr().err


def test_skip_invalid_weights_are_explained(tmp_path, capsys):
    from pathlib import Path
    warped = Path(__file__).resolve().parents[1] / "data" / "warped.vtu"
    assert main(["weights", str(warped), "-o", str(tmp_path / "w.vtu"), "--skip-invalid",
                 "-q"]) == 1
    capsys.readouterr()
    assert main(["locate", str(tmp_path / "w.vtu"), str(warped.parent / "points.csv"),
                 "-o", str(tmp_path / "l.csv"), "--weights", "weights", "--strict"]) == 2
    err = capsys.readouterr().err
    assert "--skip-invalid" in err and "hexmap planarize" in err


def test_image_and_rectilinear_grids_as_points(tmp_path):
    # The points of a .vti / .vtr (a probe grid, a CT volume's voxel centres): refused as an
    # "unknown points format" before, though transfer took them as a target
    import pyvista as pv
    mesh, _ = projective_grid((3, 3, 2), seed=1)
    hexmap.write(tmp_path / "m.vtu", mesh)
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    image = pv.ImageData(dimensions=(6, 5, 4), spacing=tuple((hi - lo) / [5, 4, 3]), origin=lo)
    image.save(tmp_path / "g.vti")
    rect = pv.RectilinearGrid(*(np.linspace(lo[a], hi[a], 3 + a) ** 1.0 for a in range(3)))
    rect.save(tmp_path / "g.vtr")
    loc = hexmap.Locator(mesh)
    for name, grid in (("g.vti", image), ("g.vtr", rect)):
        np.testing.assert_array_equal(read_points(tmp_path / name), grid.points)
        out = tmp_path / (name + ".npy")
        assert main(["locate", str(tmp_path / "m.vtu"), str(tmp_path / name), "-o", str(out),
                     "-q"]) == 1                            # 1: some points outside
        got = np.load(out)
        want = loc.locate(np.asarray(grid.points, dtype=np.float64))
        np.testing.assert_array_equal(got["cell_id"], want.cell_ids)
        assert (want.cell_ids >= 0).sum() > 3


@pytest.mark.parametrize("verb", ["locate", "parametric", "physical"])
def test_unknown_points_output_format_is_refused_before_the_mesh_is_read(files, verb, capsys):
    # the points writer refused OUT's extension only when it opened, after the mesh was read
    # and indexed: 9 minutes of `hexmap parametric` on a 216,000-cell grid, then the error
    d, _, _ = files
    (d / "broken.vtu").write_text("not a mesh")         # reading it would be the error
    src = d / "p.npy"
    if verb == "physical":
        src = d / "par.csv"
        src.write_text("cell_id,s,t,u\n0,0.5,0.5,0.5\n")
    out = d / "x.xyz"
    assert main([verb, str(d / "broken.vtu"), str(src), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"-o {out}: unknown points output format '.xyz'" in err, err
    assert not out.exists()

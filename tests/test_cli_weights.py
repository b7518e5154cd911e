"""Tests of ``hexmap weights`` (in process) and of hexmap.cell.deviation.trilinear_distances."""

import json
from pathlib import Path

import numpy as np
import pytest

import hexmap
from hexmap.cell.deviation import trilinear_distances
from hexmap.cell.geometry import classify_cells
from hexmap.cli.main import main
from hexmap.io.bezier import read_bezier
from hexmap.mesh import Mesh
from hexmap.meshing.samples import projective_grid

DATA = Path(__file__).parents[1] / "data"
GRID = DATA / "projective_grid.vtu"
WARPED = DATA / "warped.vtu"
#: Conforming weights on a lattice of planes agree up to round-off of logs of O(1) numbers.
MISMATCH_TOL = 1e-12
#: Weights and constants read back from a binary .vtu are bit-exact.
EXACT = 0.0


def run(args, capsys):
    code = main(["weights", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("strategy", ["closest", "unit", "conforming"])
def test_strategies_write_arrays(tmp_path, capsys, strategy):
    out = tmp_path / "w.vtu"
    code, stdout, _ = run([GRID, "-o", out, "--strategy", strategy, "--json"], capsys)
    assert code == 0
    report = json.loads(stdout)
    mesh = hexmap.read(out)
    src = hexmap.read(GRID)
    n = src.n_cells
    cd = mesh.cell_data
    assert cd["weights"].shape == (n, 8) and cd["alpha_beta_gamma"].shape == (n, 3)
    assert cd["config1"].all() and (cd["status"] == 0).all()
    assert hexmap.is_birational(src.corners, cd["weights"]).all()
    if strategy == "conforming":
        ref = hexmap.conforming_weights(src.points, src.cells)
        assert np.nanmax(cd["face_mismatch"]) < MISMATCH_TOL
        assert report["face_mismatch"]["max"] < MISMATCH_TOL
        assert report["face_mismatch"]["n_interior_faces"] == len(ref.face_mismatch)
    else:
        ref = hexmap.hexahedral_weights(src.corners, strategy=strategy)
        assert "face_mismatch" not in cd
    np.testing.assert_allclose(cd["weights"], ref.weights, rtol=EXACT, atol=0)
    np.testing.assert_allclose(cd["alpha_beta_gamma"],
                               np.stack([ref.alpha, ref.beta, ref.gamma], axis=1), rtol=EXACT)
    np.testing.assert_allclose(cd["trilinear_distance"],
                               trilinear_distances(src.corners, ref.weights), rtol=EXACT)
    assert report["n_valid"] == n and report["n_invalid"] == 0
    assert report["strategy"] == strategy


def test_rerun_on_its_own_output_drops_stale_arrays(tmp_path, capsys):
    # weights --strategy unit on a file that an earlier `--strategy conforming --theorem
    # auto` wrote kept that run's face_mismatch (~0: "these weights conform") and
    # quadric_axis beside the new, non-conforming weights
    first, second = tmp_path / "c.vtu", tmp_path / "u.vtu"
    assert run([GRID, "-o", first, "--strategy", "conforming", "--theorem", "auto", "-q"],
               capsys)[0] == 0
    assert {"face_mismatch", "quadric_axis"} <= set(hexmap.read(first).cell_data)
    assert run([first, "-o", second, "--strategy", "unit", "-q"], capsys)[0] == 0
    cd = hexmap.read(second).cell_data
    assert "face_mismatch" not in cd and "quadric_axis" not in cd
    src = hexmap.read(GRID)
    np.testing.assert_array_equal(cd["weights"],
                                  hexmap.hexahedral_weights(src.corners, strategy="unit").weights)


def test_summary_and_bezier(tmp_path, capsys):
    out, bez = tmp_path / "w.vtu", tmp_path / "b.vtu"
    code, stdout, err = run([GRID, "-o", out, "--strategy", "conforming", "--bezier", bez],
                            capsys)
    assert code == 0
    assert "120 Configuration 1" in stdout and "face mismatch" in stdout
    assert "trilinear distance" in stdout and "time" in stdout
    assert f"wrote {bez}" in err
    back, w = read_bezier(bez)
    written = hexmap.read(out)
    np.testing.assert_allclose(w, written.cell_data["weights"], rtol=MISMATCH_TOL)
    assert back.n_points == written.n_points           # conforming: every point shared
    code, stdout, err = run([GRID, "-o", out, "-q"], capsys)
    assert code == 0 and stdout == "" and err == ""


def test_new_weights_of_a_bezier_input_are_what_out_holds(tmp_path, capsys):
    # A --bezier file read back as MESH: OUT was written as Bézier cells with the input's
    # RationalWeights (which hexmap.read and locate take), not the new cell data `weights`
    # (off by 1.5e-3 for --strategy unit); and -o OUT.vtk was refused
    bez = tmp_path / "b.vtu"
    assert run([GRID, "-o", tmp_path / "w.vtu", "--bezier", bez, "-q"], capsys)[0] == 0
    for name in ("u.vtu", "u.vtk"):
        out = tmp_path / name
        assert run([bez, "-o", out, "--strategy", "unit", "-q"], capsys)[0] == 0
        back = hexmap.read(out)
        assert back.cell_kind == "linear" and back.n_points == hexmap.read(GRID).n_points
        w = back.cell_data["weights"]
        np.testing.assert_array_equal(w[:, [0, 1, 3, 4]], 1.0)


def test_explicit_free_and_free_array(tmp_path, capsys):
    out = tmp_path / "w.vtu"
    assert run([GRID, "-o", out, "--free", 1, 2, 3, 4, "-q"], capsys)[0] == 0
    w = hexmap.read(out).cell_data["weights"]
    np.testing.assert_allclose(w[:, [0, 1, 3, 4]], np.broadcast_to([1, 2, 3, 4], (len(w), 4)),
                               rtol=1e-12)
    src = hexmap.read(GRID)
    rng = np.random.default_rng(0)
    free = rng.uniform(0.5, 2.0, (src.n_cells, 4))
    inp = tmp_path / "in.vtu"
    hexmap.write(inp, Mesh(src.points, src.cells, cell_data={"free": free}))
    code, _, _ = run([inp, "-o", out, "--strategy", "explicit", "--free-array", "free", "-q"],
                     capsys)
    assert code == 0
    w = hexmap.read(out).cell_data["weights"]
    np.testing.assert_allclose(w[:, [0, 1, 3, 4]], free, rtol=1e-12)
    assert hexmap.is_birational(src.corners, w).all()


def test_refuses_cells_outside_configuration1(tmp_path, capsys):
    out = tmp_path / "w.vtu"
    code, stdout, err = run([WARPED, "-o", out], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 2 and lines[0].endswith("216 points")   # info line, then the error
    bad = np.flatnonzero(~classify_cells(hexmap.read(WARPED).corners).config1)
    assert "24 of 125 cells are outside Configuration 1" in lines[1]
    assert f"cells {bad[0]} (" in lines[1]
    assert "hexmap check" in lines[1] and "--skip-invalid" in lines[1]
    assert not out.exists() and stdout == ""


@pytest.mark.parametrize("strategy", ["closest", "conforming"])
def test_skip_invalid_marks_cells(tmp_path, capsys, strategy):
    out, bez = tmp_path / "w.vtu", tmp_path / "b.vtu"
    code, stdout, _ = run([WARPED, "-o", out, "--skip-invalid", "--strategy", strategy,
                           "--bezier", bez, "--json"], capsys)
    assert code == 1
    report = json.loads(stdout)
    src = hexmap.read(WARPED)
    cls = classify_cells(src.corners)
    cd = hexmap.read(out).cell_data
    invalid = ~cls.config1
    assert np.array_equal(cd["config1"].astype(bool), cls.config1)
    assert np.array_equal(cd["status"], cls.status)
    assert np.isnan(cd["weights"][invalid]).all() and np.isfinite(cd["weights"][~invalid]).all()
    assert np.isnan(cd["trilinear_distance"][invalid]).all()
    assert report["n_invalid"] == invalid.sum() == 24
    assert report["invalid_cells"]["nonplanar"] == np.flatnonzero(invalid).tolist()
    back, _ = read_bezier(bez)
    assert back.n_cells == (~invalid).sum()
    assert np.array_equal(back.cell_data["hexmap_cell_id"], np.flatnonzero(~invalid))


def test_bezier_error_after_the_plain_output(tmp_path, capsys):
    # No cell has weights: refused before the writes, naming --bezier (it was the Bézier
    # layout's refusal, computed in a thread beside OUT's writer: "`weights`: no cell has
    # finite positive weights", write_bezier's argument); the command fails as a whole, so
    # OUT is not put in place either, and no temporary is left.
    from hexmap.meshing import samples
    g = samples.box_grid((1, 1, 1))
    pts = g.points.copy()
    pts[g.cells[0, 6]] += [0.0, 0.0, 0.3]               # the cell's top face warped
    hexmap.write(tmp_path / "bad.vtu", Mesh(pts, g.cells))
    out, bez = tmp_path / "w.vtu", tmp_path / "b.vtu"
    code, stdout, err = run([tmp_path / "bad.vtu", "-o", out, "--skip-invalid", "--bezier",
                             bez, "-q"], capsys)
    assert code == 2 and stdout == ""
    assert f"--bezier {bez}: none of the 1 cells" in err and "`weights`" not in err
    assert not out.exists() and not bez.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.vtu"]     # no temporaries


def test_large_mesh_takes_the_library_compiled_path(tmp_path, capsys):
    # From COMPILED_MIN_CELLS cells on the weights come from one compiled pass, in the
    # verb and in hexmap.hexahedral_weights alike (the same bits); the report's statistics,
    # computed beside the writer, are those of the written arrays.
    from hexmap.cell.weights import COMPILED_MIN_CELLS
    mesh, _ = projective_grid((28, 28, 26), seed=5)
    assert mesh.n_cells >= COMPILED_MIN_CELLS
    src, out = tmp_path / "big.vtu", tmp_path / "w.vtu"
    hexmap.write(src, mesh)
    code, stdout, _ = run([src, "-o", out, "--json", "-q"], capsys)
    assert code == 0
    report = json.loads(stdout)
    cd = hexmap.read(out).cell_data
    ref = hexmap.hexahedral_weights(mesh.corners)
    np.testing.assert_array_equal(cd["weights"], ref.weights)
    np.testing.assert_array_equal(cd["alpha_beta_gamma"][:, 2], ref.gamma)
    np.testing.assert_array_equal(cd["trilinear_distance"],
                                  trilinear_distances(mesh, ref.weights))
    w = cd["weights"].ravel()
    assert report["weights"]["p95"] == float(np.percentile(w, 95))
    assert report["weights"]["mean"] == float(w.mean()) and report["weights"]["count"] == w.size
    assert report["trilinear_distance"]["max"] == float(cd["trilinear_distance"].max())


def test_guards_and_argument_errors(tmp_path, capsys):
    inp = tmp_path / "in.vtu"
    inp.write_bytes(GRID.read_bytes())
    before = inp.read_bytes()
    code, _, err = run([inp, "-o", inp], capsys)
    assert code == 2 and "input" in err and inp.read_bytes() == before
    code, _, err = run([inp, "-o", tmp_path / "w.vtu", "--bezier", inp], capsys)
    assert code == 2 and "input" in err and inp.read_bytes() == before
    cases = [
        (["--bezier", tmp_path / "b.vtk"], ".vtu"),
        (["--bezier", tmp_path / "w.vtu"], "same file"),
        (["--free", 1, 1, 1, 1, "--strategy", "unit"], "cannot be combined"),
        (["--strategy", "explicit"], "needs --free"),
        (["--free", 1, -1, 1, 1], "> 0"),
        (["--free-array", "nope"], "no such cell data"),
        (["--samples", 1], "--samples"),
        (["--share-tol", -1], "--share-tol"),
    ]
    for extra, message in cases:
        code, _, err = run([inp, "-o", tmp_path / "w.vtu", *extra], capsys)
        assert code == 2, extra
        assert message in err, (extra, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.vtu"]   # nothing else written
    code, _, err = run([tmp_path / "missing.vtu", "-o", tmp_path / "w.vtu"], capsys)
    assert code == 2 and "not found" in err


# ---- hexmap.cell.deviation ------------------------------------------------------------------
@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_trilinear_distances_brute_force(engine):
    mesh, _ = projective_grid((2, 2, 2), seed=4, strength=0.5)
    w = hexmap.hexahedral_weights(mesh.corners, free=[1.0, 2.0, 0.5, 1.5]).weights
    got = trilinear_distances(mesh.corners, w, samples=4, engine=engine)
    x = np.linspace(0, 1, 4)
    stu = np.stack(np.meshgrid(x, x, x, indexing="ij"), axis=-1).reshape(-1, 3)
    want = []
    for c in range(mesh.n_cells):
        cc = np.repeat(mesh.corners[c:c + 1], len(stu), axis=0)
        d = hexmap.forward(cc, np.repeat(w[c:c + 1], len(stu), 0), stu) - hexmap.forward(
            cc, np.ones((len(stu), 8)), stu)
        diag = mesh.corners[c, [6, 7, 4, 5]] - mesh.corners[c, [0, 1, 2, 3]]
        want.append(np.linalg.norm(d, axis=1).max() / np.linalg.norm(diag, axis=1).max())
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert got.min() > 1e-3                       # far from trilinear: the check has teeth


def test_trilinear_distances_invariants():
    mesh, _ = projective_grid((2, 2, 1), seed=5)
    w = hexmap.hexahedral_weights(mesh.corners, free=[1.0, 2.0, 0.5, 1.5]).weights
    d = trilinear_distances(mesh.corners, w)
    np.testing.assert_allclose(trilinear_distances(mesh.corners, 7.0 * w), d, rtol=1e-12)
    np.testing.assert_allclose(trilinear_distances(3.0 * mesh.corners + 1e6, w), d, rtol=1e-8)
    assert np.abs(trilinear_distances(mesh.corners, np.full_like(w, 2.0))).max() < 1e-15
    w[1] = np.nan
    for engine in ("numba", "numpy"):
        got = trilinear_distances(mesh.corners, w, engine=engine)
        assert np.isnan(got[1]) and np.isfinite(np.delete(got, 1)).all()
    with pytest.raises(hexmap.InvalidArgumentError, match="engine"):
        trilinear_distances(mesh.corners, w, engine="cuda")
    with pytest.raises(hexmap.InvalidArgumentError, match="samples"):
        trilinear_distances(mesh.corners, w, samples=1)
    with pytest.raises(hexmap.InvalidArgumentError, match=r"shape \(4, 8\)"):
        trilinear_distances(mesh.corners, w[:, :3])


def _mesh_with_a_theorem3_cell(path):
    # Two unit cubes (Configuration 1) and one cell whose four side faces pass through
    # V = (5, 0, 10) and whose top face is a twisted quad (Configuration 2, axis u).
    import hexmap
    from hexmap.meshing import samples
    g = samples.box_grid((2, 1, 1))
    v = np.array([5.0, 0.0, 10.0])
    base = np.array([[4, -1, 0], [6, -1, 0], [6, 1, 0], [4, 1, 0]], dtype=float)
    top = v + np.array([0.5, 0.6, 0.5, 0.6])[:, None] * (base - v)
    cells = np.vstack([g.cells, np.arange(8)[None] + len(g.points)])
    hexmap.write(path, hexmap.Mesh(np.vstack([g.points, base, top]), cells))


def test_theorem_auto_gives_theorem3_weights(tmp_path, capsys):
    import hexmap
    from hexmap.cell.quadric import is_birational_112, quadric_inverse
    src = tmp_path / "t3.vtu"
    _mesh_with_a_theorem3_cell(src)
    assert main(["weights", str(src), "-o", str(tmp_path / "a.vtu"), "-q"]) == 2
    assert "--theorem auto" in capsys.readouterr().err
    assert main(["weights", str(src), "-o", str(tmp_path / "b.vtu"), "--theorem", "auto",
                 "-q"]) == 0
    out = hexmap.read(tmp_path / "b.vtu")
    assert out.cell_data["theorem"].tolist() == [2, 2, 3]
    assert out.cell_data["quadric_axis"].tolist() == [-1, -1, 2]
    w = out.cell_data["weights"]
    assert hexmap.is_birational(out.corners[:2], w[:2]).all()
    assert is_birational_112(out.corners[2:], w[2:]).all()
    stu = np.random.default_rng(0).random((50, 3))
    corners = np.repeat(out.corners[2:], 50, axis=0)
    x = hexmap.forward(corners, np.repeat(w[2:], 50, axis=0), stu)
    assert np.abs(quadric_inverse(corners, np.repeat(w[2:], 50, axis=0), x) - stu).max() <= 1e-12


def test_planarity_tol(tmp_path, capsys):
    # Faces warped by 1e-7 (relative): refused by default (1e-9), accepted with 1e-6.
    from hexmap.meshing import samples
    g = samples.box_grid((2, 2, 2))
    pts = g.points.copy()
    pts[13] += [0.0, 0.0, 1e-7]            # the centre point: every cell has a warped face
    hexmap.write(tmp_path / "w.vtu", Mesh(pts, g.cells))
    args = ["weights", str(tmp_path / "w.vtu"), "-o", str(tmp_path / "o.vtu"), "-q"]
    assert main(args) == 2
    assert main(args + ["--planarity-tol", "1e-6"]) == 0
    assert main(args + ["--planarity-tol", "nan"]) == 2
    assert "--planarity-tol nan: tolerance `planarity` must be a finite number" in capsys.readouterr().err


def test_trilinear_distances_of_a_mesh_and_by_blocks(monkeypatch):
    # A Mesh (read through points and cells) and its (n, 8, 3) corners give the same bits;
    # so do blocks (the progress path), whose callback rises to 1.  The compiled paths,
    # which small meshes ("auto") skip.
    import hexmap.cell.geometry as geometry
    monkeypatch.setattr(geometry, "COMPILED_MIN_CELLS", 0)
    mesh, _ = projective_grid((6, 5, 4), seed=4)
    w = hexmap.hexahedral_weights(mesh.corners).weights
    w = w * np.exp(np.random.default_rng(4).uniform(-1, 1, w.shape))
    whole = trilinear_distances(mesh.corners, w)
    assert np.array_equal(trilinear_distances(mesh, w), whole)
    monkeypatch.setattr(geometry, "PROGRESS_BLOCK", 7)
    seen = []
    assert np.array_equal(trilinear_distances(mesh, w, progress=seen.append), whole)
    assert len(seen) == -(-mesh.n_cells // 7) and seen == sorted(seen) and seen[-1] == 1.0
    res = hexmap.assign_weights(mesh, theorem="2")
    fractions = []
    by_blocks = hexmap.assign_weights(mesh, theorem="2", progress=fractions.append)
    assert np.array_equal(by_blocks.weights, res.weights)
    assert np.array_equal(by_blocks.classification.size, res.classification.size)
    assert len(fractions) > mesh.n_cells // 7            # one per classified block at least
    assert fractions == sorted(fractions) and fractions[-1] == 1.0


def _weights_on_a_tty(args, code=0):
    """stderr of ``hexmap weights ARGS`` run with stderr on a pseudo-terminal."""
    import os
    import pty
    import subprocess
    import sys
    leader, follower = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "hexmap.cli.main", "weights", *map(str, args)],
                            stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    data = b""
    while True:
        try:
            chunk = os.read(leader, 1 << 16)
        except OSError:             # the child closed the terminal
            break
        if not chunk:
            break
        data += chunk
    os.close(leader)
    assert proc.wait(timeout=300) == code
    return data.decode()


def test_progress_bar_on_a_terminal_only(tmp_path, capsys):
    out, bez = tmp_path / "w.vtu", tmp_path / "b.vtu"
    err = _weights_on_a_tty([GRID, "-o", out, "--bezier", bez])
    frames = [f for f in err.replace("\r\n", "\n").split("\r") if f.startswith("weights [")]
    phases = [f.split("s ")[-1].strip() for f in frames]
    for phase in ("read", "weights", "distances", "write", "bezier", "done"):
        assert phase in phases
    percent = [float(f.split("]")[1].split("%")[0]) for f in frames]
    assert percent == sorted(percent) and percent[-1] == 100.0
    # the messages keep lines of their own (not glued to a frame of the bar)
    lines = err.replace("\r\n", "\n").split("\n")
    assert any(line.endswith(f"wrote {out}") or line.strip() == f"wrote {out}"
               for line in (x.split("\r")[-1] for x in lines))
    # -q: no bar even on a terminal; not a terminal: messages but no bar
    assert "weights [" not in _weights_on_a_tty([GRID, "-o", out, "-q"])
    code, _, err = run([GRID, "-o", out], capsys)
    assert code == 0 and "\r" not in err and f"wrote {out}" in err
    # a refusal (warped cells): the bar ends where it stands, the error has its own line
    err = _weights_on_a_tty([WARPED, "-o", out], code=2)
    lines = err.replace("\r\n", "\n").split("\n")
    (message,) = [line for line in lines if "Configuration 1" in line]
    assert "weights [" not in message and "100.0%" not in err


def test_own_process_ends_with_the_exit_code_and_complete_output(tmp_path):
    """``python -m hexmap.cli.main`` (no argv: the process is the command's) ends the
    process itself after the atexit handlers (cli.main._end_process): the same exit codes,
    the whole JSON report on a pipe, the output in place and no temporary file left."""
    import subprocess
    import sys
    out = tmp_path / "w.vtu"
    run = subprocess.run([sys.executable, "-m", "hexmap.cli.main", "weights", str(GRID), "-o",
                          str(out), "--json"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert report["n_cells"] == hexmap.read(out).n_cells == 120
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.vtu"]
    for args, code in (([WARPED, "-o", tmp_path / "x.vtu", "--skip-invalid", "-q"], 1),
                       ([WARPED, "-o", tmp_path / "y.vtu", "-q"], 2)):
        run = subprocess.run([sys.executable, "-m", "hexmap.cli.main", "weights",
                              *map(str, args)], capture_output=True, text=True, timeout=300)
        assert run.returncode == code, run.stderr
    assert (tmp_path / "x.vtu").exists() and not (tmp_path / "y.vtu").exists()
    # atexit handlers registered before main() still run, after the command's output
    flag = tmp_path / "atexit.txt"
    script = ("import atexit, sys\n"
              f"atexit.register(lambda: open({str(flag)!r}, 'w').write('ran'))\n"
              "from hexmap.cli.main import main\n"
              f"sys.argv = ['hexmap', 'weights', {str(GRID)!r}, '-o', {str(out)!r}, '-q']\n"
              "main()\n"
              "print('not reached')\n")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0 and run.stdout == "", run.stderr
    assert flag.read_text() == "ran"


def test_bezier_report_statistics_computed_beside_the_bezier_write(tmp_path, capsys):
    # With --bezier the statistics are computed beside the Bézier file's writer (the layout
    # beside OUT's): the report has them, from the written arrays, and the same keys in the
    # same order as without --bezier, then bezier_file.
    out, bez = tmp_path / "w.vtu", tmp_path / "b.vtu"
    args = [GRID, "-o", out, "--strategy", "conforming", "--json", "-q"]
    code, stdout, _ = run(args, capsys)
    assert code == 0
    plain = json.loads(stdout)
    code, stdout, _ = run([*args, "--bezier", bez], capsys)
    assert code == 0
    report = json.loads(stdout)
    assert [k for k in report if k != "bezier_file"] == list(plain)
    for key in ("weights", "alpha_beta_gamma", "trilinear_distance", "face_mismatch",
                "point_mismatch", "solver_iterations"):
        assert report[key] == plain[key]
    w = hexmap.read(out).cell_data["weights"].ravel()
    assert report["weights"]["p95"] == float(np.percentile(w, 95))
    assert report["bezier_file"]["n_cells"] == len(w) // 8


def test_own_process_ends_with_idle_thread_pool_workers():
    """``_end_process`` stops idle ``concurrent.futures`` workers (Dask's threaded scheduler
    keeps such a pool: ``hexmap locate --dask threads`` wrote its output and then hung
    forever joining them) as the interpreter's exit does, before the atexit handlers."""
    import subprocess
    import sys
    script = ("from concurrent.futures import ThreadPoolExecutor\n"
              "pool = ThreadPoolExecutor(2)\n"
              "pool.submit(print, 'job').result()\n"
              "from hexmap.cli.main import _end_process\n"
              "_end_process(1)\n")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 1 and run.stdout == "job\n", run.stderr


def test_skip_invalid_lists_only_cells_without_weights(tmp_path, capsys):
    # --theorem auto --skip-invalid on Theorem 3 cells beside a warped (fallback) cell: the
    # Theorem 3 cells are not Configuration 1 (status nonplanar) but get weights, and the
    # report listed them under invalid_cells with the cell left without weights (its
    # n_invalid said 1, its list 3 cells).  invalid_cells lists the cells without weights.
    import hexmap
    src = tmp_path / "t3.vtu"
    _mesh_with_a_theorem3_cell(src)
    m = hexmap.read(src)
    pts = m.points.copy()
    warped = hexmap.Mesh(pts[m.cells[0]] + [0.0, 0.0, 5.0], np.arange(8)[None])
    warped.points[6] += [0.05, -0.03, 0.04]
    both = hexmap.Mesh(np.vstack([pts, warped.points]),
                       np.vstack([m.cells, warped.cells + len(pts)]))
    hexmap.write(src, both)
    code, stdout, _ = run([src, "-o", tmp_path / "w.vtu", "--theorem", "auto",
                           "--skip-invalid", "--json"], capsys)
    assert code == 1
    report = json.loads(stdout)
    assert report["n_theorem3"] == 1 and report["n_invalid"] == 1
    assert report["invalid_cells"] == {"nonplanar": [3]}
    cd = hexmap.read(tmp_path / "w.vtu").cell_data
    assert np.isnan(cd["weights"][3]).all() and np.isfinite(cd["weights"][:3]).all()


def test_theorem3_weights_are_used_by_locate(tmp_path, capsys):
    # --theorem auto's help (and docs/weights.md) said "hexmap locate uses Theorem 2 cells
    # only", yet locate takes the Theorem 3 weights (--weights) and inverts those cells in
    # closed form: the point in the Theorem 3 cell gets the stu it was mapped from, exact 1.
    import hexmap
    from hexmap.cli.main import build_parser
    src, out, pts, res = (tmp_path / n for n in ("t3.vtu", "w.vtu", "p.npy", "r.csv"))
    _mesh_with_a_theorem3_cell(src)
    assert main(["weights", str(src), "-o", str(out), "--theorem", "auto", "-q"]) == 0
    m = hexmap.read(out)
    stu = np.array([[0.3, 0.6, 0.2]])
    np.save(pts, hexmap.forward(m.corners[2:], m.cell_data["weights"][2:], stu))
    assert main(["locate", str(out), str(pts), "-o", str(res), "--weights", "weights",
                 "-q"]) == 0
    r = np.genfromtxt(res, delimiter=",", names=True)
    assert int(r["cell_id"]) == 2 and int(r["exact"]) == 1
    assert np.abs(np.array([r["s"], r["t"], r["u"]]) - stu[0]).max() <= 1e-12
    capsys.readouterr()
    help_text = " ".join(build_parser()._subparsers._group_actions[0].choices["weights"]
                         .format_help().split())
    assert "Theorem 2 cells only" not in help_text

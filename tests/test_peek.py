"""Sizes of input files from their headers (hexmap.io._peek): what the CLI reads before the
file to decide which kernels to load ahead."""

import numpy as np
import pyvista as pv

import hexmap
from hexmap.io import _peek
from hexmap.meshing.samples import box_grid, projective_grid


def test_cell_and_point_counts_from_headers(tmp_path):
    mesh, _ = projective_grid((5, 4, 3), seed=1)
    for compression in ("lz4", "zlib", "none"):
        path = tmp_path / f"m_{compression}.vtu"
        hexmap.write(path, mesh, compression=compression)
        assert _peek.cell_count(path) == 60
        assert _peek.point_count(path) == mesh.n_points
    grid = pv.ImageData(dimensions=(4, 3, 6)).cast_to_structured_grid()
    grid.save(tmp_path / "s.vts")
    assert _peek.cell_count(tmp_path / "s.vts") == 3 * 2 * 5
    assert _peek.point_count(tmp_path / "s.vts") == 4 * 3 * 6
    cloud = pv.PolyData(np.random.default_rng(0).uniform(size=(77, 3)))
    cloud.save(tmp_path / "p.vtp")
    assert _peek.point_count(tmp_path / "p.vtp") == 77


def test_several_pieces_are_summed(tmp_path):
    path = tmp_path / "two.vtu"
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0">\n'
                    '<UnstructuredGrid>\n<Piece NumberOfPoints="8" NumberOfCells="1">\n'
                    '</Piece>\n<Piece NumberOfPoints="12" NumberOfCells="2">\n</Piece>\n'
                    '</UnstructuredGrid>\n</VTKFile>\n')
    assert _peek.cell_count(path) == 3 and _peek.point_count(path) == 20


def test_csv_lines_bound_the_points_and_unknowns_are_none(tmp_path):
    pts = np.random.default_rng(1).uniform(size=(40, 3))
    np.savetxt(tmp_path / "p.csv", pts, delimiter=",", header="x,y,z", comments="")
    n = _peek.point_count(tmp_path / "p.csv")
    assert 40 <= n <= 42                                 # header and final newline
    big = tmp_path / "big.csv"
    big.write_bytes(b"1,2,3\n" * (1 << 18))             # over 1 MB: not counted
    assert _peek.point_count(big) is None
    (tmp_path / "junk.vtu").write_bytes(b"\x00\x01 not xml")
    assert _peek.cell_count(tmp_path / "junk.vtu") is None
    assert _peek.cell_count(tmp_path / "missing.vtu") is None
    hexmap.write(tmp_path / "m.vtk", box_grid((2, 2, 2)))
    assert _peek.cell_count(tmp_path / "m.vtk") is None  # legacy: not from the header
    (tmp_path / "m.msh").write_text("x" * 1600)
    assert _peek.cell_count(tmp_path / "m.msh") == 100  # text: a bound from the size


def test_a_wrong_hint_changes_no_answer(tmp_path, monkeypatch):
    """The hint only chooses what to load ahead: a header claiming a tiny mesh for a large
    one (or the reverse) gives the same located cells."""
    from hexmap.cli.main import main
    mesh = box_grid((3, 3, 3))
    hexmap.write(tmp_path / "m.vtu", mesh)
    np.save(tmp_path / "p.npy", np.random.default_rng(2).uniform(-0.2, 1.2, (200, 3)))
    outs = []
    for hint in (None, 1, 10 ** 9):
        monkeypatch.setattr(_peek, "cell_count", lambda path, h=hint: h)
        out = tmp_path / f"o{hint}.npy"
        assert main(["locate", str(tmp_path / "m.vtu"), str(tmp_path / "p.npy"), "-o",
                     str(out), "-q", "--outside", "nearest"]) == 0
        outs.append(np.load(out))
    for o in outs[1:]:
        np.testing.assert_array_equal(o, outs[0])

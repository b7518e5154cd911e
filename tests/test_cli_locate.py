"""In-process tests of ``hexmap locate`` and ``hexmap transfer``: exit codes and files."""

import json

import numpy as np
import pytest

import hexmap
from hexmap.cli.main import main
from hexmap.io import read_points
from hexmap.samples import apply_homography, projective_grid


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
        np.testing.assert_array_equal(rec["cell_id"], want)
        np.testing.assert_allclose(np.stack([rec["s"], rec["t"], rec["u"]], 1), stu, atol=1e-15)
    else:
        np.testing.assert_allclose(read_points(d / f"o{ext}"), pts, atol=1e-15)


def test_locate_outside_trilinear_and_exit_codes(files, capsys):
    d, mesh, pts = files
    args = ["locate", str(d / "m.vtu"), str(d / "q.npy")]
    assert main(args + ["-o", str(d / "o.csv"), "-q"]) == 1
    assert capsys.readouterr().err == ""
    assert main(args + ["-o", str(d / "o.csv"), "--outside", "nearest", "--coords", "trilinear",
                        "-q"]) == 0
    header = (d / "o.csv").read_text().splitlines()[0]
    assert header == "x,y,z,cell_id,s,t,u,inside,distance,iterations,converged"
    assert main(args + ["-o", str(d / "o.csv"), "--outside", "error"]) == 2
    assert "inside no cell" in capsys.readouterr().err
    assert main(args + ["-o", str(d / "q.npy")]) == 2            # never overwrite an input
    assert main(args + ["-o", str(d / "o.csv"), "--weights", "nope"]) == 2
    assert "no such cell array" in capsys.readouterr().err
    assert main(args + ["-o", str(d / "o.csv"), "--inside-tol", "-1"]) == 2
    assert main(args + ["-o", str(d / "o.csv"), "--chunk-size", "0"]) == 2


def test_transfer_points_and_mesh(files, capsys):
    d, mesh, pts = files
    rc = main(["transfer", str(d / "m.vtu"), str(d / "p.npy"), "-o", str(d / "t.npy"), "-q"])
    assert rc == 0
    rec = np.load(d / "t.npy")
    np.testing.assert_allclose(rec["f"], 2 * pts[:, 0] + 1, atol=1e-12)
    assert rec["valid"].all()
    np.testing.assert_array_equal(rec["c"], rec["cell_id"])
    rc = main(["transfer", str(d / "m.vtu"), str(d / "m.vtu"), "-o", str(d / "t.vtu"),
               "--fields", "f", "--cell-fields", "", "--coords", "trilinear", "--json"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["fields"] == ["f"]
    got = hexmap.read(d / "t.vtu")
    np.testing.assert_allclose(got.point_data["f"], 2 * got.points[:, 0] + 1, atol=1e-12)
    assert main(["transfer", str(d / "m.vtu"), str(d / "p.npy"), "-o", str(d / "t.vtu")]) == 2
    assert main(["transfer", str(d / "m.vtu"), str(d / "q.npy"), "-o", str(d / "t.csv"),
                 "-q"]) == 1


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

"""Every mesh output format holds what it is documented to hold, through every verb that
writes meshes: arrays whose component count a format has no field type for (the 8
``weights`` of a cell in Gmsh and XDMF) are split into ``NAME_0`` .. ``NAME_{k-1}`` and
joined back on read; formats that drop data are refused where the data is the product."""

from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

import hexmap
from hexmap.cli.main import main
from hexmap.errors import MeshFormatError
from hexmap.mesh import Mesh
from hexmap.meshing.samples import box_grid

DATA = Path(__file__).parents[1] / "data"
GRID = DATA / "projective_grid.vtu"
#: Gmsh and VTK binary files, XDMF/Tecplot text with 17 digits: exact.
EXACT = 0.0
#: meshio's AVS-UCD writer prints data with 15 significant digits (seen: 2.3e-15 relative).
AVS_DIGITS = 1e-14
#: Formats that need an optional package.
NEEDS = {".e": "netCDF4", ".exo": "netCDF4", ".ex2": "netCDF4", ".xdmf": "h5py",
         ".xmf": "h5py", ".med": "h5py"}


def arrays_mesh():
    """A structured box with point and cell data of every shape and dtype the CLI writes."""
    grid = box_grid((2, 2, 1))
    rng = np.random.default_rng(3)
    n, p = grid.n_cells, grid.n_points
    cd = {"scalar": rng.random(n), "pair": rng.random((n, 2)), "vec": rng.random((n, 3)),
          "weights": rng.random((n, 8)), "tensor": rng.random((n, 3, 3)),
          "ids": np.arange(n, dtype=np.int64), "flag": np.arange(n) % 2 == 0,
          "code": np.arange(n, dtype=np.uint8)}
    pd = {"t": rng.random(p), "uv": rng.random((p, 2)), "w8": rng.random((p, 8)),
          "mask": np.arange(p) % 3 == 0}
    return Mesh(grid.points, grid.cells, point_data=pd, cell_data=cd,
                structured_shape=grid.structured_shape)


@pytest.mark.parametrize("ext", hexmap.io.WRITE_FORMATS)
def test_every_write_format_round_trips_its_data(tmp_path, ext):
    if ext in NEEDS:
        pytest.importorskip(NEEDS[ext])
    mesh = arrays_mesh()
    path = tmp_path / f"m{ext}"
    hexmap.write(path, mesh)
    back = hexmap.read(path)
    np.testing.assert_array_equal(back.cells, mesh.cells)
    keep_points, keep_cells = hexmap.io.keeps_data(path)
    for kind, keep in (("point_data", keep_points), ("cell_data", keep_cells)):
        got, want = getattr(back, kind), getattr(mesh, kind)
        for name, arr in want.items():
            if not keep:
                assert name not in got
                continue
            assert name in got, f"{ext}: {kind} {name!r} lost; got {sorted(got)}"
            arr = np.asarray(arr).reshape(len(arr), -1).squeeze(-1) if np.ndim(arr) > 1 and \
                np.prod(np.shape(arr)[1:]) == 1 else np.asarray(arr)
            want_shape = (len(arr),) if arr.ndim == 1 else (len(arr), int(np.prod(arr.shape[1:])))
            assert got[name].shape == want_shape, f"{ext}: {kind} {name!r}"
            np.testing.assert_allclose(np.asarray(got[name], float),
                                       arr.reshape(want_shape).astype(float),
                                       rtol=AVS_DIGITS if ext == ".avs" else EXACT)


def test_split_names_must_not_collide(tmp_path):
    grid = box_grid((1, 1, 1))
    mesh = Mesh(grid.points, grid.cells, cell_data={"w": np.ones((1, 8)), "w_3": np.ones(1)})
    with pytest.raises(MeshFormatError, match=r"'w' has 8 components.*w_0 \.\. w_7.*'w_3'"):
        hexmap.write(tmp_path / "m.msh", mesh)
    assert not (tmp_path / "m.msh").exists()


def test_join_leaves_unrelated_names_alone(tmp_path):
    grid = box_grid((1, 1, 2))
    cd = {"a_0": np.ones(2), "a_2": np.ones(2), "b_1": np.ones(2), "c": np.ones(2),
          "c_0": np.ones(2), "c_1": np.ones(2)}
    hexmap.write(tmp_path / "m.msh", Mesh(grid.points, grid.cells, cell_data=cd))
    back = hexmap.read(tmp_path / "m.msh")
    assert set(cd) <= set(back.cell_data)


@pytest.fixture
def tets(tmp_path):
    """A tetrahedral mesh of a cube (the input ``hexmap mesh`` splits)."""
    path = tmp_path / "tets.vtu"
    pv.ImageData(dimensions=(3, 3, 3)).triangulate().save(path)
    return path


def verb_runs(tmp_path, tets):
    """(verb, argv writing OUT) for every verb that writes a mesh file."""
    obj = tmp_path / "obj.vtp"
    pv.Sphere(theta_resolution=8, phi_resolution=8).save(obj)
    return {
        "weights": ["weights", str(GRID)],
        "lattice": ["lattice", "--around", str(obj), "--shape", "2", "2", "2"],
        "mesh": ["mesh", str(tets)],
        "planarize": ["planarize", str(DATA / "warped.vtu")],
        "check": ["check", str(GRID), "--no-quality"],
    }


@pytest.mark.parametrize("ext", [".msh", ".xdmf"])
def test_every_mesh_verb_writes_msh_and_xdmf(tmp_path, tets, ext, capsys):
    if ext in NEEDS:
        pytest.importorskip(NEEDS[ext])
    for verb, argv in verb_runs(tmp_path, tets).items():
        ref, out = tmp_path / f"{verb}.vtu", tmp_path / f"{verb}{ext}"
        assert main([*argv, "-o", str(ref), "-q"]) in (0, 1), verb
        rc = main([*argv, "-o", str(out), "-q"])
        err = capsys.readouterr().err
        assert rc in (0, 1) and "error" not in err, (verb, err)
        want, got = hexmap.read(ref), hexmap.read(out)
        np.testing.assert_array_equal(got.cells, want.cells)
        np.testing.assert_array_equal(got.points, want.points)
        for name, arr in want.cell_data.items():
            assert name in got.cell_data, (verb, name, sorted(got.cell_data))
            np.testing.assert_array_equal(
                np.asarray(got.cell_data[name], float).reshape(np.shape(arr)),
                np.asarray(arr, float), err_msg=f"{verb} {name}")
        if "weights" in want.cell_data:
            assert got.cell_data["weights"].shape == (want.n_cells, 8)


@pytest.mark.parametrize("ext", [".msh", ".xdmf"])
def test_locate_through_msh_and_xdmf_weights_matches_vtu(tmp_path, ext):
    if ext in NEEDS:
        pytest.importorskip(NEEDS[ext])
    results = {}
    for suffix in (".vtu", ext):
        mesh = tmp_path / f"w{suffix}"
        assert main(["weights", str(GRID), "-o", str(mesh), "-q"]) == 0
        out = tmp_path / f"l{suffix}.csv"
        assert main(["locate", str(mesh), str(DATA / "points.csv"), "-o", str(out),
                     "--weights", "weights", "-q"]) in (0, 1)
        results[suffix] = out.read_bytes()
    assert results[ext] == results[".vtu"]


@pytest.mark.parametrize("verb", ["weights", "lattice", "check", "mesh"])
def test_formats_that_drop_cell_data_are_refused_up_front(tmp_path, tets, verb, capsys):
    out = tmp_path / "out.inp"
    assert main([*verb_runs(tmp_path, tets)[verb], "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot hold cell data" in err and str(out) in err
    assert not out.exists()


@pytest.mark.parametrize("flags, pattern", [
    (["-o", "OUT.xyz"], "-o OUT.xyz: unknown mesh format"),
    (["-o", "OUT.inp"], "-o OUT.inp: this format cannot hold cell data, so the weights"),
    (["-o", "OUT.vts"], "-o OUT.vts: a .vts file holds a structured grid"),
    (["-o", "OUT.vtu", "--tets-out", "OUT.stl"],
     "--tets-out OUT.stl: the tetrahedra are written as VTK; give a .vtu or .vtk"),
])
@pytest.mark.parametrize("shell", [False, True])
def test_mesh_refuses_outputs_it_cannot_write_before_meshing(tmp_path, tets, monkeypatch,
                                                             capsys, flags, pattern, shell):
    # hexmap mesh checked OUT's format only when writing, after fTetWild (minutes): .xyz and
    # .vts failed then, --tets-out .stl was an 'unexpected ValueError', and .inp was written
    # without the weights (exit 0)
    from hexmap.meshing import shell as shell_module
    from hexmap.meshing import tetmesh

    def no_meshing(*args, **kwargs):
        raise AssertionError("meshed before refusing the output")
    monkeypatch.setattr(tetmesh, "volume_to_hexes", no_meshing)
    monkeypatch.setattr(shell_module, "cubed_sphere", no_meshing)
    if shell and "--tets-out" in flags:
        pytest.skip("--tets-out is for INPUT")
    flags = [f.replace("OUT", str(tmp_path / "out")) for f in flags]
    src = ["--shell", "2", "1", "1", "2"] if shell else [str(tets)]
    assert main(["mesh", *src, *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and pattern.replace("OUT", str(tmp_path / "out")) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tets.vtu"]


@pytest.mark.parametrize("verb", ["transfer", "push"])
@pytest.mark.parametrize("ext", [".inp", ".mesh", ".su2"])
def test_formats_that_drop_point_data_are_refused_for_sampled_fields(tmp_path, verb, ext,
                                                                     capsys):
    # transfer / push to a mesh TARGET write the sampled fields as point data; Abaqus,
    # medit, SU2, ... drop point data, so the run wrote a file without them and said
    # "sampled 1 field(s) ... wrote OUT" with exit 0
    grid = box_grid((2, 2, 2))
    src = tmp_path / "src.vtu"
    hexmap.write(src, grid.copy(point_data={"f": grid.points[:, 0]}))
    if verb == "transfer":
        argv = ["transfer", str(src), str(src)]
    else:
        assert main(["pull", str(src), str(src), "-o", str(tmp_path / "cells.npz"),
                     "-q"]) == 0
        argv = ["push", str(src), str(tmp_path / "cells.npz"), str(src)]
    out = tmp_path / f"out{ext}"
    assert main([*argv, "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot hold point data" in err and str(out) in err
    assert not out.exists()
    ok = tmp_path / "out.msh"                   # a format that keeps them still works
    assert main([*argv, "-o", str(ok), "-q"]) == 0
    assert "f" in hexmap.read(ok).point_data


def _tagged_gmsh(path):
    """A Gmsh 2.2 file as Gmsh writes one: a boundary quad (physical 7, "wall"), the two
    hexahedra (physical 1) and a line (physical 5) after them."""
    grid = box_grid((2, 1, 1))
    lines = ["$MeshFormat", "2.2 0 8", "$EndMeshFormat", "$Nodes", str(grid.n_points)]
    lines += [f"{i + 1} {x:.17g} {y:.17g} {z:.17g}" for i, (x, y, z) in enumerate(grid.points)]
    elems = [(3, 7, grid.cells[0][[0, 1, 5, 4]])] + [(5, 1, c) for c in grid.cells] + [
        (1, 5, grid.cells[1][[1, 2]])]
    lines += ["$EndNodes", "$Elements", str(len(elems))]
    lines += [f"{k + 1} {t} 2 {tag} {tag} " + " ".join(str(v + 1) for v in nodes)
              for k, (t, tag, nodes) in enumerate(elems)]
    lines += ["$EndElements"]
    path.write_text("\n".join(lines) + "\n")
    return [7, 1, 1, 5]


@pytest.mark.parametrize("ext", [".msh", ".vtu", ".med"])
@pytest.mark.parametrize("verb", ["fix", "weights"])
def test_other_cells_keep_their_cell_data(tmp_path, ext, verb):
    # a boundary quad's / line's gmsh:physical tag (the solver's boundary condition) came
    # back as 0 from fix and weights: other cells were written with fill rows
    if ext in NEEDS:
        pytest.importorskip(NEEDS[ext])
    src = tmp_path / "tagged.msh"
    tags = _tagged_gmsh(src)
    out = tmp_path / f"out{ext}"
    assert main([verb, str(src), "-o", str(out), "-q"]) == 0
    back = hexmap.read(out)
    assert back.cell_data["gmsh:physical"].tolist() == [1, 1]
    got = {t: d["gmsh:physical"].tolist() for (t, _), d in zip(back.other_cells,
                                                                 back.other_cell_data)}
    assert got == {"quad": [7], "line": [5]}
    if ext != ".med":                      # MED stores cells by type
        every = np.full(4, -1)
        every[back.file_ids] = back.cell_data["gmsh:physical"]
        for ids, d in zip(back.other_file_ids, back.other_cell_data):
            every[ids] = d["gmsh:physical"]
        assert every.tolist() == tags


@pytest.mark.parametrize("ext", [".mesh", ".meshb"])
def test_medit_refuses_cells_its_writer_skips(tmp_path, ext):
    # meshio's medit writers skip vertex (and quadratic) cells with a warning hexmap does
    # not show: fix -o m.mesh of a Gmsh mesh with a physical point lost that cell
    grid = box_grid((1, 1, 1))
    mesh = Mesh(grid.points, grid.cells, other_cells=[("vertex", [[0]]), ("quad", [[0, 1, 2, 3]])])
    with pytest.raises(MeshFormatError, match="medit writer.*cannot store vertex"):
        hexmap.write(tmp_path / f"m{ext}", mesh)
    mesh = Mesh(grid.points, grid.cells, other_cells=[("quad", [[0, 1, 2, 3]])])
    hexmap.write(tmp_path / f"m{ext}", mesh)
    assert hexmap.read(tmp_path / f"m{ext}").other_cell_counts == {"quad": 1}


@pytest.mark.parametrize("ext", [".su2", ".f3grid"])
@pytest.mark.parametrize("other", ["vertex", "line", "quad"])
def test_su2_and_flac3d_refuse_cells_their_writers_drop(tmp_path, ext, other):
    # su2 dropped vertex / line cells without a word and failed on quads with "cannot
    # unpack non-iterable CellBlock object"; flac3d failed with a bare AssertionError
    grid = box_grid((1, 1, 1))
    conn = {"vertex": [[0]], "line": [[0, 1]], "quad": [[0, 1, 2, 3]]}[other]
    mesh = Mesh(grid.points, grid.cells, other_cells=[(other, conn)])
    with pytest.raises(MeshFormatError, match=f"cannot store {other} cells"):
        hexmap.write(tmp_path / f"m{ext}", mesh)
    assert not (tmp_path / f"m{ext}").exists()
    mesh = Mesh(grid.points, grid.cells, other_cells=[("tetra", [[0, 1, 2, 4]])])
    hexmap.write(tmp_path / f"m{ext}", mesh)
    assert hexmap.read(tmp_path / f"m{ext}").other_cell_counts == {"tetra": 1}


@pytest.mark.parametrize("other", ["hexahedron20", "tetra10", "quad8", "wedge15"])
def test_xdmf_refuses_quadratic_other_cells(tmp_path, other):
    # beside hexahedra XDMF has a Mixed topology, where meshio wrote quadratic cells with
    # type codes its own reader refuses (a file nothing reads back, exit 0) or failed with
    # a bare KeyError 'wedge15' ("unexpected ... this is a bug" in the CLI)
    pytest.importorskip("h5py")
    from hexmap.mesh.mesh import NODES_PER_CELL
    grid = box_grid((3, 3, 3))
    mesh = Mesh(grid.points, grid.cells,
                other_cells=[(other, [list(range(NODES_PER_CELL[other]))])])
    with pytest.raises(MeshFormatError, match=f"cannot store {other} cells"):
        hexmap.write(tmp_path / "m.xdmf", mesh)
    assert not (tmp_path / "m.xdmf").exists()


def test_avsucd_refuses_quadratic_other_cells(tmp_path):
    # meshio's AVS-UCD writer failed with KeyError 'hexahedron20', reported as "meshio
    # could not write it ('hexahedron20'); check the mesh's data arrays and the folder"
    from hexmap.mesh.mesh import NODES_PER_CELL
    grid = box_grid((3, 3, 3))
    mesh = Mesh(grid.points, grid.cells,
                other_cells=[("hexahedron20", [list(range(NODES_PER_CELL["hexahedron20"]))])])
    with pytest.raises(MeshFormatError, match="avsucd writer.*cannot store hexahedron20"):
        hexmap.write(tmp_path / "m.avs", mesh)

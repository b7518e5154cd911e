"""Every meshio format that holds hexahedra: written and read back (where meshio writes it),
read only where meshio's writer cannot, and the reader's own reason in the error."""

import meshio
import numpy as np
import pytest

import hexmap
from hexmap.meshing.samples import projective_grid

#: Formats hexmap writes through meshio and reads back with the same points and cells.
ROUND_TRIP = [".mesh", ".meshb", ".dat", ".tec", ".su2", ".vol", ".avs", ".f3grid", ".mdpa",
              ".post"]


def sample():
    grid, _ = projective_grid((2, 2, 1), seed=1)
    return hexmap.Mesh(grid.points, grid.cells)


@pytest.mark.parametrize("ext", ROUND_TRIP)
def test_round_trip(tmp_path, ext):
    mesh = sample()
    path = tmp_path / f"m{ext}"
    hexmap.write(path, mesh)
    back = hexmap.read(path)
    np.testing.assert_array_equal(back.cells, mesh.cells)
    np.testing.assert_allclose(back.points, mesh.points, rtol=1e-12, atol=1e-12)
    assert hexmap.check_mesh(back, quality=False).ok


@pytest.mark.parametrize("ext", [".bdf", ".cgns", ".ugrid", ".h5m"])
def test_read_only_formats_are_refused_for_writing(tmp_path, ext):
    assert ext in hexmap.io.READ_FORMATS and ext not in hexmap.io.WRITE_FORMATS
    with pytest.raises(hexmap.MeshFormatError, match="unknown output format"):
        hexmap.write(tmp_path / f"m{ext}", sample())


def test_medit_file_from_meshio(tmp_path):
    grid = sample()
    meshio.write(tmp_path / "m.mesh", meshio.Mesh(grid.points, [("hexahedron", grid.cells)]))
    mesh = hexmap.read(tmp_path / "m.mesh")
    assert mesh.n_cells == grid.n_cells
    assert hexmap.Locator(mesh).locate(grid.corners.mean(axis=1)).cell_ids.tolist() == list(
        range(grid.n_cells))


def test_unreadable_msh_names_both_readers(tmp_path):
    path = tmp_path / "bad.msh"
    path.write_text("(0 \"not a gmsh file\")\n(10 (0 1 8 0))\n")
    with pytest.raises(hexmap.MeshFormatError) as err:
        hexmap.read(path)
    text = str(err.value)
    assert str(path) in text and "ANSYS/Fluent" in text
    assert "could not read it (1)" not in text          # meshio's own reason, not its exit code


def _short_hexes(tmp_path, version, every):
    """An ASCII Gmsh file (meshio's ``version`` writer) whose hexahedra keep only their first
    4 node tags: the first element, or ``every`` one (9 x 5 numbers are 5 rows of 9, which
    meshio's 4.1 reader took for 5 hexahedra)."""
    grid = hexmap.meshing.samples.box_grid((3, 3, 1))
    path = tmp_path / f"{version}.msh"
    meshio.write(path, meshio.Mesh(grid.points, [("hexahedron", grid.cells)]),
                 file_format=version, binary=False)
    lines = path.read_text().splitlines()
    start = lines.index("$Elements")
    width = 3 + 2 + 8 if version == "gmsh22" else 1 + 8     # number, type, tags; or tag
    rows = [i for i in range(start, lines.index("$EndElements"))
            if len(lines[i].split()) == width]
    for i in rows if every else rows[:1]:
        lines[i] = " ".join(lines[i].split()[:width - 4])
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("version", ["gmsh22", "gmsh"])
@pytest.mark.parametrize("every", [False, True])
def test_gmsh_hexahedron_with_4_node_tags_is_refused(tmp_path, version, every, capsys):
    from hexmap.cli.main import main
    path = _short_hexes(tmp_path, version, every)
    capsys.readouterr()                      # meshio's writer warns about missing tags
    with pytest.raises(hexmap.MeshFormatError,
                       match=r"Gmsh element 1 is of type 5 \(hexahedron\) with 4 node tags; "
                             "that type has 8"):
        hexmap.read(path)
    assert main(["check", str(path), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and "element 1" in err


def test_polyhedra_are_reported_not_dropped_without_a_word(tmp_path, capsys):
    # a .vtu of hexahedra and a VTK_POLYHEDRON (foamToVTK writes such meshes): the
    # polyhedron vanished without a word — check said "other cells: none", fix and weights
    # wrote OUT without it (exit 0)
    import json

    import vtk

    from hexmap.cli.main import main
    from hexmap.meshing.samples import box_grid
    grid = box_grid((2, 1, 1))
    ug = vtk.vtkUnstructuredGrid()
    pts = vtk.vtkPoints()
    for p in grid.points:
        pts.InsertNextPoint(*p)
    ug.SetPoints(pts)

    def cell(vtk_type, ids):
        id_list = vtk.vtkIdList()
        for i in ids:
            id_list.InsertNextId(int(i))
        ug.InsertNextCell(vtk_type, id_list)
    cell(12, grid.cells[0])
    c = grid.cells[1]
    faces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    cell(42, [6] + [v for f in faces for v in [4] + [int(c[i]) for i in f]])
    w = vtk.vtkXMLUnstructuredGridWriter()
    w.SetInputData(ug)
    w.SetFileName(str(tmp_path / "poly.vtu"))
    w.Write()
    mesh = hexmap.read(tmp_path / "poly.vtu")
    assert mesh.n_cells == 1 and mesh.skipped_cells == {"polyhedron": 1}
    assert mesh.copy().skipped_cells == {"polyhedron": 1}
    assert main(["check", str(tmp_path / "poly.vtu"), "--json", "-q", "--no-quality"]) == 0
    assert json.loads(capsys.readouterr().out)["n_other_cells"] == {"polyhedron (not read)": 1}
    assert main(["fix", str(tmp_path / "poly.vtu"), "-o", str(tmp_path / "f.vtu")]) == 0
    out = capsys.readouterr().out
    assert "lacks the input's 1 polyhedron cell(s)" in out
    assert main(["weights", str(tmp_path / "poly.vtu"), "-o", str(tmp_path / "w.vtu")]) == 0
    assert "lacks the input's 1 polyhedron cell(s)" in capsys.readouterr().err


def test_xdmf_time_series_is_named_not_called_corrupt(tmp_path, monkeypatch):
    # FEniCS / meshio TimeSeriesWriter output: meshio.read says "Couldn't read file", and
    # hexmap called the file "corrupt, truncated or not in the format its extension says"
    pytest.importorskip("h5py")
    monkeypatch.chdir(tmp_path)         # the writer puts its ts.h5 in the working folder
    from hexmap.errors import MeshFormatError
    from hexmap.meshing.samples import box_grid
    grid = box_grid((2, 1, 1))
    path = tmp_path / "ts.xdmf"
    with meshio.xdmf.TimeSeriesWriter(str(path)) as w:
        w.write_points_cells(grid.points, [("hexahedron", grid.cells)])
        for t in (0.0, 0.5, 1.0):
            w.write_data(t, point_data={"T": grid.points[:, 0] + t})
    with pytest.raises(MeshFormatError, match=r"XDMF time series \(3 time steps\)") as err:
        hexmap.read(path)
    assert "corrupt" not in str(err.value) and "TimeSeriesReader" in str(err.value)


@pytest.mark.parametrize("version", ["2.2", "4.0", "4.1"])
def test_gmsh_node_data_follows_its_node_tags(tmp_path, version):
    # $NodeData rows name their node; meshio drops the tag and takes them in $Nodes order,
    # so a field listed in another order (sparse, shuffled tags) landed on the wrong points
    from hexmap.errors import MeshFormatError
    from hexmap.meshing.samples import box_grid
    grid = box_grid((2, 1, 1))
    p = grid.n_points
    tags = 100 + 7 * np.random.default_rng(1).permutation(p)      # sparse, not in order
    lines = ["$MeshFormat", f"{version} 0 8", "$EndMeshFormat", "$Nodes"]
    if version == "2.2":
        lines += [str(p)] + [f"{t} {x!r} {y!r} {z!r}" for t, (x, y, z) in
                             zip(tags, grid.points.tolist())]
        lines += ["$EndNodes", "$Elements", str(grid.n_cells)]
        lines += [f"{k + 1} 5 2 1 1 " + " ".join(str(tags[v]) for v in c)
                  for k, c in enumerate(grid.cells)]
    elif version == "4.0":      # one line a node (tag x y z), entity blocks "tag dim ..."
        lines += [f"1 {p}", f"1 3 0 {p}"]
        lines += [f"{t} {x!r} {y!r} {z!r}" for t, (x, y, z) in zip(tags, grid.points.tolist())]
        lines += ["$EndNodes", "$Elements", f"1 {grid.n_cells}", f"1 3 5 {grid.n_cells}"]
        lines += [f"{k + 1} " + " ".join(str(tags[v]) for v in c)
                  for k, c in enumerate(grid.cells)]
    else:
        lines += [f"1 {p} {tags.min()} {tags.max()}", f"3 1 0 {p}"]
        lines += [str(t) for t in tags] + [f"{x!r} {y!r} {z!r}" for x, y, z in
                                           grid.points.tolist()]
        lines += ["$EndNodes", "$Elements", f"1 {grid.n_cells} 1 {grid.n_cells}",
                  f"3 1 5 {grid.n_cells}"]
        lines += [f"{k + 1} " + " ".join(str(tags[v]) for v in c)
                  for k, c in enumerate(grid.cells)]
    lines += ["$EndElements", "$NodeData", "1", '"T"', "1", "0.0", "3", "0", "1", str(p)]
    order = np.argsort(tags)                                     # rows by tag, not file order
    lines += [f"{tags[i]} {float(10.0 * grid.points[i, 0] + grid.points[i, 2])!r}"
              for i in order]
    lines += ["$EndNodeData"]
    path = tmp_path / "m.msh"
    path.write_text("\n".join(lines) + "\n")
    mesh = hexmap.read(path)
    np.testing.assert_array_equal(mesh.point_data["T"],
                                  10.0 * mesh.points[:, 0] + mesh.points[:, 2])
    # a block on some nodes only is refused, not spread over the first rows
    short = path.read_text().split("$NodeData")[0] + "$NodeData\n1\n\"T\"\n1\n0.0\n3\n0\n1\n" + str(p) + \
        "\n" + "\n".join(f"{tags[0]} 1.0" for _ in range(p)) + "\n$EndNodeData\n"
    path.write_text(short)
    with pytest.raises(MeshFormatError, match="not the mesh's 12 nodes once each"):
        hexmap.read(path)


@pytest.mark.parametrize("rows, refused", [("1 10.0\n2 20.0\n", False),
                                            ("2 20.0\n1 10.0\n", True)])
def test_gmsh_element_data_out_of_tag_order_is_refused(tmp_path, rows, refused):
    # meshio keeps no element tags and put $ElementData rows on the elements by position:
    # rows listed 2, 1 gave each hexahedron the other's value without a word
    from hexmap.errors import MeshFormatError
    from hexmap.meshing.samples import box_grid
    grid = box_grid((2, 1, 1))
    lines = ["$MeshFormat", "2.2 0 8", "$EndMeshFormat", "$Nodes", str(grid.n_points)]
    lines += [f"{i + 1} {x!r} {y!r} {z!r}" for i, (x, y, z) in enumerate(grid.points.tolist())]
    lines += ["$EndNodes", "$Elements", "2"]
    lines += [f"{k + 1} 5 2 1 1 " + " ".join(str(v + 1) for v in c)
              for k, c in enumerate(grid.cells)]
    lines += ["$EndElements", "$ElementData", "1", '"e"', "1", "0.0", "3", "0", "1", "2"]
    path = tmp_path / "e.msh"
    path.write_text("\n".join(lines) + "\n" + rows + "$EndElementData\n")
    if refused:
        with pytest.raises(MeshFormatError, match="another order than increasing tags"):
            hexmap.read(path)
    else:
        np.testing.assert_array_equal(hexmap.read(path).cell_data["e"], [10.0, 20.0])


ABAQUS_PART = """*Heading
*Part, name=BLOCK
*Node
1, 0., 0., 0.
2, 1., 0., 0.
3, 1., 1., 0.
4, 0., 1., 0.
5, 0., 0., 1.
6, 1., 0., 1.
7, 1., 1., 1.
8, 0., 1., 1.
*Element, type=C3D8R
1, 1, 2, 3, 4, 5, 6, 7, 8
*End Part
*Assembly, name=Assembly
"""


@pytest.mark.parametrize("instances, refused", [
    ("*Instance, name=B-1, part=BLOCK\n*End Instance\n", False),
    ("*Instance, name=B-1, part=BLOCK\n 10., 20., 30.\n*End Instance\n", True),
    # Abaqus/CAE writes a zero translation (and a zero rotation) too: not a placement
    ("*Instance, name=B-1, part=BLOCK\n 0., 0., 0.\n*End Instance\n", False),
    ("*Instance, name=B-1, part=BLOCK\n 0., 0., 0.\n 0., 0., 0., 0., 0., 1., 0.\n"
     "*End Instance\n", False),
    ("*Instance, name=B-1, part=BLOCK\n 0., 0., 0.\n 0., 0., 0., 0., 0., 1., 90.\n"
     "*End Instance\n", True),
    ("*Instance, name=B-1, part=BLOCK\n*End Instance\n"
     "*Instance, name=B-2, part=BLOCK\n*End Instance\n", True),
])
def test_abaqus_assembly_with_placed_or_repeated_instances_is_refused(tmp_path, instances,
                                                                      refused):
    # meshio reads the part once at its own coordinates: an instance translated by
    # (10, 20, 30), or a second instance, gave one cell at the origin without a word
    from hexmap.errors import MeshFormatError
    path = tmp_path / "asm.inp"
    path.write_text(ABAQUS_PART + instances + "*End Assembly\n")
    if not refused:
        assert hexmap.read(path).n_cells == 1
        return
    with pytest.raises(MeshFormatError, match="Abaqus assembly.*flat input file"):
        hexmap.read(path)


NASTRAN_HEX = """BEGIN BULK
CORD2R,1,,10.,0.,0.,10.,0.,1.,+C2
+C2,11.,0.,0.
{grids}
CHEXA,1,1,1,2,3,4,5,6,+C1
+C1,7,8
ENDDATA
"""
_CUBE = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1),
         (0, 1, 1)]


@pytest.mark.parametrize("layout", ["free", "small", "large"])
@pytest.mark.parametrize("cp", ["", "1"])
def test_nastran_grid_in_a_local_coordinate_system_is_refused(tmp_path, layout, cp):
    # GRID CP=1 (origin at x = 10): meshio took the numbers as basic coordinates, so the
    # cell sat at the origin without a word
    from hexmap.errors import MeshFormatError

    def grid(i, x):
        if layout == "free":
            return f"GRID,{i},{cp}," + ",".join(f"{v}." for v in x)
        if layout == "small":
            return f"{'GRID':<8}{i:<8}{cp:<8}" + "".join(f"{str(v) + '.':<8}" for v in x)
        return (f"{'GRID*':<8}{i:<16}{cp:<16}" + "".join(f"{str(v) + '.':<16}" for v in x[:2])
                + f"\n{'*':<8}{str(x[2]) + '.':<16}")
    path = tmp_path / "m.bdf"
    path.write_text(NASTRAN_HEX.format(grids="\n".join(grid(i + 1, x)
                                                       for i, x in enumerate(_CUBE))))
    if not cp:
        np.testing.assert_array_equal(hexmap.read(path).points, np.array(_CUBE, float))
        return
    with pytest.raises(MeshFormatError, match="coordinate system 1 \\(CP field\\)"):
        hexmap.read(path)


def test_hexahedra_meshio_reads_with_other_than_8_nodes_are_named(tmp_path):
    # a free-field CHEXA continued on a line starting with ',': meshio reads 6 nodes, and
    # the error was Mesh's "`cells` must have shape (n, 8); got (1, 6)"
    from hexmap.errors import MeshFormatError
    grids = "\n".join(f"GRID,{i + 1},," + ",".join(f"{v}." for v in x)
                      for i, x in enumerate(_CUBE))
    path = tmp_path / "m.bdf"
    path.write_text(f"BEGIN BULK\n{grids}\nCHEXA,1,1,1,2,3,4,5,6,\n,7,8\nENDDATA\n")
    with pytest.raises(MeshFormatError, match="hexahedra with 6 nodes each, not 8"):
        hexmap.read(path)


@pytest.mark.parametrize("binary", [True, False])
def test_legacy_vtk_as_meshio_writes_it_is_read(tmp_path, binary):
    # meshio.write("m.vtk", ...) writes DataFile Version 5.1 with arrays typed
    # vtktypeint32 / vtktypeint64, which VTK's legacy reader refuses: hexmap called the file
    # "corrupt, truncated or not a VTK file of this kind"; it is now read through meshio
    # (in native byte order: meshio's binary reader gives big-endian arrays)
    from hexmap.meshing.samples import box_grid
    grid = box_grid((2, 1, 1))
    path = tmp_path / "m.vtk"
    meshio.write(path, meshio.Mesh(
        grid.points, [("hexahedron", grid.cells)],
        point_data={"ids": np.arange(grid.n_points, dtype=np.int32), "t": grid.points[:, 0]},
        cell_data={"mat": [np.array([3, 4], dtype=np.int32)]}), binary=binary)
    mesh = hexmap.read(path)
    np.testing.assert_array_equal(mesh.cells, grid.cells)
    np.testing.assert_array_equal(mesh.point_data["ids"], np.arange(grid.n_points))
    np.testing.assert_array_equal(mesh.point_data["t"], grid.points[:, 0])
    assert mesh.cell_data["mat"].tolist() == [3, 4]
    assert all(a.dtype.isnative for a in (*mesh.point_data.values(),
                                          *mesh.cell_data.values()))
    hexmap.write(tmp_path / "back.vtu", mesh)
    np.testing.assert_array_equal(hexmap.read(tmp_path / "back.vtu").point_data["t"],
                                  grid.points[:, 0])
    # its points as locate's POINTS, and its cells for meshing (hexmap mesh), too
    np.testing.assert_array_equal(hexmap.io.read_points(path), grid.points)
    pts, blocks = hexmap.io.read_cells(path)
    np.testing.assert_array_equal(pts, grid.points)
    np.testing.assert_array_equal(blocks["hexahedron"], grid.cells)


def test_legacy_vtk_image_is_read_as_the_vti_is(tmp_path):
    # a legacy .vtk of image data (DATASET STRUCTURED_POINTS, pyvista's ImageData.save):
    # VTK reads a vtkStructuredPoints, which hexmap refused ("holds a vtkStructuredPoints,
    # which hexmap does not read") while reading the same grid as .vti
    import pyvista as pv
    img = pv.ImageData(dimensions=(4, 3, 2), spacing=(1.0, 0.5, 2.0), origin=(1.0, 2.0, 3.0))
    img.point_data["p"] = np.arange(img.n_points, dtype=np.float32)
    img.save(tmp_path / "g.vti")
    img.save(tmp_path / "g.vtk")
    a, b = hexmap.read(tmp_path / "g.vtk"), hexmap.read(tmp_path / "g.vti")
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.cells, b.cells)
    assert a.structured_shape == b.structured_shape == (3, 2, 1)
    np.testing.assert_array_equal(a.point_data["p"], b.point_data["p"])


@pytest.mark.parametrize("section", ["NodeData", "ElementData"])
def test_gmsh_data_on_some_entities_is_named_not_called_corrupt(tmp_path, section):
    # Gmsh allows data on a subset of the nodes / elements; meshio then fails ("Incompatible
    # cell data ...") and hexmap said "the file is corrupt, truncated or not in the format
    # its extension says. (read as ANSYS/Fluent instead: ...)"
    from hexmap.errors import MeshFormatError
    from hexmap.meshing.samples import box_grid
    grid = box_grid((2, 1, 1))
    lines = ["$MeshFormat", "2.2 0 8", "$EndMeshFormat", "$Nodes", str(grid.n_points)]
    lines += [f"{i + 1} {x!r} {y!r} {z!r}" for i, (x, y, z) in enumerate(grid.points.tolist())]
    lines += ["$EndNodes", "$Elements", "3", "1 15 2 1 1 1"]
    lines += [f"{k + 2} 5 2 1 1 " + " ".join(str(v + 1) for v in c)
              for k, c in enumerate(grid.cells)]
    lines += ["$EndElements", f"${section}", "1", '"f"', "1", "0.0", "3", "0", "1", "2",
              "2 1.0", "3 2.0", f"$End{section}"]
    path = tmp_path / "m.msh"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(MeshFormatError, match=f"\\${section} 'f' has 2 rows") as err:
        hexmap.read(path)
    assert "corrupt" not in str(err.value) and "ANSYS" not in str(err.value)

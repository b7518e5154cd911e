"""Corpus (issue 10): the same mixed mesh (tetrahedra, pyramids and wedges before and
between its hexahedra) in every format hexmap reads, generated with hexmap's writers, with
VTK (``.vti``/``.vtr``) or with meshio (formats hexmap reads only); for each, read -> check
-> weights -> locate, and the located cell ids (the file's, ``Mesh.file_ids``) against
VTK's ``find_containing_cell`` on a ``.vtu`` of the file's cells as meshio / VTK read them
(what ParaView shows).

A format that cannot hold some cell types gets the mesh without them (Abaqus and MDPA have
no pyramid, Tecplot and ``.vts`` hexahedra only); the file ids are then those of that file.
"""

import meshio
import numpy as np
import pytest
from mixed import mixed_blocks, to_pyvista, vtk_containing_cells

import hexmap
from hexmap.errors import MeshFormatError, MissingDependencyError
from hexmap.io import READ_FORMATS, WRITE_FORMATS
from hexmap.io._meshio import FORMATS as MESHIO_FORMATS

#: Read-only formats whose meshio 5.3.5 writer cannot make a file with hexahedra (and no
#: Gmsh here to write them): nothing to generate the corpus file with.
NO_WRITER = {".cgns": "meshio's CGNS writer fails on several cell blocks",
             ".ugrid": "meshio's UGRID writer output does not read back",
             ".h5m": "meshio's H5M writer fails on several cell blocks"}


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """The mixed mesh as hexmap reads it from a .vtu VTK wrote, with point and cell data."""
    points, blocks = mixed_blocks()
    n = sum(len(c) for _, c in blocks)
    grid = to_pyvista(points, blocks, {"tag": np.arange(n, dtype=np.float64)})
    grid.point_data["f"] = points @ [1.0, -2.0, 0.5]
    path = tmp_path_factory.mktemp("corpus") / "source.vtu"
    grid.save(str(path))
    mesh = hexmap.read(path)
    assert mesh.renumbered
    return mesh


def _write(path, mesh):
    """Write ``mesh`` to ``path``, leaving out the cell types the format cannot hold."""
    ext = path.suffix
    if ext == ".vts":
        return hexmap.write(path, hexmap.Mesh(mesh.points[:36], mesh.cells, structured_shape=
                                              (2, 2, 3)), other_cells="drop")
    if ext in (".vti", ".vtr"):
        import pyvista as pv
        if ext == ".vti":
            grid = pv.ImageData(dimensions=(3, 3, 4), spacing=(1.0, 1.0, 1.0))
        else:
            grid = pv.RectilinearGrid([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], [0.0, 1.0, 2.0, 3.0])
        return grid.save(str(path))
    if ext not in WRITE_FORMATS:
        if ext in NO_WRITER:
            pytest.skip(NO_WRITER[ext])
        blocks = _file_blocks(mesh)
        return meshio.write(str(path), meshio.Mesh(mesh.points, blocks),
                            file_format=MESHIO_FORMATS[ext][0])
    for drop in ((), ("pyramid",), None):
        trial = mesh if not drop else _without(mesh, drop)
        try:
            return hexmap.write(path, trial, other_cells="drop" if drop is None else "keep")
        except MeshFormatError as exc:
            if "cannot store" not in str(exc):
                raise
    raise AssertionError(f"{path}: not writable")


def _without(mesh, types):
    kept = [i for i, (t, _) in enumerate(mesh.other_cells) if t not in types]
    return hexmap.Mesh(mesh.points, mesh.cells, point_data=mesh.point_data,
                       cell_data=mesh.cell_data,
                       other_cells=[mesh.other_cells[i] for i in kept],
                       file_ids=mesh.file_ids,
                       other_file_ids=[mesh.other_file_ids[i] for i in kept])


def _file_blocks(mesh):
    """The mesh's cells in file order as meshio blocks (what hexmap's writer makes)."""
    from hexmap.io._order import written_blocks
    return [(t, c) for t, c, _ in written_blocks(mesh)]


def _reference(path, tmp_path):
    """VTK's view of the file's cells: the file itself for VTK formats, else meshio's
    reading of it written as a .vtu."""
    import pyvista as pv
    if path.suffix in (".vtu", ".vtk", ".vts", ".vti", ".vtr"):
        return pv.read(str(path))
    import contextlib

    from hexmap.io import _meshio
    fmt = MESHIO_FORMATS[path.suffix][0]
    fix = {"gmsh": _meshio._gmsh22_cell_data_fix,            # meshio 5.3.5's readers fail
           "avsucd": _meshio._avsucd_cell_data_fix}.get(fmt, contextlib.nullcontext)
    with fix():                                               # on mixed cell data there
        m = meshio.read(str(path), file_format=fmt)
    ref = tmp_path / "reference.vtu"
    pv.from_meshio(m).save(str(ref))
    return pv.read(str(ref))


@pytest.mark.parametrize("ext", READ_FORMATS)
def test_corpus(ext, source, tmp_path):
    path = tmp_path / f"mesh{ext}"
    try:
        _write(path, source)
    except MissingDependencyError as exc:
        pytest.skip(str(exc))
    mesh = hexmap.read(path)
    ref = _reference(path, tmp_path)
    types = np.asarray(ref.celltypes) if hasattr(ref, "celltypes") else None
    assert mesh.n_cells == 12
    if types is not None:
        np.testing.assert_array_equal(mesh.file_ids, np.flatnonzero((types == 12) | (types == 11)))
        assert sum(mesh.other_cell_counts.values()) == int(np.count_nonzero(
            (types != 12) & (types != 11)))
    report = hexmap.check_mesh(mesh, quality=False)
    assert report.ok, report.problems
    assert report.to_dict()["worst_cells"]["margin"][0]["cell"] in set(mesh.file_ids.tolist())
    weights = hexmap.assign_weights(mesh)
    assert weights.valid.all()
    centroids = mesh.corners.mean(axis=1)
    res = hexmap.Locator(mesh, weights.weights).locate(centroids)
    assert res.inside.all()
    got = mesh.file_cell_ids(res.cell_ids)
    np.testing.assert_array_equal(got, vtk_containing_cells(ref, centroids))
    if ext in WRITE_FORMATS and ext not in (".vts",) and mesh.other_cells:
        assert mesh.renumbered or ext in (".med",)

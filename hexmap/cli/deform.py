"""``hexmap deform OBJECT --lattice SRC --to DST -o OUT``: free-form deformation, exact inverse.

Every point of OBJECT (a surface or volume mesh in any format pyvista reads — .vtp .vtu
.vtk .vts .stl .ply .obj .msh ... — or a point cloud .csv/.npy) is located in the source
lattice SRC (cell and closed-form ``stu``) and mapped through the same cell of the deformed
lattice DST (same cells, points moved; typically both written by ``hexmap lattice``).
``--inverse`` maps a deformed object back exactly through DST's closed-form inverse.  The
object's cells and point/cell data are kept (surface normals — the active normals, arrays
named ``Normals`` — are transformed by the inverse transpose of the deformation's
Jacobian, so they stay normal); a volume mesh is checked for cells the
deformation inverted (``--strict`` refuses to write them).  .csv/.npy objects are streamed
(``--chunk-size`` points at a time).  Exit codes: 0 done, 1 points outside the lattice
(kept in place) or inverted cells, 2 could not run (including lattices with cells outside
Configuration 1, named in the message).
"""

import time
from pathlib import Path

import numpy as np

from ._common import add_common, dump_json, guard_output, info

_POINT_IN = (".csv", ".npy")
_POINT_OUT = (".csv", ".npy", ".vtp")
#: Object formats pyvista writes itself; other extensions go through meshio.
_PYVISTA_WRITE = (".vtu", ".vtk", ".vtp", ".vts", ".stl", ".ply", ".obj", ".vtm")
#: Largest number of cloud points drawn by --plot (every k-th point beyond it).
PLOT_POINTS = 200_000
#: Face mismatch (log weight) above which the deformation's jumps across lattice faces are
#: worth a note: beyond round-off of logs of O(1) weights.
MISMATCH_NOTE = 1e-9
#: VTK cell type -> meshio name for the inverted-cell check (voxels are reordered).
_VOLUME_TYPES = {10: "tetra", 12: "hexahedron", 13: "wedge", 14: "pyramid", 11: "hexahedron"}


def add_arguments(parser):
    from hexmap.query.locator import CHUNK_SIZE
    parser.add_argument("object", metavar="OBJECT",
                        help="object to deform: a mesh or surface file, or points (.csv, .npy)")
    parser.add_argument("--lattice", required=True, metavar="SRC",
                        help="source lattice (hex mesh, e.g. written by hexmap lattice)")
    parser.add_argument("--to", required=True, metavar="DST",
                        help="deformed lattice: SRC's cells with moved points")
    parser.add_argument("-o", "--output", required=True, metavar="OUT",
                        help="deformed object: same kind of file as OBJECT (a mesh may also be "
                             "written as .csv/.npy/.vtp points with its point data)")
    parser.add_argument("--inverse", action="store_true",
                        help="map a deformed OBJECT back (DST -> SRC) exactly")
    parser.add_argument("--outside", choices=("keep", "error"), default="keep",
                        help="points outside the lattice: leave them where they are (keep, "
                             "default; exit code 1) or fail (error)")
    parser.add_argument("--strict", action="store_true",
                        help="refuse to write a volume mesh with cells the deformation "
                             "inverted (exit code 1)")
    parser.add_argument("--plot", metavar="OUT.png",
                        help="render the object and the lattice before and after (off-screen)")
    parser.add_argument("--chunk-size", type=int, default=CHUNK_SIZE, metavar="K",
                        help=f"points per chunk for .csv/.npy objects (default {CHUNK_SIZE})")
    add_common(parser)


def read_object(path):
    """A pyvista dataset of any object file (image and rectilinear grids as structured
    grids, since their points will move)."""
    import pyvista as pv

    from hexmap.errors import MeshFileNotFoundError, MeshFormatError
    if not Path(path).exists():
        raise MeshFileNotFoundError(f"{path}: object file not found; check the path.")
    from hexmap.io import read_vtk
    ds = read_vtk(path)
    if isinstance(ds, (pv.ImageData, pv.RectilinearGrid)):
        ds = ds.cast_to_structured_grid()
    if ds.n_points == 0:
        raise MeshFormatError(f"{path}: has no points to deform.")
    return ds


def write_object(path, ds, protect):
    """Write a pyvista dataset atomically in the format of ``path``'s extension."""
    import pyvista as pv

    from hexmap.errors import MeshFormatError
    from hexmap.io import atomic_output
    suffix = Path(path).suffix.lower()
    if suffix == ".vts" and not isinstance(ds, pv.StructuredGrid):
        raise MeshFormatError(f"{path}: a .vts file holds structured grids only; the object is "
                              f"a {type(ds).__name__}: write .vtu or .vtk.")
    if suffix in (".stl", ".ply", ".obj", ".vtp") and not isinstance(ds, pv.PolyData):
        raise MeshFormatError(f"{path}: {suffix} holds surfaces; the object is a "
                              f"{type(ds).__name__}: write .vtu or .vtk.")
    with atomic_output(path, protect=protect) as tmp:
        try:
            if suffix in _PYVISTA_WRITE:
                ds.save(str(tmp), binary=True)
            else:
                pv.save_meshio(str(tmp), ds)
        except Exception as exc:     # pyvista/meshio raise assorted types for formats
            raise MeshFormatError(f"{path}: could not write a {type(ds).__name__} in this "
                                  f"format ({type(exc).__name__}: {exc}); use .vtu, .vtk "
                                  "(any object) or .vtp (surfaces).") from None


def volume_blocks(ds):
    """``[(meshio name, (m, k) int)]`` volume cells of a pyvista dataset, with their
    positions among the dataset's cells (for reporting ids)."""
    import pyvista as pv

    from hexmap.cell.reference import VOXEL_TO_HEX
    if isinstance(ds, pv.PolyData):
        return []
    grid = ds if isinstance(ds, pv.UnstructuredGrid) else ds.cast_to_unstructured_grid()
    types = np.asarray(grid.celltypes)
    blocks = []
    for vtk_type, conn in grid.cells_dict.items():
        name = _VOLUME_TYPES.get(int(vtk_type))
        if name is None:
            continue
        conn = np.asarray(conn, dtype=np.int64)
        if int(vtk_type) == 11:
            conn = conn[:, VOXEL_TO_HEX]
        blocks.append((name, conn, np.flatnonzero(types == vtk_type)))
    return blocks


def _lattice(path):
    import hexmap
    mesh = hexmap.read(path)
    if mesh.other_cells:
        mesh = mesh.__class__(mesh.points, mesh.cells, point_data=mesh.point_data,
                              cell_data=mesh.cell_data, structured_shape=mesh.structured_shape,
                              source=mesh.source)
    return mesh


def run(args):
    import hexmap
    from hexmap.errors import InvalidArgumentError
    from hexmap.query.deform import inverted_cells

    inputs = (args.object, args.lattice, args.to)
    guard_output(args.output, *inputs)
    guard_output(args.plot, *inputs, args.output, what="--plot")
    if args.plot and not args.plot.lower().endswith(".png"):
        raise InvalidArgumentError(f"--plot {args.plot}: give a .png file name.")
    if args.chunk_size < 1:
        raise InvalidArgumentError(f"--chunk-size must be >= 1; got {args.chunk_size}.")
    in_suffix, out_suffix = Path(args.object).suffix.lower(), Path(args.output).suffix.lower()
    if in_suffix in _POINT_IN and out_suffix not in _POINT_OUT:
        raise InvalidArgumentError(f"-o {args.output}: points ({in_suffix}) are written as "
                                   f"points: give a {', '.join(_POINT_OUT)} output.")
    if out_suffix in (".vti", ".vtr"):
        raise InvalidArgumentError(f"-o {args.output}: a deformed grid is no longer regular; "
                                   "write it as .vts (structured grid) or .vtu.")
    t0 = time.perf_counter()
    src, dst = _lattice(args.lattice), _lattice(args.to)
    deformation = hexmap.Deformation(src, dst)
    t_setup = time.perf_counter() - t0
    step = deformation.inverse if args.inverse else deformation.forward
    direction = f"{args.to} -> {args.lattice}" if args.inverse else \
        f"{args.lattice} -> {args.to}"
    report = {"object": args.object, "output": args.output, "lattice": args.lattice,
              "to": args.to, "inverse": args.inverse, "outside_policy": args.outside,
              "lattice_cells": deformation.n_cells,
              "max_face_mismatch": deformation.face_mismatch}
    t1 = time.perf_counter()
    before_ds = after_ds = None
    if in_suffix in _POINT_IN:
        n_points, n_outside = _stream_points(args, step, inputs)
        inverted = {}
    else:
        ds = read_object(args.object)
        part = {}
        moved = step(np.asarray(ds.points, dtype=np.float64), outside=args.outside,
                     report=part)
        n_points, n_outside = part["points"], part["outside"]
        inverted = {}
        before = np.asarray(ds.points, dtype=np.float64)
        for name, conn, ids in volume_blocks(ds):
            bad = inverted_cells(before, moved, [(name, conn)]).get(name, [])
            if len(bad):
                inverted[name] = ids[bad]
        out = ds.copy()
        out.points = moved
        normals = _normals_names(ds)
        for name in normals:
            out.point_data[name] = deformation.transform_normals(
                before, np.asarray(ds.point_data[name], dtype=np.float64),
                inverse=args.inverse).astype(np.asarray(ds.point_data[name]).dtype)
        report["normals_transformed"] = normals
        if args.strict and inverted:
            _report_inverted(args, inverted)
            info(args, f"--strict: not written ({args.output})")
            report.update(points=n_points, outside=n_outside, written=False,
                          inverted_cells={k: v[:100] for k, v in inverted.items()})
            if args.json:
                dump_json(report)
            return 1
        if out_suffix in _POINT_OUT and not (out_suffix == ".vtp" and
                                             type(out).__name__ == "PolyData"):
            from hexmap.io import write_points
            write_points(args.output, moved, {k: np.asarray(v) for k, v in
                                              ds.point_data.items()}, protect=inputs)
        else:
            write_object(args.output, out, protect=inputs)
        before_ds, after_ds = ds, out
    t_map = time.perf_counter() - t1
    if args.plot:
        if before_ds is None:
            import pyvista as pv

            from hexmap.io import read_points
            before_ds = pv.PolyData(read_points(args.object))
            after_ds = pv.PolyData(read_points(args.output))
        plot(args.plot, before_ds, after_ds, src, dst, inverse=args.inverse, protect=inputs)
    report.update(points=n_points, outside=n_outside, written=True,
                  n_inverted_cells={k: len(v) for k, v in inverted.items()},
                  inverted_cells={k: v[:100] for k, v in inverted.items()},
                  seconds={"lattices": t_setup, "deform_and_io": t_map})
    if args.json:
        dump_json(report)
    if inverted:
        _report_inverted(args, inverted)
    jump = max(deformation.face_mismatch.values())
    if jump > MISMATCH_NOTE:
        info(args, f"note: the lattices' weights disagree across shared faces by up to {jump:.1e} "
                   "(log): the deformation jumps slightly across lattice faces; plane "
                   "lattices (hexmap lattice) have none")
    info(args, f"deformed {n_points - n_outside} of {n_points} points ({direction})"
               + (f"; {n_outside} outside the lattice, kept in place" if n_outside else "")
               + f" in {t_map:.3f} s (lattices {t_setup:.3f} s); wrote {args.output}"
               + (f" and {args.plot}" if args.plot else ""))
    return 1 if n_outside or inverted else 0


def _normals_names(ds):
    """Point arrays holding surface normals: the active normals and arrays named
    ``Normals``/``normals`` with 3 components.  They are transformed by ``J^-T``, not
    copied (a copied normal would be wrong on the deformed surface)."""
    names = {ds.point_data.active_normals_name} if getattr(
        ds.point_data, "active_normals_name", None) else set()
    names |= {n for n in ds.point_data.keys() if n.lower() == "normals"}
    return sorted(n for n in names if n in ds.point_data.keys() and
                  np.asarray(ds.point_data[n]).shape == (ds.n_points, 3))


def _report_inverted(args, inverted):
    for name, ids in inverted.items():
        info(args, f"warning: {len(ids)} {name} cell(s) inverted by the deformation (first "
                   f"ids: {ids[:10].tolist()}); use a finer lattice or a smaller edit")


def _stream_points(args, step, inputs):
    """Deform a .csv/.npy point cloud chunk by chunk; returns (points, outside)."""
    from hexmap.errors import InvalidArgumentError
    from hexmap.io import PointsWriter, iter_points
    _, chunks = iter_points(args.object, args.chunk_size)
    total = outside = 0
    with PointsWriter(args.output, protect=inputs) as out:
        for pts in chunks:
            part = {}
            moved = step(pts, outside="keep", report=part)
            if args.outside == "error" and part["outside"]:
                first = int(np.flatnonzero(part["cell_ids"] < 0)[0])
                raise InvalidArgumentError(
                    f"point {total + first} {pts[first].tolist()} is outside the lattice; use "
                    "--outside keep to leave such points where they are, or a larger lattice "
                    "(hexmap lattice --padding).")
            out.write(moved)
            total += part["points"]
            outside += part["outside"]
    return total, outside


def plot(path, before, after, src, dst, inverse=False, protect=(), window_size=(1600, 800)):
    """Render the object and the lattice before (left) and after (right), off-screen."""
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkLogger

    from hexmap.io import atomic_output, to_pyvista

    pv.OFF_SCREEN = True
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
    if inverse:
        src, dst = dst, src
    pl = pv.Plotter(off_screen=True, shape=(1, 2), window_size=list(window_size))

    def draw(ds, lattice, title):
        pl.set_background("white")
        grid = to_pyvista(lattice, other_cells="drop")
        grid.point_data.clear()
        grid.cell_data.clear()
        pl.add_mesh(grid.extract_all_edges(), color="steelblue", line_width=1.5)
        pl.add_mesh(pv.PolyData(grid.points), color="navy", point_size=7,
                    render_points_as_spheres=True)
        shown = ds.copy(deep=False)
        shown.point_data.clear()
        shown.cell_data.clear()
        if ds.n_cells == 0 or isinstance(ds, pv.PolyData) and ds.faces.size == 0:
            pts = np.asarray(ds.points)
            step = max(1, len(pts) // PLOT_POINTS)        # the same subset before and after
            pl.add_mesh(pv.PolyData(pts[::step]), color="darkorange", point_size=3)
        else:
            if not isinstance(shown, pv.PolyData):
                shown = shown.extract_surface(algorithm="dataset_surface")
            coarse = not isinstance(ds, pv.PolyData) and ds.n_cells < 20_000  # volume cells
            pl.add_mesh(shown, color="orange", smooth_shading=not coarse, show_edges=coarse,
                        edge_color="saddlebrown", line_width=0.5)
        pl.add_text(title, position="upper_left", font_size=12, color="black")
        pl.view_isometric()

    pl.subplot(0, 0)
    draw(before, src, "before")
    pl.subplot(0, 1)
    draw(after, dst, "after" + (" (inverse)" if inverse else ""))
    pl.link_views()
    with atomic_output(path, protect=protect) as tmp:
        pl.screenshot(str(tmp))
    pl.close()

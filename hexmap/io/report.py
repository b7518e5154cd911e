"""The files of a :class:`hexmap.CheckReport` (what ``hexmap check -o/--plot`` writes).

- :func:`write_faces`: unique faces with per-face arrays (``.vtp``);
- :func:`write_check`: the hexahedra with the report's per-cell arrays (status, warp,
  margins, quality, ...) and, beside them, the unique faces as quads with the per-face
  arrays (:func:`faces_path`), for ParaView;
- :func:`plot_check`: an off-screen picture, problem cells and nonplanar faces highlighted.
"""

import os

import numpy as np

#: Legend label of each status code (``hexmap.cell.reference`` codes).
STATUS_LABELS = {0: "Configuration 1", 1: "nonplanar", 2: "nonconvex", 3: "inverted",
                 4: "degenerate"}


def faces_path(output):
    """The faces file written beside ``-o OUT``: ``OUT`` without extension + ``_faces.vtp``."""
    return os.path.splitext(output)[0] + "_faces.vtp"


def write_check(output, mesh, report, protect=()):
    """``output``: the hexahedra with :meth:`CheckReport.cell_arrays` and ``file_cell_id``
    (each one's id in the input file); ``faces_path(output)``:
    the unique faces as quads with :meth:`CheckReport.face_arrays` (both atomic)."""
    from hexmap.mesh.mesh import Mesh

    from . import write

    cell_data = dict(mesh.cell_data)
    cell_data.update(report.cell_arrays())
    # the hexahedra are written alone: each one's id in the input file (what cell0/cell1 of
    # the faces and the printed report name), as ParaView shows it there
    cell_data["file_cell_id"] = mesh.file_ids
    out = Mesh(mesh.points, mesh.cells, point_data=mesh.point_data, cell_data=cell_data,
               structured_shape=mesh.structured_shape, source=mesh.source)
    write(output, out, other_cells="drop", overwrite_protect=list(protect))
    write_faces(faces_path(output), mesh.points, report.faces.faces, report.face_arrays(),
                protect=protect)


def write_faces(path, points, faces, face_arrays, protect=()):
    """Quadrilateral ``faces (f, 4)`` over ``points (p, 3)`` as a ``.vtp`` with one cell
    array per entry of ``face_arrays`` (atomic; never over ``protect``)."""
    import pyvista as pv

    from . import atomic_output

    quads = np.hstack([np.full((len(faces), 1), 4), faces]).ravel()
    poly = pv.PolyData(points, faces=quads)
    for name, arr in face_arrays.items():
        poly.cell_data[name] = np.asarray(arr)
    with atomic_output(path, protect=list(protect)) as tmp:
        poly.save(str(tmp))


def plot_check(path, mesh, report, window_size=(1200, 900)):
    """Render ``mesh`` off-screen to ``path``: translucent grey outer surface, problem
    cells in red (colour per status), nonplanar faces coloured by log10 relative warp."""
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkLogger

    from . import atomic_output, to_pyvista

    pv.OFF_SCREEN = True
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)   # no "bad X server" warning
    grid = to_pyvista(mesh, other_cells="drop")
    grid.cell_data.clear()
    grid.point_data.clear()
    status = np.asarray(report.status)
    pl = pv.Plotter(off_screen=True, window_size=list(window_size))
    pl.set_background("white")
    try:
        surface = grid.extract_surface(algorithm="dataset_surface")
    except TypeError:                              # pyvista without the keyword
        surface = grid.extract_surface()
    clean = not np.any(status != 0)
    # A clean mesh is drawn solid (nothing to see through to); otherwise translucent, so
    # the problem cells inside show.
    pl.add_mesh(surface, color="lightsteelblue", opacity=0.85 if clean else 0.18,
                show_edges=True, edge_color="dimgray" if clean else "gray",
                line_width=1.0 if clean else 0.5)
    legend = [[f"mesh surface ({report.n_cells} cells)", "steelblue"]]
    colors = {1: "darkorange", 2: "purple", 3: "red", 4: "black"}
    for code, color in colors.items():
        ids = np.flatnonzero(status == code)
        if ids.size:
            pl.add_mesh(grid.extract_cells(ids), color=color, opacity=0.55, show_edges=True,
                        edge_color="black")
            legend.append([f"{STATUS_LABELS[code]} cells ({ids.size})", color])
    bad_faces = np.flatnonzero(report.face_status == 1)
    if bad_faces.size:
        faces = report.faces.faces[bad_faces]
        poly = pv.PolyData(mesh.points, faces=np.hstack([np.full((len(faces), 1), 4),
                                                         faces]).ravel())
        poly.cell_data["log10 relative warp"] = np.log10(report.face_warp[bad_faces])
        pl.add_mesh(poly, scalars="log10 relative warp", cmap="plasma", show_edges=True,
                    scalar_bar_args={"title": "log10 relative warp", "color": "black",
                                     "vertical": True, "position_x": 0.86,
                                     "position_y": 0.25})
        legend.append([f"nonplanar faces ({bad_faces.size}), by warp", "mediumvioletred"])
    n_ok = int(np.count_nonzero(status == 0))
    verdict = "OK" if report.ok else "problems found"
    title = (f"{os.path.basename(str(mesh.source or ''))}: {n_ok}/{report.n_cells} cells in "
             f"Configuration 1, {bad_faces.size} nonplanar faces ({verdict})")
    pl.add_text(title, position="upper_left", font_size=12, color="black")
    pl.add_legend(labels=legend, bcolor="white", border=True,
                  size=(0.34, 0.045 * len(legend)), loc="lower left", face="rectangle")
    pl.view_isometric()
    pl.camera.zoom(0.9)
    with atomic_output(path) as tmp:
        pl.screenshot(str(tmp))
    pl.close()


def plot_planarize(path, points_before, points_after, faces, boundary, warp_before, warp_after,
                   drift_rel, name="", window_size=(1800, 680)):
    """Render a planarize result off-screen to ``path``: three views of the boundary, the
    input's faces and the result's coloured by log10 relative warp (one colour scale), and
    the result coloured by each boundary point's drift from the input boundary surface
    (relative to the bounding-box diagonal), the input's outline drawn over it."""
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkLogger

    from . import atomic_output

    pv.OFF_SCREEN = True
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
    bf = np.asarray(faces)[np.asarray(boundary)]
    quads = np.hstack([np.full((len(bf), 1), 4), bf]).ravel()
    floor = 1e-16
    lw = [np.log10(np.maximum(np.nan_to_num(np.asarray(w)[np.asarray(boundary)], nan=1.0),
                              floor)) for w in (warp_before, warp_after)]
    hi = float(np.ceil(max(lw[0].max(initial=-15), lw[1].max(initial=-15))))
    clim = (np.log10(floor), max(hi, -1.0))
    pl = pv.Plotter(off_screen=True, shape=(1, 3), window_size=list(window_size), border=False)
    bar = {"color": "black", "vertical": False, "position_x": 0.15, "position_y": 0.04,
           "width": 0.7, "height": 0.07, "title_font_size": 16, "label_font_size": 14,
           "n_labels": 5, "fmt": "%.0f"}
    titles = [f"{name + ': ' if name else ''}input, max warp "
              f"{np.nanmax(warp_before, initial=0):.1e}",
              f"planarized, max warp {np.nanmax(warp_after, initial=0):.1e}"]
    for k, w in enumerate((warp_before, warp_after)):
        inner = np.nanmax(np.asarray(w)[~np.asarray(boundary)], initial=0)
        # a warp worth seeing (beyond round-off) that this boundary view cannot show
        if inner > max(np.nanmax(np.asarray(w)[np.asarray(boundary)], initial=0), 1e-12):
            titles[k] += "\n(on an interior face, not drawn; boundary faces shown)"
    for col, (pts, w, title) in enumerate(zip((points_before, points_after), lw, titles)):
        pl.subplot(0, col)
        pl.set_background("white")
        poly = pv.PolyData(np.asarray(pts, dtype=np.float64), faces=quads)
        poly.cell_data["log10 relative warp (boundary faces)"] = w
        pl.add_mesh(poly, scalars="log10 relative warp (boundary faces)", cmap="plasma",
                    clim=clim, show_edges=True, edge_color="black", line_width=0.6,
                    scalar_bar_args=dict(bar))
        pl.add_text(title, position="upper_left", font_size=11, color="black")
        pl.view_isometric()
        pl.camera.zoom(0.85)
    pl.subplot(0, 2)
    pl.set_background("white")
    poly = pv.PolyData(np.asarray(points_after, dtype=np.float64), faces=quads)
    drift = np.nan_to_num(np.asarray(drift_rel, dtype=np.float64), nan=0.0)
    poly.point_data["boundary drift / bbox diagonal"] = drift
    top = float(drift.max(initial=0.0))
    pl.add_mesh(poly, scalars="boundary drift / bbox diagonal", cmap="viridis",
                clim=(0.0, top if top > 0 else 1.0), show_edges=True, edge_color="black",
                line_width=0.6, scalar_bar_args={**bar, "fmt": "%.1e"})
    outline = pv.PolyData(np.asarray(points_before, dtype=np.float64), faces=quads)
    pl.add_mesh(outline.extract_feature_edges(boundary_edges=True, feature_edges=True,
                                              manifold_edges=False, non_manifold_edges=False,
                                              feature_angle=30),
                color="red", line_width=2.0, label="input feature edges")
    pl.add_text(f"planarized: boundary drift, max {top:.1e} of the diagonal\n(red: the input's "
                "feature edges)", position="upper_left", font_size=11, color="black")
    pl.view_isometric()
    pl.camera.zoom(0.85)
    pl.link_views()
    with atomic_output(path) as tmp:
        pl.screenshot(str(tmp))
    pl.close()

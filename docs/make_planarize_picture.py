"""Render docs/images/planarize_before_after.png: a twisted, perturbed block before and after
``hexmap.planarize``, faces coloured by log10 of their relative warp (off-screen pyvista).

Run: python docs/make_planarize_picture.py
"""

from pathlib import Path

import numpy as np

import hexmap
from hexmap.cell.geometry import quad_warps
from hexmap.mesh.grid import grid_cells, grid_points

OUT = Path(__file__).parent / "images" / "planarize_before_after.png"


def twisted_block(shape=(6, 6, 6), twist=0.6, amp=0.03, seed=0):
    rng = np.random.default_rng(seed)
    pts = grid_points(shape)
    pts = pts + amp / max(shape) * rng.standard_normal(pts.shape)
    a = twist * pts[:, 2]
    x, y = pts[:, 0] - 0.5, pts[:, 1] - 0.5
    pts = np.stack([np.cos(a) * x - np.sin(a) * y + 0.5, np.sin(a) * x + np.cos(a) * y + 0.5,
                    pts[:, 2]], axis=1)
    return hexmap.Mesh(pts, grid_cells(shape))


def _surface(pv, points, faces):
    b = faces.faces[faces.boundary]
    poly = pv.PolyData(points, faces=np.hstack([np.full((len(b), 1), 4), b]).ravel())
    warp = quad_warps(points[b])[1]
    poly.cell_data["log10 relative warp"] = np.log10(np.maximum(warp, 1e-17))
    return poly


def main():
    import pyvista as pv
    pv.OFF_SCREEN = True
    mesh = twisted_block()
    res = hexmap.planarize(mesh)
    faces = res.faces
    pl = pv.Plotter(off_screen=True, shape=(1, 2), window_size=(1400, 700))
    for col, (points, title) in enumerate([
            (mesh.points, f"input: max relative warp {np.nanmax(res.warp_before):.1e}"),
            (res.mesh.points, f"planarized: max relative warp {np.nanmax(res.warp_after):.1e}")]):
        pl.subplot(0, col)
        pl.set_background("white")
        pl.add_mesh(_surface(pv, points, faces), scalars="log10 relative warp", cmap="plasma",
                    clim=(-16, -1), show_edges=True, edge_color="black",
                    scalar_bar_args={"title": "log10 relative warp", "color": "black"})
        pl.add_text(title, font_size=11, color="black")
        pl.view_isometric()
    OUT.parent.mkdir(exist_ok=True)
    pl.screenshot(str(OUT))
    pl.close()
    print(f"wrote {OUT}; ok={res.ok}, max displacement "
          f"{res.to_dict()['max_displacement_rel']:.2e} of the diagonal")


if __name__ == "__main__":
    main()

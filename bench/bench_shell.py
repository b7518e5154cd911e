"""Benchmark: exact location on a cubed-sphere shell (Theorem 3) vs a Theorem 2 mesh of the
same size and vs pyvista ``find_containing_cell``, same run.  Run by hand (not a test)::

    python bench/bench_shell.py                      # 96,000-cell shell, 1e6 points
    python bench/bench_shell.py --n 20 --layers 5 --points 200000    # quicker

- shell: ``hexmap.meshing.shell.cubed_sphere(n, layers)`` (equiangular), every cell in
  Configuration 2, conforming Theorem 3 weights; points uniform in the ball of the outer
  radius.  Oracle: the side faces are planes through the centre, so a point's panel and
  grid cell (i, j) follow exactly from its direction; among the ``layers`` cells of that
  column the oracle takes the one whose own closed-form inverse lands in [0, 1]^3 and
  maps back (hexmap.cell.maps, numpy).  Points within 1e-9 of a face are not scored.
- Theorem 2 peer of the same size: a projective grid with about as many cells.
- VTK: pyvista's ``find_containing_cell`` on the same shell (linear hexahedra: VTK's
  trilinear map, which differs from the rational cells near the curved faces); counted:
  points it puts in a different cell from the exact answer.

Printed: medians of --repeats, the Theorem 3 / Theorem 2 ratio (target: within 2x) on
points inside both meshes (the shell's points then uniform in the shell itself, not the
ball), and the hexmap / VTK ratio on the ball's points.
"""

import argparse
import statistics
import time

import numpy as np

import hexmap
from hexmap.meshing.samples import projective_grid
from hexmap.meshing.shell import cubed_sphere


def timed(fn, repeats):
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        runs.append(time.perf_counter() - t)
    return statistics.median(runs), runs, out


def column_oracle(mesh, loc, pts, n, layers):
    """Exact cell of each point from its direction (panel, i, j) and the column's inverses."""
    x = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    k = len(pts)
    axis = np.argmax(np.abs(x), axis=1)
    sign = np.sign(x[np.arange(k), axis])
    # Panel numbering and (a, b) axes as in cubed_sphere: +x, -x, +y, -y, +z, -z.
    panel = 2 * axis + (sign < 0)
    ab = {0: (1, 2), 1: (2, 1), 2: (2, 0), 3: (0, 2), 4: (0, 1), 5: (1, 0)}
    best = np.full(k, -1)
    near = np.zeros(k, dtype=bool)
    for p in range(6):
        rows = np.flatnonzero(panel == p)
        a_ax, b_ax = ab[p]
        main = x[rows, p // 2]
        ga, gb = x[rows, a_ax] / np.abs(main), x[rows, b_ax] / np.abs(main)
        fa = (np.arctan(ga) / (np.pi / 4) + 1) / 2 * n            # equiangular grid coords
        fb = (np.arctan(gb) / (np.pi / 4) + 1) / 2 * n
        i = np.clip(np.floor(fa).astype(int), 0, n - 1)
        j = np.clip(np.floor(fb).astype(int), 0, n - 1)
        near[rows] |= (np.abs(fa - np.round(fa)) < 1e-9) | (np.abs(fb - np.round(fb)) < 1e-9)
        for L in range(layers):
            c = (p * layers + L) * n * n + i * n + j
            stu = loc.maps.inverse(pts[rows], c)
            ok = (stu >= -1e-9).all(axis=1) & (stu <= 1 + 1e-9).all(axis=1)
            back = loc.maps.forward(np.clip(np.nan_to_num(stu), 0, 1), c)
            ok &= np.linalg.norm(back - pts[rows], axis=1) <= 1e-9 * loc.maps.size[c]
            edge = ok & ((stu[:, 2] < 1e-9) | (stu[:, 2] > 1 - 1e-9))
            near[rows] |= edge
            best[rows] = np.where((best[rows] < 0) & ok, c, best[rows])
    return best, near


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=40, help="cells per cube-face edge")
    ap.add_argument("--layers", type=int, default=10)
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--weights", choices=("conforming", "closest"), default="conforming",
                    help="Theorem 3 weights (conforming: shared curved faces agree)")
    args = ap.parse_args()
    n, layers = args.n, args.layers
    rng = np.random.default_rng(0)
    shell = cubed_sphere(n, layers, 0.5, 1.0)
    t = time.perf_counter()
    res = hexmap.assign_weights(shell, theorem="auto", strategy=args.weights)
    t_w = time.perf_counter() - t
    _, mismatch = hexmap.mesh.conforming.face_mismatches(shell.cells, res.weights,
                                                         faces=shell.faces)
    print(f"shell: {shell.n_cells} cells (n={n}, layers={layers}); theorem 3: "
          f"{int((res.theorem == 3).sum())}; {args.weights} weights {t_w:.2f} s, max face "
          f"mismatch {np.nanmax(mismatch):.1e}")
    d = rng.standard_normal((args.points, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = d * rng.uniform(0, 1, (args.points, 1)) ** (1 / 3)
    t_build, _, loc = timed(lambda: hexmap.Locator(shell, weights=res.weights), 1)
    loc.locate(pts[:1000])                                  # kernels loaded
    t3, runs3, out = timed(lambda: loc.locate(pts), args.repeats)
    print(f"hexmap Theorem 3 locate: median {t3:.3f} s runs {[round(r, 3) for r in runs3]} "
          f"({args.points / t3 / 1e6:.2f} Mpts/s); build {t_build:.2f} s; found "
          f"{int((out.cell_ids >= 0).sum())}")
    m = max(1, round((shell.n_cells) ** (1 / 3)))
    grid, h = projective_grid((m, m, m), seed=0)
    loc2 = hexmap.Locator(grid)
    from hexmap.meshing.samples import apply_homography
    q = apply_homography(h, rng.uniform(0, 1, (args.points, 3)))
    loc2.locate(q[:1000])
    t2, runs2, _ = timed(lambda: loc2.locate(q), args.repeats)
    print(f"hexmap Theorem 2 locate ({grid.n_cells} cells): median {t2:.3f} s runs "
          f"{[round(r, 3) for r in runs2]}")
    # the ratio on points inside both meshes: the ball's points include the hole (1/8 of
    # them), which cost a Locator less than points in cells, and the grid's are all inside
    inner = (0.125 + 0.875 * rng.uniform(0, 1, (args.points, 1))) ** (1 / 3)
    in_shell = d * inner
    t3s, runs3s, _ = timed(lambda: loc.locate(in_shell), args.repeats)
    print(f"hexmap Theorem 3 locate, points uniform in the shell itself: median {t3s:.3f} s "
          f"runs {[round(r, 3) for r in runs3s]}")
    print(f"RATIO Theorem 3 / Theorem 2 time = {t3s / t2:.2f} (target <= 2; inside points on "
          f"both; {t3 / t2:.2f} with the ball's points)")
    k = min(args.points, 200_000)
    want, near = column_oracle(shell, loc, pts[:k], n, layers)
    score = ~near
    wrong = int((out.cell_ids[:k][score] != want[score]).sum())
    print(f"vs column oracle on {int(score.sum())} points: misplaced {wrong}")
    import pyvista as pv
    grid_vtk = hexmap.io.to_pyvista(shell)
    grid_vtk.find_containing_cell(pts[:1000])
    tv, runsv, vtk_ids = timed(lambda: grid_vtk.find_containing_cell(pts), args.repeats)
    vtk_ids = np.asarray(vtk_ids)
    differ = int((vtk_ids[:k][score] != want[score]).sum())
    print(f"pyvista find_containing_cell: median {tv:.3f} s runs {[round(r, 3) for r in runsv]}; "
          f"cells different from the exact answer: {differ} of {int(score.sum())} "
          f"(pyvista {pv.__version__})")
    print(f"RATIO locate throughput hexmap / VTK = {tv / t3:.1f}x")


if __name__ == "__main__":
    main()

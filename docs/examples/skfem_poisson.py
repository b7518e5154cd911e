"""Solve a Poisson problem with scikit-fem on a hex mesh, evaluate it with hexmap.

The mesh is a projective image of a box grid: its faces are planar and its cells convex
(Configuration 1), but they are not parallelepipeds, so locating points needs a real
inverse.  scikit-fem solves ``-laplace(u) = 1`` with ``u = 0`` on the boundary with Q1
(trilinear) elements; hexmap then evaluates ``u`` at many points with
``coords="trilinear"`` (the coordinates Q1 elements use: Newton started from hexmap's exact
birational solution in the right cell), and the result is compared with scikit-fem's own
interpolator (``basis.probes``) on a subset.

Run: ``python docs/examples/skfem_poisson.py`` (needs scikit-fem).
"""

import time

import numpy as np
import skfem
from skfem.models.poisson import laplace, unit_load

import hexmap
from hexmap.meshing.samples import apply_homography, random_homography

def solve_poisson(n, homography):
    """Q1 solution on the image of an n^3 grid of the unit cube: (skfem mesh, basis, u)."""
    grid = skfem.MeshHex.init_tensor(*[np.linspace(0.0, 1.0, n + 1)] * 3)
    mesh = skfem.MeshHex(apply_homography(homography, grid.p.T).T, grid.t)
    basis = skfem.Basis(mesh, skfem.ElementHex1())
    a, b = laplace.assemble(basis), unit_load.assemble(basis)
    u = skfem.solve(*skfem.condense(a, b, D=mesh.boundary_nodes()))
    return mesh, basis, u


def main(n=6, n_points=10_000, n_check=200, seed=0):
    """Returns a dict: sizes, timings, and the largest difference to scikit-fem."""
    rng = np.random.default_rng(seed)
    h = random_homography(rng, strength=0.3)
    sk_mesh, basis, u = solve_poisson(n, h)

    # The same mesh for hexmap (corners reordered to VTK's), with the nodal values of u.
    mesh = hexmap.io.from_skfem(sk_mesh, point_data={"u": u[basis.nodal_dofs[0]]})
    points = apply_homography(h, rng.uniform(size=(n_points, 3)))

    t0 = time.perf_counter()
    values = hexmap.sample(mesh, points, coords="trilinear")["u"]
    t_hexmap = time.perf_counter() - t0

    t0 = time.perf_counter()
    reference = basis.probes(points[:n_check].T) @ u
    t_skfem = time.perf_counter() - t0

    return {"cells": mesh.n_cells, "points": n_points, "checked": n_check,
            "max_abs_difference": float(np.abs(values[:n_check] - reference).max()),
            "hexmap_seconds": t_hexmap, "skfem_seconds_for_checked": t_skfem,
            "speedup_per_point": (t_skfem / n_check) / (t_hexmap / n_points)}


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key}: {value}")

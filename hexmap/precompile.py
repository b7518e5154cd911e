"""Compile hexmap's numba kernels into numba's on-disk cache now, not at their first call.

    python -m hexmap.precompile [--quiet]

After an install or an upgrade each kernel is compiled at its first call: 1-100 s each,
about 5 minutes of CPU for all of them on a 2-core machine (the CLI says so in one line
when a verb is about to).  This runs every verb's kernels once, on small built-in meshes and
with the argument types the library passes them (read-only input arrays, the Locator's
strided rows), so that later processes only load them: a step of a Docker image build, or
of a CI job before its tests.  Cached kernels are loaded, not compiled again, so running it
twice costs a few seconds.  The steps run in the order jobs need the kernels (the build
and the locate first: the test suite runs this beside itself, and its first tests locate;
the nearest-cell search, the heaviest, after the classification), each step in its own
``try``: a failure is reported and the rest still run.  Exit code 0, or 1 when a step failed.
"""

import sys
import time

import numpy as np


def _meshes():
    from hexmap.mesh.mesh import Mesh
    from hexmap.meshing.samples import box_grid, projective_grid
    mesh, _ = projective_grid((6, 5, 4), seed=3)
    grid = box_grid((3, 3, 3))
    # A second, far copy of a grid makes the index hash a level (its sparse path).
    far = Mesh(np.concatenate([grid.points, grid.points + 1e3]),
               np.concatenate([grid.cells, grid.cells + grid.n_points]))
    pts = grid.points.copy()
    inner = (pts > 1e-9).all(axis=1) & (pts < 1 - 1e-9).all(axis=1)
    pts[inner] += np.random.default_rng(1).normal(scale=0.03, size=pts[inner].shape)
    warped = Mesh(pts, grid.cells)                          # trilinear-fallback cells
    return mesh, far, warped


def _points(mesh, k, spread=0.2, seed=0):
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    return np.random.default_rng(seed).uniform(lo - spread * (hi - lo), hi + spread * (hi - lo),
                                               (k, 3))


def _readonly(mesh):
    """The mesh as a file read gives it: read-only arrays."""
    from hexmap.mesh.mesh import Mesh
    points, cells = mesh.points.copy(), mesh.cells.copy()
    points.flags.writeable = cells.flags.writeable = False
    return Mesh(points, cells, point_data={"f": points @ np.array([1.0, -2.0, 0.5])},
                cell_data={"c": np.arange(len(cells), dtype=np.float64)})


def steps():
    """``(name, function)`` of each precompile step, in the order jobs need them: the
    Locator's build and inside location first (every locate, transfer, pull/push, deform),
    the nearest-cell search (the heaviest, ~100 s of CPU) after the classification."""
    import hexmap
    from hexmap.query.locator import SERIAL_POINTS, Locator

    def nearest():
        mesh, _, warped = _meshes()
        for m in (mesh, warped):
            loc = Locator(_readonly(m), engine="numba")
            loc.locate(_points(m, 2000, 1.0), outside="nearest")
        # the tolerance margins' kernel, which runs from COMPILED_MIN_CELLS planes on (the
        # nearest tree of a large mesh, its Theorem 3 and fallback cells)
        from hexmap.cell.geometry import COMPILED_MIN_CELLS
        from hexmap.query.index import tolerance_margins
        reps = COMPILED_MIN_CELLS // loc.n_cells + 1
        tolerance_margins(np.tile(loc.planes, (reps, 1, 1)), np.tile(loc.eps, reps))

    def locate():
        mesh, far, warped = _meshes()
        for m in (mesh, far, warped):
            loc = Locator(_readonly(m), engine="numba")
            loc.locate(_points(m, 4 * SERIAL_POINTS))
            loc.locate(_points(m, 5))
            loc.locate(_points(m, 4 * SERIAL_POINTS), coords="trilinear")
        # the sizes of trilinear coordinates on COMPILED_MIN_CELLS cells or more (numpy's
        # classification below), with the signature Locator.size passes
        from hexmap._validation import kernel_array
        from hexmap.query._near_kernels import cell_sizes_local
        cell_sizes_local(kernel_array(loc.corners, np.float64), np.empty(loc.n_cells))
        # the cells' internal order (meshes of ORDER_MIN_CELLS cells or more) and its kernel
        loc = Locator(_readonly(mesh), engine="numba", _order=True)
        loc.locate(_points(mesh, 4 * SERIAL_POINTS))
        loc.locate(_points(mesh, 5))

    def transfer():
        mesh, _, _ = _meshes()
        source = _readonly(mesh)
        loc = Locator(source, engine="numba")
        for k in (5, 4 * SERIAL_POINTS):
            hexmap.sample(source, _points(mesh, k), locator=loc)

    def cells():
        from hexmap.cell.deviation import trilinear_distances
        from hexmap.cell.geometry import classify_compiled
        from hexmap.cell.weights import corner_determinants
        from hexmap.mesh.duplicates import close_groups
        mesh = _readonly(_meshes()[0])
        classify_compiled(mesh.points, mesh.cells)
        classify_compiled(mesh.points, mesh.cells, margins=False, planes=True)
        corner_determinants(mesh, compiled=True)
        w = hexmap.hexahedral_weights(mesh.corners).weights
        from hexmap.cell.weights import compiled_weights
        compiled_weights(mesh.points, mesh.cells,                # the path of >= 20000 cells
                         classify_compiled(mesh.points, mesh.cells, margins=False).config1)
        trilinear_distances(mesh, w, engine="numba")
        from hexmap.io import bezier
        big = np.concatenate([mesh.cells] * (bezier.COMPILED_MIN_CORNERS // mesh.cells.size + 1))
        bezier.share_points(big, np.ones(big.shape))          # the compiled twin's size
        close_groups(np.concatenate([mesh.points, mesh.points + 1e-13]), 1e-9)
        # the face keys of unique_faces on COMPILED_MIN_CELLS cells or more
        from hexmap._validation import kernel_array
        from hexmap.mesh._face_kernels import face_keys
        m = 6 * mesh.n_cells
        face_keys(kernel_array(mesh.cells, np.int64), int(mesh.cells.max()) + 1,
                  np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64),
                  np.empty(m, dtype=bool))

    def deform():
        from hexmap.meshing.samples import box_grid
        from hexmap.query.deform import deform as ffd
        lattice = box_grid((3, 3, 3))
        moved = hexmap.Mesh(lattice.points * [1.0, 1.1, 0.9] + 0.05 * lattice.points ** 2,
                            lattice.cells)
        pts = np.random.default_rng(2).uniform(0.05, 0.95, (4 * SERIAL_POINTS, 3))
        ffd(pts, lattice, moved)
        ffd(pts[:5], lattice, moved, inverse=True)

    return [("locate", locate), ("transfer", transfer), ("cells", cells),
            ("nearest", nearest), ("deform", deform)]


def main(argv=None):
    import argparse
    parser = argparse.ArgumentParser(
        prog="python -m hexmap.precompile",
        description="Compile every hexmap numba kernel into numba's on-disk cache now "
                    "(about 5 minutes of CPU from an empty cache, a few seconds when "
                    "cached), so that later processes only load them.",
        epilog="Exit code 0, or 1 when a step failed (the others still run).")
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="print only failures (stderr)")
    # an unknown argument or --help exits here, before any compiling (--help started the
    # whole five-minute compile)
    quiet = parser.parse_args(sys.argv[1:] if argv is None else argv).quiet
    # Every kernel taken as ready, so that the library's defaults choose the compiled path
    # (on first use they would take numpy below COLD_CELLS cells and compile nothing).
    import os

    from hexmap._kernel_cache import FORCE_ENV
    before = os.environ.get(FORCE_ENV)
    os.environ[FORCE_ENV] = "1"
    try:
        return _run_steps(quiet)
    finally:
        if before is None:
            os.environ.pop(FORCE_ENV, None)
        else:
            os.environ[FORCE_ENV] = before


def _run_steps(quiet):
    failed = 0
    t_all = time.perf_counter()
    for name, fn in steps():
        t = time.perf_counter()
        try:
            fn()
        except Exception as exc:          # noqa: BLE001 - report it, go on with the others
            failed += 1
            print(f"hexmap.precompile: {name} failed: {type(exc).__name__}: {exc}",
                  file=sys.stderr)
            continue
        if not quiet:
            print(f"hexmap.precompile: {name} kernels ready in {time.perf_counter() - t:.1f} s",
                  file=sys.stderr)
    if not quiet:
        print(f"hexmap.precompile: done in {time.perf_counter() - t_all:.1f} s", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

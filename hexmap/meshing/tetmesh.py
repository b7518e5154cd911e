"""Hex meshes that are birational by construction: surface -> tets (fTetWild) -> hexahedra.

Pipeline: read and check a closed triangle surface, tetrahedralize it with fTetWild
(through ``pytetwild``), split every tetrahedron into 4 hexahedra
(:func:`hexmap.meshing.tetsplit.tets_to_hexes`).  Every output cell has exactly planar faces and is
convex, i.e. in Configuration 1, so Theorem 2 weights exist for all of them.

An existing volume mesh (``.vtu``, ``.vtk``, ``.msh``, anything ``pyvista.read`` opens) can
be used instead of a surface: tetrahedra are split into 4 hexahedra, wedges into 3 tets and
pyramids into 2 first (minimal-vertex-index rule, conforming), hexahedra are kept as they
are (:func:`hexmap.meshing.tetsplit.cells_to_hexes`).  Other cell types are refused.

Determinism
-----------
fTetWild's output is **not deterministic**: two runs on the same input, even with one
thread, give different meshes (different point and cell counts).  ``pytetwild`` exposes no
seed.  To reproduce a result, keep the tet mesh (``tets_out=``) or the hex mesh written
the first time; meshing an existing tet mesh is deterministic.

fTetWild writes ``__tracked_surface.stl`` into the current working directory; this module
runs it inside a temporary directory and restores the working directory afterwards.
"""

import contextlib
import os
import tempfile
import time
import warnings
from typing import NamedTuple

import numpy as np

from hexmap import io
from hexmap.errors import (
    InvalidArgumentError,
    InvalidMeshError,
    MissingDependencyError,
)
from hexmap.mesh.mesh import Mesh

from .tetsplit import cells_to_hexes, positively_oriented, tets_to_hexes


class SurfaceWarning(UserWarning):
    """The input surface is open or non-manifold; fTetWild meshes it anyway (best effort)."""


class SurfaceReport(NamedTuple):
    """What :func:`check_surface` found.

    Attributes
    ----------
    n_points, n_faces : int
        Size of the surface.
    n_open_edges : int
        Edges used by one triangle.
    n_nonmanifold_edges : int
        Edges used by three or more.
    n_degenerate_faces : int
        Triangles of (relative) zero area.
    diagonal : float
        The bounding-box diagonal (the length the relative tests refer to).
    """

    n_points: int
    n_faces: int
    n_open_edges: int
    n_nonmanifold_edges: int
    n_degenerate_faces: int
    diagonal: float

    @property
    def closed(self):
        return self.n_open_edges == 0 and self.n_nonmanifold_edges == 0


class MeshingResult(NamedTuple):
    """Result of :func:`surface_to_hexes` / :func:`volume_to_hexes`.

    Attributes
    ----------
    mesh : Mesh
        The hexahedral mesh (cell data ``source_cell``: the tet or input cell each
        hexahedron comes from).
    tet_points : (p, 3) float
    tet_cells : (m, 4) int
        The tetrahedra that were split.
    timings : dict
        Seconds per stage.
    surface : SurfaceReport or None
        The input surface's report (None for volume input).
    n_nonconforming : int
        Quad faces of kept hexahedra that face a split wedge or pyramid.
    """

    mesh: Mesh
    tet_points: np.ndarray
    tet_cells: np.ndarray
    timings: dict
    surface: object
    n_nonconforming: int


def check_surface(points, faces, tol=None):
    """Count open, non-manifold and degenerate pieces of a triangle surface.

    Parameters
    ----------
    points : (p, 3) float
    faces : (f, 3) int

    Returns
    -------
    SurfaceReport
    """
    from hexmap.tolerances import TOL
    tol = tol or TOL
    points = np.asarray(points, dtype=np.float64)
    faces = np.asarray(faces)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise InvalidArgumentError(f"`points` must have shape (p, 3) with p > 0; got "
                                   f"{points.shape}.")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise InvalidArgumentError(f"`faces` must have shape (f, 3) with f > 0 (triangles); got "
                                   f"{faces.shape}.")
    if not np.isfinite(points).all():
        raise InvalidMeshError("the surface has NaN or infinite coordinates; fix them first.")
    if faces.min() < 0 or faces.max() >= len(points):
        raise InvalidArgumentError(f"`faces` has point ids outside 0..{len(points) - 1}.")
    used = points[np.unique(faces)]
    diagonal = float(np.linalg.norm(used.max(axis=0) - used.min(axis=0)))
    edges = np.sort(faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, mult = np.unique(edges, axis=0, return_counts=True)
    x = points[faces]
    area2 = np.linalg.norm(np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), axis=1)
    degenerate = area2 <= tol.degenerate * max(diagonal, np.finfo(float).tiny) ** 2
    return SurfaceReport(len(points), len(faces), int(np.sum(mult == 1)),
                         int(np.sum(mult > 2)), int(degenerate.sum()), diagonal)


@contextlib.contextmanager
def _in_tempdir():
    """Run the body with the cwd in a fresh temporary directory; restore and delete it."""
    old = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="hexmap-ftetwild-") as tmp:
        os.chdir(tmp)
        try:
            yield tmp
        finally:
            os.chdir(old)


def tetrahedralize(points, faces, edge_length=None, edge_length_rel=None, epsilon=1e-3,
                   optimize=True, threads=0, open_surface="error"):
    """Tetrahedralize the inside of a closed triangle surface with fTetWild.

    Parameters
    ----------
    points : (p, 3) float
    faces : (f, 3) int
    edge_length : float, optional
        Target tet edge length, absolute (same units as ``points``).
    edge_length_rel : float, optional
        Target edge length relative to the bounding-box diagonal, in ``(0, 1]``; default
        0.05 (fTetWild's default) when neither is given.  Give at most one of the two.
    epsilon : float
        fTetWild envelope: the largest distance of the output boundary from the input
        surface, relative to the bounding-box diagonal.
    optimize : bool
        Run fTetWild's quality optimisation (slower, better tets).
    threads : int
        Number of threads; 0 uses all cores.
    open_surface : {"error", "warn"}
        Policy for surfaces with open or non-manifold edges: raise
        :class:`~hexmap.InvalidMeshError`, or warn (:class:`SurfaceWarning`) and let
        fTetWild fill what its winding number calls the inside.

    Returns
    -------
    tet_points : (q, 3) float
    tets : (m, 4) int
        Positively oriented tetrahedra.  Not deterministic (module docstring).
    report : SurfaceReport
    """
    report = check_surface(points, faces)
    if open_surface not in ("error", "warn"):
        raise InvalidArgumentError(f"`open_surface` must be 'error' or 'warn'; got "
                                   f"{open_surface!r}.")
    if edge_length is not None and edge_length_rel is not None:
        raise InvalidArgumentError("give `edge_length` or `edge_length_rel`, not both.")
    if edge_length is not None and not (np.isfinite(edge_length) and edge_length > 0):
        raise InvalidArgumentError(f"`edge_length` must be a positive length; got {edge_length}.")
    if edge_length_rel is None:
        edge_length_rel = 0.05
    if not 0 < edge_length_rel <= 1:
        raise InvalidArgumentError(f"`edge_length_rel` must be in (0, 1] (fraction of the "
                                   f"bounding-box diagonal); got {edge_length_rel}.")
    if not (np.isfinite(epsilon) and epsilon > 0):
        raise InvalidArgumentError(f"`epsilon` must be positive; got {epsilon}.")
    if int(threads) < 0:
        raise InvalidArgumentError(f"`threads` must be >= 0 (0: all cores); got {threads}.")
    if report.diagonal == 0 or report.n_degenerate_faces == report.n_faces:
        raise InvalidMeshError("the surface is degenerate (all triangles have zero area); "
                               "nothing to mesh.")
    if not report.closed:
        what = (f"the surface is not closed: {report.n_open_edges} open edge(s), "
                f"{report.n_nonmanifold_edges} non-manifold edge(s)")
        if open_surface == "error":
            raise InvalidMeshError(f"{what}; repair it (e.g. close holes) or allow it "
                                   "(open_surface='warn', CLI --open warn) to let fTetWild "
                                   "guess the inside by winding number.")
        warnings.warn(f"{what}; fTetWild fills what its winding number calls the inside.",
                      SurfaceWarning, stacklevel=2)
    try:
        import pytetwild
    except ImportError as exc:
        raise MissingDependencyError("meshing surfaces needs pytetwild (fTetWild): "
                                     "pip install pytetwild") from exc
    vertices = np.ascontiguousarray(points, dtype=np.float64)
    tris = np.ascontiguousarray(faces, dtype=np.int32)
    with _in_tempdir():
        tet_points, tets = pytetwild.tetrahedralize(
            vertices, tris, edge_length_fac=float(edge_length_rel),
            edge_length_abs=None if edge_length is None else float(edge_length),
            optimize=bool(optimize), epsilon=float(epsilon), num_threads=int(threads),
            quiet=True, vtk_ordering=True)
    tet_points = np.asarray(tet_points, dtype=np.float64)
    tets = np.asarray(tets, dtype=np.int64)
    if len(tets) == 0:
        raise InvalidMeshError("fTetWild produced no tetrahedra: the surface encloses no "
                               "volume (flat, open, or inside-out?).")
    return tet_points, positively_oriented(tet_points, tets), report


def _hex_mesh(points, cells, source_cell, source):
    return Mesh(points, cells, cell_data={"source_cell": source_cell}, source=source)


def surface_to_hexes(surface, edge_length=None, edge_length_rel=None, epsilon=1e-3,
                     optimize=True, threads=0, open_surface="error"):
    """Closed surface -> birational hex mesh (fTetWild, then 4 hexahedra per tet).

    Parameters
    ----------
    surface : str or (points (p, 3), faces (f, 3))
        A surface file (read with :func:`hexmap.io.read_surface`) or its arrays.
    edge_length, edge_length_rel, epsilon, optimize, threads, open_surface
        As in :func:`tetrahedralize`.

    Returns
    -------
    MeshingResult
        Timings ``read``, ``tetrahedralize``, ``split`` in seconds.
    """
    timings = {}
    t0 = time.perf_counter()
    source = surface if isinstance(surface, (str, os.PathLike)) else None
    points, faces = io.read_surface(os.fspath(surface)) if source else surface
    timings["read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    tet_points, tets, report = tetrahedralize(points, faces, edge_length, edge_length_rel,
                                              epsilon, optimize, threads, open_surface)
    timings["tetrahedralize"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        hex_points, cells = tets_to_hexes(tet_points, tets)
    except InvalidMeshError as exc:     # fTetWild's own output (not seen): say so
        where = f"{os.fspath(source)}: " if source else ""
        raise InvalidMeshError(f"{where}the tetrahedral mesh fTetWild made of it is not "
                               f"usable ({exc}); try another --edge-length-rel or "
                               "--epsilon.") from None
    timings["split"] = time.perf_counter() - t0
    mesh = _hex_mesh(hex_points, cells, np.repeat(np.arange(len(tets)), 4),
                     os.fspath(source) if source else None)
    return MeshingResult(mesh, tet_points, tets, timings, report, 0)


#: meshio cell type -> the argument of :func:`hexmap.meshing.tetsplit.cells_to_hexes`.
_VOLUME_BLOCKS = {"tetra": "tets", "wedge": "wedges", "pyramid": "pyramids",
                  "hexahedron": "hexes"}

#: Lower-dimensional cells a volume file may carry besides its volume cells (ignored).
_IGNORED_TYPES = ("vertex", "line", "triangle", "quad", "polygon")


def read_volume(path):
    """Read a volume mesh (any format :func:`hexmap.io.read_cells` reads), by cell type.

    Returns
    -------
    points : (p, 3) float
    blocks : dict
        ``"tets" (m, 4)``, ``"wedges" (m, 6)``, ``"pyramids" (m, 5)``, ``"hexes" (m, 8)``
        (VTK point order; voxels reordered to hexahedra), only the types present.
    """
    points, cells = io.read_cells(path)
    unsupported = {t: len(c) for t, c in cells.items()
                   if t not in _VOLUME_BLOCKS and t not in _IGNORED_TYPES}
    if unsupported:
        raise InvalidMeshError(f"{path}: cell types {unsupported} (type: count) are not "
                               "supported; hexmap mesh splits tetrahedra, wedges and pyramids "
                               "and keeps hexahedra (linear cells only).")
    blocks = {_VOLUME_BLOCKS[t]: c for t, c in cells.items() if t in _VOLUME_BLOCKS}
    if not blocks:
        raise InvalidMeshError(f"{path}: no volume cells (tetrahedra, wedges, pyramids, "
                               "hexahedra); give a surface file instead to mesh its inside.")
    return points, blocks


def volume_to_hexes(volume):
    """Tet (or mixed tet/wedge/pyramid/hex) mesh -> birational hex mesh.

    Parameters
    ----------
    volume : str or (points (p, 3), blocks dict)
        A volume mesh file (read with :func:`read_volume`) or its arrays.

    Returns
    -------
    MeshingResult
        ``source_cell`` is ``-1`` for kept hexahedra and the index of the split tet
        otherwise (``tet_cells`` lists them: input tets, then tets of wedges, of pyramids).
    """
    timings = {}
    t0 = time.perf_counter()
    source = volume if isinstance(volume, (str, os.PathLike)) else None
    points, blocks = read_volume(os.fspath(volume)) if source else volume
    timings["read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        hex_points, cells, nonconf = cells_to_hexes(points, **blocks)
    except InvalidMeshError as exc:         # a flat tet: name the file it came from
        if source is None:
            raise
        raise InvalidMeshError(f"{os.fspath(volume)}: {exc}") from None
    timings["split"] = time.perf_counter() - t0
    from .tetsplit import pyramids_to_tets, wedges_to_tets
    tets = [np.zeros((0, 4), dtype=np.int64), blocks.get("tets", np.zeros((0, 4), int))]
    if "wedges" in blocks:
        tets.append(wedges_to_tets(blocks["wedges"]))
    if "pyramids" in blocks:
        tets.append(pyramids_to_tets(blocks["pyramids"]))
    tets = np.concatenate(tets).astype(np.int64)
    n_kept = len(blocks.get("hexes", ()))
    source_cell = np.concatenate([np.full(n_kept, -1), np.repeat(np.arange(len(tets)), 4)])
    mesh = _hex_mesh(hex_points, cells, source_cell, os.fspath(source) if source else None)
    return MeshingResult(mesh, points, tets, timings, None, nonconf)

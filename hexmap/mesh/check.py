"""The mesh check of ``hexmap check``: planarity of every face, Configuration 1 of every cell.

:func:`check_mesh` runs, over a whole :class:`~hexmap.Mesh`:

1. the face topology (:func:`hexmap.mesh.topology.unique_faces`): every face once, non-manifold
   faces, interior faces whose two cells disagree on orientation;
2. the per-cell classification (:func:`hexmap.cell.geometry.classify_cells`) in blocks of cells
   (bounded memory; blocks run on a few threads, numpy releases the GIL): status, reason,
   face warps, worst vertex-plane margin, signed volume;
3. per unique face, its absolute and relative warp (:func:`hexmap.cell.geometry.quad_warps`, as
   computed for the cells that contain it; the larger of the two cells' values, which agree
   to round-off), so a face is flagged non-planar exactly when a cell containing it is;
4. optionally VTK's scaled Jacobian and volume (:func:`hexmap.mesh.quality.cell_quality`);
5. duplicate points (within ``tol.degenerate`` times the bounding-box diagonal, by
   :meth:`hexmap.Mesh.duplicate_points`).

The result, :class:`CheckReport`, holds the arrays and turns them into a JSON-ready dict
(:meth:`CheckReport.to_dict`).  The mesh *passes* (``report.ok``) when every hexahedron is in
Configuration 1 and the topology is sound (no non-manifold or inconsistently oriented faces,
no duplicate points).
"""

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict

import numpy as np

from hexmap._validation import check_tol, not_a_mesh
from hexmap.cell import geometry
from hexmap.cell.geometry import CONFIG1, DEGENERATE, INVERTED, NONCONVEX, NONPLANAR, STATUS_NAMES
from hexmap.errors import InvalidArgumentError
from hexmap.mesh.mesh import Mesh
from hexmap.tolerances import TOL

__all__ = ["CheckReport", "check_mesh", "classify_blocks",
           "FACE_PLANAR", "FACE_NONPLANAR", "FACE_DEGENERATE", "WARP_BINS"]

#: Face status codes of :attr:`CheckReport.face_status`.
FACE_PLANAR = 0          #: relative warp <= tol.planarity
FACE_NONPLANAR = 1       #: relative warp > tol.planarity
FACE_DEGENERATE = 2      #: zero-size face (its warp is NaN)

#: Bin edges of the relative-warp histogram (the last bin also holds warps above 1).
WARP_BINS = (0.0, 1e-15, 1e-12, 1e-9, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)

#: Cells per block of the classification.
CHUNK = 20_000


#: Relative face warp that float32 coordinates can produce on their own (their rounding,
#: 2^-24 of a coordinate, over a face; the faces of float32-rounded planar meshes reach
#: ~1e-7): nonplanar faces all within it, on points that are all float32 values, get the
#: single-precision explanation of :attr:`CheckReport.problems`.
SINGLE_PRECISION_WARP = 1e-5

#: Absolute face warp, in units of round-off (``2**-52``) of the mesh's largest
#: ``|coordinate|``, that the rounding of float64 coordinates produces on its own (a planar
#: grid of 0.25 cells moved to 1e9 reaches 0.23): nonplanar faces all within it get the
#: coordinate-rounding explanation of :attr:`CheckReport.problems`.
ROUNDING_WARP_ULPS = 4.0


def rounding_tolerance(warp):
    """The power of 10 at or above twice the relative ``warp``: the tolerance suggested for
    faces warped by coordinate rounding only (``check``'s ``--planarity-tol``,
    ``planarize``'s ``--target``)."""
    return float(10.0 ** np.ceil(np.log10(2.0 * warp)))


class CheckReport:
    """Result of :func:`check_mesh`.

    Attributes
    ----------
    tol : Tolerances
    source : str or None
    n_points, n_cells : int
    other_cell_counts : dict of str -> int
        Non-hexahedral cells by meshio type name (not checked).
    faces : topology.Faces
    face_warp_abs, face_warp : (f,) float
        Absolute and relative warp of every unique face (NaN for zero-size faces).
    face_status : (f,) int8
        :data:`FACE_PLANAR`, :data:`FACE_NONPLANAR` or :data:`FACE_DEGENERATE`.
    classification : geometry.CellClassification
        Per-cell results (status, warps, min_margin, ...), see
        :func:`geometry.classify_cells`; its ``margins`` may be None (not kept).
    quality : dict of str -> (n,) float, or None
        ``scaled_jacobian`` and ``volume`` from VTK, None when ``quality=False``.
    duplicate_ids, duplicate_of : (k,) int64
        Points that repeat an earlier point, and the point each repeats.
    unreferenced_ids : (k,) int64
        Points no cell uses (hexahedra or other cells).  Harmless for hexmap, but they make
        a finite element system singular (scikit-fem, ...): reported, not a problem.
    config2_axis : (n,) int8
        For nonplanar cells where Theorem 3 applies instead (Configuration 2,
        :func:`hexmap.cell.quadric.classify_config2`), the reference axis (0 = s, 1 = t, 2 = u) of
        the quadric faces; -1 elsewhere.
    single_precision : bool
        Every point is a float32 value and the nonplanar faces are warped by no more than
        float32 rounding does (:data:`SINGLE_PRECISION_WARP`): a file that stores single
        precision; :attr:`problems` says so, with the fix.
    coordinate_rounding : dict or None
        Where the nonplanar faces are warped by no more than rounding the coordinates does
        (:data:`ROUNDING_WARP_ULPS`): cells small for their distance from the origin (0.25
        cells at 1e9), whose float64 coordinates cannot hold planarity to the tolerance,
        ``{"max_abs", "ulp", "warp", "suggested_planarity"}`` (the largest ``|coordinate|``,
        its ulp, the largest relative warp and a tolerance that accepts it); None
        otherwise.  :attr:`problems` says so, with the fix.
    elapsed : float
        Seconds the check took.
    file_ids : (n,) int64
        The file's id of each hexahedron (``Mesh.file_ids``).  The arrays above index the
        hexahedra ``0..n-1``; :meth:`to_dict` and :meth:`face_arrays` (what ``hexmap check``
        prints and writes) name cells by their file ids, as ParaView does.
    """

    def __init__(self, **fields):
        self.__dict__.update(fields)
        if getattr(self, "file_ids", None) is None:
            self.file_ids = np.arange(self.n_cells, dtype=np.int64)

    def file_cell_ids(self, ids):
        """The file's ids of hexahedron indices ``ids`` (negative entries stay -1)."""
        ids = np.asarray(ids, dtype=np.int64)
        return np.where(ids < 0, -1, self.file_ids[np.clip(ids, 0, None)]) if ids.size else ids

    # ---- per-cell views -------------------------------------------------------------
    @property
    def status(self):
        """(n,) int8: cell status codes (:data:`geometry.STATUS_NAMES`)."""
        return self.classification.status

    @property
    def config1(self):
        """(n,) bool: cells where Theorem 2 applies."""
        return self.classification.config1

    @property
    def cell_max_warp(self):
        """(n,) float: the largest relative warp of each cell's six faces."""
        return np.fmax.reduce(self.classification.warp_rel, axis=1)

    @property
    def min_margin(self):
        """(n,) float: the smallest relative vertex-plane margin of each cell."""
        return self.classification.min_margin

    def reason(self, cell):
        """One line saying why ``cell`` is (not) in Configuration 1 (and whether Theorem 3
        applies instead)."""
        text = self.classification.reason(cell)
        axis = int(self.config2_axis[cell])
        if axis >= 0:
            text += (f"; Theorem 3 applies (Configuration 2: quadric faces at "
                     f"{'stu'[axis]} = 0, 1)")
        return text

    def count(self, status):
        return int(np.count_nonzero(self.status == status))

    # ---- verdict --------------------------------------------------------------------
    @property
    def problems(self):
        """List of one-line problem descriptions (empty when the mesh passes)."""
        out = []
        unusable = self.theorem == 0
        bad = int(unusable.sum())
        if bad:
            status = self.status[unusable]
            parts = [f"{int(np.count_nonzero(status == s))} {STATUS_NAMES[s]}" for s in
                     (NONPLANAR, NONCONVEX, INVERTED, DEGENERATE) if (status == s).any()]
            out.append(f"{bad} of {self.n_cells} cells are in neither Configuration 1 nor 2 "
                       f"(no birational weights: {', '.join(parts)})")
        k = self.faces.nonmanifold.size
        if k:
            out.append(f"{k} faces are shared by more than two cells (non-manifold)")
        k = int(self.faces.same_direction.sum())
        if k:
            out.append(f"{k} interior faces are traversed in the same direction by both cells "
                       "(inconsistent orientation)")
        if self.duplicate_ids.size:
            out.append(f"{self.duplicate_ids.size} points duplicate other points (cells that "
                       "touch there are not connected)")
        if getattr(self, "single_precision", False):
            out.append("every point is a single-precision (float32) value, whose rounding "
                       "alone warps faces by ~1e-7 of their size, more than the planarity "
                       f"tolerance {self.tol.planarity:g}: save the points as Float64, or accept "
                       "that warp with a planarity tolerance of 1e-6 (`--planarity-tol 1e-6`)")
        rounding = getattr(self, "coordinate_rounding", None)
        if rounding:
            out.append(f"the nonplanar faces are warped (up to {rounding['warp']:.2g} of a face) "
                       f"no more than rounding coordinates as large as {rounding['max_abs']:.3g} "
                       f"does (an ulp there is {rounding['ulp']:.2g}): the cells are too small "
                       "for their distance from the origin for float64 to hold them planar to "
                       f"the tolerance {self.tol.planarity:g}; write the mesh from its source "
                       "in coordinates nearer its own origin (translating these points keeps "
                       "their rounding), or accept that warp with "
                       f"`--planarity-tol {rounding['suggested_planarity']:g}` (locate and "
                       "transfer take such cells through the trilinear fallback, exact = 0)")
        return out

    @property
    def ok(self):
        """True when every cell is in Configuration 1 or 2 (Theorem 2 or 3 gives it
        birational weights) and the topology is sound."""
        return not self.problems

    @property
    def theorem(self):
        """(n,) int8: 2 (Configuration 1), 3 (Configuration 2) or 0 (neither)."""
        return np.where(self.status == CONFIG1, 2,
                        np.where(self.config2_axis >= 0, 3, 0)).astype(np.int8)

    # ---- arrays for output files ----------------------------------------------------
    def cell_arrays(self):
        """dict of per-cell arrays (n,) for writing: status, config1, max_warp, min_margin,
        worst_vertex, worst_face, signed_volume, config2_axis, theorem, and VTK's
        scaled_jacobian,
        volume."""
        c = self.classification
        out = {"status": c.status.astype(np.int32),
               "config1": c.config1.astype(np.int32),
               "max_warp": self.cell_max_warp,
               "min_margin": c.min_margin,
               "worst_vertex": c.worst_vertex.astype(np.int32),
               "worst_face": c.worst_face.astype(np.int32),
               "signed_volume": c.volume,
               "config2_axis": self.config2_axis.astype(np.int32),
               "theorem": self.theorem.astype(np.int32)}
        if self.quality is not None:
            out.update(self.quality)
        return out

    def face_arrays(self):
        """dict of per-face arrays (f,): warp, warp_abs, planar, face_status, n_cells,
        cell0, cell1 (the file's ids of the face's cells, -1 none)."""
        return {"warp": self.face_warp, "warp_abs": self.face_warp_abs,
                "planar": (self.face_status == FACE_PLANAR).astype(np.int32),
                "face_status": self.face_status.astype(np.int32),
                "n_cells": self.faces.n_face_cells.astype(np.int32),
                "cell0": self.file_cell_ids(self.faces.face_cells[:, 0]),
                "cell1": self.file_cell_ids(self.faces.face_cells[:, 1])}

    # ---- JSON -----------------------------------------------------------------------
    def warp_histogram(self):
        """dict: ``edges`` (:data:`WARP_BINS`), ``counts`` of faces per bin, ``n_degenerate``."""
        w = self.face_warp[np.isfinite(self.face_warp)]
        counts, _ = np.histogram(np.clip(w, 0.0, 1.0), bins=np.asarray(WARP_BINS))
        return {"edges": list(WARP_BINS), "counts": counts.tolist(),
                "n_degenerate": int(self.face_warp.size - w.size)}

    def _listing(self, ids, max_listed):
        shown = ids[:max_listed]
        return {"count": int(ids.size), "ids": self.file_cell_ids(shown).tolist(),
                "reasons": [self.reason(int(i)) for i in shown]}

    def _worst(self, values, n_worst, largest):
        v = np.asarray(values, dtype=np.float64)
        finite = np.flatnonzero(np.isfinite(v))
        if finite.size == 0:
            return []
        key = -v[finite] if largest else v[finite]
        k = min(n_worst, finite.size)
        part = np.argpartition(key, k - 1)[:k]
        part = part[np.argsort(key[part], kind="stable")]
        ids = finite[part]
        return [{"cell": int(self.file_ids[i]), "value": float(v[i]),
                 "status": STATUS_NAMES[int(self.status[i])],
                 "reason": self.reason(int(i))} for i in ids]

    def to_dict(self, max_listed=100, n_worst=10):
        """The report as a JSON-ready dict (numpy scalars allowed; NaN means not available).

        Cells are named by their ids in the file (:attr:`file_ids`, what ParaView shows),
        faces and points by hexmap's face numbering and the file's point ids.
        Lists of offending cells are capped at ``max_listed`` ids each (their ``count`` is
        the full number); ``worst_cells`` holds the ``n_worst`` cells with the largest face
        warp, the smallest vertex-plane margin and the smallest scaled Jacobian.
        """
        from hexmap import __version__
        fw = self.face_warp
        finite = np.isfinite(fw)
        if finite.any():
            fmax = int(np.flatnonzero(finite)[np.argmax(fw[finite])])
            max_warp, max_warp_abs = float(fw[fmax]), float(np.nanmax(self.face_warp_abs))
            max_face = {"face": fmax, "points": self.faces.faces[fmax].tolist(),
                        "cells": [int(self.file_ids[c]) for c in self.faces.face_cells[fmax]
                                  if c >= 0],
                        "warp": max_warp, "warp_abs": float(self.face_warp_abs[fmax])}
        else:
            max_warp = max_warp_abs = float("nan")
            max_face = None
        offending = {}
        for s in (NONPLANAR, NONCONVEX, INVERTED, DEGENERATE):
            ids = np.flatnonzero(self.status == s)
            offending[STATUS_NAMES[s]] = self._listing(ids, max_listed)
        nonplanar_faces = np.flatnonzero(self.face_status == FACE_NONPLANAR)
        top = nonplanar_faces[np.argsort(-fw[nonplanar_faces], kind="stable")][:max_listed]
        worst = {"warp": self._worst(self.cell_max_warp, n_worst, largest=True),
                 "margin": self._worst(self.min_margin, n_worst, largest=False)}
        q = None
        if self.quality is not None:
            from .quality import summarize
            q = {name: summarize(v) for name, v in self.quality.items()}
            q["volume"]["total"] = float(np.nansum(self.quality["volume"]))
            worst["scaled_jacobian"] = self._worst(self.quality["scaled_jacobian"], n_worst,
                                                   largest=False)
        return {
            "hexmap_version": __version__,
            "source": self.source,
            "ok": self.ok,
            "problems": self.problems,
            "n_points": self.n_points,
            "n_cells": self.n_cells,
            "n_other_cells": dict(self.other_cell_counts),
            "n_faces": self.faces.n_faces,
            "n_boundary_faces": int(self.faces.boundary.sum()),
            "n_interior_faces": int(self.faces.interior.sum()),
            "n_nonmanifold_faces": int(self.faces.nonmanifold.size),
            "n_inconsistent_faces": int(self.faces.same_direction.sum()),
            "max_warp": max_warp,
            "max_warp_abs": max_warp_abs,
            "max_warp_face": max_face,
            "n_nonplanar_faces": int(nonplanar_faces.size),
            "n_degenerate_faces": int(np.count_nonzero(self.face_status == FACE_DEGENERATE)),
            "n_config1_cells": self.count(CONFIG1),
            "n_config2_cells": int(np.count_nonzero(self.config2_axis >= 0)),
            "config2_cells": {"ids": self.file_cell_ids(
                np.flatnonzero(self.config2_axis >= 0)[:max_listed]).tolist(),
                              "axes": self.config2_axis[self.config2_axis >= 0][:max_listed]
                              .tolist()},
            "n_nonplanar_cells": self.count(NONPLANAR),
            "n_nonconvex_cells": self.count(NONCONVEX),
            "n_inverted_cells": self.count(INVERTED),
            "n_degenerate_cells": self.count(DEGENERATE),
            "n_duplicate_points": int(self.duplicate_ids.size),
            "n_unreferenced_points": int(self.unreferenced_ids.size),
            "single_precision_points": bool(getattr(self, "single_precision", False)),
            "coordinate_rounding": bool(getattr(self, "coordinate_rounding", None)),
            "unreferenced_points": self.unreferenced_ids[:max_listed].tolist(),
            "duplicate_points": {"ids": self.duplicate_ids[:max_listed].tolist(),
                                 "of": self.duplicate_of[:max_listed].tolist()},
            "tolerances": asdict(self.tol),
            "min_margin": float(np.nanmin(self.min_margin)) if self.n_cells else None,
            "warp_histogram": self.warp_histogram(),
            "quality": q,
            "status_codes": {str(k): v for k, v in STATUS_NAMES.items()},
            "offending_cells": offending,
            "nonplanar_faces": {"count": int(nonplanar_faces.size), "ids": top.tolist(),
                                "warps": fw[top].tolist(),
                                "cells": self.file_cell_ids(self.faces.face_cells[top]).tolist()},
            "nonmanifold_faces": self.faces.nonmanifold[:max_listed].tolist(),
            "worst_cells": worst,
            "max_listed": max_listed,
            "elapsed_s": self.elapsed,
        }


def _merge(parts):
    """Concatenate CellClassification blocks along the cell axis (None stays None)."""
    return geometry.CellClassification(
        **{k: None if v is None else np.concatenate([vars(p)[k] for p in parts])
           for k, v in vars(parts[0]).items()})


def classify_blocks(points, cells, tol=TOL, chunk=CHUNK, workers=None, progress=None,
                    engine="auto", margins=True):
    """:func:`geometry.classify_cells` over ``cells`` in blocks (bounded memory, threads).

    Parameters
    ----------
    points : (p, 3) float
    cells : (n, 8) int
    progress : callable(done_cells) or None
    engine : {"auto", "numba", "numpy"}
        ``numba``: :func:`classify_compiled` per block; ``numpy``: ``classify_cells`` per
        block on ``workers`` threads (the reference path); ``auto``: numpy below
        :data:`hexmap.cell.geometry.COMPILED_MIN_CELLS` cells (no numba import and cache load,
        ~1 s, for a small mesh), numba from there on.  The classification is the same.
    margins : bool
        Keep the ``(n, 8, 3)`` margins; with ``False`` the numba engine leaves them out
        (``None``) to save memory and time.

    Returns
    -------
    geometry.CellClassification, identical to ``classify_cells(points[cells], tol)``.
    """
    if engine not in ("auto", "numba", "numpy"):
        raise InvalidArgumentError(f"`engine` must be 'auto', 'numba' or 'numpy'; got "
                                   f"{engine!r}.")
    n = cells.shape[0]
    workers = workers or min(4, os.cpu_count() or 1)
    if engine == "auto":
        engine = "numba" if geometry.compiled_for(n) else "numpy"
    if engine == "numba":
        chunk, workers = max(chunk, 250_000), 1   # the kernel is parallel itself
    blocks = [slice(s, min(s + chunk, n)) for s in range(0, n, chunk)] or [slice(0, 0)]

    def one(sl):
        if engine == "numba":
            return geometry.classify_compiled(points, cells[sl], tol=tol, margins=margins)
        return geometry.classify_cells(points[cells[sl]], tol=tol)

    if workers == 1 or len(blocks) == 1:
        parts = []
        for sl in blocks:
            parts.append(one(sl))
            if progress:
                progress(sl.stop)
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            parts = []
            for sl, part in zip(blocks, pool.map(one, blocks)):
                parts.append(part)
                if progress:
                    progress(sl.stop)
    return parts[0] if len(parts) == 1 else _merge(parts)


#: Duplicate points are at most this fraction of the mesh's median edge apart (the cap of
#: ``tol.degenerate`` times the bounding-box diagonal, which a mesh of parts far apart,
#: 1e9 between two grids of 3e-4 cells, made 1.7e-3: every point was the duplicate of its
#: neighbour, and ``fix --merge-duplicates`` would have collapsed the cells).  Below
#: ``tol.degenerate`` times the diagonal on any mesh less than 1e6 edges across.
DUPLICATE_EDGE_FRACTION = 1e-6


def _rounding_top(mesh, nonplanar, warp_abs, chunk=CHUNK):
    """The largest ``|coordinate|`` of the nonplanar faces (``nonplanar``, ``warp_abs``: per
    face of ``mesh.faces``) where every one is warped by no more than
    :data:`ROUNDING_WARP_ULPS` ulps of its own largest ``|coordinate|`` (the rounding of
    float64 coordinates there), else None; per block of ``chunk`` faces."""
    ids = np.flatnonzero(nonplanar)
    quads = mesh.faces.faces
    unit = ROUNDING_WARP_ULPS * np.finfo(np.float64).eps
    top = 0.0
    for a in range(0, ids.size, chunk):
        f = ids[a:a + chunk]
        x = mesh.points[quads[f]].reshape(len(f), -1)
        big = np.maximum(x.max(axis=1), -x.min(axis=1))            # (m,) max |x| a face
        if not (warp_abs[f] <= unit * big).all():                  # NaN: not rounding
            return None
        top = max(top, float(big.max()))
    return top


def _duplicates(mesh, tol):
    """Points within ``tol.degenerate`` times the bounding-box diagonal of a lower-numbered
    point (:meth:`Mesh.duplicate_points`), but no more than
    :data:`DUPLICATE_EDGE_FRACTION` of the median edge (of up to 4096 hexahedra, evenly
    spaced) -> (ids, the smallest id of each one's group)."""
    diag = float(np.linalg.norm(np.ptp(mesh.points, axis=0))) if mesh.n_points else 0.0
    distance = tol.degenerate * diag
    if mesh.n_cells:
        some = mesh.cells[::max(1, mesh.n_cells // 4096)]
        edges = mesh.points[some[:, [1, 3, 4]]] - mesh.points[some[:, :1]]
        median = float(np.median(np.linalg.norm(edges, axis=2)))
        if median > 0:
            distance = min(distance, DUPLICATE_EDGE_FRACTION * median)
    groups = mesh.duplicate_points(distance=distance)
    if not groups:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    dup = np.concatenate([g[1:] for g in groups])
    of = np.concatenate([np.full(len(g) - 1, g[0]) for g in groups])
    order = np.argsort(dup, kind="stable")
    return dup[order].astype(np.int64), of[order].astype(np.int64)


def check_mesh(mesh, tol=TOL, quality=True, progress=None, chunk=CHUNK, workers=None,
               engine="auto"):
    """Check every face for planarity and every cell for Configuration 1.

    Parameters
    ----------
    mesh : Mesh
    tol : Tolerances
        ``tol.planarity`` (relative face warp), ``tol.convexity`` (relative vertex-plane
        margin) and ``tol.degenerate`` (zero size; duplicate points) are used.
    quality : bool
        Also compute VTK's scaled Jacobian and volume per cell.
    progress : callable(percent) or None
        Called with the percentage of the whole check done, 0..100 (e.g. a
        ``cli._common.Progress(100, ...)``).
    chunk, workers : int
        Cells per classification block, and threads (default ``min(4, cpu_count)``).
    engine : {"auto", "numba", "numpy"}
        How cells are classified (:func:`classify_blocks`); the results are the same.

    Returns
    -------
    CheckReport

    Examples
    --------
    >>> import hexmap
    >>> from hexmap.meshing.samples import projective_grid
    >>> mesh, _ = projective_grid((3, 3, 3))
    >>> report = hexmap.check_mesh(mesh, quality=False)
    >>> report.ok, report.to_dict()["n_config1_cells"]
    (True, 27)
    """
    tol = check_tol(tol)
    if not isinstance(mesh, Mesh):
        raise not_a_mesh(mesh)
    start = time.perf_counter()
    report = progress or (lambda pct: None)
    n = mesh.n_cells
    report(0)
    faces = mesh.faces
    report(15)
    cls = classify_blocks(mesh.points, mesh.cells, tol=tol, chunk=chunk, workers=workers,
                          engine=engine, margins=False,
                          progress=lambda done: report(15 + int(65 * done / max(n, 1))))

    # Per-face warps from the cells containing the face (the larger side's value).
    fc, fl = faces.face_cells, faces.face_local
    warp_abs = cls.warp_abs[fc[:, 0], fl[:, 0]]
    warp_rel = cls.warp_rel[fc[:, 0], fl[:, 0]]
    two = fc[:, 1] >= 0
    if two.any():
        other_abs = cls.warp_abs[fc[two, 1], fl[two, 1]]
        other_rel = cls.warp_rel[fc[two, 1], fl[two, 1]]
        # np.maximum propagates NaN: a face degenerate from either side is degenerate.
        warp_abs[two] = np.maximum(warp_abs[two], other_abs)
        warp_rel[two] = np.maximum(warp_rel[two], other_rel)
    face_status = np.full(faces.n_faces, FACE_NONPLANAR, dtype=np.int8)
    face_status[warp_rel <= tol.planarity] = FACE_PLANAR
    face_status[np.isnan(warp_rel)] = FACE_DEGENERATE
    report(82)

    q = None
    if quality:
        from .quality import cell_quality
        q = cell_quality(mesh)
    report(95)
    dup, dup_of = _duplicates(mesh, tol)
    used = np.zeros(mesh.n_points, dtype=bool)
    used[mesh.cells] = True
    for _, block in mesh.other_cells:
        used[block] = True
    # Theorem 3: cells with one pair of non-planar (doubly ruled quadric) faces whose other
    # four face planes meet in one point still have a birational map, of type (1,1,2).
    config2_axis = np.full(n, -1, dtype=np.int8)
    candidates = np.flatnonzero(cls.status == NONPLANAR)
    if candidates.size:
        from hexmap.cell.quadric import classify_config2
        config2_axis[candidates] = classify_config2(mesh.points[mesh.cells[candidates]],
                                                    tol=tol)[0]
    report(100)
    # Faces warped by single-precision round-off only: every point a float32 value (a file
    # that stores Float32, ParaView's and VTK's common default) and no face warped beyond
    # what float32 rounding does (~1e-7 of a face; SINGLE_PRECISION_WARP).
    nonplanar = face_status == FACE_NONPLANAR
    single = bool(nonplanar.any()) and \
        float(np.nanmax(warp_rel[nonplanar])) <= SINGLE_PRECISION_WARP and \
        np.array_equal(mesh.points, mesh.points.astype(np.float32).astype(np.float64))
    # Faces warped by float64 round-off only: no face warped (absolutely) beyond what
    # rounding the largest coordinates does (cells small for their distance from the
    # origin; ROUNDING_WARP_ULPS), where planarize cannot help either.
    rounding = None
    if nonplanar.any() and not single and mesh.n_points:
        # each face against its own cell's largest |coordinate|: against the mesh's, a
        # warped part near the origin of a mesh that also reaches 1e9 was called rounding
        top = _rounding_top(mesh, nonplanar, warp_abs)
        if top is not None:
            worst = float(np.nanmax(warp_rel[nonplanar]))
            rounding = {"max_abs": top, "ulp": float(np.spacing(top)), "warp": worst,
                        "suggested_planarity": rounding_tolerance(worst)}
    return CheckReport(tol=tol, source=mesh.source, n_points=mesh.n_points, n_cells=n,
                       single_precision=single, coordinate_rounding=rounding,
                       other_cell_counts=dict(mesh.other_cell_counts, **{
                           f"{k} (not read)": v for k, v in mesh.skipped_cells.items()}),
                       faces=faces,
                       face_warp_abs=warp_abs, face_warp=warp_rel, face_status=face_status,
                       classification=cls, quality=q, duplicate_ids=dup, duplicate_of=dup_of,
                       config2_axis=config2_axis, unreferenced_ids=np.flatnonzero(~used),
                       file_ids=mesh.file_ids,
                       elapsed=time.perf_counter() - start)

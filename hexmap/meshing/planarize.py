"""Move the points of a hex mesh so that every face is planar and every cell Configuration 1.

:func:`planarize` solves, for the point coordinates ``x``, the planarity constraints of every
unique quadrilateral face (interior and boundary) -- the signed relative warp ``g_f(x) = 0``
of :mod:`hexmap.meshing._planarsolve` -- staying close to the input ``x0``:

1. *frames*: every point that may move gets 3 unknowns; on the boundary they are scaled so
   that leaving the input boundary surface costs ``normal_weight`` times more than sliding
   in its tangent plane (or along a feature edge: boundary edges whose faces meet at more
   than ``feature_angle`` degrees; at feature corners every direction costs).  Pinned
   points, points of non-hexahedral cells and unused points get none;
2. optional *local/global* iterations (Shape-Up with closeness, one factorisation);
3. *Gauss-Newton* on the constraints (least-norm steps, Levenberg-Marquardt damped, one
   sparse direct solve per iteration): quadratic convergence to round-off.  If it stalls
   in the boundary metric, it restarts from the input with isotropic steps;
4. optional *relaxation* towards the input (closest-point steps, :func:`_planarsolve.relax`);
5. the *drift phase* (default): SQP along the planarity constraints that brings boundary
   points back towards the input boundary surface (:func:`_planarsolve.reduce_drift`).

Every step is checked on every cell that was valid in the input before it is accepted: its
signed volume stays positive and its smallest vertex-plane margin stays above a floor (a
quarter of its input margin, at most ``1e-3``, never below twice ``tol.convexity``).  A step
that breaks a cell is rejected and the damping grows; at the largest damping the points of
the offending cells are held where they are (``held_points``) and the step is recomputed:
the guarantee is never traded for planarity.  Cells inverted or degenerate in the input are
reported (``inverted_input``) and left out of the guarantee, not repaired.  VTK's scaled
Jacobian is guarded the same way against a floor (``min_quality``), except that this guard
gives way, on the cells it blocked and reported, where planarity needs it.

Point data keeps its rows (each value moves with its point); cell data is kept unchanged.
"""

import time

import numpy as np

from hexmap.cell import reference as ref
from hexmap.cell.geometry import (
    CONFIG1,
    DEGENERATE,
    INVERTED,
    STATUS_NAMES,
    classify_rows,
    quad_warps,
)
from hexmap.errors import InvalidArgumentError
from hexmap.mesh.mesh import Mesh
from hexmap.mesh.topology import unique_faces
from hexmap.tolerances import TOL

from . import _planarsolve as ps

__all__ = ["PlanarizeResult", "planarize", "DEFAULT_TARGET"]

#: Default target relative warp: round-off level (``check`` calls a face planar far above).
DEFAULT_TARGET = 1e-12

#: ``min_quality="auto"``: the floor is this fraction of the input's smallest scaled Jacobian.
QUALITY_FRACTION = 0.7

#: Bin edges of the warp histograms in :meth:`PlanarizeResult.to_dict`.
WARP_BINS = (0.0, 1e-15, 1e-12, 1e-9, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, np.inf)


def _classify(points, cells, tol):
    return classify_rows(points, cells, tol=tol)


def _histogram(warps):
    finite = warps[np.isfinite(warps)]
    counts, _ = np.histogram(np.minimum(finite, 1e300), bins=np.array(WARP_BINS))
    return {"edges": [float(e) for e in WARP_BINS], "counts": counts.tolist(),
            "n_degenerate": int((~np.isfinite(warps)).sum())}


class PlanarizeResult:
    """Result of :func:`planarize`.

    Attributes
    ----------
    mesh : Mesh
        The moved mesh (same cells, point and cell data, other cells).  Point data
        ``displacement (p, 3)`` is added; cell data ``max_face_warp (n,)`` and
        ``status (n,)`` (:data:`hexmap.geometry.STATUS_NAMES`) after planarizing.
    ok : bool
        Every face at most ``target`` and every hexahedron in Configuration 1.
    faces : Faces
        The unique faces (:func:`hexmap.unique_faces`).
    warp_before, warp_after : (f,) float
        Relative warp of every face before and after.
    status_before, status_after : (n,) int8
        Cell classification (:func:`hexmap.classify_cells`) before and after.
    displacement : (p,) float
        How far each point moved (absolute); ``diagonal``: bounding-box diagonal.
    boundary_drift : (p,) float
        Distance of each boundary point from the input boundary surface (NaN elsewhere).
    kind : (p,) int8
        0 interior, 1 boundary surface, 2 feature edge, 3 feature corner or fixed.
    fixed : (p,) bool
        Points that did not move by construction (pinned, unused, of other cells).
    scaled_jacobian_before, scaled_jacobian_after : (n,) float
        VTK's scaled Jacobian of every hexahedron before and after.
    quality_floor : (n,) float or None
        Each cell's scaled-Jacobian floor (``min_quality``).
    quality_failed_cells : list of dict
        ``{"cell", "scaled_jacobian_before", "scaled_jacobian", "floor"}`` for every cell
        that ended below its floor (the floor was released there for planarity).
    held_points : (h,) int64
        Points held in place to keep a cell convex (back-offs), ascending.
    inverted_input : (k,) int64
        Cells inverted or degenerate in the input (reported, not repaired).
    failed_faces : list of dict
        ``{"face", "points", "cells", "warp", "why"}`` for every face above ``target``.
    failed_cells : list of dict
        ``{"cell", "status", "why"}`` for every hexahedron not in Configuration 1.
        In both, cells are named by the file's ids (``mesh.file_ids``), as ParaView does.
    stop_reason : str
        Why the iterations ended ("converged", "iteration limit (N) reached", ...).
    history : list of dict
        One entry per iteration: phase, iteration, max warp, step length.
    timings : dict
        Seconds per phase.
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    def conforming_mismatch(self):
        """Largest face mismatch of :func:`hexmap.conforming_weights` on the result (log),
        or ``None`` when the mesh has no interior face with weights on both sides."""
        from hexmap.mesh.conforming import conforming_weights
        res = conforming_weights(self.mesh.points, self.mesh.cells, tol=self.tol)
        m = res.face_mismatch[np.isfinite(res.face_mismatch)]
        return float(m.max()) if m.size else None

    def to_dict(self, max_listed=20):
        """A JSON-ready summary (lists capped at ``max_listed`` entries)."""
        d = self.diagonal if self.diagonal > 0 else 1.0
        moved = self.displacement
        drift = self.boundary_drift[np.isfinite(self.boundary_drift)]
        counts = lambda s: {STATUS_NAMES[k]: int((s == k).sum()) for k in STATUS_NAMES}  # noqa
        return {
            "ok": bool(self.ok), "method": self.method, "target": self.target,
            "stop_reason": self.stop_reason,
            "n_points": int(self.mesh.n_points), "n_cells": int(self.mesh.n_cells),
            "n_faces": int(self.faces.n_faces),
            "other_cells": self.mesh.other_cell_counts,
            "max_warp_before": float(np.nanmax(self.warp_before, initial=0.0)),
            "max_warp_after": float(np.nanmax(self.warp_after, initial=0.0)),
            "warp_histogram_before": _histogram(self.warp_before),
            "warp_histogram_after": _histogram(self.warp_after),
            "cells_before": counts(self.status_before), "cells_after": counts(self.status_after),
            "max_displacement_rel": float(moved.max(initial=0.0) / d),
            "mean_displacement_rel": float(moved.mean() / d) if moved.size else 0.0,
            "max_boundary_drift_rel": float(drift.max(initial=0.0) / d),
            "points": {**{name: int(((self.kind == k) & ~self.fixed).sum()) for k, name in
                          enumerate(("interior", "surface", "feature_edge", "corner"))},
                       "fixed": int(self.fixed.sum())},
            "n_feature_edges": int(self.n_feature_edges),
            "n_held_points": int(self.held_points.size),
            "min_quality": self.min_quality,
            "scaled_jacobian_before": _quality_summary(self.scaled_jacobian_before),
            "scaled_jacobian_after": _quality_summary(self.scaled_jacobian_after),
            "n_quality_failed_cells": len(self.quality_failed_cells),
            "quality_failed_cells": self.quality_failed_cells[:max_listed],
            "inverted_input": self.inverted_input[:max_listed].tolist(),
            "n_inverted_input": int(self.inverted_input.size),
            "n_failed_faces": len(self.failed_faces),
            "failed_faces": self.failed_faces[:max_listed],
            "n_failed_cells": len(self.failed_cells),
            "failed_cells": self.failed_cells[:max_listed],
            "iterations": len(self.history), "history": self.history,
            "timings_s": self.timings,
        }


def _quality_summary(sj):
    sj = sj[np.isfinite(sj)]
    if not sj.size:
        return None
    return {"min": float(sj.min()),
            **{f"p{q}": float(np.percentile(sj, q)) for q in (1, 5, 50)}}


def _fixed_points(mesh, faces, pin, pin_mask, pin_boundary):
    p = mesh.n_points
    fixed = np.ones(p, dtype=bool)
    fixed[mesh.cells.ravel()] = False                       # unused points stay fixed
    for _, conn in mesh.other_cells:                         # shared with other cells
        fixed[conn.ravel()] = True
    if pin is not None:
        ids = np.asarray(pin).ravel()
        if ids.size and (not np.issubdtype(ids.dtype, np.integer) or ids.min() < 0
                         or ids.max() >= p):
            raise InvalidArgumentError(f"`pin` must hold point ids in 0..{p - 1}; got "
                                       f"{ids[:5].tolist()}... ; check the id list.")
        fixed[ids.astype(np.int64)] = True
    if pin_mask is not None:
        if isinstance(pin_mask, str):
            if pin_mask not in mesh.point_data:
                raise InvalidArgumentError(
                    f"`pin_mask` {pin_mask!r} is not a point data array of "
                    f"{mesh.source or 'the mesh'}; it has {sorted(mesh.point_data)}.")
            pin_mask = mesh.point_data[pin_mask]
        mask = np.asarray(pin_mask)
        if mask.shape[0] != p or mask.ndim != 1:
            raise InvalidArgumentError(f"`pin_mask` must have shape ({p},); got {mask.shape}.")
        fixed |= mask != 0
    if pin_boundary:
        fixed[faces.faces[faces.boundary].ravel()] = True
    return fixed


def _floors(cls, tol):
    """Per-cell margin floor of the module docstring, and the guarded cells."""
    m0 = cls.min_margin
    guarded = ~((cls.status == INVERTED) | (cls.status == DEGENERATE))
    floor = np.maximum(np.minimum(0.25 * m0, 1e-3), 2 * tol.convexity)
    # A cell already at or below that floor may not get worse than it is.
    floor = np.where(m0 > floor, floor, m0 - 1e-3 * np.abs(m0))
    return floor, guarded


def _scaled_jacobian(points, cells):
    from hexmap.mesh.quality import cell_quality
    return cell_quality(Mesh(points, cells), ("scaled_jacobian",))["scaled_jacobian"]


class _Guard:
    """``guard(points) -> (k,) int``: the guarded cells a candidate step would break.

    A cell breaks when its signed volume is not positive, its smallest vertex-plane margin
    falls below its floor (:func:`_floors`) or, with a quality floor, its scaled Jacobian
    (VTK's) falls below ``qfloor``.  Cells rejected for quality are remembered
    (``quality_blocked``) for the report.
    """

    def __init__(self, cells, guarded_ids, floor, tol, qfloor=None):
        self.cells, self.ids, self.floor, self.tol = cells, guarded_ids, floor, tol
        self.qfloor = None if qfloor is None else qfloor[guarded_ids]
        self.quality_blocked = set()
        self.released = np.zeros(0, dtype=np.int64)

    def release(self, cell_ids):
        """No quality floor on these cells any more."""
        if self.qfloor is None:
            return
        self.released = np.union1d(self.released, cell_ids).astype(np.int64)
        self.qfloor[np.isin(self.ids, self.released)] = -np.inf

    def tighten(self, points):
        """Floor of the cells below theirs at ``points`` := their quality there."""
        if self.qfloor is None or not self.ids.size:
            return
        sj = _scaled_jacobian(points, self.cells[self.ids])
        low = sj < self.qfloor
        below = np.isin(self.ids, self.released) | low
        self.qfloor[below] = np.nan_to_num(sj[below], nan=-np.inf) - 1e-9

    def __call__(self, points):
        cells = self.cells[self.ids]
        c = _classify(points, cells, self.tol)
        bad = ~(c.volume > 0) | ~(c.min_margin >= self.floor[self.ids])
        if self.qfloor is not None and not bad.all():
            sj = _scaled_jacobian(points, cells)
            low = ~(sj >= self.qfloor)
            self.quality_blocked.update(self.ids[low & ~bad].tolist())
            bad |= low
        return self.ids[bad]


def _quality_floor(min_quality, sj0):
    """Per-cell scaled-Jacobian floor (``min_quality`` of :func:`planarize`): "auto" keeps
    every cell at or above :data:`QUALITY_FRACTION` of its own input value; a number is one
    floor for all cells, lowered for cells already below it to their input value (less a
    little slack: they may not get worse)."""
    slack = 1e-6 * np.maximum(np.abs(sj0), 1e-3)
    if isinstance(min_quality, str):
        value = np.where(sj0 > 0, QUALITY_FRACTION * sj0, -np.inf)
    else:
        value = np.full(sj0.shape, float(min_quality))
    return np.where(sj0 - slack > value, value, sj0 - slack)


def planarize(mesh, *, target=DEFAULT_TARGET, max_iter=50, pin=None, pin_mask=None,
              pin_boundary=False, pin_features=False, feature_angle=30.0, method="newton",
              local_global=0, normal_weight=10.0, relax=0, drift=20, drift_metric="surface",
              min_quality="auto", tol=TOL, progress=None):
    """Make every quadrilateral face planar and every hexahedron Configuration 1.

    Parameters
    ----------
    mesh : Mesh
    target : float
        Relative face warp (distance from the best-fit plane over the longer diagonal) to
        reach on every face; default :data:`DEFAULT_TARGET`.
    max_iter : int
        Gauss-Newton iterations at most.
    pin : (m,) int, optional
        Point ids that must not move.
    pin_mask : str or (p,) array, optional
        Points to pin: a point data name or an array, nonzero = pinned.
    pin_boundary : bool
        Pin every boundary point (then only interior points move).
    pin_features : bool
        Pin the points of feature edges and feature corners.
    feature_angle : float
        Degrees between boundary face normals above which an edge is a feature edge.
    method : {"newton", "lattice"}
        ``lattice``: refit a structured grid to a plane lattice
        (:class:`hexmap.PlaneLattice`); needs ``mesh.structured_shape`` or ``ijk`` point data.
    local_global : int
        Local/global iterations before Gauss-Newton (0: none).
    normal_weight : float
        How much more motion off the input boundary surface costs than motion along it
        (tangent plane; along feature edges).  Gauss-Newton runs in this metric first; if
        it stalls within 12 iterations it restarts from the input with isotropic steps.
    relax : int
        Relaxation iterations after convergence (default 0: none): closest-point steps in
        that metric, each followed by Gauss-Newton corrections back to ``target``; a step is
        kept only if it lowers the weighted displacement (a sum over all points) and breaks
        no cell.  It lowers that sum but measured, it can raise the largest displacement
        and boundary drift, hence off by default.
    drift : int
        Iterations of the drift phase after convergence (default 20; 0: none): points slide
        along the planarity constraints so that boundary points come back towards the input
        boundary surface (:func:`_planarsolve.reduce_drift`: SQP on the sum of squared
        distances, interior points free to absorb the motion, every step checked like the
        others).  Stops early when the largest drift falls by less than 1 % in 5 iterations.
    drift_metric : {"surface", "features"}
        What the drift phase brings back: ``surface`` (default) the distance of every
        boundary point from the input boundary surface (the triangles of its own input
        faces, what ``boundary_drift`` reports; a feature-edge point may slide off its
        feature line onto a neighbouring face); ``features``: feature-edge points from their
        input feature lines and feature corners from their input position, the others from
        the surface.
    min_quality : "auto", float or None
        Floor of VTK's scaled Jacobian, guarded at every step like convexity: "auto"
        (default) keeps every cell at or above :data:`QUALITY_FRACTION` (0.7) of its own
        input value; a number keeps every cell at or above it (cells already below it may
        not get worse); None: no floor.  Where the floor blocks Gauss-Newton from reaching
        ``target`` it is released on the cells it blocked and the run goes on: those cells
        are listed in ``quality_failed_cells`` (planarity and convexity are never traded,
        quality is).
    tol : Tolerances
        ``convexity`` and ``planarity`` of the cell classification.
    progress : callable(iteration, max_warp) or None

    Returns
    -------
    PlanarizeResult
    """
    if not isinstance(mesh, Mesh):
        raise InvalidArgumentError(f"`mesh` must be a hexmap.Mesh; got {type(mesh).__name__}.")
    if not (np.isfinite(target) and 0 < target < 1):
        raise InvalidArgumentError(f"`target` must be a relative warp in (0, 1); got {target}.")
    if method not in ("newton", "lattice"):
        raise InvalidArgumentError(f"`method` must be 'newton' or 'lattice'; got {method!r}.")
    if not (isinstance(feature_angle, (int, float, np.integer, np.floating))
            and 0 <= feature_angle <= 180):
        raise InvalidArgumentError(f"`feature_angle` must be degrees in [0, 180]; got "
                                   f"{feature_angle!r}.")
    if int(max_iter) < 0 or int(local_global) < 0 or int(relax) < 0:
        raise InvalidArgumentError("`max_iter`, `local_global` and `relax` must be >= 0; got "
                                   f"{max_iter}, {local_global} and {relax}.")
    if int(drift) < 0:
        raise InvalidArgumentError(f"`drift` must be >= 0; got {drift}.")
    if drift_metric not in ("surface", "features"):
        raise InvalidArgumentError(f"`drift_metric` must be 'surface' or 'features'; got "
                                   f"{drift_metric!r}.")
    if not (min_quality is None or min_quality == "auto" or (
            isinstance(min_quality, (int, float)) and -1 <= min_quality <= 1)):
        raise InvalidArgumentError(f"`min_quality` must be 'auto', None or a scaled Jacobian "
                                   f"in [-1, 1]; got {min_quality!r}.")
    if not (np.isfinite(normal_weight) and normal_weight > 0):
        raise InvalidArgumentError(f"`normal_weight` must be a positive number; got "
                                   f"{normal_weight}.")
    report = progress or (lambda it, warp: None)
    timings, history = {}, []
    t0 = time.perf_counter()
    x0 = mesh.points
    cells = mesh.cells
    faces = unique_faces(cells)
    fq = faces.faces
    fixed = _fixed_points(mesh, faces, pin, pin_mask, pin_boundary)
    kind, normal, tangent, n_feat, fedges = ps.vertex_frames(
        x0, fq, faces.boundary, feature_angle, fixed, return_edges=True)
    if pin_features:
        fixed = fixed | (kind == ps.EDGE) | (kind == ps.FIXED)
    B = ps.reduction(kind, normal, tangent, fixed, 1.0)     # isotropic: to converge
    col_point = np.repeat(np.flatnonzero(~fixed), 3)
    cls0 = _classify(x0, cells, tol)
    floor, guarded = _floors(cls0, tol)
    guarded_ids = np.flatnonzero(guarded)
    sj0 = _scaled_jacobian(x0, cells) if cells.shape[0] else np.zeros(0)
    qfloor = None if min_quality is None else _quality_floor(min_quality, sj0)
    bad = _Guard(cells, guarded_ids, floor, tol, qfloor)
    warp0 = quad_warps(x0[fq])[1]
    timings["setup"] = time.perf_counter() - t0

    x = x0
    stop = "converged"
    active = np.ones(B.shape[1], dtype=bool)
    held = np.zeros(mesh.n_points, dtype=bool)
    max0 = float(np.nanmax(warp0, initial=0.0))
    report(0, max0)
    if method == "lattice":
        t = time.perf_counter()
        x = _lattice_points(mesh)          # checked like any result, in _finish
        timings["lattice"] = time.perf_counter() - t
        history.append({"phase": "lattice", "iteration": 1,
                        "max_warp": float(np.nanmax(quad_warps(x[fq])[1], initial=0.0)),
                        "step": 1.0})
    elif max0 > target and not B.shape[1]:
        stop = "nothing can move (every point is fixed)"
    elif max0 > target:
        y = np.zeros(B.shape[1])
        if local_global:
            t = time.perf_counter()
            lg = ps.LocalGlobal(x0.ravel(), fq, B)
            for it in range(int(local_global)):
                y_new = lg.step(y)
                x_new = x0 + (B @ y_new).reshape(-1, 3)
                if bad(x_new).size:
                    break                              # back off: keep the last good iterate
                y, x = y_new, x_new
                w = float(np.nanmax(quad_warps(x[fq])[1], initial=0.0))
                history.append({"phase": "local_global", "iteration": it + 1,
                                "max_warp": w, "step": 1.0})
                report(it + 1, w)
            timings["local_global"] = time.perf_counter() - t
        t = time.perf_counter()
        # First in the boundary metric (keeps the boundary close); if that stalls, again
        # from the start with isotropic steps (converges where the metric makes it stiff).
        Bw, Bwinv = ps.reduction(kind, normal, tangent, fixed, normal_weight, inverse=True)
        x_start = x
        x, stop = ps.levenberg_marquardt(x0, x, fq, Bw, bad, target, min(int(max_iter), 12),
                                         active, col_point, held, cells, history, report)
        if stop != "converged" and int(max_iter) > 12:
            held[:] = False
            active[:] = True
            x, stop = ps.levenberg_marquardt(x0, x_start, fq, B, bad, target,
                                             int(max_iter) - 12, active, col_point, held,
                                             cells, history, report)
        if stop != "converged" and bad.quality_blocked and int(max_iter) > 12:
            # The quality floor is the one guard that may give way to planarity: once more,
            # without it on the cells it blocked (reported in quality_failed_cells).
            bad.release(sorted(bad.quality_blocked))
            history.append({"phase": "gauss_newton", "iteration": 0,
                            "max_warp": float(np.nanmax(quad_warps(x[fq])[1], initial=0.0)),
                            "quality_floor_released": len(bad.released)})
            held[:] = False
            active[:] = True
            x, stop = ps.levenberg_marquardt(x0, x_start, fq, B, bad, target,
                                             int(max_iter) - 12, active, col_point, held,
                                             cells, history, report)
        timings["gauss_newton"] = time.perf_counter() - t
        if stop == "converged" and relax and normal_weight != 1:
            t = time.perf_counter()
            x = ps.relax(x0, x, fq, Bw, Bwinv, B, bad, target, int(relax), active, history)
            timings["relax"] = time.perf_counter() - t
        if stop == "converged" and drift:
            t = time.perf_counter()
            bad.tighten(x)          # a cell already below its quality floor gets no worse
            surface = ps.BoundarySurface(x0, fq[faces.boundary], kind, fixed, fedges,
                                         features=drift_metric == "features")
            x = ps.reduce_drift(x, fq, surface, fixed, bad, cells, target, int(drift), history)
            timings["drift"] = time.perf_counter() - t

    t = time.perf_counter()
    result = _finish(mesh, x, faces, cls0, warp0, kind, fixed, n_feat, held, guarded, target,
                     tol, method, history, timings, stop, sj0, qfloor, min_quality)
    timings["check"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    return result


def _lattice_points(mesh):
    from .lattice import lattice_structure, refit
    shape, grid_points = lattice_structure(mesh)
    lat, _, _ = refit(grid_points, shape)
    if "ijk" in mesh.point_data:
        ijk = np.asarray(mesh.point_data["ijk"]).astype(np.int64).reshape(mesh.n_points, -1)
        ni, nj = shape[0] + 1, shape[1] + 1
        return lat.points[ijk[:, 0] + ni * (ijk[:, 1] + nj * ijk[:, 2])]
    return lat.points


def _rounding_why(quad, warp_abs, warp_rel, target):
    """Why a face stays above ``target`` when its warp is the rounding of its coordinates
    (:data:`hexmap.mesh.check.ROUNDING_WARP_ULPS`, as ``hexmap check`` judges it: a warped
    grid of 0.4 cells moved to 1e6 ends at ~1e-10, above the default target 1e-12), else
    None: more iterations or pins cannot help there."""
    from hexmap.mesh.check import ROUNDING_WARP_ULPS, rounding_tolerance
    top = float(np.abs(quad).max())
    if not (np.isfinite(warp_abs) and warp_abs <= ROUNDING_WARP_ULPS * np.finfo(float).eps * top):
        return None
    suggest = rounding_tolerance(warp_rel) if warp_rel > 0 else target
    return (f"its warp is no more than rounding its coordinates does (|x| up to {top:.3g}, "
            f"an ulp {np.spacing(top):.2g}): float64 cannot hold the face planar to "
            f"{target:g} this far from the origin for its size; ask for a target it can "
            f"hold (--target {suggest:g}; hexmap check accepts {TOL.planarity:g}), or write "
            "the mesh from its source in coordinates nearer its own origin")


def _why_face(fid, faces, fixed, held, inverted, stop, file_ids):
    pts = faces.faces[fid]
    cs = [int(c) for c in faces.face_cells[fid] if c >= 0]
    if np.all(fixed[pts]):
        return ("all four corners are fixed (pinned, or shared with non-hexahedral cells): "
                "unpin some of them, or use --split")
    bad = [c for c in cs if inverted[c]]
    if bad:
        return f"it belongs to cell {file_ids[bad[0]]}, inverted or degenerate in the input"
    if np.any(held[pts]):
        return ("corners held in place so that a neighbouring cell stays strictly convex; "
                "use --split")
    return (f"{stop}: the planarity constraints around this face, the boundary and the "
            "convexity guard leave no descent (try more iterations, a larger feature angle, "
            "fewer pins, or --split)")


def _finish(mesh, x, faces, cls0, warp0, kind, fixed, n_feat, held, guarded, target, tol,
            method, history, timings, stop, sj0, qfloor, min_quality):
    fq = faces.faces
    sj1 = _scaled_jacobian(x, mesh.cells) if mesh.n_cells else np.zeros(0)
    quality_failed = []
    if qfloor is not None:
        for c in np.flatnonzero(guarded & ~(sj1 >= qfloor)):
            quality_failed.append({"cell": int(mesh.file_ids[c]), "scaled_jacobian_before":
                                   float(sj0[c]), "scaled_jacobian": float(sj1[c]),
                                   "floor": float(qfloor[c])})
    cls1 = _classify(x, mesh.cells, tol)
    abs1, warp1 = quad_warps(x[fq])
    inverted = ~guarded
    failed_faces = []
    over = np.flatnonzero(~(warp1 <= target))
    for fid in over[np.argsort(-np.nan_to_num(warp1[over], nan=np.inf), kind="stable")]:
        why = _rounding_why(x[fq[fid]], abs1[fid], warp1[fid], target) or \
            _why_face(fid, faces, fixed, held, inverted, stop, mesh.file_ids)
        failed_faces.append({"face": int(fid), "points": fq[fid].tolist(),
                             "cells": [int(mesh.file_ids[c]) for c in faces.face_cells[fid]
                                       if c >= 0],
                             "warp": float(warp1[fid]),
                             "why": why})
    failed_cells = []
    for c in np.flatnonzero(cls1.status != CONFIG1):
        why = STATUS_NAMES[int(cls1.status[c])]
        if inverted[c]:
            why += " (inverted or degenerate in the input; not repaired)"
        elif cls1.status[c] == 1:
            f = int(np.nanargmax(cls1.warp_rel[c]))
            why += f" (face {ref.FACE_NAMES[f]} relative warp {cls1.warp_rel[c, f]:.3g})"
        failed_cells.append({"cell": int(mesh.file_ids[c]),
                             "status": STATUS_NAMES[int(cls1.status[c])],
                             "why": why})
    moved = np.linalg.norm(x - mesh.points, axis=1)
    point_data = dict(mesh.point_data)
    point_data["displacement"] = x - mesh.points
    stale = mesh.moved(x)       # the input geometry's arrays kept as before_<name>
    cell_data = dict(stale.cell_data)
    cell_data["max_face_warp"] = np.nanmax(cls1.warp_rel, axis=1)
    cell_data["status"] = cls1.status.astype(np.int8)
    out = Mesh(x, mesh.cells, point_data=point_data, cell_data=cell_data,
               other_cells=mesh.other_cells, structured_shape=mesh.structured_shape,
               source=mesh.source, file_ids=mesh.file_ids, other_file_ids=mesh.other_file_ids,
               other_cell_data=mesh.other_cell_data)
    out.renamed_stale, out.stale_names = stale.renamed_stale, stale.stale_names
    diag = float(np.linalg.norm(np.ptp(mesh.points, axis=0))) if mesh.n_points else 0.0
    return PlanarizeResult(
        mesh=out, ok=not failed_faces and not failed_cells, faces=faces,
        warp_before=warp0, warp_after=warp1, status_before=cls0.status,
        status_after=cls1.status, displacement=moved, diagonal=diag,
        boundary_drift=ps.boundary_drift(mesh.points, x, fq[faces.boundary]), kind=kind,
        n_feature_edges=n_feat, fixed=fixed, held_points=np.flatnonzero(held),
        inverted_input=np.flatnonzero(inverted), failed_faces=failed_faces,
        failed_cells=failed_cells, history=history, timings=timings, target=float(target),
        scaled_jacobian_before=sj0, scaled_jacobian_after=sj1, quality_floor=qfloor,
        quality_failed_cells=quality_failed, min_quality=min_quality,
        method=method, tol=tol, stop_reason=stop)

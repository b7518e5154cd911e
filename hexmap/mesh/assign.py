"""Birational weights for every cell of a mesh, by the theorem that applies to the cell.

:func:`assign_weights` is the one entry point behind ``hexmap weights``:

- cells in **Configuration 1** (planar faces, strictly convex) get Theorem 2's weights
  (:func:`hexmap.hexahedral_weights`, or :func:`hexmap.conforming_weights` for weights that
  agree across shared faces);
- with ``theorem="auto"``, the other cells that are in **Configuration 2** (one pair of
  opposite faces doubly ruled quadrics, :func:`hexmap.classify_config2`) get Theorem 3's
  weights with their quadric axis (:func:`hexmap.quadric_weights`);
- every other cell gets NaN weights and ``theorem == 0``; :attr:`MeshWeights.valid` says
  which cells have weights, and the classification says why the others do not.
"""

from typing import NamedTuple, Optional

import numpy as np

from hexmap._validation import check_tol, corner_rows, corners_of
from hexmap.cell import geometry
from hexmap.cell.geometry import CellClassification, classify_cells, classify_compiled
from hexmap.cell.maps import theorem_weights
from hexmap.errors import InvalidArgumentError
from hexmap.tolerances import TOL

#: The weight strategies of :func:`assign_weights`.
STRATEGIES = ("closest", "unit", "conforming", "explicit")

#: The theorem choices of :func:`assign_weights`.
THEOREMS = ("2", "auto")


class MeshWeights(NamedTuple):
    """Result of :func:`assign_weights`.

    Attributes
    ----------
    weights : (n, 8) float
        Birational weights in VTK corner order; NaN where not ``valid``.
    alpha_beta_gamma : (n, 3) float
        The constants of each cell's closed-form inverse; NaN where not ``valid``.
    theorem : (n,) int8
        2 (Theorem 2), 3 (Theorem 3) or 0 (no birational weights).
    quadric_axis : (n,) int8
        The reference axis (0 = s, 1 = t, 2 = u) of the quadric pair of Theorem 3 cells;
        -1 for the others.
    valid : (n,) bool
        Cells with weights (``theorem > 0``).
    classification : CellClassification
        The Configuration 1 classification of every cell (``reason(c)`` says why a cell
        is not in Configuration 1).
    conforming : ConformingResult or None
        With ``strategy="conforming"``: the solver's result (interior faces, face and point
        mismatches, iterations).
    cell_face_mismatch : (n,) float or None
        With ``strategy="conforming"``: per cell, the largest mismatch over its interior
        faces with neighbours that have weights (0 for none); NaN for cells without.
    """

    weights: np.ndarray
    alpha_beta_gamma: np.ndarray
    theorem: np.ndarray
    quadric_axis: np.ndarray
    valid: np.ndarray
    classification: CellClassification
    conforming: Optional[object]
    cell_face_mismatch: Optional[np.ndarray]


def _points_cells(mesh):
    cells = getattr(mesh, "cells", None)
    if hasattr(mesh, "points") and isinstance(cells, np.ndarray) and cells.ndim == 2:
        return mesh.points, mesh.cells
    return corner_rows(corners_of(mesh, allow_empty=True))


def cell_face_mismatches(n_cells, pairs, face_mismatch, valid):
    """``(n,)``: per cell, the largest of ``face_mismatch`` over its interior faces (``pairs
    (f, 2)``, the two cells of each face), 0 for a cell without any, NaN where not
    ``valid``."""
    out = np.zeros(n_cells)
    m = np.where(np.isfinite(face_mismatch), face_mismatch, 0.0)
    if len(pairs):
        np.maximum.at(out, pairs[:, 0], m)
        np.maximum.at(out, pairs[:, 1], m)
    out[~valid] = np.nan
    return out


def assign_weights(mesh, theorem="auto", strategy="closest", free=None, tol=TOL,
                   progress=None):
    """Birational weights per cell, by the theorem that applies to each cell.

    Parameters
    ----------
    mesh : Mesh or (n, 8, 3) float corners
    theorem : {"auto", "2"}
        ``"2"``: Theorem 2 only (Configuration 1 cells); ``"auto"``: also Theorem 3 for
        Configuration 2 cells.
    strategy : {"closest", "unit", "conforming", "explicit"}
        How the four free weights of each cell are chosen (:func:`hexmap.hexahedral_weights`;
        ``"conforming"``: :func:`hexmap.conforming_weights` over the cells of both theorems).
        ``"explicit"`` needs ``free``.
    free : (4,) or (n, 4) float, optional
        ``(w000, w100, w010, w001)`` per cell, finite and > 0, for ``strategy="explicit"``
        (rows of cells that get no weights are ignored).
    tol : Tolerances
    progress : callable(fraction) or None
        Called with the fraction done (0..1) during the classification and the corner
        determinants (blocks of cells), e.g. ``cli._common.PhaseProgress.part``.

    Returns
    -------
    MeshWeights

    Examples
    --------
    >>> import hexmap
    >>> from hexmap.meshing.samples import projective_grid
    >>> mesh, _ = projective_grid((2, 2, 2))
    >>> res = hexmap.assign_weights(mesh, strategy="conforming")
    >>> bool(res.valid.all()), sorted(set(res.theorem.tolist()))
    (True, [2])
    >>> bool(res.conforming.face_mismatch.max() < 1e-12)
    True
    """
    tol = check_tol(tol)
    if theorem == 2 and not isinstance(theorem, bool):  # the number 2 was refused with
        theorem = "2"                                  # "must be one of ('2', 'auto')"
    if theorem not in THEOREMS:
        raise InvalidArgumentError(f"`theorem` must be one of {THEOREMS}; got {theorem!r}.")
    if strategy not in STRATEGIES:
        raise InvalidArgumentError(f"`strategy` must be one of {STRATEGIES}; got {strategy!r}.")
    if (strategy == "explicit") != (free is not None):
        raise InvalidArgumentError("`free` weights go with strategy='explicit' (and it needs "
                                   f"them); got strategy={strategy!r} and free="
                                   f"{'given' if free is not None else 'None'}.")
    points, cells = _points_cells(mesh)
    n = len(cells)
    # A Mesh goes to theorem_weights as it is: its points and cells, no (n, 8, 3) corners.
    corners = mesh if hasattr(mesh, "points") and hasattr(mesh, "cells") else \
        points.reshape(n, 8, 3)
    # Shares of the time on 1e6 cells: classification 0-0.5, determinants 0.5-0.8, the rest.
    part = (lambda lo, hi: None) if progress is None else (
        lambda lo, hi: (lambda f: progress(lo + f * (hi - lo))))
    if geometry.compiled_for(n):             # (its threshold read now: tests patch it)
        cls = classify_compiled(points, cells, tol=tol, margins=False, progress=part(0.0, 0.5))
    else:                   # a small mesh: numpy, no numba import (the same classification)
        cls = classify_cells(points[cells], tol=tol)
        if progress is not None:
            part(0.0, 0.5)(1.0)
    if free is not None:
        free = np.array(free, dtype=np.float64)
        if free.shape not in ((4,), (n, 4)):
            raise InvalidArgumentError(f"`free` must have shape (4,) or ({n}, 4); got "
                                       f"{free.shape}.")
    conf = None
    weights, abg, kind, axis = theorem_weights(
        corners, theorem=theorem, free=free, tol=tol,
        strategy="unit" if strategy == "unit" else "closest", classification=cls,
        progress=part(0.5, 0.8))
    if strategy == "conforming":
        # One mesh-wide solve over both theorems' cells: shared planar and curved faces agree
        # where the geometry allows (face_mismatch says how well).
        from .conforming import conforming_weights
        conf = conforming_weights(points, cells, tol=tol, theorem=theorem)
        same = conf.valid
        weights[same] = conf.weights[same]
        abg[same] = np.stack([conf.alpha, conf.beta, conf.gamma], axis=1)[same]
    if progress is not None:
        progress(1.0)
    cell_mm = None
    if conf is not None:
        cell_mm = cell_face_mismatches(n, conf.faces, conf.face_mismatch, conf.valid)
    return MeshWeights(weights, abg, kind, axis, kind > 0, cls, conf, cell_mm)

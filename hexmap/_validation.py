"""Validators of the public entry points: one home for the checks and their messages.

Each returns the validated array in the dtype and layout the algorithms use, or raises
:class:`~hexmap.errors.InvalidArgumentError` with a message that names the argument, what
was expected, what was found, and the fix.  Validation happens once, where a public
function receives its input; internal calls pass arrays already checked.
"""

import numpy as np

from hexmap.errors import InvalidArgumentError


def check_real(a, name):
    """``a`` (an ndarray) if it holds real numbers (a float or integer dtype); complex values
    (whose imaginary part a float conversion drops with only a warning), booleans, objects
    and strings raise naming ``name``."""
    if a.dtype.kind not in "fiu":
        raise InvalidArgumentError(f"`{name}` must be a float or integer array; got dtype "
                                   f"{a.dtype} (convert it with np.asarray({name}, "
                                   f"dtype=float) if its values are real numbers).")
    return a


def unmasked(a, name):
    """``a`` itself, unless it is a ``numpy.ma.MaskedArray`` with masked entries: numpy's
    conversions drop the mask (the hidden values would be used as if valid), so those raise
    naming ``name`` and the two ways out."""
    if isinstance(a, np.ma.MaskedArray) and np.ma.getmaskarray(a).any():
        n = int(np.ma.getmaskarray(a).sum())
        raise InvalidArgumentError(
            f"`{name}` is a masked array with {n} masked value(s); hexmap does not read masks "
            f"(their hidden values would be used): pass the unmasked rows, or "
            f"{name}.filled(np.nan) to give them NaN (non-finite rows are reported as such).")
    return a


def check_tol(tol, name="tol"):
    """``tol`` if it is a :class:`hexmap.Tolerances`; anything else (a bare number, None)
    raises naming ``name`` and how to make one."""
    from hexmap.tolerances import Tolerances
    if not isinstance(tol, Tolerances):
        raise InvalidArgumentError(f"`{name}` must be a hexmap.Tolerances, e.g. hexmap.TOL or "
                                   f"hexmap.TOL.with_(inside=1e-8); got {type(tol).__name__} "
                                   f"{tol!r}.")
    return tol


def check_corners(corners, name="corners"):
    """Validate ``corners`` as a finite ``(n, 8, 3)`` float array (public entry points)."""
    corners = np.asarray(unmasked(corners, name))
    if corners.ndim != 3 or corners.shape[1:] != (8, 3):
        raise InvalidArgumentError(f"`{name}` must have shape (n, 8, 3) (8 corners per cell in "
                                   f"VTK_HEXAHEDRON order); got {corners.shape}.")
    corners = check_real(corners, name).astype(np.float64, copy=False)
    bad = ~np.isfinite(corners).all(axis=(1, 2))
    if bad.any():
        raise InvalidArgumentError(f"`{name}` has NaN or infinite coordinates in cells "
                                   f"{np.flatnonzero(bad)[:10].tolist()}; fix those cells.")
    return corners


def corner_array(corners, name="corners"):
    """``corners`` as a float64 ``(n, 8, 3)`` array, NaN allowed (for the classifiers, which
    report such cells); anything else raises naming the shape."""
    unmasked(corners, name)
    try:
        arr = np.asarray(corners, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"`{name}` must be an (n, 8, 3) float array (8 corners per "
                                   f"cell in VTK_HEXAHEDRON order); got "
                                   f"{type(corners).__name__}." + mesh_hint(corners)) from None
    if arr.ndim != 3 or arr.shape[1:] != (8, 3):
        raise InvalidArgumentError(f"`{name}` must have shape (n, 8, 3) (8 corners per cell in "
                                   f"VTK_HEXAHEDRON order; mesh.corners of a hexmap.Mesh); got "
                                   f"{arr.shape}.")
    return arr


def check_rows(name, a, k, width):
    """``a`` as a float ``(k, width)`` array, one row per cell (``k=None``: any number)."""
    a = np.asarray(unmasked(a, name))
    if a.ndim != 2 or a.shape[1] != width or (k is not None and a.shape[0] != k):
        want = f"({k}, {width})" if k is not None else f"(k, {width})"
        raise InvalidArgumentError(f"`{name}` must have shape {want}, one row per cell; got "
                                   f"{a.shape}.")
    return check_real(a, name).astype(np.float64, copy=False)


def check_cell_ids(cell_ids, k, n_cells):
    """Validate ``cell_ids`` for ``k`` rows of a set of ``n_cells`` precomputed cells.

    Returns None when ``cell_ids`` is None and ``k == n_cells`` (one row per cell), else the
    ``(k,)`` integer array; raises :class:`InvalidArgumentError` otherwise.
    """
    if cell_ids is None:
        if k != n_cells:
            raise InvalidArgumentError(f"without `cell_ids`, one row per cell is needed "
                                       f"({n_cells}); got {k} rows.")
        return None
    cell_ids = np.asarray(cell_ids)
    if cell_ids.shape != (k,) or not np.issubdtype(cell_ids.dtype, np.integer):
        raise InvalidArgumentError(f"`cell_ids` must be an integer array of shape ({k},); "
                                   f"got {cell_ids.dtype} {cell_ids.shape}.")
    if k and (cell_ids.min() < 0 or cell_ids.max() >= n_cells):
        raise InvalidArgumentError(f"`cell_ids` must lie in 0..{n_cells - 1}; got "
                                   f"{cell_ids.min()}..{cell_ids.max()}.")
    return cell_ids


def check_points(points):
    """``points`` as a C-contiguous float64 ``(k, 3)`` array (integers accepted)."""
    points = np.asarray(unmasked(points, "points"))
    if points.ndim != 2 or points.shape[1] != 3:
        raise InvalidArgumentError(f"`points` must have shape (k, 3); got {points.shape}.")
    if not (np.issubdtype(points.dtype, np.floating) or np.issubdtype(points.dtype, np.integer)):
        raise InvalidArgumentError(f"`points` must be numeric; got dtype {points.dtype}.")
    return np.ascontiguousarray(points, dtype=np.float64)


def mesh_hint(obj):
    """The sentence that names the conversion of ``obj`` (a path, a pyvista dataset, a
    meshio or scikit-fem mesh) to a :class:`hexmap.Mesh`; ``""`` for anything else."""
    import os
    if isinstance(obj, (str, bytes, os.PathLike)):
        return " Read the file first: hexmap.read(path)."
    module = type(obj).__module__.split(".")[0]
    hint = {"pyvista": "hexmap.io.from_pyvista(dataset)", "vtkmodules": "hexmap.io.from_pyvista(dataset)",
            "meshio": "hexmap.io.from_meshio(m)", "skfem": "hexmap.io.from_skfem(m)"}.get(module)
    return f" Convert it first: {hint}." if hint else ""


def not_a_mesh(obj, name="mesh", what="a hexmap.Mesh"):
    """The :class:`InvalidArgumentError` for ``obj`` passed where a mesh was expected."""
    return InvalidArgumentError(f"`{name}` must be {what}; got {type(obj).__name__}."
                                + mesh_hint(obj))


def corners_of(mesh, allow_empty=False):
    """The ``(n, 8, 3)`` float corners of a :class:`hexmap.Mesh` or of corners, n >= 1
    (``allow_empty``: n >= 0)."""
    corners = getattr(mesh, "corners", mesh)
    what = "a hexmap.Mesh or (n, 8, 3) corners" + ("" if allow_empty else " with n >= 1")
    try:
        corners = np.asarray(corners, dtype=np.float64)
    except (TypeError, ValueError):     # a pyvista / meshio / scikit-fem mesh, a path
        raise not_a_mesh(mesh, what=what) from None
    if corners.ndim != 3 or corners.shape[1:] != (8, 3) or (len(corners) == 0
                                                            and not allow_empty):
        if corners.ndim == 0 or mesh_hint(mesh):
            raise not_a_mesh(mesh, what=what)
        raise InvalidArgumentError(f"`mesh` must be {what}; got shape {corners.shape}.")
    return corners


def corner_rows(corners):
    """``(points (8n, 3), cells (n, 8))`` of ``corners (n, 8, 3)``: every cell its own 8
    points, so a kernel of ``(points, cells)`` runs on bare corners (a view of ``corners``
    where they are C-contiguous float64)."""
    corners = np.ascontiguousarray(corners, dtype=np.float64)
    n = len(corners)
    return corners.reshape(8 * n, 3), np.arange(8 * n, dtype=np.int64).reshape(n, 8)


def check_connectivity(points, cells, k, name):
    """``(points (p, 3) float, cells (m, k) int64)`` with every id in ``0..p-1``; ``name``
    is the argument the message names."""
    points = np.asarray(unmasked(points, "points"), dtype=np.float64)
    cells = np.asarray(unmasked(cells, name))
    if points.ndim != 2 or points.shape[1] != 3:
        raise InvalidArgumentError(f"`points` must have shape (p, 3); got {points.shape}.")
    if cells.ndim != 2 or cells.shape[1] != k:
        raise InvalidArgumentError(f"`{name}` must have shape (m, {k}); got {cells.shape}.")
    if not np.issubdtype(cells.dtype, np.integer):
        raise InvalidArgumentError(f"`{name}` must hold integer point ids; got {cells.dtype}.")
    cells = cells.astype(np.int64)
    if cells.size and (cells.min() < 0 or cells.max() >= len(points)):
        raise InvalidArgumentError(f"`{name}` has point ids outside 0..{len(points) - 1}; "
                                   "the connectivity does not match `points`.")
    return points, cells


def check_weights(weights, n_cells, name="weights"):
    """``weights`` as a float ``(n_cells, 8)`` array (values are checked by the theorems)."""
    weights = np.asarray(unmasked(weights, name))
    if weights.shape != (n_cells, 8):
        raise InvalidArgumentError(f"`{name}` must have shape ({n_cells}, 8), one row of 8 "
                                   f"weights per cell in VTK corner order; got {weights.shape}.")
    return check_real(weights, name).astype(np.float64, copy=False)


def kernel_array(a, dtype):
    """``a`` as a C-contiguous ``dtype`` array, read-only (a view when it is writable).

    numba compiles one signature per argument type, and a read-only array (a mesh read from
    a file comes back in read-only maps) is another type than a writable one: passing every
    input array of a kernel read-only compiles each kernel once, not twice (a cold compile
    of ``classify_kernel`` or ``cell_records`` costs 10-17 s)."""
    a = np.ascontiguousarray(a, dtype=dtype)
    if a.flags.writeable:
        a = a.view()
        a.flags.writeable = False
    return a

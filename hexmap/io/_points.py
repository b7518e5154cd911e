"""Point clouds: CSV, NPY and VTK point sets in; CSV, NPY and VTP with named arrays out."""

from pathlib import Path

import numpy as np

from ..errors import InvalidArgumentError, InvalidMeshError, MeshFileNotFoundError, MeshFormatError
from ._atomic import atomic_output

POINT_READ_FORMATS = (".csv", ".npy", ".vtp", ".vtu", ".vtk", ".vts")
POINT_WRITE_FORMATS = (".csv", ".npy", ".vtp")


def _is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def _read_csv(path):
    with open(path, encoding="utf-8-sig") as fh:
        lines = [ln for ln in fh.read().splitlines() if ln.strip() and not ln.startswith("#")]
    if not lines:
        return np.zeros((0, 3))
    delim = "," if "," in lines[0] else None
    first = [f.strip() for f in lines[0].split(delim)]
    columns, named = [0, 1, 2], False
    if not all(_is_number(f) for f in first):       # a header line
        names = [f.lower().strip('"\'') for f in first]
        if all(c in names for c in "xyz"):
            columns, named = [names.index(c) for c in "xyz"], True
        elif len(names) != 3:
            raise MeshFormatError(f"{path}: the CSV header {first} has no x, y, z columns; "
                                  "name them x,y,z or give exactly 3 columns.")
        lines = lines[1:]
    try:
        rows = [[float(f) for f in ln.split(delim)] for ln in lines]
        table = np.array(rows, dtype=np.float64)
    except ValueError as exc:
        raise MeshFormatError(f"{path}: a CSV row is not numeric or has a different number of "
                              f"columns ({exc}); fix the file.") from None
    if table.ndim != 2 or (table.size and table.shape[1] < 3) or (
            table.size and table.shape[1] != 3 and not named):
        width = table.shape[1] if table.ndim == 2 else 0
        raise MeshFormatError(f"{path}: expected 3 columns x, y, z; got {width}. Give 3 "
                              "columns or a header naming x, y, z.")
    return table[:, columns] if table.size else np.zeros((0, 3))


def read_points(path):
    """Read points from CSV (3 columns or a header naming x, y, z; header optional), NPY
    (a ``(k, 3)`` array or a structured array with fields x, y, z) or a VTK file (its
    points: .vtp, .vtu, .vtk, .vts).

    Returns
    -------
    points : (k, 3) float64, finite
    """
    path = Path(path)
    if not path.exists():
        raise MeshFileNotFoundError(f"{path}: points file not found; check the path.")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        pts = _read_csv(path)
    elif suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise MeshFormatError(f"{path}: not a readable .npy file ({exc}).") from None
        if arr.dtype.names and all(c in arr.dtype.names for c in "xyz"):
            arr = np.stack([arr[c] for c in "xyz"], axis=-1)
        pts = arr
    elif suffix in (".vtp", ".vtu", ".vtk", ".vts"):
        from ._vtk import read_dataset
        import pyvista as pv
        pts = np.asarray(pv.wrap(read_dataset(path)).points)
    else:
        raise MeshFormatError(f"{path}: unknown points format {suffix or '(no extension)'!r}; "
                              f"hexmap reads points from {', '.join(POINT_READ_FORMATS)}.")
    pts = np.asarray(pts)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.dtype.kind not in "biuf":
        raise MeshFormatError(f"{path}: points must be a (k, 3) numeric array; got shape "
                              f"{pts.shape} dtype {pts.dtype}.")
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise InvalidMeshError(f"{path}: {bad.sum()} point(s) have NaN or infinite coordinates "
                               f"(first rows: {np.flatnonzero(bad)[:10].tolist()}); fix them.")
    return pts


def _columns(arrays, k):
    """[(column name, (k,) array)] of named ``(k,)`` or ``(k, c)`` arrays."""
    cols = []
    for name, arr in arrays.items():
        arr = np.asarray(arr)
        if len(arr) != k:
            raise InvalidArgumentError(f"array {name!r} has {len(arr)} rows; there are {k} "
                                       "points.")
        arr = arr.reshape(k, -1)
        if arr.shape[1] == 1:
            cols.append((name, arr[:, 0]))
        else:
            cols += [(f"{name}_{c}", arr[:, c]) for c in range(arr.shape[1])]
    return cols


def write_points(path, points, arrays=None, protect=()):
    """Write ``points (k, 3)`` and named ``arrays`` (each ``(k,)`` or ``(k, c)``) atomically.

    .csv: header ``x,y,z,<name>`` (multi-component arrays as ``<name>_0, <name>_1, ...``),
    full float precision.  .npy: a structured array with the same fields (plain ``(k, 3)``
    float64 when there are no arrays).  .vtp: VTK poly data with vertex cells and point data.
    ``protect`` lists input files the output must not replace.
    """
    path = Path(path)
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InvalidArgumentError(f"`points` must have shape (k, 3); got {points.shape}.")
    arrays = dict(arrays or {})
    k = len(points)
    suffix = path.suffix.lower()
    if suffix not in POINT_WRITE_FORMATS:
        raise MeshFormatError(f"{path}: unknown points output format "
                              f"{suffix or '(no extension)'!r}; hexmap writes "
                              f"{', '.join(POINT_WRITE_FORMATS)}.")
    cols = [("x", points[:, 0]), ("y", points[:, 1]), ("z", points[:, 2])] + _columns(arrays, k)
    with atomic_output(path, protect=protect) as tmp:
        if suffix == ".csv":
            table = np.column_stack([c for _, c in cols]) if k else np.zeros((0, len(cols)))
            fmts = ["%d" if c.dtype.kind in "biu" else "%.17g" for _, c in cols]
            np.savetxt(tmp, table, delimiter=",", fmt=fmts, header=",".join(n for n, _ in cols),
                       comments="")
        elif suffix == ".npy":
            if not arrays:
                np.save(tmp, points)
            else:
                rec = np.empty(k, dtype=[(n, c.dtype) for n, c in cols])
                for n, c in cols:
                    rec[n] = c
                np.save(tmp, rec)
        else:
            import pyvista as pv
            cloud = pv.PolyData(points)
            for name, arr in arrays.items():
                arr = np.asarray(arr)
                cloud.point_data[name] = arr.astype(np.uint8) if arr.dtype == bool else arr
            cloud.save(str(tmp), binary=True)

"""Point clouds: CSV, NPY, VTK point sets and surfaces (.stl/.ply/.obj) in; CSV, NPY, VTP
and VTU with named arrays out (a surface's polygons kept in a .vtp/.vtu)."""

import contextlib
import itertools
import struct
import sys
from pathlib import Path

import numpy as np

from hexmap.errors import (
    InvalidArgumentError,
    InvalidMeshError,
    MeshFileNotFoundError,
    MeshFormatError,
    OutputWriteError,
)

from ._atomic import atomic_output, check_output_path

POINT_READ_FORMATS = (".csv", ".npy", ".vtp", ".vtu", ".vtk", ".vts", ".vti", ".vtr", ".stl",
                      ".ply", ".obj")
POINT_WRITE_FORMATS = (".csv", ".npy", ".vtp", ".vtu")
#: Outputs that are VTK datasets, written whole (they can hold a surface's polygons).
VTK_POINT_OUTPUTS = (".vtp", ".vtu")
#: Formats :func:`iter_points` reads and :class:`PointsWriter` writes in bounded memory.
STREAM_FORMATS = (".csv", ".npy")
#: Points per chunk of :func:`iter_points` by default.
STREAM_CHUNK = 1 << 20


def _is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def _data_lines(lines):
    return [ln for ln in lines if ln.strip() and not ln.startswith("#")]


def _csv_chunks(path, chunk_size, extras=False):
    """Open a CSV points file: ``(None, iterator of (m, 3) float64)`` (rules: read_points);
    with ``extras``, of ``((m, 3), {name: (m,)})``: the header's other columns too.

    The layout (delimiter, header, which columns are x, y, z) comes from the first data line,
    read now; rows are parsed in blocks of ``chunk_size`` lines with ``np.loadtxt`` (its
    float parsing is correctly rounded, as ``float()``)."""
    fh = open(path, encoding="utf-8-sig")
    try:
        lineno, first = 0, None
        for ln in fh:
            lineno += 1
            if ln.strip() and not ln.startswith("#"):
                first = ln
                break
        if first is None:
            fh.close()
            if lineno == 0:             # 0 bytes: a failed write more likely than no points
                raise MeshFormatError(
                    f"{path}: the file is empty (0 bytes), not even a header; a points CSV "
                    "has x,y,z columns (write the header line alone for no points).")
            return 0, iter([(np.zeros((0, 3)), {}) if extras else np.zeros((0, 3))])
        delim = "," if "," in first else None
        fields = [f.strip() for f in first.split(delim)]
        columns, named, pending, n_names = [0, 1, 2], False, [first], None
        numeric = [_is_number(f) for f in fields]
        if any(numeric) and not all(numeric):
            raise MeshFormatError(f"{path}: line {lineno} mixes numbers and text ({fields}); a "
                                  "header names every column (x,y,z) and a data row is all "
                                  "decimal numbers — fix that line.")
        names = []
        if not any(numeric):                            # a header line
            names = [f.strip('"\'') for f in fields]         # as written (extras' names)
            n_names = len(names)
            paraview = [f"points:{i}" for i in range(3)]    # ParaView's "Save Data" CSV
            low = [n.lower() for n in names]
            coords = set("xyz") | set(paraview)            # matched whatever the case
            twice = sorted({n for n, c in zip(names, low) if names.count(n) > 1 or
                            (c in coords and low.count(c) > 1)})
            if twice:       # which column is x? taking the first was silently another point
                raise MeshFormatError(f"{path}: the CSV header {fields} names the column(s) "
                                      f"{twice} more than once; give every column its own "
                                      "name (x, y, z once each).")
            if all(c in low for c in "xyz"):
                columns, named = [low.index(c) for c in "xyz"], True
            elif all(c in low for c in paraview):
                columns, named = [low.index(c) for c in paraview], True
            elif len(low) != 3:
                raise MeshFormatError(f"{path}: the CSV header {fields} has no x, y, z columns; "
                                      "name them x,y,z (or Points:0,Points:1,Points:2, as "
                                      "ParaView writes them) or give exactly 3 columns.")
            pending = []
    except BaseException:
        fh.close()
        raise

    def parse(lines, line0):
        try:
            table = np.loadtxt(lines, delimiter=delim, comments=None, dtype=np.float64, ndmin=2)
        except ValueError as exc:
            raise MeshFormatError(f"{path}: a CSV row is not numeric or has a different number "
                                  f"of columns (in lines {line0}-{line0 + len(lines) - 1}: "
                                  f"{exc}); fix the file.") from None
        width = table.shape[1]
        if n_names is not None and width != n_names:
            raise MeshFormatError(f"{path}: the header names {n_names} columns but rows in lines "
                                  f"{line0}-{line0 + len(lines) - 1} have {width}; make every "
                                  "row match the header.")
        if width < 3 or (width != 3 and not named) or width <= max(columns):
            raise MeshFormatError(f"{path}: expected 3 columns x, y, z; got {width}. Give 3 "
                                  "columns or a header naming x, y, z.")
        pts = table[:, columns] if columns != [0, 1, 2] or width != 3 else table
        if not extras:
            return pts
        other = {names[i]: table[:, i] for i in range(width) if named and i not in columns}
        return pts, other

    def chunks(lineno=lineno, pending=pending):
        line0 = lineno if pending else lineno + 1   # file line of the block's first line
        with fh:
            while True:
                block = pending + list(itertools.islice(fh, chunk_size - len(pending)))
                pending = []
                if not block:
                    return
                lines = _data_lines(block)
                if lines:
                    yield parse(lines, line0)
                line0 += len(block)

    return None, chunks()


def _npy_header_3_0(fh, version):
    """``(shape, fortran_order, dtype)`` of an NPY 3.0 header: as 2.0 (4-byte length) but
    UTF-8 text; parsed here because numpy has no public reader for it."""
    import ast

    from numpy.lib import format as npy_format
    if version != (3, 0):
        raise ValueError(f"unknown .npy format version {version[0]}.{version[1]}")
    (length,) = struct.unpack("<I", fh.read(4))
    if length > 1 << 20:
        raise ValueError(f"header of {length:,} bytes")
    header = ast.literal_eval(fh.read(length).decode("utf-8"))
    if not isinstance(header, dict) or set(header) != {"descr", "fortran_order", "shape"}:
        raise ValueError(f"header {header!r} is not a .npy header")
    shape, fortran = header["shape"], header["fortran_order"]
    if not (isinstance(shape, tuple) and all(isinstance(x, int) and x >= 0 for x in shape)
            and isinstance(fortran, bool)):
        raise ValueError(f"header {header!r} has a bad shape or fortran_order")
    return shape, fortran, npy_format.descr_to_dtype(header["descr"])


def _npy_layout(path):
    """``(shape, dtype, fortran_order, data offset)`` from a .npy header."""
    from numpy.lib import format as npy_format
    try:
        with open(path, "rb") as fh:
            version = npy_format.read_magic(fh)
            reader = {1: npy_format.read_array_header_1_0,
                      2: npy_format.read_array_header_2_0}.get(version[0])
            if reader is None:                          # format 3.0 (utf-8 field names)
                shape, fortran, dtype = _npy_header_3_0(fh, version)
            else:
                shape, fortran, dtype = reader(fh)
            return shape, dtype, fortran, fh.tell()
    except (ValueError, OSError, SyntaxError, TypeError, KeyError, struct.error) as exc:
        raise MeshFormatError(f"{path}: not a readable .npy file ({exc}).") from None


def _npy_chunks(path, chunk_size, extras=False):
    """``(k, iterator of (m, 3) float64)`` over a .npy file, read ``chunk_size`` rows at a
    time (sequential reads, so neither the array nor a mapping of it stays in memory); with
    ``extras``, of ``((m, 3), {name: (m,) or (m, c)})``: a structured array's other numeric
    fields too, in their own dtypes (a field of shape ``(c,)``, or any shape, as ``(m, c)``)."""
    shape, dtype, fortran, offset = _npy_layout(path)
    if dtype.hasobject:
        raise MeshFormatError(f"{path}: not a readable .npy file (it holds Python objects).")
    names = dtype.names
    xyz = bool(names) and all(c in names for c in "xyz")
    if xyz:
        ok = len(shape) == 1 and all(dtype[c].kind in "biuf" and dtype[c].shape == ()
                                     for c in "xyz")
        shape = shape + (3,)
    else:
        ok = len(shape) == 2 and shape[1] == 3 and dtype.kind in "biuf"
    if not ok:
        raise MeshFormatError(f"{path}: points must be a (k, 3) numeric array; got shape "
                              f"{shape} dtype {dtype}.")
    if extras and xyz:
        text = [n for n in names if n not in "xyz" and dtype[n].base.kind not in "biuf"]
        if text:
            # kept columns are numbers (a CSV with a text column is refused as well):
            # such a field was dropped from the output without a word
            raise MeshFormatError(
                f"{path}: field(s) {text} are not numbers "
                f"({', '.join(str(dtype[n]) for n in text)}); the other columns are carried "
                "to the output as numbers only: drop those fields or store them as codes.")
    k = shape[0]
    row = dtype if xyz else np.dtype((dtype, (3,)))
    if k * row.itemsize > Path(path).stat().st_size - offset:
        raise MeshFormatError(f"{path}: not a readable .npy file (shorter than its header "
                              f"says: {k} rows of {row.itemsize} bytes).")

    def chunks():
        mapped = np.load(path, mmap_mode="r") if fortran and k else None
        with open(path, "rb") as fh:
            fh.seek(offset)
            for a in range(0, max(k, 1), chunk_size):
                m = min(chunk_size, k - a)
                if mapped is not None:                  # (k, 3) in Fortran order: columns
                    part = mapped[a:a + m]
                else:
                    part = np.fromfile(fh, dtype=dtype, count=m * (1 if xyz else 3))
                    if len(part) != m * (1 if xyz else 3):
                        raise MeshFormatError(f"{path}: not a readable .npy file (it ends "
                                              f"before row {a + m}).")
                    part = part if xyz else part.reshape(m, 3)
                other = {}
                if xyz:     # numeric fields; a (c,) field as (m, c): it was dropped
                    other = {n: np.array(part[n]).reshape(m, -1) if dtype[n].shape else
                             np.array(part[n]) for n in names if n not in "xyz" and
                             dtype[n].base.kind in "biuf"}
                    part = np.stack([part[c] for c in "xyz"], axis=-1)
                pts = np.ascontiguousarray(part, dtype=np.float64)
                yield (pts, other) if extras else pts

    return k, chunks()


def _raw_chunks(path, chunk_size, extras=False):
    path = Path(path)
    if not path.exists():
        raise MeshFileNotFoundError(f"{path}: points file not found; check the path.")
    if path.is_dir():
        raise MeshFormatError(f"{path}: is a folder, not a points file.")
    chunk_size = int(chunk_size)
    if chunk_size < 1:
        raise InvalidArgumentError(f"`chunk_size` must be >= 1; got {chunk_size}.")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        try:
            k, chunks = _csv_chunks(path, chunk_size, extras)
        except UnicodeDecodeError as exc:
            raise _not_utf8(path, exc) from None
        return k, _utf8_guarded(path, chunks)
    if suffix == ".npy":
        return _npy_chunks(path, chunk_size, extras)
    if extras:                  # the other formats: no columns besides the points here
        k, chunks = _raw_chunks(path, chunk_size)
        return k, ((pts, {}) for pts in chunks)
    if suffix in (".vtp", ".vtu", ".vtk", ".vts", ".vti", ".vtr"):
        # an image or rectilinear grid: its grid points, x fastest (VTK's point order)
        from ._vtk import dataset_points, read_dataset
        try:
            pts = np.asarray(dataset_points(read_dataset(path)))
        except MeshFormatError as exc:
            if suffix != ".vtk" or "vtktype" not in str(exc):
                raise
            # a legacy file as meshio writes it (vtktypeint32 arrays VTK's reader refuses):
            # its points through meshio, as hexmap.read reads its mesh
            from ._meshio import _read_raw
            pts = _read_raw(Path(path), "vtk")[1]
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.dtype.kind not in "biuf":
            raise MeshFormatError(f"{path}: points must be a (k, 3) numeric array; got shape "
                                  f"{pts.shape} dtype {pts.dtype}.")
        pts = np.ascontiguousarray(pts, dtype=np.float64)
        return len(pts), (pts[a:a + chunk_size] for a in range(0, max(len(pts), 1), chunk_size))
    if suffix in (".stl", ".ply", ".obj"):
        from ._surface import read_polygons
        pts = read_polygons(path)[0]
        return len(pts), (pts[a:a + chunk_size] for a in range(0, max(len(pts), 1), chunk_size))
    raise MeshFormatError(f"{path}: unknown points format {suffix or '(no extension)'!r}; "
                          f"hexmap reads points from {', '.join(POINT_READ_FORMATS)}.")


def _not_utf8(path, exc):
    return MeshFormatError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at "
                           f"offset {exc.start} of a block); a CSV points file must be UTF-8 "
                           "or ASCII — re-export it as UTF-8.")


def _utf8_guarded(path, chunks):
    try:
        yield from chunks
    except UnicodeDecodeError as exc:
        raise _not_utf8(path, exc) from None


def _check_finite(path, pts, first_row=0):
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise InvalidMeshError(f"{path}: {bad.sum()} point(s) have NaN or infinite coordinates "
                               f"(first rows: {(first_row + np.flatnonzero(bad)[:10]).tolist()}"
                               "); fix them.")


def read_points(path):
    """Read points from CSV (3 columns or a header naming x, y, z; header optional), NPY
    (a ``(k, 3)`` array or a structured array with fields x, y, z), a VTK file (its
    points: .vtp, .vtu, .vtk, .vts) or a surface (its vertices: .stl, .ply, .obj).

    Returns
    -------
    points : (k, 3) float64, finite

    See :func:`iter_points` for the same in chunks of bounded size.
    """
    _, chunks = _raw_chunks(path, STREAM_CHUNK)
    parts = list(chunks)
    if not parts:                   # a CSV header with no rows
        return np.zeros((0, 3))
    pts = parts[0] if len(parts) == 1 else np.concatenate(parts)
    _check_finite(path, pts)
    return pts


def iter_points(path, chunk_size=STREAM_CHUNK, columns=False):
    """Read a points file (formats and rules of :func:`read_points`) in chunks.

    .npy files are read ``chunk_size`` rows at a time from the file (Fortran-ordered ones
    through a read-only memory map) and .csv files parsed ``chunk_size`` lines at a time, so
    memory stays bounded by the chunk whatever the file size.  VTK files (.vtp, .vtu, .vtk,
    .vts) and surfaces (.stl, .ply, .obj) are read whole (VTK's readers load the whole file)
    and then handed out in chunks (:func:`open_points` also gives a surface's polygons).
    The file's format and layout (NPY shape and dtype, CSV header) are checked now; a bad
    row, or a NaN or infinite coordinate, raises when its chunk is read.

    Parameters
    ----------
    path : str or Path
    chunk_size : int
        Points per chunk (a CSV chunk is ``chunk_size`` lines, so comment lines make it
        shorter).
    columns : bool
        Also hand out the file's other columns: a CSV header's other columns (float64),
        a structured .npy's other numeric fields (their dtypes; ``(m, c)`` for a field of
        ``c`` components); none for the other formats.  Then each chunk is ``(points,
        {name: (m,) or (m, c) array})``.

    Returns
    -------
    n_points : int or None
        The number of points, or None where it is not known before reading (CSV).
    chunks : iterator of (m, 3) float64, finite
        At least one chunk (an empty one for an empty file), in file order.
    """
    n, chunks = _raw_chunks(path, chunk_size, columns)

    def checked():
        row, empty = 0, True
        for chunk in chunks:
            pts = chunk[0] if columns else chunk
            _check_finite(path, pts, row)
            row += len(pts)
            if len(pts) or empty:
                empty = False
                yield chunk
        if empty:
            yield (np.zeros((0, 3)), {}) if columns else np.zeros((0, 3))

    return n, checked()


def open_points(path, chunk_size=STREAM_CHUNK):
    """:func:`iter_points` plus the polygons of a surface file: ``(n_points, chunks,
    polygons)``, ``polygons`` a :class:`~hexmap.io._surface.Polygons` for a .vtp/.stl/.ply/
    .obj with polygons (read once, whole), else None."""
    from ._surface import POLYGON_SUFFIXES, read_polygons
    if Path(path).suffix.lower() not in POLYGON_SUFFIXES or not Path(path).is_file():
        n, chunks = iter_points(path, chunk_size)
        return n, chunks, None
    if int(chunk_size) < 1:
        raise InvalidArgumentError(f"`chunk_size` must be >= 1; got {chunk_size}.")
    pts, polygons = read_polygons(path)
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    _check_finite(path, pts)
    size = int(chunk_size)
    return len(pts), (pts[a:a + size] for a in range(0, max(len(pts), 1), size)), polygons


def _columns(arrays, k):
    """[(column name, (k,) array)] of named ``(k,)`` or ``(k, c)`` arrays."""
    cols = []
    for name, arr in arrays.items():
        arr = np.asarray(arr)
        if len(arr) != k:
            raise InvalidArgumentError(f"array {name!r} has {len(arr)} rows; there are {k} "
                                       "points.")
        arr = arr.reshape(k, int(np.prod(arr.shape[1:], dtype=np.int64)))   # k may be 0
        if arr.shape[1] == 1:
            cols.append((name, arr[:, 0]))
        else:
            cols += [(f"{name}_{c}", arr[:, c]) for c in range(arr.shape[1])]
    return cols


def _check_unique(path, names):
    """A column name twice (an array named ``x``, or ``v_0`` beside a 3-component ``v``)
    would make a file whose readers see one of them only: refuse."""
    seen = set()
    for n in names:
        if n in seen:
            raise InvalidArgumentError(f"{path}: two columns would be named {n!r} (the "
                                       "coordinates are x, y, z; an array of c components "
                                       "becomes <name>_0..<name>_{c-1}); rename one array.")
        seen.add(n)


def _check_compression(compression):
    from ._vtk import COMPRESSIONS
    if compression not in COMPRESSIONS:
        raise InvalidArgumentError(f"`compression` must be one of {COMPRESSIONS}; got "
                                   f"{compression!r}.")
    return compression


def write_points(path, points, arrays=None, protect=(), compression="none", polygons=None):
    """Write ``points (k, 3)`` and named ``arrays`` (each ``(k,)`` or ``(k, c)``) atomically.

    .csv: header ``x,y,z,<name>`` (multi-component arrays as ``<name>_0, <name>_1, ...``),
    full float precision.  .npy: a structured array with the same fields (plain ``(k, 3)``
    float64 when there are no arrays).  .vtp: VTK poly data with vertex cells (or the
    ``polygons``, a :class:`~hexmap.io._surface.Polygons` over the points, when given) and
    point data, appended binary data compressed with ``compression`` ("none", the default:
    fastest to write and to read; "lz4"; "zlib": smallest, 20x slower to write).  .vtu: the
    same as an unstructured grid (vertex cells, or triangles / quads / polygons).  .csv and
    .npy have no cells: ``polygons`` are not written there.  Column names must be distinct.
    ``protect`` lists input files the output must not replace.
    """
    _check_compression(compression)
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
    if suffix in VTK_POINT_OUTPUTS:
        _check_unique(path, list(arrays))
    else:
        _check_unique(path, [n for n, _ in cols])
    _check_polygons(path, polygons, k)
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
            from ._vtk import write_point_cloud
            write_point_cloud(tmp, points, arrays, compression, path=path, polygons=polygons,
                              grid=suffix == ".vtu")


def _check_polygons(path, polygons, k):
    if polygons is None or not len(polygons):
        return
    conn = polygons.connectivity
    if conn.size and (conn.min() < 0 or conn.max() >= k):
        raise InvalidArgumentError(f"{path}: the polygons reference points outside 0..{k - 1}; "
                                   "write them with the points they were read with.")


class PointsWriter:
    """Write points and named arrays chunk by chunk, in bounded memory where the format allows.

    ``with PointsWriter("out.npy", protect=[input]) as out: out.write(points, arrays)`` for
    each chunk, in order.  The file is the one :func:`write_points` writes for all the chunks
    at once (the same bytes for .csv and .npy).  The columns (names, dtypes) are fixed by the
    first :meth:`write`; later chunks must have the same.

    - .csv: the header, then each chunk's rows appended.
    - .npy: the header (its shape written when the file is closed: NumPy leaves room for
      it), then each chunk's records appended.
    - .vtp / .vtu: the chunks are kept in memory and written when the writer closes (VTK
      writes whole files), compressed with ``compression`` as in :func:`write_points`, with
      ``polygons`` (a surface's, over all the points) as cells when given.

    Atomic: the data go to a temporary file in the output's folder, which replaces ``path``
    when the ``with`` block ends normally and is removed when it raises.  ``protect`` lists
    input files the output must not replace.
    """

    def __init__(self, path, protect=(), compression="none", polygons=None):
        self.path = Path(path)
        self.compression = _check_compression(compression)
        self.suffix = self.path.suffix.lower()
        if self.suffix not in POINT_WRITE_FORMATS:
            raise MeshFormatError(f"{self.path}: unknown points output format "
                                  f"{self.suffix or '(no extension)'!r}; hexmap writes "
                                  f"{', '.join(POINT_WRITE_FORMATS)}.")
        self.protect = tuple(protect)
        self.polygons = polygons
        self.n_points = 0
        self._columns = None          # [(name, dtype)] fixed by the first write
        self._parts = []              # .vtp: the chunks
        self._stack = None

    def __enter__(self):
        check_output_path(self.path, self.protect)
        if self.suffix in STREAM_FORMATS:
            with contextlib.ExitStack() as stack:
                tmp = stack.enter_context(atomic_output(self.path, protect=self.protect))
                mode = dict(mode="w", encoding="utf-8", newline="") if self.suffix == ".csv" \
                    else dict(mode="wb")
                self._fh = stack.enter_context(open(tmp, **mode))
                self._stack = stack.pop_all()
        return self

    def write(self, points, arrays=None):
        """Append ``points (m, 3)`` and ``arrays`` (name -> ``(m,)`` or ``(m, c)``)."""
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise InvalidArgumentError(f"`points` must have shape (k, 3); got {points.shape}.")
        arrays = dict(arrays or {})
        m = len(points)
        if self.suffix in VTK_POINT_OUTPUTS:
            self._parts.append((points, arrays))
            self.n_points += m
            return
        cols = [("x", points[:, 0]), ("y", points[:, 1]), ("z", points[:, 2])] + \
            _columns(arrays, m)
        spec = [(n, c.dtype) for n, c in cols]
        if self._columns is None:
            _check_unique(self.path, [n for n, _ in spec])
            self._start(spec, plain=not arrays)
        elif spec != self._columns:
            raise InvalidArgumentError(f"{self.path}: this chunk has columns {spec}; the first "
                                       f"had {self._columns}: every chunk needs the same.")
        if self.suffix == ".csv":
            if m:
                fmts = ["%d" if c.dtype.kind in "biu" else "%.17g" for _, c in cols]
                np.savetxt(self._fh, np.column_stack([c for _, c in cols]), delimiter=",",
                           fmt=fmts)
        elif self._plain:
            points.tofile(self._fh)
        else:
            rec = np.empty(m, dtype=spec)
            for n, c in cols:
                rec[n] = c
            rec.tofile(self._fh)
        self.n_points += m

    def _start(self, spec, plain):
        self._columns, self._plain = spec, plain
        if self.suffix == ".csv":
            self._fh.write(",".join(n for n, _ in spec) + "\n")
        else:
            self._header_end = self._npy_header(0)

    def _npy_header(self, k):
        from numpy.lib import format as npy_format
        dtype = np.dtype(np.float64) if self._plain else np.dtype(self._columns)
        head = npy_format.header_data_from_array_1_0(np.empty((0, 3) if self._plain else 0,
                                                              dtype=dtype))
        head["shape"] = (k, 3) if self._plain else (k,)
        self._fh.seek(0)
        npy_format.write_array_header_1_0(self._fh, head)
        return self._fh.tell()

    def _finish(self):
        if self.suffix in VTK_POINT_OUTPUTS:
            pts = np.concatenate([p for p, _ in self._parts]) if self._parts else np.zeros((0, 3))
            names = self._parts[0][1] if self._parts else {}
            arrays = {n: np.concatenate([a[n] for _, a in self._parts]) for n in names}
            self._parts = []
            write_points(self.path, pts, arrays, protect=self.protect,
                         compression=self.compression, polygons=self.polygons)
            return
        if self._columns is None:
            self._start([("x", np.dtype(np.float64)), ("y", np.dtype(np.float64)),
                         ("z", np.dtype(np.float64))], plain=True)
        if self.suffix == ".npy":
            end = self._fh.tell()
            if self._npy_header(self.n_points) != self._header_end:   # NumPy leaves room
                raise OutputWriteError(f"{self.path}: the .npy header of {self.n_points} "
                                       "points does not fit the space reserved for it.")
            self._fh.seek(end)

    def __exit__(self, exc_type, exc, tb):
        stack, self._stack = self._stack, None
        if exc_type is None:
            try:
                self._finish()
            except BaseException:
                if stack is None or not stack.__exit__(*sys.exc_info()):
                    raise
                return False
        self._parts = []
        return stack.__exit__(exc_type, exc, tb) if stack is not None else False

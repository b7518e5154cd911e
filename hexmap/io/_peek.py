"""Sizes of input files from their first bytes, before they are read.

The command line decides which compiled kernels to load while a file is read ahead
(:func:`hexmap.cli._common.read_ahead`): a small mesh is indexed and located in numpy, so a
small run need not import numba at all.  That decision needs the number of cells (or points)
before the reading ends.  These functions give it from a file's header, or an upper bound
from its size for uncompressed text; None where neither is cheap.

A hint only chooses what to load ahead: the verb still reads the whole file and the
:class:`hexmap.Locator` decides its engine on the mesh it is given, so a wrong or missing
hint costs time, never a different answer.
"""

import re
from pathlib import Path

#: Bytes read from the start of an XML VTK file: its piece headers come before the data
#: (appended or binary files); inline ASCII files of several pieces may hide later pieces,
#: counted only if they appear in this window.
HEAD_BYTES = 1 << 16

#: Text formats without compression: a hexahedron takes at least this many bytes in them
#: (8 indices and separators), so ``size // MIN_TEXT_CELL_BYTES`` bounds the cell count.
TEXT_MESH_SUFFIXES = (".msh", ".inp", ".mesh", ".dat")
MIN_TEXT_CELL_BYTES = 16

_ATTR = {name: re.compile(rb'\b%s="\s*(\d+)\s*"' % name)
         for name in (b"NumberOfCells", b"NumberOfPoints")}
_EXTENT = re.compile(rb'\bWholeExtent="\s*(-?\d+)\s+(-?\d+)\s+(-?\d+)\s+(-?\d+)\s+(-?\d+)\s+'
                     rb'(-?\d+)\s*"')


def _head(path):
    try:
        with open(path, "rb") as fh:
            data = fh.read(HEAD_BYTES)
    except OSError:
        return None
    cut = data.find(b"<AppendedData")
    return data if cut < 0 else data[:cut]


def _xml_count(path, attr):
    head = _head(path)
    if head is None or b"<VTKFile" not in head:
        return None
    found = _ATTR[attr].findall(head)
    if found:
        return sum(int(x) for x in found)
    m = _EXTENT.search(head)                      # structured: cells or points of the extent
    if m is None:
        return None
    x0, x1, y0, y1, z0, z1 = (int(v) for v in m.groups())
    if attr == b"NumberOfCells":
        return max(x1 - x0, 0) * max(y1 - y0, 0) * max(z1 - z0, 0)
    return (x1 - x0 + 1) * (y1 - y0 + 1) * (z1 - z0 + 1)


def cell_count(path):
    """The number of cells of the mesh file ``path`` from its header (XML VTK: the pieces'
    ``NumberOfCells`` or a structured ``WholeExtent``), an upper bound from its size (text
    formats of :data:`TEXT_MESH_SUFFIXES`), or None (unknown without reading it)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".vtu", ".vts", ".vtr", ".vti"):
        return _xml_count(path, b"NumberOfCells")
    if suffix in TEXT_MESH_SUFFIXES:
        try:
            return path.stat().st_size // MIN_TEXT_CELL_BYTES
        except OSError:
            return None
    return None


def point_count(path):
    """The number of points of an XML VTK points file (``.vtp``, ``.vtu``) from its header,
    an upper bound for a ``.csv`` (its number of lines, counted when it is under 1 MB), or
    None.  ``.npy`` headers are read by the points reader itself (``_npy_layout``)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".vtp", ".vtu", ".vts"):
        return _xml_count(path, b"NumberOfPoints")
    if suffix == ".csv":
        try:
            if path.stat().st_size > 1 << 20:
                return None
            return path.read_bytes().count(b"\n") + 1
        except OSError:
            return None
    return None

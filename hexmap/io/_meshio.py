"""Non-VTK mesh formats through meshio: Gmsh, Exodus, XDMF, Abaqus, MED.

meshio is wrapped so that it can never end the process (it calls ``sys.exit`` on some
inputs) nor print (it warns through ``rich`` on stderr): every call runs under
:func:`_guarded`, which turns any exception or ``SystemExit`` into
:class:`~hexmap.errors.MeshFormatError` naming the file.

What survives a write-read round trip here (meshio 5.3.5, tested in tests/test_io.py):

=========  ==============  ======  ==========  =========  =========  =======================
format     extensions      points  point data  cell data  needs      other cells it refuses
=========  ==============  ======  ==========  =========  =========  =======================
gmsh       .msh            yes     yes         yes        -          -
exodus     .e .exo .ex2    yes     yes         no         netCDF4    -
xdmf       .xdmf .xmf      yes     yes         yes        h5py       vertex
abaqus     .inp            yes     no          no         -          pyramid, vertex, ...
med        .med            yes     yes         yes        h5py       -
=========  ==============  ======  ==========  =========  =========  =======================

Gmsh: MSH 4.1 and 2.2 are read; MSH 2.2 is written (meshio writes 4.1 with several cell
types only given Gmsh entity data), binary by default.  meshio 5.3.5 writes ASCII Gmsh data
sections as ``np.float64(...)`` text under numpy 2, which :func:`write_meshio` repairs
before the file is published, its readers put ``$NodeData`` rows in ``$Nodes`` order
whatever node tag each row names, which :func:`_gmsh_node_data_fix` corrects, and its MSH
2.2 reader splits cell data of mixed meshes at the wrong rows, which
:func:`_gmsh22_cell_data_fix` corrects while reading (as :func:`_avsucd_cell_data_fix`
does for AVS-UCD, whose reader fails on them); data given on some nodes or elements only,
which meshio cannot place, is refused as such.

Cells are written in the file's order (``Mesh.file_ids``), so a round trip keeps every
cell's id, except in MED, SU2 and MDPA, which store one block per cell type.  Reading adds
``gmsh:physical`` / ``gmsh:geometrical`` cell data (and ``gmsh:dim_tags`` point data for 4.1).
XDMF is written with its data inline (XML), as one file.

Arrays with a component count a format has no field type for (:data:`SPLIT_COMPONENTS`:
Gmsh 1, 3, 9; XDMF 1, 2, 3, 6, 9; Tecplot 1) are written as scalar fields ``NAME_0`` ..
``NAME_{k-1}`` and joined back into ``(n, k)`` by :func:`read_meshio` in those formats;
more than 2 dimensions become ``(n, -1)``, bool uint8.  What the other writers drop
without a word is in :data:`KEEPS_DATA` (the table above lists the five main formats).
"""

import contextlib
import io as _io
import re

import numpy as np

from hexmap.errors import InvalidMeshError, MeshFormatError, MissingDependencyError
from hexmap.mesh.mesh import Mesh

#: extension -> (meshio format name, optional module it needs)
FORMATS = {
    ".msh": ("gmsh", None),
    ".e": ("exodus", "netCDF4"), ".exo": ("exodus", "netCDF4"), ".ex2": ("exodus", "netCDF4"),
    ".xdmf": ("xdmf", "h5py"), ".xmf": ("xdmf", "h5py"),
    ".inp": ("abaqus", None),
    ".med": ("med", "h5py"),
    ".mesh": ("medit", None), ".meshb": ("medit", None),
    ".dat": ("tecplot", None), ".tec": ("tecplot", None),
    ".su2": ("su2", None), ".vol": ("netgen", None), ".avs": ("avsucd", None),
    ".f3grid": ("flac3d", None), ".mdpa": ("mdpa", None), ".post": ("permas", None),
    ".dato": ("permas", None),
    # read only: meshio 5.3.5's writers of these fail on hexahedra with data
    ".bdf": ("nastran", None), ".nas": ("nastran", None), ".fem": ("nastran", None),
    ".cgns": ("cgns", "h5py"), ".ugrid": ("ugrid", None), ".h5m": ("h5m", "h5py"),
}
#: Extensions read but not written (meshio's writer cannot round-trip hexahedra there).
READ_ONLY = (".bdf", ".nas", ".fem", ".cgns", ".ugrid", ".h5m")
_NUMPY_REPR = re.compile(rb"np\.[a-z]+[0-9]*\(([^()]*)\)")
#: Components per data array each format stores as one field (Gmsh: scalars, vectors and
#: 3x3 tensors; XDMF: its Scalar, Vector, Tensor6 and Tensor types; meshio's Tecplot writer
#: splits every array itself).  An array with another count, e.g. the 8 ``weights`` of a
#: cell, is written as scalar fields ``NAME_0`` .. ``NAME_{k-1}`` and joined back into one
#: ``(n, k)`` array ``NAME`` when such a file is read.
SPLIT_COMPONENTS = {"gmsh": (1, 3, 9), "xdmf": (1, 2, 3, 6, 9), "tecplot": (1,)}
_PART = re.compile(r"^(.+)_(0|[1-9][0-9]*)$")
#: What each meshio writer keeps: format -> (point data, cell data).  The others drop it
#: without a word, so :func:`lost_data` lets callers refuse such an output up front.
KEEPS_DATA = {"gmsh": (True, True), "xdmf": (True, True), "med": (True, True),
              "tecplot": (True, True), "avsucd": (True, True), "exodus": (True, False)}
#: other-cell types a meshio writer cannot store, or stores so that meshio cannot read back.
#: (XDMF: beside the hexahedra a file has a Mixed topology, where meshio 5.3.5 writes
#: quadratic cells with type codes its reader does not know, and fails with a bare KeyError
#: on pyramid13 / wedge15.)
_UNWRITABLE = {"xdmf": {"vertex", "line3", "triangle6", "quad8", "quad9", "tetra10",
                        "pyramid13", "wedge15", "hexahedron20", "hexahedron27"},
               "mdpa": {"pyramid"}}
#: formats that store cells by type: one block per type (two blocks of one type fail or
#: come back corrupt), so the written file's cell ids follow that grouping.
_BY_TYPE = {"med", "su2", "mdpa"}


def _writable_types(fmt):
    """Set of cell types the meshio writer of ``fmt`` accepts (None: no known limit)."""
    if fmt == "abaqus":
        from meshio.abaqus._abaqus import meshio_to_abaqus_type
        return set(meshio_to_abaqus_type)
    if fmt == "avsucd":      # other types fail with a bare KeyError ('hexahedron20')
        from meshio.avsucd._avsucd import meshio_to_avsucd_type
        return set(meshio_to_avsucd_type)
    if fmt == "tecplot":     # one zone type per file: meshio would write tetrahedra, wedges,
        return set()         # ... as degenerate bricks, read back as hexahedra
    if fmt == "medit":       # its writers skip other types (vertex, quadratic) with a warning
        return {"line", "triangle", "quad", "tetra", "wedge", "pyramid", "hexahedron"}
    if fmt in ("su2", "flac3d"):
        # su2 drops vertex / line cells and fails on triangles / quads; flac3d fails on
        # every 2-D or lower cell and writes quadratic cells as linear ones (a hexahedron20
        # came back as a hexahedron)
        return {"tetra", "wedge", "pyramid", "hexahedron"}
    return None


@contextlib.contextmanager
def _gmsh22_cell_data_fix(path=None):
    """meshio 5.3.5's MSH 2.2 reader splits ElementData by ``len((type, data)) == 2``
    instead of each block's length, so mixed meshes with cell data fail; patch it while
    reading.  An ElementData block with another number of rows than the file has elements
    (Gmsh allows data on some elements only) is refused as such, not called corrupt."""
    from meshio.gmsh import _gmsh22, _gmsh40, _gmsh41
    originals = {m: m.cell_data_from_raw for m in (_gmsh22, _gmsh40, _gmsh41)}

    def checked(split):
        def fixed(cells, cell_data_raw):
            n = sum(len(c[1]) if isinstance(c, tuple) else len(c.data) for c in cells)
            for name, d in cell_data_raw.items():
                if len(d) != n:
                    raise MeshFormatError(
                        f"{path}: $ElementData {name!r} has {len(d)} rows and the file has "
                        f"{n} elements; hexmap (meshio) reads element data given on every "
                        "element once, in element order — re-export the field on all "
                        "elements.")
            return split(cells, cell_data_raw)
        return fixed

    def by_blocks(cells, cell_data_raw):
        cuts = np.cumsum([len(c[1]) for c in cells])[:-1]
        return {name: np.split(d, cuts) for name, d in cell_data_raw.items()}
    _gmsh22.cell_data_from_raw = checked(by_blocks)
    _gmsh40.cell_data_from_raw = checked(originals[_gmsh40])
    _gmsh41.cell_data_from_raw = checked(originals[_gmsh41])
    try:
        yield
    finally:
        for module, original in originals.items():
            module.cell_data_from_raw = original


@contextlib.contextmanager
def _gmsh_node_data_fix(path, found):
    """meshio 5.3.5 reads a Gmsh ``$NodeData`` block row by row into point order, throwing
    away each row's node tag, so values listed in another order than ``$Nodes`` (Gmsh allows
    any order, and sparse tags) land on the wrong points without a word.  While reading,
    keep each block's node tags and the ``$Nodes`` tags (``found`` gets ``"nodes"`` and
    ``"data"``: name -> tags) for :func:`_reorder_node_data`."""
    from meshio.gmsh import _gmsh22, _gmsh40, _gmsh41, common
    originals = {m: (m._read_nodes, m._read_data) for m in (_gmsh22, _gmsh40, _gmsh41)}

    def nodes_of(module, read_nodes):
        def wrapped(*args, **kwargs):
            out = read_nodes(*args, **kwargs)
            # MSH 2.2 and 4.0 give the tags as they are, 4.1 minus one
            tags = np.asarray(out[1]).astype(np.int64)
            found["nodes"] = tags + 1 if module is _gmsh41 else tags
            return out
        return wrapped

    def read_data(f, tag, data_dict, data_size, is_ascii):
        if tag not in ("NodeData", "ElementData"):
            return common._read_data(f, tag, data_dict, data_size, is_ascii)
        n_strings = int(f.readline().decode())
        strings = [f.readline().decode().strip().replace('"', "") for _ in range(n_strings)]
        for _ in range(int(f.readline().decode())):
            f.readline()
        ints = [int(f.readline().decode()) for _ in range(int(f.readline().decode()))]
        n_comp, n_items = ints[1], ints[2]
        if is_ascii:
            data = np.fromfile(f, count=n_items * (1 + n_comp), sep=" ").reshape(
                (n_items, 1 + n_comp))
            index, data = data[:, 0].astype(np.int64), data[:, 1:]
        else:
            dtype = [("index", common.c_int), ("values", common.c_double, (n_comp,))]
            data = np.fromfile(f, count=n_items, dtype=dtype)
            index, data = data["index"].astype(np.int64), np.ascontiguousarray(data["values"])
        common._fast_forward_to_end_block(f, tag)
        if tag == "ElementData":
            # meshio keeps no element tags, so rows go on the elements by position: right
            # only where they come in increasing tag order (as Gmsh writes them)
            if np.any(np.diff(index) <= 0):
                raise MeshFormatError(
                    f"{path}: $ElementData {strings[0]!r} lists its elements in another order "
                    "than increasing tags; hexmap (meshio) places element data by position — "
                    "re-export the field in element order.")
            data_dict[strings[0]] = data[:, 0] if data.shape[1] == 1 else data
            return
        if "nodes" in found and n_items != len(found["nodes"]):
            raise MeshFormatError(
                f"{path}: $NodeData {strings[0]!r} has {n_items} rows and the file has "
                f"{len(found['nodes'])} nodes; hexmap (meshio) reads node data given on "
                "every node — re-export the field on all nodes.")
        data_dict[strings[0]] = data[:, 0] if data.shape[1] == 1 else data
        found.setdefault("data", {})[strings[0]] = index

    for module, (read_nodes, _) in originals.items():
        module._read_nodes = nodes_of(module, read_nodes)
        module._read_data = read_data
    try:
        yield
    finally:
        for module, (read_nodes, read) in originals.items():
            module._read_nodes, module._read_data = read_nodes, read


def _reorder_node_data(path, m, found):
    """Put the values of each ``$NodeData`` block on the nodes its rows name (see
    :func:`_gmsh_node_data_fix`); a block that names other nodes than the mesh's is
    refused."""
    nodes = found.get("nodes")
    for name, index in found.get("data", {}).items():
        if nodes is None or name not in m.point_data or np.array_equal(index, nodes):
            continue
        order = np.argsort(nodes, kind="stable")
        pos = np.searchsorted(nodes, index, sorter=order)
        pos = order[np.clip(pos, 0, len(nodes) - 1)]
        if len(index) != len(nodes) or not np.array_equal(nodes[pos], index) or \
                np.unique(pos).size != len(pos):
            raise MeshFormatError(
                f"{path}: $NodeData {name!r} lists {len(index)} rows whose node tags are not "
                f"the mesh's {len(nodes)} nodes once each; hexmap needs one value per node — "
                "re-export the field on every node.")
        values = np.asarray(m.point_data[name])
        out = np.empty_like(values)
        out[pos] = values
        m.point_data[name] = out


@contextlib.contextmanager
def _avsucd_cell_data_fix():
    """meshio 5.3.5's AVS-UCD reader splits cell data with ``len(c[1])`` of a ``CellBlock``
    (a TypeError once a file has two cell blocks and cell data); read with the blocks'
    lengths instead."""
    from meshio import Mesh as MeshioMesh
    from meshio.avsucd import _avsucd
    original = _avsucd.read_buffer

    def fixed(f):
        num_nodes, num_cells, num_node_data, num_cell_data, _ = np.genfromtxt(
            f, max_rows=1, dtype=int, comments="#")
        point_ids, points = _avsucd._read_nodes(f, num_nodes)
        cell_ids, cells, cell_data = _avsucd._read_cells(f, num_cells, point_ids)
        point_data = _avsucd._read_data(f, num_nodes, point_ids) if num_node_data else {}
        if num_cell_data:
            cuts = np.cumsum([len(c.data) for c in cells[:-1]])
            for k, v in _avsucd._read_data(f, num_cells, cell_ids).items():
                cell_data[k] = np.split(v, cuts)
        return MeshioMesh(points, cells, point_data=point_data, cell_data=cell_data)
    _avsucd.read_buffer = fixed
    try:
        yield
    finally:
        _avsucd.read_buffer = original


def _require(path, module):
    if module is None:
        return
    try:
        __import__(module)
    except ImportError:
        raise MissingDependencyError(
            f"{path}: this format needs the Python package {module}; install it with "
            f"`pip install {module}`.") from None


@contextlib.contextmanager
def _guarded(path, action):
    sink = _io.StringIO()
    try:
        with contextlib.redirect_stderr(sink), contextlib.redirect_stdout(sink):
            yield
    except (MissingDependencyError, MeshFormatError):
        raise
    except ModuleNotFoundError as exc:
        raise MissingDependencyError(
            f"{path}: meshio needs the Python package {exc.name} for this format; install it "
            f"with `pip install {exc.name}`.") from None
    except FileNotFoundError as exc:
        if action != "read":
            raise MeshFormatError(f"{path}: meshio could not {action} it ({exc}); check the "
                                  "folder.") from None
        # a heavy-data file (XDMF's .h5) that the file names is not there; h5py gives the
        # name only in its message
        found = re.search(r"name = '([^']*)'", str(exc))
        missing = exc.filename or (found.group(1) if found else None)
        raise MeshFormatError(
            f"{path}: the data file it refers to is missing"
            f"{f' ({missing})' if missing else ''}; keep the files it names (an XDMF "
            "file's .h5) beside it, under those names.") from None
    except (Exception, SystemExit) as exc:
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        said = [ln.strip() for ln in sink.getvalue().splitlines() if ln.strip()]
        if said and (isinstance(exc, SystemExit) or detail.isdigit()):
            detail = said[-1][:200]          # meshio printed its reason, then exited
        hint = ("the file is corrupt, truncated or not in the format its extension says"
                if action == "read" else "check the mesh's data arrays and the folder")
        raise MeshFormatError(f"{path}: meshio could not {action} it ({detail}); {hint}.") from None


def _gmsh_nodes_per_type():
    from meshio._common import num_nodes_per_cell
    from meshio.gmsh.common import _gmsh_to_meshio_type
    return {t: (name, num_nodes_per_cell[name]) for t, name in _gmsh_to_meshio_type.items()
            if name in num_nodes_per_cell}


def _bad_element(path, tag, gmsh_type, name, got, want):
    return MeshFormatError(
        f"{path}: Gmsh element {tag} is of type {gmsh_type} ({name}) with {got} node tag"
        f"{'' if got == 1 else 's'}; that type has {want} — the file is corrupt (meshio would "
        "read other numbers as its nodes); re-export the mesh.")


def check_gmsh_elements(path):
    """Refuse an ASCII Gmsh file whose element has fewer or more node tags than its type:
    meshio's MSH 2.2 reader takes the last ``n`` numbers of the line (tags included) as the
    nodes and its 4.1 reader reads ``n`` numbers across line ends, so a hexahedron (type 5)
    with 4 node tags becomes garbage geometry.  Binary files (fixed-size records) and
    sections meshio cannot parse at all are left to meshio."""
    nodes = None
    with open(path, "rb") as fh:
        version = None
        for line in fh:
            if line.startswith(b"$MeshFormat"):
                fields = fh.readline().split()
                if len(fields) < 2 or fields[1] != b"0":
                    return                      # binary, or a header meshio refuses
                version = fields[0]
            elif line.startswith(b"$Elements") and version is not None:
                nodes = _gmsh_nodes_per_type()
                check = (_check_gmsh22_elements if version.startswith(b"2") else
                         _check_gmsh41_elements if version.startswith(b"4") else None)
                try:
                    bad = check and check(fh, path, nodes)
                except (ValueError, IndexError):
                    return                      # not numbers where they belong: meshio says
                if bad:
                    raise _bad_element(path, *bad)
                return


def _check_gmsh22_elements(fh, path, nodes):
    for _ in range(int(fh.readline())):
        data = fh.readline().split()
        if not data or data[0].startswith(b"$"):
            return
        gmsh_type, n_tags = int(data[1]), int(data[2])
        if gmsh_type in nodes:
            name, want = nodes[gmsh_type]
            got = len(data) - 3 - n_tags
            if got != want:
                return data[0].decode(), gmsh_type, name, max(got, 0), want


def _check_gmsh41_elements(fh, path, nodes):
    n_blocks = int(fh.readline().split()[0])
    for _ in range(n_blocks):
        _, _, gmsh_type, n_elements = (int(v) for v in fh.readline().split()[:4])
        name, want = nodes.get(gmsh_type, (None, None))
        for _ in range(n_elements):
            data = fh.readline().split()
            if not data or data[0].startswith(b"$"):
                return
            if want is not None and len(data) - 1 != want:
                return data[0].decode(), gmsh_type, name, len(data) - 1, want


def _meshio_read(path, fmt):
    """Run in the isolated child: ``meshio.read`` with its exits and errors contained."""
    import meshio
    if fmt == "gmsh":
        check_gmsh_elements(path)
    fix = (_gmsh22_cell_data_fix(path) if fmt == "gmsh" else _avsucd_cell_data_fix()
           if fmt == "avsucd" else contextlib.nullcontext())
    found = {}
    nodes = _gmsh_node_data_fix(path, found) if fmt == "gmsh" else contextlib.nullcontext()
    try:
        with _guarded(path, "read"), fix, nodes:
            m = meshio.read(str(path), file_format=fmt)
        _reorder_node_data(path, m, found)
        return m
    except MeshFormatError as gmsh_error:
        if fmt == "xdmf":
            _refuse_time_series(path)
        if fmt != "gmsh" or _has_gmsh_header(path):
            raise                            # a Gmsh file: what the Gmsh reader says
        try:                                 # .msh is also ANSYS/Fluent's extension
            with _guarded(path, "read"):
                return meshio.read(str(path), file_format="ansys")
        except MeshFormatError as ansys_error:
            why = str(ansys_error).split("(", 1)[-1].split(")", 1)[0]
            raise MeshFormatError(f"{gmsh_error} (read as ANSYS/Fluent instead: {why})") from None


_TEMPORAL = re.compile(rb"CollectionType\s*=\s*[\"']Temporal[\"']", re.IGNORECASE)
_TIME = re.compile(rb"<Time\b")


def _refuse_time_series(path):
    """An XDMF time series (FEniCS / dolfinx output, meshio's ``TimeSeriesWriter``), which
    ``meshio.read`` refuses with "Couldn't read file", is named as such with the way out."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 24)
    if _TEMPORAL.search(head):
        n = len(_TIME.findall(head))
        raise MeshFormatError(
            f"{path}: is an XDMF time series ({n} time step{'' if n == 1 else 's'}); hexmap "
            "reads one mesh per file: write the step you need as its own file (meshio."
            "xdmf.TimeSeriesReader: read_points_cells() and read_data(k), then meshio.write "
            "to .vtu or .xdmf; or ParaView's Save Data) and pass that.")


def _has_gmsh_header(path):
    """Whether the file starts with Gmsh's ``$MeshFormat`` (ANSYS/Fluent files never do)."""
    with open(path, "rb") as fh:
        return fh.read(4096).lstrip().startswith(b"$MeshFormat")


_INCLUDE = re.compile(rb"^\s*\*\s*INCLUDE", re.IGNORECASE | re.MULTILINE)


def _refuse_abaqus_include(path):
    """Abaqus ``*INCLUDE, INPUT=...`` makes meshio open any path named in the file."""
    with open(path, "rb") as fh:
        if _INCLUDE.search(fh.read()):
            raise MeshFormatError(f"{path}: has an *INCLUDE line; hexmap does not follow "
                                  "includes (they can name any file) — inline the included "
                                  "file's content.")


def _refuse_abaqus_assembly(path):
    """An Abaqus assembly whose part instances are placed (a translation / rotation line)
    or repeated: meshio reads each part once, at the part's own coordinates, so the mesh
    would be silently in the wrong place or missing cells."""
    placed, instances = 0, 0
    data_lines = None           # within an *Instance: its data lines read so far
    with open(path, "rb") as fh:
        for raw in fh:
            line = raw.strip()
            if not line or line.startswith(b"**"):
                continue
            upper = line.upper()
            if upper.startswith(b"*"):
                keyword = upper[1:].split(b",")[0].strip()
                if keyword == b"INSTANCE" and b"PART" in upper:
                    instances, data_lines = instances + 1, 0
                else:
                    data_lines = None
            elif data_lines is not None:
                # a translation (x, y, z), then maybe a rotation (two axis points, angle):
                # a placement only where it moves the part (CAE writes 0., 0., 0. too)
                try:
                    values = [float(v) for v in line.split(b",") if v.strip()]
                except ValueError:
                    values = [1.0] * 7      # not numbers: take it as a placement
                moved = any(values[:3]) if data_lines == 0 else \
                    len(values) < 7 or values[6] != 0.0
                placed += bool(moved)
                data_lines = data_lines + 1 if data_lines < 1 else None
    if placed or instances > 1:
        raise MeshFormatError(
            f"{path}: is an Abaqus assembly ({instances} part instance"
            f"{'' if instances == 1 else 's'}{', placed by translation / rotation' if placed else ''}"
            "); meshio reads each part once at its own coordinates, so the mesh would be in "
            "the wrong place or miss cells — write a flat input file (Abaqus/CAE: Model > "
            "Edit Attributes > 'Do not use parts and assemblies in input files').")


def _grid_cp(line):
    """The CP field (coordinate system of the position) of a Nastran GRID card, as text:
    free field (commas), small (8-column) or large (``GRID*``, 16-column) fixed field."""
    text = line.decode("latin-1").rstrip("\r\n")
    if "," in text:
        fields = text.split(",")
        return fields[2].strip() if len(fields) > 2 else ""
    if text[:5].upper() == "GRID*":
        return text[24:40].strip()
    return text[16:24].strip()


def _refuse_nastran_cp(path):
    """Nastran GRID cards whose position is given in a local coordinate system (CP not 0):
    meshio reads the numbers as basic coordinates, so such points were silently
    misplaced."""
    with open(path, "rb") as fh:
        for number, line in enumerate(fh, 1):
            if line[:4].upper() != b"GRID":
                continue
            cp = _grid_cp(line)
            try:
                local = cp not in ("", "0") and float(cp) != 0
            except ValueError:
                local = True
            if local:
                raise MeshFormatError(
                    f"{path}: line {number}: a GRID point is given in coordinate system "
                    f"{cp} (CP field); meshio reads its numbers as basic coordinates, so the "
                    "mesh would be misplaced — export the grid points in the basic system "
                    "(CP blank or 0).")


def _read_raw(path, fmt=None):
    """The ``meshio.Mesh`` of ``path`` and its points as ``(p, 3)`` float64 (``fmt``: the
    meshio format, default the extension's)."""
    from ._guard import isolated
    fmt, module = FORMATS[path.suffix.lower()] if fmt is None else (fmt, None)
    _require(path, module)
    if fmt == "abaqus":
        _refuse_abaqus_include(path)
        _refuse_abaqus_assembly(path)
    if fmt == "nastran":
        _refuse_nastran_cp(path)
    m = isolated(_meshio_read, path, fmt, path=path)    # h5py / netCDF4 are C readers too
    points = np.asarray(m.points, dtype=np.float64)
    if points.ndim == 2 and points.shape[1] == 2:
        points = np.hstack([points, np.zeros((len(points), 1))])
    return m, points


def read_meshio_cells(path, fmt=None):
    """``(points (p, 3), [(meshio type name, (m, k) int64), ...])`` of a meshio-format file,
    every non-empty cell block (meshio's node order is VTK's for linear cells; ``fmt``: the
    meshio format, default the extension's)."""
    m, points = _read_raw(path, fmt=fmt)
    blocks = [(c.type, np.asarray(c.data, dtype=np.int64)) for c in m.cells if len(c.data)]
    return points, blocks


def read_meshio(path, keep_other=True, fmt=None):
    """Read a meshio-format file into a :class:`Mesh` (hexahedron blocks -> ``cells``;
    ``fmt``: the meshio format, default the extension's)."""
    m, points = _read_raw(path, fmt)
    if (fmt or FORMATS[path.suffix.lower()][0]) in SPLIT_COMPONENTS:
        m.point_data = _join(m.point_data)
        m.cell_data = _join(m.cell_data)
    return mesh_from_meshio(m, points, source=str(path), keep_other=keep_other)


def mesh_from_meshio(m, points=None, source=None, keep_other=True):
    """A :class:`Mesh` of a ``meshio.Mesh`` (its hexahedron blocks are the cells; other
    blocks go to ``other_cells``; numeric point and cell data are kept)."""
    path = source or "meshio.Mesh"
    if points is None:
        points = np.asarray(m.points, dtype=np.float64)
        if points.ndim == 2 and points.shape[1] == 2:
            points = np.hstack([points, np.zeros((len(points), 1))])
    hex_blocks = [i for i, c in enumerate(m.cells) if c.type == "hexahedron" and len(c.data)]
    if not hex_blocks:
        counts = {}
        for c in m.cells:
            counts[c.type] = counts.get(c.type, 0) + len(c.data)
        found = ", ".join(f"{n} {t}" for t, n in counts.items()) or "none"
        from ._vtk import higher_order_hint
        raise InvalidMeshError(f"{path}: no hexahedra found (cells: {found}); hexmap needs "
                               "hexahedral cells." + higher_order_hint(counts))
    for i in hex_blocks:
        width = np.shape(m.cells[i].data)[1] if np.ndim(m.cells[i].data) == 2 else None
        if width != 8:
            # Mesh would say "`cells` must have shape (n, 8)", naming no cause
            raise MeshFormatError(
                f"{path}: meshio read its hexahedra with {width or 'an irregular number of'} "
                "nodes each, not 8: the file is corrupt or in a layout meshio misreads (it "
                "takes a Nastran free-field continuation line only when it starts with '+' "
                "or '*'); re-export it.")
    cells = np.concatenate([m.cells[i].data for i in hex_blocks]).astype(np.int64)
    # the file's cell ids: positions in the concatenation of every block, in file order
    # (what ParaView shows after reading through meshio or VTK)
    starts = np.concatenate([[0], np.cumsum([len(c.data) for c in m.cells])])
    file_ids = np.concatenate([np.arange(starts[i], starts[i + 1]) for i in hex_blocks])
    hex_set = set(hex_blocks)              # (a list lookup per block: O(blocks^2))
    kept = [i for i, c in enumerate(m.cells) if i not in hex_set and len(c.data)] \
        if keep_other else []
    other = [(m.cells[i].type, np.asarray(m.cells[i].data, dtype=np.int64)) for i in kept]
    other_ids = [np.arange(starts[i], starts[i + 1]) for i in kept]
    for name, block in other:
        if block.size and (block.min() < 0 or block.max() >= len(points)):
            raise InvalidMeshError(f"{path}: {name} cells reference point indices outside "
                                   f"0..{len(points) - 1}; the connectivity is corrupt.")
    cell_data = {}
    for name, blocks in m.cell_data.items():
        arrays = [np.asarray(blocks[i]) for i in hex_blocks]
        if arrays and all(a.dtype.kind in "biuf" for a in arrays):
            shapes = {a.shape[1:] for a in arrays}
            if len(shapes) > 1 or any(a.ndim == 0 for a in arrays):
                # np.concatenate's "all the input arrays must have same number of dimensions"
                raise MeshFormatError(
                    f"{path}: cell data {name!r} has rows of different shapes in its "
                    f"hexahedron blocks ({', '.join(str(a.shape) for a in arrays)}), so it is "
                    "no one array over the hexahedra; give every block the same shape, e.g. "
                    "(n,) or (n, k).")
            cell_data[name] = np.concatenate(arrays)
    # the other cells' rows of those arrays (a Gmsh boundary's gmsh:physical tags), written
    # back with them
    other_data = [{name: np.asarray(m.cell_data[name][i]) for name in cell_data
                   if len(m.cell_data[name]) > i
                   and np.asarray(m.cell_data[name][i]).dtype.kind in "biuf"} for i in kept]
    point_data = {k: np.asarray(v) for k, v in m.point_data.items()
                  if np.asarray(v).dtype.kind in "biuf"}
    # in native byte order (meshio's binary legacy-VTK reader gives big-endian arrays)
    native = (lambda a: a if a.dtype.isnative else a.astype(a.dtype.newbyteorder("=")))
    point_data = {k: native(v) for k, v in point_data.items()}
    cell_data = {k: native(v) for k, v in cell_data.items()}
    other_data = [{k: native(v) for k, v in d.items()} for d in other_data]
    mesh = Mesh(points, cells, point_data=point_data, cell_data=cell_data, other_cells=other,
                source=source, file_ids=file_ids, other_file_ids=other_ids,
                other_cell_data=other_data)
    mesh.dropped_sets = dropped_sets(m)
    return mesh


def dropped_sets(m):
    """``{"cell_sets": [names], "point_sets": [...], "field_data": [...]}`` (non-empty
    lists only): what a ``meshio.Mesh`` holds that :class:`Mesh` does not carry (Abaqus
    ELSET / NSET, Gmsh physical names, MED families, ...), so that the verbs whose product
    is the mesh can say it is missing from their output."""
    def names(kind):
        # meshio's own bookkeeping (gmsh:bounding_entities of every Gmsh 4.1 file with
        # $Entities) is no user's set
        return sorted(n for n in map(str, getattr(m, kind, None) or {})
                      if not n.startswith("gmsh:"))
    found = {kind: names(kind) for kind in ("cell_sets", "point_sets", "field_data")}
    return {k: v for k, v in found.items() if v}


def mesh_to_meshio(mesh, other_cells="keep", by_type=False):
    """A ``meshio.Mesh`` of ``mesh``: its hexahedra and (``"keep"``) other cells in the file's
    order (``Mesh.file_ids``; hexahedra first for a mesh hexmap made), as blocks of
    consecutive cells of one type; cell-data rows of other cells from
    ``Mesh.other_cell_data``, else NaN (floats) or 0;
    boolean point and cell data as uint8 (meshio's writers have no bool type: a bool cell
    array failed in meshio.write with a bare KeyError dtype('bool'))."""
    import meshio

    from ._order import block_cell_data, written_blocks
    written = written_blocks(mesh, other_cells, by_type=by_type, sources=True)
    blocks = [(t, c) for t, c, _, _ in written]
    cell_data = {name: [b.astype(np.uint8) if b.dtype == bool else b
                        for b in block_cell_data(arr, written, name, mesh.other_cell_data)]
                 for name, arr in mesh.cell_data.items()}
    point_data = {k: (np.asarray(v).astype(np.uint8) if np.asarray(v).dtype == bool
                      else np.asarray(v)) for k, v in mesh.point_data.items()}
    return meshio.Mesh(mesh.points, blocks, point_data=point_data, cell_data=cell_data)


def _split(arrays, fmt, path, where):
    """``arrays`` (name -> array, or name -> list of per-block arrays for cell data) as the
    writer of ``fmt`` can hold them: more than 2 dimensions flattened to ``(n, -1)``, bool as
    uint8, and for :data:`SPLIT_COMPONENTS` formats every array with a component count the
    format has no field type for split into ``NAME_0`` .. ``NAME_{k-1}``."""
    def flat(a):
        a = np.asarray(a)
        a = a.astype(np.uint8) if a.dtype == bool else a
        if fmt == "avsucd" and where == "cell" and a.dtype.kind in "iu":
            a = a.astype(np.float64)     # else the first int array becomes avsucd:material
        return a.reshape(len(a), -1) if a.ndim > 2 else a
    allowed = SPLIT_COMPONENTS.get(fmt)
    out = {}
    for name, value in arrays.items():
        blocks = [flat(b) for b in value] if isinstance(value, list) else flat(value)
        first = blocks[0] if isinstance(blocks, list) else blocks
        k = 1 if first.ndim == 1 else first.shape[1]
        if allowed is None or k in allowed:
            out[name] = blocks
            continue
        for i in range(k):
            part = f"{name}_{i}"
            if part in arrays:
                raise MeshFormatError(
                    f"{path}: {where} data {name!r} has {k} components, which {fmt} stores as "
                    f"{name}_0 .. {name}_{k - 1}, but {part!r} is also an array; rename one.")
            out[part] = ([np.ascontiguousarray(b[:, i]) for b in blocks]
                         if isinstance(blocks, list) else np.ascontiguousarray(blocks[:, i]))
    return out


def _join(arrays):
    """The inverse of :func:`_split` on what a reader returned: scalar arrays ``NAME_0`` ..
    ``NAME_{k-1}`` (k >= 2, every index from 0, same dtype, no array ``NAME``) become one
    ``(n, k)`` array ``NAME``; values are name -> array or name -> list of block arrays."""
    groups = {}
    for name in arrays:
        m = _PART.match(name)
        if m:
            groups.setdefault(m[1], {})[int(m[2])] = name
    out = dict(arrays)
    for base, parts in groups.items():
        k = len(parts)
        if k < 2 or base in arrays or sorted(parts) != list(range(k)):
            continue
        cols = [arrays[parts[i]] for i in range(k)]
        as_blocks = [c if isinstance(c, list) else [c] for c in cols]
        n_blocks = {len(b) for b in as_blocks}
        flat = [np.asarray(a) for b in as_blocks for a in b]
        if len(n_blocks) != 1 or any(a.ndim != 1 for a in flat) or len(
                {a.dtype for a in flat}) != 1:
            continue
        joined = [np.stack([np.asarray(b[j]) for b in as_blocks], axis=1)
                  for j in range(n_blocks.pop())]
        for i in range(k):
            del out[parts[i]]
        out[base] = joined if isinstance(cols[0], list) else joined[0]
    return out


@contextlib.contextmanager
def _xdmf_small_ints():
    """meshio 5.3.5's XDMF XML writer has text formats for 32/64-bit numbers only (uint8
    fails with a KeyError); its reader knows every XDMF integer type, so add the rest while
    writing."""
    from meshio.xdmf import common
    added = {k: "%d" for k in ("int8", "int16", "uint8", "uint16")
             if k not in common.dtype_to_format_string}
    common.dtype_to_format_string.update(added)
    try:
        yield
    finally:
        for k in added:
            common.dtype_to_format_string.pop(k, None)


def keeps_data(suffix):
    """``(point data, cell data)``: whether the meshio writer of ``suffix`` keeps them
    (exodus keeps no cell data; abaqus, medit, su2, netgen, flac3d, mdpa and permas keep no
    data at all, without a word: meshio 5.3.5, see :data:`KEEPS_DATA`)."""
    return KEEPS_DATA.get(FORMATS[suffix][0], (False, False))


def write_meshio(tmp, mesh, suffix, other_cells="keep", binary=True, path=None):
    """Write ``mesh`` to ``tmp`` in the meshio format of ``suffix`` (hexahedra first).

    Cell-data rows of kept other cells are their ``Mesh.other_cell_data``, else NaN
    (floats) or 0.  Gmsh is written as MSH 2.2,
    binary unless ``binary=False``; XDMF with its data inline (XML), as one file.
    """
    import meshio
    path = path or tmp
    fmt, module = FORMATS[suffix]
    _require(path, module)
    if other_cells == "keep":
        allowed = _writable_types(fmt)
        bad = sorted({t for t, c in mesh.other_cells if len(c) and (
            (allowed is not None and t not in allowed) or t in _UNWRITABLE.get(fmt, ()))})
        if bad:
            raise MeshFormatError(f"{path}: the {fmt} writer (meshio) cannot store {', '.join(bad)} "
                                  "cells; write .vtu (from Python, other_cells='drop' leaves "
                                  "them out).")
    m = mesh_to_meshio(mesh, other_cells, by_type=fmt in _BY_TYPE)
    m.point_data = _split(m.point_data, fmt, path, "point")
    m.cell_data = _split(m.cell_data, fmt, path, "cell")
    kwargs = {}
    patch = contextlib.nullcontext()
    if fmt == "gmsh":
        # MSH 2.2: meshio 5.3.5 writes MSH 4.1 with several cell types only given Gmsh
        # entity data (gmsh:dim_tags); 2.2 needs none and every Gmsh version reads it.
        fmt, kwargs["binary"] = "gmsh22", bool(binary)
        m.point_data.pop("gmsh:dim_tags", None)
    elif fmt == "xdmf":
        kwargs["data_format"] = "XML"    # one self-contained file (HDF would add a .h5 beside it)
        patch = _xdmf_small_ints()
    with _guarded(path, "write"), patch:
        meshio.write(str(tmp), m, file_format=fmt, **kwargs)
    if fmt == "gmsh22" and not binary:
        with open(tmp, "rb") as fh:
            text = fh.read()
        fixed = _NUMPY_REPR.sub(rb"\1", text)
        if fixed != text:
            with open(tmp, "wb") as fh:
                fh.write(fixed)

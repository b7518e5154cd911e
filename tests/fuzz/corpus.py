"""The fuzz corpus as a generator: valid seed files of every format, and seeded mutations.

``seeds(folder)`` writes one small valid file per format (and the auxiliary inputs the
verbs need); ``cases(seeds, n_per_seed, rng)`` yields :class:`Case` objects, each a mutated
copy of a seed in one category:

=============  ======================================================================
category       what is changed
=============  ======================================================================
truncate       the file cut at an offset (start, header, middle, the last bytes)
bitflip        one to four random bits flipped
size           a declared count (``NumberOfPoints``, ``POINTS n``, ``$Nodes``, zlib
               block header, ``.npy`` shape, CSV row) set to 0, -1, n+-1, 2**31, 2**40
header         a header field (``header_type``, ``type``, ``format``, ``byte_order``,
               ``compressor``, ``DATASET``, ``.npy`` descr, CSV header) replaced
nesting        200,000 nested XML elements, or a line repeated 100,000 times
encoding       invalid UTF-8, UTF-16, a BOM, CR line ends
=============  ======================================================================

Nothing here is a file in the repository: the corpus is rebuilt from the seed and the
generator's seed (``tests/fuzz/run.py --seed``), so any case can be reproduced by its name.
"""

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CATEGORIES = ("truncate", "bitflip", "size", "header", "nesting", "encoding")


@dataclass
class Case:
    name: str          # "<seed file>:<category>:<k>"
    seed: str          # seed file name
    category: str
    data: bytes


def _mesh():
    from hexmap.meshing.samples import projective_grid
    return projective_grid((2, 2, 2), seed=3, strength=0.2)[0]


def seeds(folder):
    """Write the valid seed files into ``folder``; returns ``{name: Path}``.

    Mesh seeds: .vtu (binary, ASCII), .vtk (binary, ASCII), .vts, .vti, .vtr, .msh (binary,
    ASCII), .inp, .xdmf.  Point seeds: .csv, .npy, .vtp.  Also ``tets.vtu`` (for ``mesh``),
    ``lattice_src.vts`` / ``lattice_dst.vts`` (for ``deform``), ``params.csv``.
    """
    import pyvista as pv

    import hexmap
    folder = Path(folder)
    mesh = _mesh()
    out = {}

    def put(name, writer):
        path = folder / name
        writer(path)
        out[name] = path

    put("mesh.vtu", lambda p: hexmap.write(p, mesh))
    put("mesh_ascii.vtu", lambda p: hexmap.write(p, mesh, binary=False))
    put("mesh.vtk", lambda p: hexmap.write(p, mesh))
    put("mesh_ascii.vtk", lambda p: hexmap.write(p, mesh, binary=False))
    put("mesh.vts", lambda p: hexmap.write(p, mesh))
    put("mesh.msh", lambda p: hexmap.write(p, mesh))
    put("mesh_ascii.msh", lambda p: hexmap.write(p, mesh, binary=False))
    put("mesh.inp", lambda p: hexmap.write(p, mesh))
    put("mesh.xdmf", lambda p: hexmap.write(p, mesh))
    img = pv.ImageData(dimensions=(3, 3, 3), spacing=(0.5, 0.5, 0.5))
    img.point_data["f"] = np.arange(27, dtype=np.float64)
    put("image.vti", lambda p: img.save(p))
    rect = pv.RectilinearGrid(np.array([0, .4, 1.]), np.array([0, .5, 1.]), np.array([0, .6, 1.]))
    rect.point_data["f"] = np.arange(27, dtype=np.float64)
    put("rect.vtr", lambda p: rect.save(p))
    rng = np.random.default_rng(5)
    pts = rng.uniform(0.1, 0.9, (20, 3))
    put("points.csv", lambda p: np.savetxt(p, pts, delimiter=",", header="x,y,z",
                                           comments=""))
    put("points.npy", lambda p: np.save(p, pts))
    put("points.vtp", lambda p: pv.PolyData(pts).save(p))
    tets = pv.ImageData(dimensions=(2, 2, 2)).triangulate()
    put("tets.vtu", lambda p: tets.save(p))
    box = pv.ImageData(dimensions=(3, 3, 3), spacing=(1.0, 1.0, 1.0), origin=(-0.5, -0.5, -0.5))
    put("lattice_src.vts", lambda p: box.cast_to_structured_grid().save(p))
    moved = box.cast_to_structured_grid()
    moved.points = moved.points * 1.1
    put("lattice_dst.vts", lambda p: moved.save(p))
    put("params.csv", lambda p: np.savetxt(p, np.c_[np.zeros(4), np.full((4, 3), 0.5)],
                                           delimiter=",", header="cell_id,s,t,u",
                                           comments=""))
    return out


#: Seeds that are mutated (the others are valid companions of a verb's arguments).
MUTATED = ("mesh.vtu", "mesh_ascii.vtu", "mesh.vtk", "mesh_ascii.vtk", "mesh.vts", "image.vti",
           "rect.vtr", "mesh.msh", "mesh_ascii.msh", "mesh.inp", "mesh.xdmf", "points.csv",
           "points.npy", "points.vtp", "tets.vtu")

_NUMBER_FIELDS = [
    rb'NumberOfPoints="(\d+)"', rb'NumberOfCells="(\d+)"', rb'WholeExtent="[^"]*?(\d+)"',
    rb'Extent="[^"]*?(\d+)"', rb'offset="(\d+)"', rb'NumberOfComponents="(\d+)"',
    rb"POINTS (\d+)", rb"CELLS (\d+)", rb"CELLS \d+ (\d+)", rb"CELL_TYPES (\d+)",
    rb"DIMENSIONS (\d+)", rb"CELL_DATA (\d+)", rb"POINT_DATA (\d+)", rb"\$Nodes\n(\d+)",
    rb"\$Elements\n(\d+)", rb"'shape': \((\d+)", rb'Dimensions="(\d+)', rb"\n(\d+)\n",
]
_NEW_NUMBERS = [b"0", b"-1", b"1", b"2147483648", b"1099511627776", b"4294967295"]
_HEADER_SWAPS = [
    (rb'header_type="UInt64"', [b'header_type="UInt32"', b'header_type="Int8"',
                                b'header_type=""']),
    (rb'type="Float64"', [b'type="Int8"', b'type="Float32"', b'type="Bogus"']),
    (rb'type="Int64"', [b'type="Int8"', b'type="Float64"', b'type="UInt32"']),
    (rb'format="appended"', [b'format="ascii"', b'format="binary"']),
    (rb'format="ascii"', [b'format="binary"', b'format="appended"']),
    (rb'byte_order="LittleEndian"', [b'byte_order="BigEndian"', b'byte_order="Middle"']),
    (rb'compressor="vtkZLibDataCompressor"', [b'compressor="vtkLZ4DataCompressor"',
                                              b'compressor="Nope"']),
    (rb"BINARY", [b"ASCII"]), (rb"ASCII", [b"BINARY"]),
    (rb"UNSTRUCTURED_GRID", [b"STRUCTURED_GRID", b"POLYDATA", b"FIELD"]),
    (rb"double", [b"float", b"int", b"char"]), (rb"float", [b"double", b"int"]),
    (rb"'descr': '<f8'", [b"'descr': '<f4'", b"'descr': '|O'", b"'descr': '>f8'"]),
    (rb"x,y,z", [b"x,y", b"1e0x,y,z", b"0x1p0,0,0"]),
    (rb"\$MeshFormat\n2.2 1 8", [b"$MeshFormat\n4.1 1 8", b"$MeshFormat\n2.2 0 8"]),
    (rb"\*NODE", [b"*INCLUDE, INPUT=/etc/passwd\n*NODE"]),
]


def _truncate(data, rng, k):
    n = len(data)
    picks = [0, 1, min(16, n - 1), n // 10, n // 3, n // 2, 2 * n // 3, n - 64, n - 16, n - 1]
    cut = picks[k] if k < len(picks) else int(rng.integers(0, n))
    return data[:max(cut, 0)]


def _bitflip(data, rng, k):
    buf = bytearray(data)
    for _ in range(1 + k % 4):
        i = int(rng.integers(0, len(buf)))
        buf[i] ^= 1 << int(rng.integers(0, 8))
    return bytes(buf)


def _size(data, rng, k):
    found = [(m.start(1), m.end(1)) for pat in _NUMBER_FIELDS for m in re.finditer(pat, data)]
    new = _NEW_NUMBERS[k % len(_NEW_NUMBERS)]
    if b"<AppendedData" in data and k % 3 == 2:      # a zlib block header: 2**40 bytes
        at = data.index(b"<AppendedData")
        start = data.index(b"_", at) + 1
        return data[:start + 8] + (1 << 40).to_bytes(8, "little") + data[start + 16:]
    if not found:
        return data + b"\n" + new
    a, b = found[int(rng.integers(0, len(found)))]
    return data[:a] + new + data[b:]


def _header(data, rng, k):
    swaps = [(pat, new) for pat, news in _HEADER_SWAPS if re.search(pat, data) for new in news]
    if not swaps:
        return b"\x93NUMPY\x03\x00" + data[8:] if data.startswith(b"\x93NUMPY") else \
            data.replace(b"\n", b"\n#", 1)
    pat, new = swaps[k % len(swaps)]
    return re.sub(pat, new.replace(b"\\", b"\\\\"), data, count=1)


def _nesting(data, rng, k):
    depth = 200_000 if k % 2 == 0 else 70
    at = data.find(b"<VTKFile")
    if at < 0:
        at = data.find(b"<Xdmf")
    if at >= 0:
        end = data.index(b">", at) + 1
        return data[:end] + b"<a>" * depth + b"</a>" * depth + data[end:]
    lines = data.split(b"\n")
    i = min(len(lines) - 1, 1 + k % 4)
    return b"\n".join(lines[:i] + [lines[i]] * 100_000 + lines[i:])


def _encoding(data, rng, k):
    kind = k % 4
    if kind == 0:
        i = min(len(data) - 1, 10 + k)
        return data[:i] + b"\xff\xfe\xc3\x28" + data[i:]
    if kind == 1:
        return data.decode("latin-1").encode("utf-16")
    if kind == 2:
        return b"\xef\xbb\xbf" + data
    return data.replace(b"\n", b"\r")


_MUTATORS = {"truncate": _truncate, "bitflip": _bitflip, "size": _size, "header": _header,
             "nesting": _nesting, "encoding": _encoding}
#: Per category, how many cases one ``scale`` unit makes per seed.
_PER_SEED = {"truncate": 4, "bitflip": 4, "size": 3, "header": 3, "nesting": 1, "encoding": 2}


def cases(seed_files, scale=1, seed=0):
    """Mutated cases of every seed in :data:`MUTATED`, ``scale`` times the default count.

    Deterministic in ``seed``: the k-th case of a seed and category is always the same.
    """
    for name in MUTATED:
        data = Path(seed_files[name]).read_bytes()
        for cat in CATEGORIES:
            for k in range(_PER_SEED[cat] * scale):
                rng = np.random.default_rng([seed, CATEGORIES.index(cat), k, len(name)])
                mutated = _MUTATORS[cat](data, rng, k)
                if mutated != data:
                    yield Case(f"{name}:{cat}:{k}", name, cat, mutated)

"""The mesh object: hexahedra in VTK order, named point and cell data, other cells kept aside.

A :class:`Mesh` validates its arrays once, at construction, and caches derived arrays
(``corners``, the face topology ``faces``).  Its methods delegate to the pure modules.
"""

import numpy as np

from hexmap.errors import InvalidArgumentError, InvalidMeshError

#: Cell arrays that describe the cells' geometry, as hexmap writes them (``hexmap check -o``,
#: ``weights``, ``planarize``): :meth:`Mesh.moved` keeps them as ``before_<name>``.
GEOMETRY_CELL_ARRAYS = ("status", "config1", "config2_axis", "theorem", "max_warp",
                        "max_face_warp", "min_margin", "worst_vertex", "worst_face",
                        "signed_volume", "scaled_jacobian", "volume", "weights",
                        "alpha_beta_gamma", "trilinear_distance", "face_mismatch",
                        "quadric_axis")


def before_name(name, taken):
    """The name a stale array ``name`` is kept under: ``before_<name>``, with one more
    ``before_`` while that is in ``taken`` (any container of names: a dict, VTK's arrays)."""
    new = f"before_{name}"
    while new in taken:
        new = f"before_{new}"
    return new


#: Points per cell of the fixed-size meshio cell types (``other_cells`` blocks are checked).
NODES_PER_CELL = {"vertex": 1, "line": 2, "line3": 3, "triangle": 3, "triangle6": 6,
                  "quad": 4, "quad8": 8, "quad9": 9, "tetra": 4, "tetra10": 10,
                  "pyramid": 5, "pyramid13": 13, "wedge": 6, "wedge15": 15,
                  "hexahedron": 8, "hexahedron20": 20, "hexahedron27": 27}


class Mesh:
    """A hexahedral mesh.

    Parameters
    ----------
    points : (p, 3) float
        Point coordinates (converted to float64; must be finite).
    cells : (n, 8) int
        Hexahedra as point indices in VTK_HEXAHEDRON order (converted to int64).
    point_data : dict of str -> (p, ...) array, optional
    cell_data : dict of str -> (n, ...) array, optional
        Arrays for the hexahedra only.
    other_cells : list of (str, (m, k) int array), optional
        Non-hexahedral cells as (meshio cell type name, connectivity), kept so that they
        can be written back or reported; never used by the hexahedral algorithms.
    structured_shape : tuple of 3 int, optional
        ``(NI, NJ, NK)`` cells when the mesh is a structured grid; then cell
        ``i + NI * (j + NJ * k)`` spans grid points ``(i..i+1, j..j+1, k..k+1)`` and points
        are numbered ``i + (NI + 1) * (j + (NJ + 1) * k)``.  Kept on a round trip.
    source : str, optional
        The file the mesh was read from (used in messages).
    file_ids : (n,) int, optional
        The id of each hexahedron in the file's own cell numbering (VTK's cell index over
        all cells, hexahedra or not, in file order; for meshio formats the position in the
        concatenation of the file's cell blocks): what ParaView shows as the cell id.
        Default ``0..n-1``.  Every cell number the command line prints or writes is
        translated with it (:meth:`file_cell_ids`); library results (``LocateResult.cell_ids``,
        ``CheckReport`` arrays, weights) index ``cells`` (``0..n-1``).
    other_file_ids : list of (m,) int, optional
        The file's ids of the cells of each ``other_cells`` block (default: numbered after
        the hexahedra, ``n, n+1, ...``).  Writers put every cell back in this order, so a
        read-write round trip keeps the file's cell ids.
    other_cell_data : list of dict of str -> (m, ...) array, optional
        The cell data of each ``other_cells`` block (one dict per block, in its order; the
        rows of the file's cell arrays that belong to those cells, such as a Gmsh file's
        ``gmsh:physical`` boundary tags), written back with them for the names that are
        also in ``cell_data``.  Default: none (other cells are written with NaN / 0 rows).
    rational_weights : (n, 8) float, optional
        The cells' own corner weights when they are rational Bézier hexahedra (VTK type 79,
        as :func:`hexmap.read` / :func:`hexmap.read_bezier` read them); None (default) for
        ordinary linear hexahedra (VTK type 12, every other mesh file).  It decides what
        the source's point data mean between the corners (:attr:`cell_kind`): what
        :func:`hexmap.sample` interpolates by default.  Kept by :meth:`copy`.

    Notes
    -----
    ``points`` and ``cells`` are used as given where they already are C-contiguous float64
    / int64 arrays (no copy: a 1e6-cell mesh is not held twice), and what is derived from
    them is cached (:attr:`corners`, :attr:`faces`).  So do not edit them in place once the
    mesh is built: make a new mesh instead (:meth:`copy` with ``points=``, :meth:`moved`).
    """

    def __init__(self, points, cells, point_data=None, cell_data=None, other_cells=None,
                 structured_shape=None, source=None, file_ids=None, other_file_ids=None,
                 rational_weights=None, other_cell_data=None):
        where = f"{source}: " if source else ""
        from hexmap._validation import unmasked  # a mask's hidden values are not data
        points = np.asarray(unmasked(points, "points"))
        cells = np.asarray(unmasked(cells, "cells"))
        if points.ndim != 2 or points.shape[1] != 3:
            raise InvalidMeshError(f"{where}`points` must have shape (p, 3); got {points.shape}.")
        if cells.ndim != 2 or cells.shape[1] != 8:
            raise InvalidMeshError(f"{where}`cells` must have shape (n, 8); got {cells.shape}.")
        if cells.shape[0] == 0:
            raise InvalidMeshError(f"{where}the mesh has no hexahedra; hexmap needs at least one "
                                   "hexahedral cell (VTK type 12 or voxel 11).")
        if not np.issubdtype(cells.dtype, np.integer):
            raise InvalidMeshError(f"{where}`cells` must hold integer point indices; got dtype "
                                   f"{cells.dtype}.")
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        self.cells = np.ascontiguousarray(cells, dtype=np.int64)
        # one pass, no temporaries: a sum is finite only when every term is (a sum that
        # overflows to inf is checked element by element)
        with np.errstate(over="ignore", invalid="ignore"):
            total = np.add.reduce(self.points, axis=None)
        if not np.isfinite(total):
            ids = np.flatnonzero(~np.isfinite(self.points).all(axis=1))
            if ids.size:
                raise InvalidMeshError(f"{where}{ids.size} point(s) have NaN or infinite "
                                       f"coordinates (first ids: {ids[:10].tolist()}); fix or "
                                       "remove them.")
        if self.cells.min() < 0 or self.cells.max() >= len(self.points):
            out = (self.cells < 0) | (self.cells >= len(self.points))
            ids = np.flatnonzero(out.any(axis=1))
            raise InvalidMeshError(f"{where}{ids.size} cell(s) reference point indices outside "
                                   f"0..{len(self.points) - 1} (first cell ids: "
                                   f"{ids[:10].tolist()}); the connectivity is corrupt.")
        self.point_data = {k: np.asarray(v) for k, v in (point_data or {}).items()}
        self.cell_data = {k: np.asarray(v) for k, v in (cell_data or {}).items()}
        for kind, data, n, what in (("point", self.point_data, self.n_points, "points"),
                                    ("cell", self.cell_data, self.n_cells, "hexahedra")):
            for name, arr in data.items():
                if arr.ndim == 0 or len(arr) != n:
                    rows = len(arr) if arr.ndim else 0
                    # (3, n) is a vector field stored by component (scikit-fem's
                    # u[basis.nodal_dofs]): one row per point or cell is what is read
                    hint = (f" It looks transposed: pass {name}.T (one row per "
                            f"{what[:-1] if what == 'points' else 'hexahedron'})."
                            if arr.ndim == 2 and arr.shape[1] == n else "")
                    raise InvalidMeshError(f"{where}{kind} data {name!r} has {rows} rows; the "
                                           f"mesh has {n} {what}.{hint}")
        self.other_cells = [(str(t), np.asarray(c, dtype=np.int64)) for t, c in (other_cells or [])]
        for t, c in self.other_cells:
            # ids past the points or a short tetra were kept, written to a file hexmap's own
            # reader refuses, and made check / fix / deform fail with an IndexError
            width = NODES_PER_CELL.get(t)
            if c.size and (c.ndim != 2 or (width is not None and c.shape[1] != width)):
                raise InvalidMeshError(f"{where}`other_cells` block {t!r} must have shape "
                                       f"(m, {width or 'k'}); got {c.shape}.")
            if c.size and (c.min() < 0 or c.max() >= len(self.points)):
                raise InvalidMeshError(f"{where}`other_cells` block {t!r} references point "
                                       f"indices outside 0..{len(self.points) - 1} (got "
                                       f"{c.min()}..{c.max()}); the connectivity is corrupt.")
        self.other_cell_data = self._other_cell_data(other_cell_data, where)
        if structured_shape is not None:
            structured_shape = tuple(int(x) for x in structured_shape)
            if len(structured_shape) != 3 or np.prod(structured_shape) != self.n_cells:
                raise InvalidMeshError(f"{where}structured_shape {structured_shape} does not match "
                                       f"{self.n_cells} cells.")
        self.structured_shape = structured_shape
        self.source = source
        self._set_file_ids(file_ids, other_file_ids, where)
        if rational_weights is not None:
            rational_weights = np.ascontiguousarray(rational_weights, dtype=np.float64)
            if rational_weights.shape != (self.n_cells, 8):
                raise InvalidMeshError(f"{where}`rational_weights` must have shape "
                                       f"({self.n_cells}, 8); got {rational_weights.shape}.")
        self.rational_weights = rational_weights
        #: Cells of the file that a reader could not keep, by type name (VTK_POLYHEDRON:
        #: its face-stream connectivity has no (m, k) block), so that verbs can say that
        #: they are missing from every output; set by the readers, kept by :meth:`copy`.
        self.skipped_cells = {}
        #: What the file held that a Mesh does not carry, by kind (``cell_sets``,
        #: ``point_sets``, ``field_data`` of a meshio format: Abaqus ELSET / NSET, Gmsh
        #: physical names): ``{kind: [names]}``, set by the meshio reader, kept by
        #: :meth:`copy`, so that ``fix`` and ``weights`` can say their output lacks them.
        self.dropped_sets = {}
        self._corners = None
        self._faces = None

    def _other_cell_data(self, other_cell_data, where=""):
        """``other_cell_data`` checked: one dict per ``other_cells`` block, each array with
        one row per cell of its block."""
        if other_cell_data is None:
            return [{} for _ in self.other_cells]
        other_cell_data = list(other_cell_data)
        if len(other_cell_data) != len(self.other_cells):
            raise InvalidMeshError(f"{where}`other_cell_data` must hold one dict per "
                                   f"`other_cells` block ({len(self.other_cells)}); got "
                                   f"{len(other_cell_data)}.")
        out = []
        for (t, c), arrays in zip(self.other_cells, other_cell_data):
            arrays = {k: np.asarray(v) for k, v in (arrays or {}).items()}
            for name, arr in arrays.items():
                if arr.ndim == 0 or len(arr) != len(c):
                    raise InvalidMeshError(f"{where}`other_cell_data` {name!r} of the {t!r} "
                                           f"block has {len(arr) if arr.ndim else 0} rows; "
                                           f"the block has {len(c)} cells.")
            out.append(arrays)
        return out

    def _set_file_ids(self, file_ids, other_file_ids, where=""):
        n = self.n_cells
        if file_ids is None:
            file_ids = np.arange(n, dtype=np.int64)
        file_ids = np.ascontiguousarray(file_ids, dtype=np.int64).ravel()
        if len(file_ids) != n:
            raise InvalidMeshError(f"{where}`file_ids` has {len(file_ids)} entries; the mesh has "
                                   f"{n} hexahedra.")
        if other_file_ids is None:
            start, other_file_ids = int(file_ids.max()) + 1 if n else 0, []
            for _, block in self.other_cells:
                other_file_ids.append(np.arange(start, start + len(block), dtype=np.int64))
                start += len(block)
        other_file_ids = [np.ascontiguousarray(i, dtype=np.int64).ravel() for i in other_file_ids]
        if len(other_file_ids) != len(self.other_cells) or any(
                len(i) != len(c) for i, (_, c) in zip(other_file_ids, self.other_cells)):
            raise InvalidMeshError(f"{where}`other_file_ids` must hold one id per cell of each "
                                   "`other_cells` block.")
        every = np.concatenate([file_ids, *other_file_ids])
        # increasing (hexmap's own numbering, or hexahedra only): distinct without a sort
        if every.size and (every.min() < 0 or not (np.diff(every) > 0).all()
                           and np.unique(every).size != every.size):
            raise InvalidMeshError(f"{where}cell file ids must be distinct and >= 0; got "
                                   f"{every.size - np.unique(every).size} repeated or "
                                   f"{int((every < 0).sum())} negative ones.")
        self.file_ids = file_ids
        self.other_file_ids = other_file_ids

    @property
    def renumbered(self):
        """True when the file's cell ids differ from the hexahedra's indices ``0..n-1`` (a
        mixed mesh whose other cells come first or in between)."""
        return not np.array_equal(self.file_ids, np.arange(self.n_cells))

    def file_cell_ids(self, ids):
        """The file's cell ids of hexahedron indices ``ids`` (any shape; negative entries,
        "no cell", stay -1).

        >>> import numpy as np, hexmap
        >>> m = hexmap.Mesh(np.eye(8, 3), [list(range(8))], file_ids=[5])
        >>> m.file_cell_ids(np.array([0, -1])).tolist()
        [5, -1]
        """
        ids = np.asarray(ids)
        if ids.size and (not np.issubdtype(ids.dtype, np.integer) or ids.max() >= self.n_cells):
            # 0.7 was hexahedron 0 and an index past the end came back as its own file id
            # (IndexError on a renumbered mesh)
            raise InvalidArgumentError(
                f"`ids` must be integer hexahedron indices below {self.n_cells} (-1: no cell); "
                f"got {ids.dtype} {'up to ' + str(ids.max()) if ids.dtype.kind in 'iuf' else ''}"
                .rstrip() + ".")
        if not self.renumbered:
            return np.where(ids < 0, -1, ids).astype(np.int64) if ids.size else \
                ids.astype(np.int64)
        return np.where(ids < 0, -1, self.file_ids[np.clip(ids, 0, None)]).astype(np.int64)

    def hex_index(self, file_ids):
        """Hexahedron indices (rows of ``cells``) of the file's cell ids ``file_ids``; -1
        where an id is negative, -2 where it is not a hexahedron of this mesh."""
        file_ids = np.asarray(file_ids)
        if file_ids.size and not np.issubdtype(file_ids.dtype, np.integer):
            # 0.7 was file cell 0
            raise InvalidArgumentError(f"`file_ids` must be integer cell ids; got "
                                       f"{file_ids.dtype}.")
        file_ids = file_ids.astype(np.int64)
        if not self.renumbered:
            return np.where(file_ids < 0, -1,
                            np.where(file_ids < self.n_cells, file_ids, -2)).astype(np.int64)
        order = np.argsort(self.file_ids)
        sorted_ids = self.file_ids[order]
        pos = np.clip(np.searchsorted(sorted_ids, file_ids), 0, self.n_cells - 1)
        found = sorted_ids[pos] == file_ids
        return np.where(file_ids < 0, -1, np.where(found, order[pos], -2)).astype(np.int64)

    @property
    def n_points(self):
        return self.points.shape[0]

    @property
    def n_cells(self):
        """Number of hexahedra."""
        return self.cells.shape[0]

    @property
    def corners(self):
        """(n, 8, 3) float: the corners of every cell (cached: computed from ``points`` at
        the first use, so the points are not to be edited in place afterwards)."""
        if self._corners is None:
            self._corners = self.points[self.cells]
        return self._corners

    @property
    def faces(self):
        """:class:`~hexmap.mesh.topology.Faces`: every quadrilateral face once, with the cells
        that share it (:func:`~hexmap.mesh.topology.unique_faces`; computed once, cached)."""
        if self._faces is None:
            from .topology import unique_faces
            self._faces = unique_faces(self.cells)
        return self._faces

    @property
    def cell_kind(self):
        """``"rational"`` (rational Bézier hexahedra: :attr:`rational_weights` is set) or
        ``"linear"`` (trilinear hexahedra, as VTK, ParaView and Q1 finite elements
        interpolate them)."""
        return "linear" if self.rational_weights is None else "rational"

    @property
    def other_cell_counts(self):
        """dict: number of non-hexahedral cells per meshio type name."""
        counts = {}
        for t, c in self.other_cells:
            counts[t] = counts.get(t, 0) + len(c)
        return counts

    def duplicate_points(self, distance=0.0):
        """Groups of points at the same place (reading never rejects them; ``check`` reports).

        Parameters
        ----------
        distance : float
            Points closer than or as close as this (absolute, in mesh units) are grouped,
            transitively; ``0.0`` (default) groups exactly equal coordinates only.

        Returns
        -------
        list of (m,) int64 arrays
            One array per group of ``m >= 2`` point ids, ascending, groups ordered by their
            first id; ``[]`` when every point is distinct.
        """
        if self.n_points < 2:
            return []
        # Equal points first (sorting: n log n time, n memory); the grid of
        # hexmap.mesh.duplicates then sees each place once and lists no pairs.
        from .duplicates import close_groups, equal_rows
        unique, labels = equal_rows(self.points)
        if distance > 0 and len(unique) > 1:
            # Near-equal points (round-off) in bounded memory: no list of pairs.
            labels = close_groups(unique, distance)[labels]
        order = np.argsort(labels, kind="stable")
        sl = labels[order]
        starts = np.flatnonzero(np.r_[True, sl[1:] != sl[:-1]])
        ends = np.r_[starts[1:], len(sl)]
        many = np.flatnonzero(ends - starts > 1)    # only those: not one array per point
        groups = [np.sort(order[starts[i]:ends[i]]).astype(np.int64) for i in many]
        return sorted(groups, key=lambda g: g[0])

    def moved(self, points):
        """A copy with new ``points`` (the same cells), whose cell arrays that described the
        old geometry (:data:`GEOMETRY_CELL_ARRAYS`: what ``hexmap check -o``, ``weights``
        and ``planarize`` write) are kept as ``before_<name>``: not lost, and not read as
        the new geometry's (stale weights on moved points would give wrong maps).  The names
        moved are in the copy's ``renamed_stale`` (a tuple), with the name each was kept
        under in its ``stale_names`` (``{name: "before_<name>"}``, ``before_before_<name>``
        where the input has a ``before_<name>`` already).  Rational Bézier cells
        (:attr:`rational_weights`, birational weights of the old cells) become linear ones,
        their weights kept as cell data ``before_rational_weights``."""
        cell_data = dict(self.cell_data)
        renamed = []
        stale = {name: cell_data.pop(name) for name in GEOMETRY_CELL_ARRAYS
                 if name in cell_data}
        if self.rational_weights is not None:
            stale["rational_weights"] = self.rational_weights
        for name, values in stale.items():
            new = before_name(name, cell_data)
            cell_data[new] = values
            renamed.append((name, new))
        mesh = self.copy(points=points, cell_data=cell_data)
        mesh.rational_weights = None
        mesh.renamed_stale = tuple(name for name, _ in renamed)
        mesh.stale_names = dict(renamed)
        return mesh

    def copy(self, points=None, point_data=None, cell_data=None):
        """A new mesh with the same cells; optionally new points or data (others kept).

        The cached topology (:attr:`faces`) is shared: it depends on the cells only."""
        mesh = Mesh(self.points if points is None else points, self.cells,
                    point_data=dict(self.point_data) if point_data is None else point_data,
                    cell_data=dict(self.cell_data) if cell_data is None else cell_data,
                    other_cells=self.other_cells, structured_shape=self.structured_shape,
                    source=self.source, file_ids=self.file_ids,
                    other_file_ids=self.other_file_ids,
                    rational_weights=self.rational_weights,
                    other_cell_data=self.other_cell_data)
        mesh._faces = self._faces
        mesh.skipped_cells = dict(self.skipped_cells)
        mesh.dropped_sets = dict(self.dropped_sets)
        return mesh

    def __repr__(self):
        other = f", other cells {self.other_cell_counts}" if self.other_cells else ""
        grid = f", structured {self.structured_shape}" if self.structured_shape else ""
        kind = " (rational Bézier)" if self.rational_weights is not None else ""
        return f"Mesh({self.n_points} points, {self.n_cells} hexahedra{kind}{other}{grid})"

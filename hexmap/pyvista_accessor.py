"""``dataset.hexmap``: hexmap on pyvista datasets (pyvista >= 0.48 accessors).

>>> import pyvista as pv
>>> grid = pv.read("data/projective_grid.vtu")              # doctest: +SKIP
>>> grid.hexmap.sample(pv.Line((0, 0, 0), (1, 1, 1), 50)).plot(scalars="temperature")  # doctest: +SKIP

When it is available: pyvista reads hexmap's ``pyvista.accessors`` entry point (in
``pyproject.toml``), so with hexmap installed, ``dataset.hexmap`` works after ``import
pyvista`` alone: pyvista imports this module the first time the name is used.  Importing it
(``import hexmap.pyvista_accessor``) registers it too, which is needed where the package
metadata is not installed (a source tree on ``sys.path``).  ``import hexmap`` does not
import pyvista and so registers nothing.

Every method returns a pyvista object with named arrays and leaves the dataset unchanged.
The dataset's hexahedra are linear (VTK 12, voxels 11) or degree-1 rational Bézier (79,
with their active ``RationalWeights``); each is located and interpolated by its own map
(trilinear for linear cells, rational for Bézier cells), as :mod:`hexmap.paraview.filters`
(shared with the ParaView plugin) documents.
"""

import numpy as np

from hexmap.errors import InvalidArgumentError, MissingDependencyError
from hexmap.io.vtkgrid import add_arrays, dataset_points, grid_to_mesh
from hexmap.paraview import filters
from hexmap.query.locator import Locator

#: The accessor's name: ``dataset.hexmap``.
NAME = "hexmap"


def _pyvista():
    import pyvista as pv
    if not hasattr(pv, "register_dataset_accessor"):
        raise MissingDependencyError(
            f"`dataset.hexmap` needs pyvista >= 0.48 (register_dataset_accessor); found "
            f"pyvista {pv.__version__}: pip install 'pyvista>=0.48', or call hexmap's "
            "functions directly (hexmap.io.from_pyvista, hexmap.sample).")
    return pv


def _points_dataset(points, what):
    """A pyvista dataset from a dataset or ``(k, 3)`` points."""
    pv = _pyvista()
    if isinstance(points, pv.DataSet):
        return points
    from vtkmodules.vtkCommonCore import vtkObjectBase
    if isinstance(points, (pv.MultiBlock, vtkObjectBase)):
        # numpy's conversion of a MultiBlock failed with 'setting an array element with a
        # sequence'; a bare VTK dataset is wrapped, anything else VTK is named (not a
        # pyvista_ndarray such as grid.points, which is points)
        from vtkmodules.vtkCommonDataModel import vtkDataSet
        if isinstance(points, vtkDataSet):
            return pv.wrap(points)
        hint = (": pass one block, or its combine() (dataset.hexmap.sample samples a "
                "MultiBlock's blocks one by one)" if isinstance(points, pv.MultiBlock) else ".")
        raise InvalidArgumentError(f"`{what}` must be a pyvista dataset or (k, 3) points; got "
                                   f"a {type(points).__name__}{hint}")
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1 and arr.shape == (3,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidArgumentError(f"`{what}` must be a pyvista dataset or (k, 3) points; got "
                                   f"shape {arr.shape}.")
    return pv.PolyData(arr)


class HexmapAccessor:
    """The methods of ``dataset.hexmap`` (registered on every ``pyvista.DataSet``)."""

    def __init__(self, dataset):
        self._dataset = dataset

    def to_mesh(self):
        """``(mesh, weights)``: the :class:`hexmap.Mesh` of the dataset's hexahedra, and the
        ``(n, 8)`` rational Bézier weights (None for linear cells)."""
        return grid_to_mesh(self._dataset, source="the dataset")

    def check(self, quality=True):
        """:func:`hexmap.check_mesh` as a copy with cell data ``status``, ``max_warp``,
        ``min_margin``, ``theorem``, ... and the summary as field data
        (:func:`hexmap.paraview.filters.check_grid`).  Returns a ``pyvista.UnstructuredGrid``."""
        pv = _pyvista()
        return pv.wrap(filters.check_grid(self._dataset, quality=quality, source="the dataset"))

    def weights(self, strategy="closest", theorem="auto", bezier=False):
        """:func:`hexmap.assign_weights` as cell data ``weights`` (n, 8), ``alpha_beta_gamma``,
        ``theorem``, ``valid``; or with ``bezier=True`` the rational Bézier grid of the
        weighted cells (:func:`hexmap.paraview.filters.weights_grid`)."""
        pv = _pyvista()
        return pv.wrap(filters.weights_grid(self._dataset, strategy=strategy, theorem=theorem,
                                            bezier=bezier, source="the dataset"))

    def locate(self, points, outside="none"):
        """Exact point location: a ``pyvista.PolyData`` of ``points`` ((k, 3) or a dataset)
        with point data ``cell_id`` (the dataset's cell id, as ``find_containing_cell``
        gives it; -1 outside), ``stu`` (the cell's own coordinates:
        trilinear for linear cells, birational for Bézier cells) and ``valid`` (1 inside);
        ``distance`` too with ``outside="nearest"``."""
        pv = _pyvista()
        target = _points_dataset(points, "points")
        mesh, weights = self.to_mesh()
        pts = dataset_points(target)
        coords = "trilinear" if weights is None else "birational"
        res = Locator(mesh, weights=weights).locate(pts, coords=coords, outside=outside)
        out = pv.PolyData(pts)
        arrays = {"cell_id": mesh.file_cell_ids(res.cell_ids),    # the dataset's cell ids
                  filters.STU_NAME: res.stu,
                  "valid": np.asarray(res.inside, dtype=np.uint8)}
        if outside == "nearest":
            arrays["distance"] = res.distance
        add_arrays(out.GetPointData(), arrays)
        return out

    def sample(self, target, outside="none"):
        """The dataset's fields at ``target``'s points, exactly
        (:func:`hexmap.paraview.filters.probe_grid`): a copy of ``target`` (a dataset, or
        (k, 3) points as ``PolyData``) with every point and cell array of this dataset,
        ``valid``, ``cell_id``, ``exact`` and ``stu``.  A ``pyvista.MultiBlock`` target
        gives a MultiBlock of the same blocks (and names), each sampled."""
        pv = _pyvista()
        if isinstance(target, pv.MultiBlock):     # block by block, the same structure
            out = pv.MultiBlock()
            for i in range(target.n_blocks):
                block = target[i]
                out.append(None if block is None else self.sample(block, outside=outside),
                           target.get_block_name(i))
            return out
        target = _points_dataset(target, "target")
        return pv.wrap(filters.probe_grid(self._dataset, target, outside=outside,
                                          source="the dataset"))


def _register():
    pv = _pyvista()
    pv.register_dataset_accessor(NAME, pv.DataSet)(HexmapAccessor)


_register()     # once per process: Python imports a module once

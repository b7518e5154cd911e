"""VTK image files (``.vti``) as :class:`hexmap.RegularGrid`: CT volumes, index-space fields."""

from pathlib import Path

import numpy as np

from hexmap.errors import MeshFileNotFoundError, MeshFormatError

from ._atomic import atomic_output


def read_image(path):
    """Read a ``.vti`` file as a :class:`~hexmap.parametric.RegularGrid`.

    Point data are kept; an image with cell data only (voxel values) has them converted
    to point data by VTK's cell-to-point averaging.  Images with a rotated ``direction``
    matrix are refused (resample them axis-aligned first).
    """
    import pyvista as pv

    from hexmap.mesh.structured import RegularGrid
    path = Path(path)
    if not path.exists():
        raise MeshFileNotFoundError(f"{path}: image file not found; check the path.")
    if path.suffix.lower() != ".vti":
        raise MeshFormatError(f"{path}: an image must be a .vti file (VTK image data); got "
                              f"{path.suffix or 'no extension'}.")
    from ._vtk import read_dataset
    img = pv.wrap(read_dataset(path))       # VTK's reader, its errors as MeshFormatError
    if not isinstance(img, pv.ImageData):
        raise MeshFormatError(f"{path}: holds a {type(img).__name__}, not image data.")
    direction = np.asarray(getattr(img, "direction_matrix", np.eye(3)))
    if not np.allclose(direction, np.eye(3)):
        raise MeshFormatError(f"{path}: the image has a rotated direction matrix; resample "
                              "it axis-aligned first.")
    if min(img.dimensions) < 2:
        raise MeshFormatError(f"{path}: the image has dimensions {img.dimensions}; a 3-D image "
                              "needs at least 2 points on each axis.")
    if not img.point_data.keys() and img.cell_data.keys():
        img = img.cell_data_to_point_data()
    data = {k: np.asarray(img.point_data[k]) for k in img.point_data.keys()}
    return RegularGrid(img.origin, img.spacing, img.dimensions, data)


def to_image(grid):
    """A ``pyvista.ImageData`` of a :class:`~hexmap.parametric.RegularGrid`."""
    import pyvista as pv
    img = pv.ImageData(dimensions=grid.dims, spacing=grid.spacing, origin=grid.origin)
    for name, arr in grid.point_data.items():
        arr = np.asarray(arr)
        img.point_data[name] = arr.astype(np.uint8) if arr.dtype == bool else arr
    return img


def write_image(path, grid, protect=()):
    """Write a RegularGrid as ``.vti`` atomically (never over the ``protect`` paths)."""
    path = Path(path)
    if path.suffix.lower() != ".vti":
        raise MeshFormatError(f"{path}: an image is written as .vti; got "
                              f"{path.suffix or 'no extension'}.")
    from ._vtk import save_xml
    img = to_image(grid)
    with atomic_output(path, protect=protect) as tmp:
        save_xml(tmp, img, path)

"""hexmap: birational rational-trilinear maps on hexahedral meshes with planar faces.

Read a hex mesh, check its faces and cells against the conditions of González-Mazón & Busé
(2023), assign birational weights per cell (Theorem 2, and Theorem 3 for cells with one
pair of quadric faces), and use the closed-form inverse for exact point location and field
transfer.

The names below are the public API.  Each is imported from its home module on first use
(``hexmap.read`` loads the readers, ``hexmap.Locator`` the locator), so ``import hexmap``
costs only what the caller touches; ``docs/architecture.md`` draws the modules.
"""

import importlib

from .errors import (
    HexmapError,
    InvalidArgumentError,
    InvalidMeshError,
    MeshFileNotFoundError,
    MeshFormatError,
    MissingDependencyError,
    NotBirationalError,
    OutputExistsError,
    OutputWriteError,
)
from .tolerances import TOL, Tolerances

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_HOMES = {
    "Mesh": "hexmap.mesh.mesh",
    "read": "hexmap.io", "write": "hexmap.io",
    "read_bezier": "hexmap.io.bezier", "write_bezier": "hexmap.io.bezier",
    "classify_cells": "hexmap.cell.geometry", "face_planes": "hexmap.cell.geometry",
    "planarity_residuals": "hexmap.cell.geometry",
    "WeightResult": "hexmap.cell.weights", "hexahedral_weights": "hexmap.cell.weights",
    "is_birational": "hexmap.cell.weights",
    "CellMaps": "hexmap.cell.mapping", "forward": "hexmap.cell.mapping",
    "inverse": "hexmap.cell.mapping", "jacobian": "hexmap.cell.mapping",
    "trilinear_distances": "hexmap.cell.deviation",
    "QuadricMaps": "hexmap.cell.quadric", "QuadricWeightResult": "hexmap.cell.quadric",
    "classify_config2": "hexmap.cell.quadric", "is_birational_112": "hexmap.cell.quadric",
    "quadric_inverse": "hexmap.cell.quadric", "quadric_weights": "hexmap.cell.quadric",
    "Faces": "hexmap.mesh.topology", "unique_faces": "hexmap.mesh.topology",
    "CheckReport": "hexmap.mesh.check", "check_mesh": "hexmap.mesh.check",
    "ConformingResult": "hexmap.mesh.conforming", "conforming_weights": "hexmap.mesh.conforming",
    "MeshWeights": "hexmap.mesh.assign", "assign_weights": "hexmap.mesh.assign",
    "FixReport": "hexmap.mesh.repair", "fix_mesh": "hexmap.mesh.repair",
    "Locator": "hexmap.query.locator", "locate": "hexmap.query.locator",
    "sample": "hexmap.query.transfer",
    "ParametricSpace": "hexmap.query.parametric", "to_parametric": "hexmap.query.parametric",
    "to_physical": "hexmap.query.parametric", "RegularGrid": "hexmap.mesh.structured",
    "Deformation": "hexmap.query.deform", "deform": "hexmap.query.deform",
    "tets_to_hexes": "hexmap.meshing.tetsplit", "PlaneLattice": "hexmap.meshing.lattice",
    "PlanarizeResult": "hexmap.meshing.planarize", "planarize": "hexmap.meshing.planarize",
    "SplitResult": "hexmap.meshing.planarsplit", "split_to_planar": "hexmap.meshing.planarsplit",
}

#: Subpackages reachable as attributes (``hexmap.io.read_points``) without an import.
_SUBPACKAGES = ("cell", "cli", "dask", "io", "mesh", "meshing", "query")

__all__ = [
    "__version__",
    "HexmapError", "InvalidArgumentError", "InvalidMeshError", "MeshFileNotFoundError",
    "MeshFormatError", "MissingDependencyError", "NotBirationalError", "OutputExistsError",
    "OutputWriteError", "TOL", "Tolerances", *_HOMES,
]


def __getattr__(name):
    home = _HOMES.get(name)
    if home is not None:
        value = getattr(importlib.import_module(home), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"hexmap.{name}")
    else:
        raise AttributeError(f"module 'hexmap' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__) | set(_SUBPACKAGES))

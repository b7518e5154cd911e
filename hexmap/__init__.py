"""hexmap: birational rational-trilinear maps on hexahedral meshes with planar faces.

Read a hex mesh, check its faces and cells against the conditions of González-Mazón & Busé
(2023), assign birational weights per cell (Theorem 2), and use the closed-form inverse
for exact point location and field transfer.
"""

__version__ = "0.1.0"

from .errors import (HexmapError, InvalidArgumentError, InvalidMeshError, MeshFileNotFoundError,
                     MeshFormatError, MissingDependencyError, NotBirationalError,
                     OutputExistsError, OutputWriteError)
from .tolerances import TOL, Tolerances
from hexmap.mesh.mesh import Mesh
from hexmap.cell.geometry import classify_cells, face_planes, planarity_residuals
from .io import read, write
from hexmap.cell.weights import WeightResult, hexahedral_weights, is_birational
from hexmap.mesh.conforming import ConformingResult, conforming_weights
from hexmap.cell.mapping import CellMaps, forward, inverse, jacobian
from hexmap.cell.deviation import trilinear_distances
from hexmap.io.bezier import read_bezier, write_bezier
from hexmap.meshing.tetsplit import tets_to_hexes
from hexmap.meshing.lattice import PlaneLattice
from hexmap.query.locator import Locator, locate
from hexmap.query.transfer import sample
from hexmap.mesh.topology import Faces, unique_faces
from hexmap.mesh.check import CheckReport, check_mesh
from hexmap.cell.quadric import (QuadricMaps, QuadricWeightResult, classify_config2, is_birational_112,
                      quadric_inverse, quadric_weights)

__all__ = [
    "__version__",
    "HexmapError", "InvalidArgumentError", "InvalidMeshError", "MeshFileNotFoundError",
    "MeshFormatError", "MissingDependencyError", "NotBirationalError", "OutputExistsError",
    "OutputWriteError",
    "TOL", "Tolerances", "Mesh",
    "classify_cells", "face_planes", "planarity_residuals",
    "read", "write",
    "WeightResult", "hexahedral_weights", "is_birational", "ConformingResult",
    "conforming_weights", "CellMaps", "forward", "inverse", "jacobian",
    "trilinear_distances", "write_bezier", "read_bezier",
    "tets_to_hexes", "PlaneLattice",
    "Locator", "locate", "sample",
    "Faces", "unique_faces", "CheckReport", "check_mesh",
    "QuadricMaps", "QuadricWeightResult", "classify_config2", "is_birational_112",
    "quadric_inverse", "quadric_weights",
]

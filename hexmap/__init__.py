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
from .mesh import Mesh
from .geometry import classify_cells, face_planes, planarity_residuals
from .io import read, write
from .weights import WeightResult, hexahedral_weights, is_birational
from .conforming import ConformingResult, conforming_weights
from .mapping import CellMaps, forward, inverse, jacobian
from .deviation import trilinear_distances
from .io.bezier import read_bezier, write_bezier
from .tetsplit import tets_to_hexes
from .lattice import PlaneLattice
from .locate import Locator, locate
from .transfer import sample
from .topology import Faces, unique_faces
from .check import CheckReport, check_mesh
from .planarize import PlanarizeResult, planarize
from .planarsplit import SplitResult, split_to_planar
from .quadric import (QuadricMaps, QuadricWeightResult, classify_config2, is_birational_112,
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
    "PlanarizeResult", "planarize", "SplitResult", "split_to_planar",
    "QuadricMaps", "QuadricWeightResult", "classify_config2", "is_birational_112",
    "quadric_inverse", "quadric_weights",
]

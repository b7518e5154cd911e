"""Building hex meshes: ``tetsplit`` (4 hexahedra per tetrahedron), ``tetmesh`` (surface
or volume file -> tetrahedra -> hexahedra), ``lattice`` (plane lattices for free-form
deformation) and ``samples`` (meshes from formulas, for examples and tests)."""

from hexmap._lazy import submodules

__getattr__ = submodules(__name__)   # hexmap.meshing.<module> on first use

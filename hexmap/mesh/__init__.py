"""The mesh and what is computed over all of it: ``mesh`` (the :class:`Mesh` object),
``grid`` (structured numbering), ``topology`` (shared faces), ``check`` (the report of
``hexmap check``), ``quality`` (VTK's cell quality), ``conforming`` (weights that agree
across shared faces)."""

from hexmap._lazy import submodules
from hexmap.mesh.mesh import Mesh

__all__ = ["Mesh"]


__getattr__ = submodules(__name__)   # hexmap.mesh.<module> on first use

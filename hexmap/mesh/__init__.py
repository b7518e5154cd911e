"""The mesh and what is computed over all of it: ``mesh`` (the :class:`Mesh` object),
``grid`` (structured numbering), ``topology`` (shared faces), ``check`` (the report of
``hexmap check``), ``quality`` (VTK's cell quality), ``conforming`` (weights that agree
across shared faces)."""

from hexmap.mesh.mesh import Mesh

__all__ = ["Mesh"]


def __getattr__(name):
    # Submodules on attribute access (``hexmap.meshing.samples.box_grid`` after ``import
    # hexmap``), loaded when first used.
    import importlib
    try:
        return importlib.import_module(f"{__name__}.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None

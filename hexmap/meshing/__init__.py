"""Building hex meshes: ``tetsplit`` (4 hexahedra per tetrahedron), ``tetmesh`` (surface
or volume file -> tetrahedra -> hexahedra), ``lattice`` (plane lattices for free-form
deformation) and ``samples`` (meshes from formulas, for examples and tests)."""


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

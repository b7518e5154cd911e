"""Questions about points in a mesh: ``locator`` (exact point location with its bin
index), ``transfer`` (fields sampled at located points) and ``_kernels`` (their compiled
loops)."""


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

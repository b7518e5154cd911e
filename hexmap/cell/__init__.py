"""Per-cell mathematics on ``(n, 8, 3)`` corners: no mesh object, no search, no I/O.

``reference`` (the unit cube as data), ``geometry`` (face planes, planarity, the
Configuration 1 classification), ``weights`` (Theorem 2), ``quadric`` (Theorem 3),
``mapping`` (the rational map, its closed-form inverse, the Jacobian), ``deviation``
(how far a rational map is from the trilinear one) and ``_kernels`` (their compiled
twins).
"""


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

"""Packages that load their modules when first used (``import hexmap`` stays light)."""

import importlib


def submodules(package):
    """A module ``__getattr__`` for ``package`` that imports ``package.<name>`` on first
    attribute access (``hexmap.meshing.samples`` after ``import hexmap``)."""
    def __getattr__(name):
        try:
            return importlib.import_module(f"{package}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{package}.{name}":
                raise
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
    return __getattr__

"""Questions about points in a mesh: ``locator`` (exact point location with its bin
index), ``transfer`` (fields sampled at located points) and ``_kernels`` (their compiled
loops)."""

from hexmap._lazy import submodules

__getattr__ = submodules(__name__)   # hexmap.query.<module> on first use

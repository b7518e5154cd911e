"""Questions about points in a mesh: ``locator`` (exact point location with its bin
index), ``transfer`` (fields sampled at located points) and ``_kernels`` (their compiled
loops)."""

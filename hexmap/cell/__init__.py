"""Per-cell mathematics on ``(n, 8, 3)`` corners: no mesh object, no search, no I/O.

``reference`` (the unit cube as data), ``geometry`` (face planes, planarity, the
Configuration 1 classification), ``weights`` (Theorem 2), ``quadric`` (Theorem 3),
``mapping`` (the rational map, its closed-form inverse, the Jacobian), ``deviation``
(how far a rational map is from the trilinear one) and ``_kernels`` (their compiled
twins).
"""

from hexmap._lazy import submodules

__getattr__ = submodules(__name__)   # hexmap.cell.<module> on first use

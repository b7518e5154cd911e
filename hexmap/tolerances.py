"""The one object of named tolerances hexmap uses.

All tolerances are *relative* to a length scale of the cell or face they apply to, so the
same mesh scaled by 1e-6 or 1e6, or moved far from the origin, gives the same answers.

=====================  =======  ==========================================================
name                   default  meaning
=====================  =======  ==========================================================
``planarity``          1e-9     a face is planar when the largest distance of its vertices
                                from its best-fit plane is at most this times the face's
                                longer diagonal
``convexity``          1e-9     a vertex is strictly inside a face plane when its signed
                                distance exceeds this times the cell size (longest
                                corner-to-corner diagonal)
``degenerate``         1e-12    a face or cell whose size measure (diagonal cross product,
                                determinant) is below this, relative, is degenerate
``birational``         1e-9     weights are birational when the interaction terms of
                                ``log w - log |D|`` are at most this (absolute, in log)
``inside``             1e-10    a point is inside a cell when every face-plane distance is
                                at least minus this times the cell size (and at least
                                minus a few ulps of the cell's coordinates, far from
                                the origin: ``hexmap.query.locator.INSIDE_ULPS``)
=====================  =======  ==========================================================
"""

import math
from dataclasses import dataclass, fields, replace

from hexmap.errors import InvalidArgumentError


@dataclass(frozen=True)
class Tolerances:
    """Named relative tolerances; see the module docstring for each meaning."""

    planarity: float = 1e-9
    convexity: float = 1e-9
    degenerate: float = 1e-12
    birational: float = 1e-9
    inside: float = 1e-10

    def __post_init__(self):
        # Each is a fraction of a cell or face size (or, for ``birational``, of 1 in log):
        # 1 or more would accept anything (every point inside, every face planar).
        for f in fields(self):
            value = getattr(self, f.name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and 0 <= value < 1):
                raise InvalidArgumentError(
                    f"tolerance `{f.name}` must be a finite number in [0, 1) (it is relative "
                    f"to the cell or face size; default {f.default}); got {value!r}.")

    def with_(self, **changes):
        """Return a copy with some tolerances changed, e.g. ``TOL.with_(planarity=1e-6)``."""
        return replace(self, **changes)


TOL = Tolerances()

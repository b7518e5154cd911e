"""The documented examples run and give what they claim."""

import runpy
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"

#: hexmap (trilinear Newton to ~1e-15 in stu) vs scikit-fem's probes (its own Newton):
#: the agreement hexmap promises (docs/locate.md).
SKFEM_AGREEMENT = 1e-10


def test_skfem_poisson():
    import skfem  # noqa: F401
    example = runpy.run_path(str(EXAMPLES / "skfem_poisson.py"))
    result = example["main"](n=4, n_points=2000, n_check=100)
    assert result["cells"] == 64
    assert result["max_abs_difference"] <= SKFEM_AGREEMENT

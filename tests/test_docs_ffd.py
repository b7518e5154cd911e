"""The free-form deformation example in docs/examples runs and gives what it claims."""

import runpy
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "ffd.py"

#: Round-off relative to the object size: a few closed-form inverses and forward maps.
ROUND_OFF = 1e-12

#: Trilinear interpolation of a smooth O(1) field at spacing 1/8 of a lattice cell.
INTERPOLATION = 5e-3


def test_ffd_example(tmp_path):
    result = runpy.run_path(str(EXAMPLE))["main"](tmp_path)
    assert result["moved"] > 0.05
    assert result["round_trip"] <= ROUND_OFF
    assert result["composition"] <= ROUND_OFF
    lo, hi = result["index_range"]
    assert 0 < lo < hi < 4
    assert result["affine_push_error"] <= ROUND_OFF
    assert result["pull_push_error"] <= INTERPOLATION
    assert result["straight_dims"] == (33, 33, 33)
    assert (tmp_path / "deformed.vtp").exists() and (tmp_path / "dst.vtu").exists()

"""The quickstart example in docs/examples runs and gives what it claims."""

import runpy
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"

#: Round-off level for unit-size cells: a few hundred ulps of 1.
ROUND_OFF = 1e-12


def test_quickstart(tmp_path):
    result = runpy.run_path(str(EXAMPLES / "quickstart.py"))["main"](tmp_path)
    assert result["n_cells"] == 120
    assert result["round_trip"] <= ROUND_OFF
    assert result["face_mismatch"] <= ROUND_OFF
    assert result["misplaced"] == 0
    assert result["transfer_error"] <= ROUND_OFF
    assert (tmp_path / "grid.vtu").exists()


def test_cli_reference_is_current():
    # docs/cli.md is generated from the parser; regenerate with docs/make_cli_reference.py.
    render = runpy.run_path(str(EXAMPLES.parent / "make_cli_reference.py"))["render"]
    assert (EXAMPLES.parent / "cli.md").read_text() == render(), (
        "docs/cli.md is out of date: run python docs/make_cli_reference.py")

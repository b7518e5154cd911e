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


#: VTK's probe of rational Bézier cells ignores the weights (docs/pyvista.md says so, with
#: the example's numbers): if a VTK release fixes it, this fails and the page must change.
VTK_VISIBLE = 1e-8


def test_pyvista_accessor_example(tmp_path):
    result = runpy.run_path(str(EXAMPLES / "pyvista_accessor.py"))["main"](tmp_path)
    assert result["n_config1_cells"] == result["n_rational_cells"] == 120
    assert 0 < result["n_inside"] < 201
    assert result["hexmap_max_error"] <= ROUND_OFF * 20
    assert result["vtk_max_error"] > VTK_VISIBLE
    assert len(result["located_cells"]) == 5 and min(result["located_cells"]) >= 0


def test_meshio_example(tmp_path):
    result = runpy.run_path(str(EXAMPLES / "meshio_formats.py"))["main"](tmp_path)
    assert result["ok"] and result["n_cells"] == 24
    assert result["weights_round_trip"] <= ROUND_OFF
    assert result["n_inside"] > 0
    assert result["max_error"] <= ROUND_OFF

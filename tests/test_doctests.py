"""The ``Examples`` sections of the library's docstrings run and print what they show."""

import doctest
import importlib
import pkgutil

import pytest

import hexmap

#: Modules that run only inside ParaView's Python (tests/test_paraview.py runs them there).
PARAVIEW_ONLY = {"hexmap.paraview.plugin", "hexmap.paraview.startup"}
MODULES = sorted(m.name for m in pkgutil.walk_packages(hexmap.__path__, "hexmap.")
                 if m.name not in PARAVIEW_ONLY)

#: Entry points that must carry a runnable example.
DOCUMENTED = ["read", "check_mesh", "hexahedral_weights", "assign_weights", "sample"]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
                             report=True)
    assert result.failed == 0


@pytest.mark.parametrize("name", DOCUMENTED)
def test_entry_points_have_examples(name):
    assert ">>> " in getattr(hexmap, name).__doc__


def test_locate_has_examples():
    assert ">>> " in hexmap.Locator.locate.__doc__
    found = doctest.DocTestFinder().find(hexmap.Locator)
    assert sum(len(t.examples) for t in found) >= 4

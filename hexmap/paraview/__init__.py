"""hexmap inside ParaView: a Python plugin with the filters hexmap Check, hexmap Weights and
hexmap Probe (``docs/paraview.md``).

:data:`PLUGIN_PATH` is the file to load (Tools > Manage Plugins > Load New, or
``LoadPlugin(PLUGIN_PATH, ns=globals())`` in pvpython); ``hexmap paraview`` prints it.
:mod:`hexmap.paraview.filters` holds what the filters compute, as functions of VTK datasets.
Importing this package loads neither ParaView nor VTK.
"""

from pathlib import Path

#: The ParaView plugin file.
PLUGIN_PATH = Path(__file__).resolve().parent / "plugin.py"
#: The filters' ``paraview.simple`` function names (their menu labels: "hexmap Check", ...).
FILTERS = ("hexmapCheck", "hexmapWeights", "hexmapProbe", "hexmapDeform")


def patch_paraview_python():
    """Give :mod:`inspect` back ``getargspec`` where it is missing (Python >= 3.11).

    ParaView 5.11's ``paraview.detail.pythonalgorithm``, which loads every Python plugin,
    imports ``inspect.getargspec``; Python 3.11 removed it, so Debian 12's ParaView 5.11
    (Python 3.11) cannot load any Python plugin until this has run in its Python.  The
    replacement is ``inspect.getfullargspec``, whose ``args`` that module reads.  Nothing is
    changed where ``getargspec`` exists.
    """
    import inspect
    if not hasattr(inspect, "getargspec"):
        inspect.getargspec = inspect.getfullargspec


def load_plugin(ns=None):
    """Load the plugin in pvpython or ParaView's Python Shell (after :func:`patch_paraview_python`).

    Parameters
    ----------
    ns : dict, optional
        Namespace that also gets the filter functions (:data:`FILTERS`: ``hexmapCheck``,
        ``hexmapWeights``, ``hexmapProbe``, ``hexmapDeform``), as ``paraview.simple.LoadPlugin``'s ``ns``: pass ``globals()``
        after ``from paraview.simple import *``; they are always ``paraview.simple``'s.
    """
    patch_paraview_python()
    from paraview import simple
    simple.LoadPlugin(str(PLUGIN_PATH))          # defines the functions in paraview.simple
    if ns is not None:
        ns.update({name: getattr(simple, name) for name in FILTERS})

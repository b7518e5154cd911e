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

"""Startup script for the ParaView GUI: ``paraview --script=<this file>`` loads the hexmap
plugin (with :func:`hexmap.paraview.patch_paraview_python`), so the filters are under
Filters > hexmap.  ``hexmap paraview`` prints the command."""

import sys
from pathlib import Path

try:
    import hexmap.paraview as _hexmap_paraview
except ImportError:      # run from a source checkout that ParaView's Python does not see
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    import hexmap.paraview as _hexmap_paraview

_hexmap_paraview.load_plugin(globals())

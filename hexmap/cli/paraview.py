"""``hexmap paraview``: where the ParaView plugin is and how to load it.

Prints the plugin file, the startup script for the ParaView GUI and the pvpython lines;
``--path`` prints only the plugin file (for scripts: ``paraview --script=$(hexmap paraview
--startup)``); ``--json`` all of it as one JSON object.  Exit code 0.
"""

import json

STEPS = """\
hexmap ParaView plugin (filters hexmap Check, hexmap Weights, hexmap Probe, hexmap Deform)
  plugin:   {plugin}
  GUI:      paraview --script={startup}
            (or Tools > Manage Plugins > Load New > the plugin file; on ParaView 5.11 with
            Python >= 3.11 first run in View > Python Shell:
            import hexmap.paraview; hexmap.paraview.patch_paraview_python())
  pvpython: import hexmap.paraview; hexmap.paraview.load_plugin(globals())
ParaView's own Python must import hexmap and numba (not the pip vtk or pyvista):
see docs/paraview.md, e.g. a venv made with --system-site-packages from that Python,
'pip install numba' and 'pip install --no-deps hexmap' in it, and PYTHONPATH set to
that venv's site-packages when ParaView starts.
"""


def add_arguments(parser):
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--path", action="store_true", help="print only the plugin file")
    what.add_argument("--startup", action="store_true",
                      help="print only the GUI startup script (for paraview --script=...)")
    what.add_argument("--json", action="store_true",
                      help="print plugin, startup and pvpython lines as one JSON object")


def run(args):
    from hexmap.paraview import PLUGIN_PATH

    startup = PLUGIN_PATH.with_name("startup.py")
    info = {"plugin": str(PLUGIN_PATH), "startup": str(startup),
            "pvpython": "import hexmap.paraview; hexmap.paraview.load_plugin(globals())"}
    if args.path:
        print(info["plugin"])
    elif args.startup:
        print(info["startup"])
    elif args.json:
        print(json.dumps(info, indent=2))
    else:
        print(STEPS.format(**info), end="")
    return 0

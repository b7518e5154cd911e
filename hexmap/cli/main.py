"""``hexmap`` entry point: dispatches to one module per subcommand.

Each subcommand module ``hexmap.cli.<verb>`` defines ``add_arguments(parser)`` and
``run(args) -> int``.  Exit codes: 0 success / every cell passes, 1 problems found,
2 could not run (bad arguments, unreadable or invalid input).
"""

import argparse
import importlib
import sys

#: verb -> one-line help.  Modules are imported only when their verb is used.
VERBS = {
    "check": "check faces for planarity and cells for Configuration 1 (Theorem 2)",
    "weights": "assign birational weights per cell and write them",
    "locate": "exact point location: cell id and (s, t, u) for each point",
    "transfer": "transfer point and cell fields from a source mesh to target points",
    "mesh": "build a birational hex mesh from a closed surface or a tet mesh",
    "lattice": "build, deform and refit plane lattices for free-form deformation",
    "deform": "free-form deformation of an object through a lattice pair, exact inverse",
    "parametric": "parametric coordinates (cell_id, s, t, u and grid index I+s, J+t, K+u)",
    "physical": "physical points of parametric coordinates (the forward map)",
    "pull": "sample a physical field on a regular grid in parametric space",
    "push": "evaluate a parametric-space field at physical points",
    "planarize": "move points until every face is planar and every cell Configuration 1",
    "paraview": "print where the ParaView plugin is and how to load it",
}


def _versions():
    import numpy
    import scipy

    from hexmap import __version__
    parts = [f"hexmap {__version__}", f"numpy {numpy.__version__}", f"scipy {scipy.__version__}"]
    for mod in ("meshio", "vtk", "pyvista", "numba"):
        try:
            m = importlib.import_module(mod)
            v = getattr(m, "__version__", None) or getattr(m, "VTK_VERSION", "?")
            parts.append(f"{mod} {v}")
        except ImportError:
            parts.append(f"{mod} (not installed)")
    return ", ".join(parts)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # exit code 2 with one line, as argparse does, but no usage spam
        self.exit(2, f"hexmap: error: {message}\n")


def build_parser():
    parser = _Parser(prog="hexmap", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="store_true", help="print versions and exit")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    for verb, help_ in VERBS.items():
        p = sub.add_parser(verb, help=help_, description=help_)
        p.set_defaults(_verb=verb)
        importlib.import_module(f"hexmap.cli.{verb}").add_arguments(p)
    return parser


def main(argv=None):
    """Run the command line; returns the exit code."""
    from hexmap.errors import HexmapError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.version:
        print(_versions())
        return 0
    if not getattr(args, "_verb", None):
        parser.print_help(sys.stderr)
        return 2
    module = importlib.import_module(f"hexmap.cli.{args._verb}")
    try:
        return int(module.run(args) or 0)
    except HexmapError as exc:
        print(f"hexmap {args._verb}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hexmap {args._verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

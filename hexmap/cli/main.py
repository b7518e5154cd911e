"""``hexmap`` entry point: dispatches to one module per subcommand.

Each subcommand module ``hexmap.cli.<verb>`` defines ``add_arguments(parser)`` and
``run(args) -> int``.  Exit codes: 0 success / every cell passes, 1 problems found,
2 could not run (bad arguments, unreadable or invalid input, and anything unexpected:
one line on stderr, ``--debug`` adds the traceback), 130 interrupted, 143 terminated
(SIGTERM; temporary outputs are removed, previous outputs left as they were).
"""

import argparse
import importlib
import os
import signal
import sys

#: verb -> one-line help.  Modules are imported only when their verb is used.
VERBS = {
    "check": "check faces for planarity and cells for Configuration 1 (Theorem 2)",
    "fix": "remove unreferenced points, reorder mirrored cells, merge duplicate points",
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
    #: The verb of this command line (set by :func:`_main`): the top-level parser reports
    #: the arguments no verb took, and its messages name that verb.
    verb = None

    def error(self, message):  # exit code 2 with one line, as argparse does, but no usage spam
        prog = f"hexmap {self.verb}" if self.prog == "hexmap" and self.verb else self.prog
        self.exit(2, f"{prog}: error: {message} (`{prog} --help` lists the arguments)\n")


def _verb_of(argv):
    """The verb ``argv`` names (its first word that is not an option; the top-level options
    take no value), or None."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in VERBS else None
    return None


def build_parser(only=None):
    """The whole parser; with ``only`` (a verb), only that verb's module is imported and
    its options added (the others keep their one-line help): ~0.2 s less per process."""
    parser = _Parser(prog="hexmap", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="store_true", help="print versions and exit")
    parser.add_argument("--debug", action="store_true",
                        help="on an unexpected error, print its traceback after the one-line "
                             "message (exit code 2 either way)")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    for verb, help_ in VERBS.items():
        p = sub.add_parser(verb, help=help_, description=help_)
        p.set_defaults(_verb=verb)
        if only is not None and verb != only:
            continue
        importlib.import_module(f"hexmap.cli.{verb}").add_arguments(p)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="on an unexpected error, also print its traceback")
    return parser


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every ``with`` block (temporary outputs
    included) unwinds before the process exits."""


def _on_sigterm(signum, frame):
    raise Terminated()


def _on_sigint(signum, frame):
    raise KeyboardInterrupt


#: Seconds after which a signal that came while VTK's Python code ran is taken again.
SIGNAL_RETRY = 0.05
#: Python code that native code calls back and that must not raise: package -> its files
#: (None: all of them).  VTK's extension modules run Python while they are imported;
#: numba's compiled kernels call ``_numba_unpickle`` (both crashed with SIGSEGV).
_NATIVE_CALLBACKS = {"vtkmodules": None, "numba": ("core/serialize.py",)}


def _in_native_callback(frame):
    """Whether ``frame`` or a caller of it runs Python code that native code called back
    and that must not raise (:data:`_NATIVE_CALLBACKS`: VTK's own, numba's unpickling)."""
    prefixes = []
    for name, files in _NATIVE_CALLBACKS.items():
        module = sys.modules.get(name)
        folder = os.path.dirname(getattr(module, "__file__", None) or "") if module else ""
        if folder:
            prefixes += [os.path.join(folder, "")] if files is None else \
                [os.path.join(folder, *f.split("/")) for f in files]
    while prefixes and frame is not None:
        if frame.f_code.co_filename.startswith(tuple(prefixes)):
            return True
        frame = frame.f_back
    return False


def _outside_vtk(handler):
    """``handler`` for a signal, taken only outside Python code that native code called
    back (:func:`_in_native_callback`): an exception raised there while VTK imports one of its
    extension modules (the writers import them lazily), or while a numba kernel unpickles
    a constant, killed the process with SIGSEGV, the temporary output left behind (Ctrl-C
    during ``hexmap locate ... -o OUT.vtp``, ``hexmap transfer`` indexing its mesh).
    Inside, the signal is sent again in :data:`SIGNAL_RETRY` seconds."""
    def deferred(signum, frame):
        if _in_native_callback(frame):
            import threading
            timer = threading.Timer(SIGNAL_RETRY, os.kill, (os.getpid(), signum))
            timer.daemon = True
            timer.start()
            return
        handler(signum, frame)
    return deferred


def _input_sizes(args):
    """``"a.vtu (12,345 bytes), ..."``: the existing files among the parsed arguments."""
    found = []
    for value in vars(args).values():
        for v in value if isinstance(value, (list, tuple)) else [value]:
            if isinstance(v, (str, os.PathLike)) and os.path.isfile(v):
                found.append(f"{v} ({os.path.getsize(v):,} bytes)")
    return ", ".join(dict.fromkeys(found)) or "no input files"


def _memory_limit():
    import resource
    soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    if soft != resource.RLIM_INFINITY:
        return f"the address-space limit of {soft / 2**30:.1f} GiB"
    try:
        ram = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        return f"the machine's {ram / 2**30:.1f} GiB of memory"
    except (ValueError, OSError):
        return "the available memory"


def main(argv=None):
    """Run the command line; returns the exit code.

    The contract, enforced here for every verb: 0 success, 1 problems found (a finding),
    2 could not run — a :class:`~hexmap.errors.HexmapError`, a ``MemoryError`` (with the
    inputs' sizes and the limit hit) or any other exception, each as one line on stderr
    (``--debug`` adds the traceback) — 130 interrupted, 143 terminated by SIGTERM.

    Without ``argv`` (the ``hexmap`` script, ``python -m hexmap.cli.main``) the process is
    the command's own: it ends here (:func:`_end_process`) instead of returning.
    """
    try:
        code = _main(argv)
    except KeyboardInterrupt:
        # Ctrl-C before the verb runs (importing its modules, parsing) or after it: the
        # verb's own handler (:func:`_run`) is not there yet, or no longer
        code = _interrupted(argv)
    if argv is None:
        try:
            _end_process(code)
        except KeyboardInterrupt:       # the outputs are in place by then
            os._exit(_interrupted(argv))
    return code


def _interrupted(argv):
    """The one line of a Ctrl-C outside the verb's run; exit code 130."""
    argv = sys.argv[1:] if argv is None else list(argv)
    verb = _verb_of(argv)
    try:
        print(f"hexmap{' ' + verb if verb else ''}: interrupted", file=sys.stderr)
    except (OSError, KeyboardInterrupt):
        pass
    return 130


def _end_process(code):
    """End the process with ``code`` once stdout and stderr are flushed, the other
    non-daemon threads have ended and the ``atexit`` handlers have run (the reads still in
    flight are stopped, the reader process is shut down, temporary files go), without the
    interpreter's teardown: freeing every module and array of a large run took 0.3-0.4 s
    after a 1e6-cell ``hexmap weights`` had written its outputs (all written, flushed and
    closed by then).  If stdout cannot be flushed (a closed pipe) the interpreter's own
    exit reports it as before."""
    import atexit
    import threading
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except Exception:                   # noqa: BLE001 - the interpreter's exit handles it
        return
    # As the interpreter's own exit: threading's exit hooks first (they stop idle
    # concurrent.futures workers, e.g. Dask's threaded scheduler's pool, which would never
    # end otherwise), then the join of every other non-daemon thread.
    shutdown = getattr(threading, "_shutdown", None)
    if shutdown is not None and threading.current_thread() is threading.main_thread():
        shutdown()
    else:
        for thread in threading.enumerate():
            if thread is not threading.current_thread() and not thread.daemon:
                thread.join()
    atexit._run_exitfuncs()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except Exception:                   # noqa: BLE001
        return
    os._exit(code)


def _main(argv):
    argv = sys.argv[1:] if argv is None else list(argv)
    verb = _verb_of(argv)
    parser = build_parser(only=verb)
    parser.verb = verb
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0) if isinstance(exc.code, int) or exc.code is None else 2
    if args.version:
        print(_versions())
        return 0
    if not getattr(args, "_verb", None):
        parser.print_help(sys.stderr)
        return 2
    previous = {}
    for signum, handler, default in ((signal.SIGTERM, _on_sigterm, (signal.SIG_DFL, None)),
                                     (signal.SIGINT, _on_sigint, (signal.default_int_handler,))):
        if signal.getsignal(signum) in default:
            try:
                previous[signum] = signal.signal(signum, _outside_vtk(handler))
            except ValueError:          # not the main thread: leave the signals alone
                break
    from hexmap.io._zygote import held
    try:
        with held():                    # one read per file: no reader process to start
            return _run(args)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)


def _unexpected(exc):
    """The one line of an exception hexmap did not expect."""
    text = " ".join(str(exc).split())[:300] or "(no message)"
    return (f"unexpected {type(exc).__name__}: {text}; this is a bug in hexmap or an input it "
            "does not recognise as invalid — rerun with --debug for the traceback and report "
            "it.")


def _run(args):
    from hexmap.errors import HexmapError

    verb = args._verb
    try:
        from hexmap.io import output_group
        module = importlib.import_module(f"hexmap.cli.{verb}")
        with output_group():            # every output of the command appears, or none
            code = module.run(args)
        return int(code or 0)
    except HexmapError as exc:
        error, message = exc, str(exc)
    except MemoryError as exc:
        error = exc
        message = (f"out of memory (MemoryError) with inputs {_input_sizes(args)}: the work "
                   f"needs more than {_memory_limit()}; use smaller inputs or chunks "
                   "(--chunk-size where the verb has it), or a machine with more memory.")
    except KeyboardInterrupt:
        print(f"hexmap {verb}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"hexmap {verb}: terminated (SIGTERM); no output was replaced", file=sys.stderr)
        return 143
    except BrokenPipeError as exc:      # stdout closed early (`| head`): the outputs were
        error = exc                     # discarded with the command, so say so on stderr
        message = ("standard output was closed before the command finished (a broken pipe, "
                   "e.g. `| head`); no output file was written or replaced: let the reader "
                   "take the whole output, or redirect it to a file.")
    except OSError as exc:              # a file the system refused (a name too long, ...)
        error = exc
        message = (f"{exc.filename}: {exc.strerror or exc}; check the path, its length and "
                   "its permissions." if exc.filename and exc.strerror else _unexpected(exc))
    except Exception as exc:            # noqa: BLE001 - the exit-code contract: 2, one line
        error = exc
        message = _unexpected(exc)
    try:
        print(f"hexmap {verb}: error: {message}", file=sys.stderr)
        if getattr(args, "debug", False):
            import traceback
            traceback.print_exception(type(error), error, error.__traceback__, file=sys.stderr)
    except OSError:                     # stderr closed too: the exit code is all there is
        pass
    return 2


if __name__ == "__main__":
    sys.exit(main())

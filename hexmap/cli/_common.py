"""Helpers shared by the subcommands: progress on stderr, JSON output, input/output guards."""

import argparse
import json
import sys
import time

import numpy as np

# The compiled kernels each verb runs, their cache state and their loading ahead:
# hexmap._kernel_cache, under the names the notice and the read-ahead use (tests patch them).
from hexmap._kernel_cache import load as load_kernels
from hexmap._kernel_cache import uncached as uncached_kernels


def add_common(parser, json_flag=True):
    """Flags every subcommand has: ``-q`` and (optionally) ``--json``."""
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="print nothing on stderr (no progress bar, no diagnostics); "
                             "results and --json still go to stdout")
    if json_flag:
        parser.add_argument("--json", action="store_true",
                            help="print a machine-readable JSON report on stdout")


class Progress:
    """A progress bar on stderr, shown only when stderr is a terminal and not ``quiet``.

    ``Progress(total, label)(done)`` redraws at most 10 times a second; ``close()`` ends it.
    ``note`` (a phase name) is printed after the bar.  Pass an instance as the ``progress``
    callback of library functions that take one.  Thread-safe (:class:`PhaseProgress`
    redraws the clock from a second thread).
    """

    def __init__(self, total, label, quiet=False, stream=None):
        import threading
        self.stream = stream or sys.stderr
        self.enabled = not quiet and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.total, self.label = max(int(total), 1), label
        self.start = self.last = time.perf_counter()
        self.done, self.note, self._width = 0, "", 0
        self._lock = threading.Lock()

    def __call__(self, done, note=None, force=False):
        if not self.enabled:
            return
        with self._lock:
            now = time.perf_counter()
            self.done = done
            if note is not None and note != self.note:
                self.note, force = note, True
            if not force and now - self.last < 0.1 and done < self.total:
                return
            self.last = now
            frac = min(done / self.total, 1.0)
            bar = "#" * int(30 * frac)
            text = (f"{self.label} [{bar:<30}] {100 * frac:5.1f}% {now - self.start:6.1f}s"
                    + (f" {self.note}" if self.note else ""))
            self.stream.write("\r" + text.ljust(self._width))
            self._width = len(text)
            self.stream.flush()

    def tick(self):
        """Redraw the clock (and the bar where it stands)."""
        self(self.done)

    def say(self, message):
        """``message`` on a line of its own above the bar (on stderr; the bar is redrawn)."""
        if not self.enabled:
            print(message, file=sys.stderr)
            return
        with self._lock:
            self.stream.write("\r" + message.ljust(self._width) + "\n")
            self._width = 0
        self(self.done, force=True)

    def close(self):
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


class PhaseProgress:
    """One :class:`Progress` over named phases, each its share of the bar.

    ``phases``: ``{name: cost}`` (relative costs, e.g. seconds measured on a large input).
    ``start(name)`` enters a phase, ``part(fraction)`` (or the ``callback`` passed as
    ``progress=`` to library functions, which report the fraction of their cells done) moves
    within it, and the next ``start`` or ``close`` completes it.  On a terminal a thread
    redraws the clock twice a second whenever the main thread lets it run (reads wait on a
    child process, VTK writes), so a long phase without callbacks still shows it is alive;
    the bar itself only moves for work done.
    """

    STEPS = 1000

    def __init__(self, phases, label, quiet=False, stream=None):
        self.bar = Progress(self.STEPS, label, quiet=quiet, stream=stream)
        total = float(sum(phases.values())) or 1.0
        self.share = {k: v / total for k, v in phases.items()}
        self.base, self.current = 0.0, None
        self._stop, self._closed = None, False
        if self.bar.enabled:
            import threading
            self._stop = threading.Event()
            threading.Thread(target=self._clock, daemon=True).start()

    def _clock(self):
        while not self._stop.wait(0.5):
            self.bar.tick()

    def start(self, name):
        if self.current is not None:
            self.base += self.share[self.current]
        self.current = name
        self.bar(self.base * self.STEPS, note=name)

    def part(self, fraction):
        w = self.share.get(self.current, 0.0)
        self.bar((self.base + min(max(fraction, 0.0), 1.0) * w) * self.STEPS)

    callback = part

    def say(self, args, message):
        """:func:`info` (nothing with ``-q``) without breaking the bar's line."""
        if not getattr(args, "quiet", False):
            self.bar.say(message)

    def close(self):
        """Complete the bar (100%, "done") and end its line."""
        if self._closed:
            return
        self._closed = True
        if self._stop is not None:
            self._stop.set()
        self.bar(self.STEPS, note="done", force=True)
        self.bar.close()

    def stop(self):
        """End the bar where it stands (a run that failed): the clock stops, the line ends,
        so an error message starts on a line of its own.  Nothing after :meth:`close`."""
        if self._closed:
            return
        self._closed = True
        if self._stop is not None:
            self._stop.set()
        self.bar.close()


def info(args, message):
    """A diagnostic line on stderr unless ``-q``."""
    if not getattr(args, "quiet", False):
        print(message, file=sys.stderr)


def _jsonable(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def dump_json(report, stream=None):
    """Print ``report`` (dict with numpy values allowed) as JSON; NaN/inf become null."""
    def clean(x):
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, np.ndarray):
            return clean(x.tolist())
        if isinstance(x, np.generic):
            x = x.item()
        if isinstance(x, float) and not np.isfinite(x):
            return None
        return x
    json.dump(clean(report), stream or sys.stdout, indent=2, default=_jsonable)
    (stream or sys.stdout).write("\n")


#: CLI flag -> the :class:`hexmap.Tolerances` field it sets.
TOLERANCE_FLAGS = {"planarity_tol": "planarity", "convexity_tol": "convexity",
                   "inside_tol": "inside"}


def tolerances(args):
    """:data:`hexmap.TOL` with the verb's ``--*-tol`` flags applied (those it has); a bad
    value names its flag."""
    from hexmap import TOL
    from hexmap.errors import InvalidArgumentError
    tol = TOL
    for flag, name in TOLERANCE_FLAGS.items():
        value = getattr(args, flag, None)
        if value is None:
            continue
        try:
            tol = tol.with_(**{name: value})
        except InvalidArgumentError as exc:
            raise InvalidArgumentError(f"--{flag.replace('_', '-')} {value}: {exc}") from None
    return tol


def _positive_int(flag):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            value = 0
        if value < 1:
            raise argparse.ArgumentTypeError(f"{flag} must be an integer >= 1; got {text!r}")
        return value
    return parse


def add_chunk_size(parser, what="points"):
    """``--chunk-size K`` (an integer >= 1, checked when parsed): rows per chunk of the
    streamed .npy/.csv inputs and outputs, so memory stays bounded by the chunk."""
    from hexmap.query.locator import CHUNK_SIZE
    parser.add_argument("--chunk-size", type=_positive_int("--chunk-size"), default=CHUNK_SIZE,
                        metavar="K",
                        help=f"{what} read, processed and written per chunk: .npy/.csv files "
                             "stream, so memory is ~250 bytes per row of a chunk whatever "
                             f"the file size (default {CHUNK_SIZE})")


def weights_option(name, mesh, path=None):
    """The ``(n, 8)`` cell array ``name`` of ``mesh`` given as ``--weights NAME`` (None when
    not given); a missing or misshaped array is refused naming the flag and the file."""
    if name is None:
        return None
    from hexmap.errors import InvalidArgumentError
    where = f"{path} has" if path else "the mesh has"
    if name not in mesh.cell_data:
        raise InvalidArgumentError(f"--weights {name}: {where} no such cell array; it has "
                                   f"{sorted(mesh.cell_data)}.")
    weights = np.asarray(mesh.cell_data[name], dtype=np.float64)
    if weights.shape != (mesh.n_cells, 8):
        raise InvalidArgumentError(f"--weights {name}: expected shape ({mesh.n_cells}, 8); got "
                                   f"{weights.shape}.")
    return weights


def guard_output(output, *inputs, what="-o"):
    """Refuse an output path that cannot be written or is one of the inputs, before any work
    (:func:`hexmap.io.check_output_path`); ``None`` (no such output) passes."""
    if output is not None:
        from hexmap.io import check_output_path
        check_output_path(output, inputs, what=what)


def mesh_output(output, what="-o"):
    """Refuse, before any work, a mesh output whose extension ``hexmap.write`` does not
    write, naming the flag; ``None`` passes."""
    if output is None:
        return
    import os

    from hexmap.errors import InvalidArgumentError
    from hexmap.io import WRITE_FORMATS
    if os.path.splitext(str(output))[1].lower() not in WRITE_FORMATS:
        raise InvalidArgumentError(f"{what} {output}: unknown mesh format; give one of "
                                   f"{', '.join(WRITE_FORMATS)} (.vtu for ParaView).")


def points_output(output, what="-o"):
    """Refuse, before any work, a points output whose extension hexmap's points writers
    (:class:`hexmap.io.PointsWriter`) do not write, naming the flag: the writer refused it
    only when it opened, after the mesh was read and indexed (minutes for ``parametric`` of a
    large mesh); ``None`` passes."""
    if output is None:
        return
    import os

    from hexmap.errors import InvalidArgumentError
    from hexmap.io._points import POINT_WRITE_FORMATS
    suffix = os.path.splitext(str(output))[1].lower()
    if suffix not in POINT_WRITE_FORMATS:
        raise InvalidArgumentError(f"{what} {output}: unknown points output format "
                                   f"{suffix or '(no extension)'!r}; give one of "
                                   f"{', '.join(POINT_WRITE_FORMATS)}.")


def keeps_cell_data(output, what="-o", product="the cell data"):
    """Refuse, before any work, an output format that would drop cell data without a word
    (Abaqus, Exodus, medit, ...: :func:`hexmap.io.keeps_data`) when cell data is what the
    verb writes; ``None`` passes."""
    _keeps(output, what, product, 1, "cell", ".vtu (ParaView), .msh, .xdmf or .med")


def keeps_point_data(output, what="-o", product="the point data"):
    """Refuse, before any work, a mesh output format that would drop point data without a
    word (Abaqus, medit, SU2, ...: :func:`hexmap.io.keeps_data`) when point data is what the
    verb writes (``transfer`` and ``push`` to a mesh); ``None`` passes."""
    _keeps(output, what, product, 0, "point", ".vtu (ParaView), .msh, .xdmf, .med or .e")


def _keeps(output, what, product, which, kind, formats):
    if output is None:
        return
    from hexmap.errors import InvalidArgumentError
    from hexmap.io import keeps_data
    mesh_output(output, what)
    if not keeps_data(output)[which]:
        raise InvalidArgumentError(
            f"{what} {output}: this format cannot hold {kind} data, so {product} would be "
            f"lost; write {formats}.")


def renumbered_note(mesh, output):
    """The warning that ``output``'s format stores cells by type (MED, SU2, MDPA), so that
    the cells of ``mesh`` get other ids there than in its input file, or None."""
    import os

    import numpy as np

    from hexmap.io._meshio import _BY_TYPE, FORMATS
    from hexmap.io._order import written_blocks
    fmt = FORMATS.get(os.path.splitext(str(output))[1].lower(), (None,))[0]
    if fmt not in _BY_TYPE or not mesh.other_cells:
        return None
    ids = np.concatenate([mesh.file_ids[rows] if rows is not None else
                          np.concatenate([mesh.other_file_ids[k][r] for k, r in pieces])
                          for _, _, rows, pieces in written_blocks(mesh, by_type=True,
                                                                   sources=True)])
    if (np.diff(ids) > 0).all():
        return None
    return (f"warning: {output} stores cells grouped by type ({fmt}), so its cell ids are "
            "not the input's; cell ids located in it follow its own numbering")


def skipped_note(mesh, output):
    """The warning that ``mesh``'s input cells hexmap could not read (polyhedra:
    ``Mesh.skipped_cells``) are missing from ``output``, or None."""
    if not mesh.skipped_cells:
        return None
    said = ", ".join(f"{n} {t}" for t, n in mesh.skipped_cells.items())
    return (f"warning: {output} lacks the input's {said} cell(s): hexmap cannot hold "
            "VTK_POLYHEDRON cells (their points count as unreferenced)")


def sets_note(mesh, output):
    """The warning that the named sets of ``mesh``'s input file (``Mesh.dropped_sets``:
    Abaqus ELSET / NSET, Gmsh physical names, ...) are missing from ``output``, or None."""
    sets = getattr(mesh, "dropped_sets", None)
    if not sets:
        return None
    said = "; ".join(f"{kind.replace('_', ' ')} {', '.join(names[:10])}"
                     + (f" (+{len(names) - 10} more)" if len(names) > 10 else "")
                     for kind, names in sets.items())
    return (f"warning: {output} lacks the input's named sets ({said}): hexmap keeps cells, "
            "points and their data arrays, not meshio's cell_sets / point_sets / field_data; "
            "re-apply them from the input file")


def dropped_arrays(output, mesh):
    """``{"point_data": [names], "cell_data": [names]}``: the arrays of ``mesh`` that the
    format of ``output`` cannot hold (:func:`hexmap.io.keeps_data`: meshio's writers drop
    them without a word), for a verb whose product is the mesh itself to say so."""
    from hexmap.io import keeps_data
    keep_points, keep_cells = keeps_data(output)
    return {"point_data": [] if keep_points else sorted(mesh.point_data),
            "cell_data": [] if keep_cells else sorted(mesh.cell_data)}


def structured_output(output, mesh, what="-o"):
    """Refuse, before any work, a ``.vts`` output of a mesh that is not a structured grid
    (the writer refused it only once everything was computed, and ``check`` printed its
    whole report before that error); ``None`` and other formats pass."""
    if output is None or not str(output).lower().endswith(".vts"):
        return
    from hexmap.errors import InvalidArgumentError
    from hexmap.io._vtk import _is_structured
    shape = mesh.structured_shape
    if shape is None or not _is_structured(mesh, shape):
        raise InvalidArgumentError(
            f"{what} {output}: a .vts file holds a structured grid and "
            f"{mesh.source or 'the mesh'} is not one; write .vtu or .vtk instead.")


def distinct_outputs(*flag_paths):
    """Refuse two outputs of one command on one file (the second would replace the first):
    ``distinct_outputs(("-o", args.output), ("--bezier", args.bezier))``; ``None`` paths
    (outputs not asked for) are skipped."""
    import os

    from hexmap.errors import InvalidArgumentError
    seen = {}
    for flag, path in flag_paths:
        if path is None:
            continue
        key = os.path.realpath(path)
        if key in seen:
            raise InvalidArgumentError(f"{seen[key]} and {flag} name the same file {path}; "
                                       "give each output its own file.")
        seen[key] = flag


def known_points(path):
    """The number of points of a points file known without reading it: a ``.npy``'s header,
    an XML VTK file's header, or an upper bound for a small ``.csv`` (its lines;
    :func:`hexmap.io._peek.point_count`); None: not known.  A small run then loads only the
    kernels it calls, or none."""
    from hexmap.errors import HexmapError
    from hexmap.io._peek import point_count
    from hexmap.io._points import _npy_layout
    if not str(path).lower().endswith(".npy"):
        return point_count(path)
    try:
        shape = _npy_layout(path)[0]
    except HexmapError:                 # the points reader reports a bad file itself
        return None
    return int(shape[0]) if len(shape) == 2 else None


def read_ahead(args, verb, paths, n_points=None, outputs=()):
    """Start reading ``paths`` (the mesh first, then a VTK or surface points file) in their
    isolated children, then load the kernels the run will need while they read: on two
    cores the fixed cost of loading numba's kernels no longer adds to the reading.  The
    mesh's cell count comes from its header where it can (:func:`hexmap.io._peek.cell_count`):
    a small mesh with few points needs no kernel, and numba is then not even imported.  The
    reads are taken by the verb's own :func:`hexmap.read` / points reader calls.  A run
    that loads kernels (a large one) then imports the VTK writers of ``outputs`` too
    (:func:`hexmap.io._vtk.preload_writer`), in the time the read may still take."""
    from hexmap.io._peek import cell_count
    from hexmap.io._vtk import prefetch, preload_writer
    for path in paths:
        prefetch(path)
    groups = kernel_groups(args, verb, n_points, cell_count(paths[0]))
    if groups:
        load_kernels(groups)
        for path in outputs:
            preload_writer(path)


def kernel_groups(args, verb, n_points=None, n_cells=None):
    """The kernel groups (:data:`hexmap._kernel_cache.KERNEL_GROUPS`) a run with ``args`` on
    ``n_points`` points and a mesh of ``n_cells`` cells (None: unknown) uses: up to
    ``SERIAL_POINTS`` points are located by the serial kernel only, and a mesh of up to
    ``SMALL_CELLS`` cells is indexed in numpy (and, with up to ``SMALL_POINTS`` points,
    located, sampled, Newton-solved and, up to ``NEAREST_NUMPY_PAIRS`` (point, cell) pairs,
    searched for nearest cells in numpy too), so a small run neither compiles nor announces
    the others; a compiled build of ``ORDER_MIN_CELLS`` cells or more (or of unknown size)
    also reads its points' bounds (``locate_order``; where it reorders the cells, the
    ``locate_reorder`` kernels are the build's own business).  ``hexmap weights`` (verb
    "weights"): its cell kernels (and with ``--bezier`` the point sharing's) from
    ``COMPILED_MIN_CELLS`` cells on, none below.
    First use (the kernels neither cached nor compiled): a mesh of up to ``COLD_CELLS``
    cells runs in numpy as the Locator and ``compiled_for`` decide, no group is returned,
    and ``args.numpy_first_use`` is set for :func:`compiling_notice`."""
    from hexmap import _kernel_cache
    from hexmap.cell.geometry import COMPILED_MIN_CELLS, compiled_for
    args.numpy_first_use = False
    if verb == "weights":
        if n_cells is not None and not compiled_for(n_cells):
            # first use (not compiled yet) on a moderate mesh: numpy too, and said so
            args.numpy_first_use = n_cells >= COMPILED_MIN_CELLS
            return []
        return ["weights"] + (["bezier"] if getattr(args, "bezier", None) else [])
    from hexmap.query.locator import (
        COLD_NEAREST_PAIRS,
        NEAREST_NUMPY_PAIRS,
        ORDER_MIN_CELLS,
        SERIAL_POINTS,
        SMALL_CELLS,
        SMALL_POINTS,
        _kernels_loaded,
        _point_kernels,
        _ready,
    )
    few = n_points is not None and n_points <= SERIAL_POINTS
    small = n_cells is not None and n_cells <= SMALL_CELLS
    # as the Locator (engine "auto") decides: indexed in numpy (a small mesh, or first use
    # on a moderate one), then located in numpy (few points, or their kernels not ready)
    numpy_build = small or (n_cells is not None and n_cells <= _kernel_cache.COLD_CELLS
                            and not _ready("locate"))
    if numpy_build and n_points is not None:
        pairs = n_points * n_cells
        at_once = n_points <= SMALL_POINTS and not _kernels_loaded()
        if at_once and (args.outside != "nearest" or pairs <= NEAREST_NUMPY_PAIRS):
            return []                   # numpy throughout: numba not even imported
        cold_near = args.outside != "nearest" or pairs <= NEAREST_NUMPY_PAIRS or (
            pairs <= COLD_NEAREST_PAIRS and not _ready("nearest"))
        if cold_near and (at_once or not _ready(*_point_kernels(n_points))):
            args.numpy_first_use = True     # the kernels not compiled yet: numpy instead
            return []
    groups = ([] if numpy_build else ["locate"]) + ["locate_few" if few else "locate_many"]
    if not numpy_build and (n_cells is None or n_cells >= ORDER_MIN_CELLS):
        groups.append("locate_order")
    if not few and not (verb == "transfer" and getattr(args, "spatial_chunks", False)):
        groups.append("locate_flags")
    if verb == "transfer":
        groups += [] if few else ["transfer_many"]
        # not yet known (read ahead, before the source is read): both, to be safe
        groups += [name for name in ("point_fields", "cell_fields") if getattr(args, name, True)]
    if args.outside == "nearest":
        groups.append("nearest")
        if n_cells is None or n_cells >= COMPILED_MIN_CELLS:     # the nearest tree's margins
            groups.append("margins")
    if args.coords == "trilinear":
        groups.append("trilinear")
    return groups


def compiling_notice(args, groups, say=None):
    """One line on stderr (unless ``-q``) when the kernels the verb needs are not cached:
    numba compiles them now, once, into its cache (docs/locate.md gives the cost per verb);
    or, on first use with a moderate mesh (``args.numpy_first_use``, set by
    :func:`kernel_groups`), that the run takes the numpy path instead.  ``say(message)``:
    how to print it (default :func:`info`)."""
    if getattr(args, "quiet", False):
        return
    say = say or (lambda message: info(args, message))
    if getattr(args, "numpy_first_use", False):
        say("hexmap: first use: numba's kernels are not compiled yet, so this run takes the "
            "numpy path (seconds at this size); `python -m hexmap.precompile` compiles them "
            "once (~5 minutes), for full speed.")
        return
    cold = uncached_kernels(groups)
    if cold:
        say(f"hexmap: compiling {len(cold)} kernel(s) for first use ({', '.join(cold[:3])}"
            f"{', ...' if len(cold) > 3 else ''}); this happens once and takes 1-3 minutes, "
            "later runs load them from numba's cache.")

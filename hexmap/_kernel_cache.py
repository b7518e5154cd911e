"""Which compiled kernels this process can run without compiling them: the kernel groups
of each job, numba's on-disk cache of them, loading them ahead.

numba compiles a kernel at its first call (``cache=True`` keeps the result on disk, keyed by
the source file and the CPU); after an install that costs 1-100 s a kernel, ~5 minutes of
CPU for all of them (``python -m hexmap.precompile`` does it in one go).  Two readers ask
about it:

- the CLI (:mod:`hexmap.cli._common`): a first-use notice, and loading a run's kernels while
  its input is read;
- the Locator's ``engine="auto"`` (:mod:`hexmap.query.locator`): while the kernels a job
  needs are neither cached nor compiled, a mesh of moderate size is indexed and located in
  numpy instead (seconds, where compiling takes minutes).

Kernel modules are named by string and imported only when asked (importing one imports
numba, ~0.3-0.5 s): this module imports no other part of hexmap.
"""

import importlib
import os

#: The compiled kernels of each job (module, names).  Names missing from a module are
#: ignored.
KERNEL_GROUPS = {
    "locate": [("hexmap.query._kernels", ("cell_records", "grow_boxes", "level_bins",
                                          "sort_bins", "entry_codes"))],
    # a compiled build of ORDER_MIN_CELLS cells or more: the bounds its order decision reads
    "locate_order": [("hexmap.query._order_kernels", ("point_bounds",))],
    # ... and where the mesh's order is not local, the cells' internal order and the locate
    # kernels of rows in that order (decided by the build: not announced nor loaded ahead)
    "locate_reorder": [("hexmap.query._order_kernels", ("cell_keys", "cell_order",
                                                         "permute_cells")),
                       ("hexmap.query._kernels", ("locate_points_public_serial",
                                                  "locate_points_public"))],
    "locate_few": [("hexmap.query._kernels", ("locate_points_serial",))],
    "locate_many": [("hexmap.query._kernels", ("spatial_order", "gather_rows",
                                               "locate_points"))],
    # Locator.locate's results in input order (not iter_chunks' spatial order)
    "locate_flags": [("hexmap.query._kernels", ("scatter_results",)),
                     ("hexmap.query._pass_kernels", ("chunk_flags",))],
    "point_fields": [("hexmap.query._kernels", ("interpolate",))],
    "cell_fields": [("hexmap.query._kernels", ("gather_cells",))],
    "transfer_many": [("hexmap.query._kernels", ("scatter_rows",))],
    "nearest": [("hexmap.query._kernels", ("spatial_order", "near_cell_bounds",
                                           "nearest_tree")),
                # NearTree's build, and the corners it reads
                ("hexmap.query._near_kernels", ("gather_corners", "near_tree_keys",
                                                "near_tree_boxes")),
                ("hexmap.query._order_kernels", ("cell_order",)),
                # the exposed faces, which pick the cells the tree holds
                ("hexmap.mesh._face_kernels", ("face_keys",))],
    "trilinear": [("hexmap.query._kernels", ("trilinear_newton",)),
                  ("hexmap.query._near_kernels", ("cell_sizes_local",))],
    # the tolerance margins of COMPILED_MIN_CELLS cells or more (numpy's twin below)
    "margins": [("hexmap.query._kernels", ("corner_growth",))],
    "weights": [("hexmap.cell._kernels", ("classify_kernel", "theorem2_weights_kernel",
                                          "deviation_kernel")),
                # the face topology of COMPILED_MIN_CELLS cells or more (check, conforming)
                ("hexmap.mesh._face_kernels", ("face_keys",))],
    "bezier": [("hexmap.io._kernels", ("share_points_kernel",))],
}

#: First use: while the kernels a job needs are neither cached nor compiled, a job on up to
#: this many cells takes the numpy path instead (the Locator's index and location,
#: ``hexmap weights``' classification, weights and distances: ~25-35 us a cell, ~4 s here,
#: where compiling them takes 20-70 s); a larger one compiles them, which it pays for.
COLD_CELLS = 1 << 17

#: Tests only: "1" takes every kernel as ready (compiled or cached), "0" none, whatever
#: numba's cache holds, so that a test's path does not depend on what an earlier test, or
#: the suite's background precompile, has compiled.
FORCE_ENV = "_HEXMAP_KERNELS_READY"

_on_disk = {}                   # kernel name -> whether numba's cache holds it (per process)
_ready_groups = set()           # group tuples found ready (they stay so: a ~0.1 us answer)


def kernels(groups):
    """``(name, dispatcher)`` of every kernel of ``groups`` (keys of :data:`KERNEL_GROUPS`);
    importing the kernel modules loads numba."""
    for group in groups:
        for module, names in KERNEL_GROUPS[group]:
            mod = importlib.import_module(module)
            for name in names:
                kernel = getattr(mod, name, None)
                if kernel is not None:
                    yield name, kernel


def _cache_keys(kernel):
    """The index keys numba's cache holds for ``kernel`` and this source and CPU."""
    cache, codegen = kernel._cache, kernel.targetctx.codegen()
    return [key for key in cache._cache_file._load_index()
            if key == cache._index_key(key[0], codegen)]


def uncached(groups):
    """Names of the kernels of ``groups`` that numba has not cached for the current source
    (first use after an install or an upgrade); nothing is compiled here.  A numba whose
    cache layout is not the one read here counts as cached (no false notice)."""
    cold = []
    for name, kernel in kernels(groups):
        try:
            if not kernel._cache._cache_file._load_index():
                cold.append(name)
        except Exception:          # noqa: BLE001 (numba internals vary by version)
            continue
    return cold


def load(groups):
    """Load the kernels of ``groups`` from numba's on-disk cache now, as their first call
    would (numba's registries, ~1 s per process, come with the first one), and compile
    nothing: a kernel without a cache entry for this source and machine is left for its
    first call."""
    for _, kernel in kernels(groups):
        try:
            for key in _cache_keys(kernel):
                kernel.compile(key[0])                        # a cache hit: loaded
        except Exception:              # noqa: BLE001 (numba internals vary by version)
            continue


def ready(groups):
    """Whether every kernel of ``groups`` runs without compiling: compiled or loaded in
    this process, or in numba's on-disk cache for this source and CPU.  The cache is read
    once per kernel and process (another process compiling meanwhile is not seen); a numba
    that cannot be imported, or whose cache cannot be read, counts as not ready / ready
    respectively."""
    forced = os.environ.get(FORCE_ENV)
    if forced in ("0", "1"):
        return forced == "1"
    groups = tuple(groups)
    if groups in _ready_groups:
        return True
    try:
        found = list(kernels(groups))
    except ImportError:                 # no numba here: nothing is ever ready
        return False
    for name, kernel in found:
        if kernel.overloads:
            continue
        key = f"{kernel.py_func.__module__}.{name}"
        if key not in _on_disk:
            try:
                _on_disk[key] = bool(_cache_keys(kernel))
            except Exception:           # noqa: BLE001 (numba internals vary by version)
                _on_disk[key] = True
        if not _on_disk[key]:
            return False
    _ready_groups.add(groups)
    return True

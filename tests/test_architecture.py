"""The layout's rules (docs/architecture.md), read from the source: who may import whom.

Every ``import``/``from ... import`` of a hexmap module is an edge, at module level or
inside a function alike.  The graph must have no cycle, and each layer imports only the
layers below it.
"""

import ast
import functools
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "hexmap"

#: Layer -> the layers (besides itself) its modules may import.  ``base`` is errors,
#: tolerances and _validation; ``root`` the package's __init__ (the public names).
ALLOWED = {
    "base": set(),
    "cell": {"base"},
    "mesh": {"base", "cell", "io", "root"},
    "query": {"base", "cell", "mesh", "meshing"},
    "meshing": {"base", "cell", "mesh", "io"},
    "io": {"base", "cell", "mesh"},
    "paraview": {"base", "cell", "mesh", "query", "io", "root"},
    "pyvista_accessor": {"base", "cell", "mesh", "query", "io", "paraview"},
    "cli": {"base", "cell", "mesh", "query", "meshing", "io", "paraview", "root"},
    "root": {"base"},
    "dask": {"query"},               # hexmap.dask: the alias of hexmap.query.dask
    # python -m hexmap.precompile runs every verb's kernels, as the CLI does
    "precompile": {"base", "cell", "mesh", "query", "meshing", "io", "root"},   # io: Bézier sharing
}


def _module_name(path):
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_module(name):
    p = PACKAGE.parent / name.replace(".", "/")
    return p.with_suffix(".py").exists() or (p / "__init__.py").exists()


@functools.lru_cache(maxsize=1)
def import_graph():
    """module -> set of hexmap modules it imports (anywhere in its body)."""
    graph = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        name = _module_name(path)
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        edges = graph.setdefault(name, set())
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] != "hexmap":
                    continue
                for alias in node.names:
                    full = f"{target}.{alias.name}"
                    edges.add(full if _is_module(full) else target)
            elif isinstance(node, ast.Import):
                edges.update(a.name for a in node.names if a.name.split(".")[0] == "hexmap")
        edges.discard(name)
    return graph


def layer(module):
    parts = module.split(".")
    if len(parts) == 1:
        return "root"
    if parts[1] in ("errors", "tolerances", "_validation", "_lazy", "_numba", "_kernel_cache"):
        return "base"
    return parts[1]


def test_graph_is_read():
    graph = import_graph()
    assert "hexmap.query.locator" in graph
    assert "hexmap.cell.maps" in graph["hexmap.query.locator"]
    assert len(graph) > 30


def test_no_import_cycle():
    graph = import_graph()
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == "open":
                cycles.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


@pytest.mark.parametrize("module", sorted(import_graph()))
def test_layers(module):
    mine = layer(module)
    bad = sorted(n for n in import_graph()[module]
                 if layer(n) != mine and layer(n) not in ALLOWED[mine])
    assert not bad, f"{module} ({mine}) may not import {bad}"


def test_kernel_modules_import_only_reference():
    """Kernel modules hold compiled loops only: numba (set up once in hexmap._numba) and
    the reference cube's constants."""
    graph = import_graph()
    for kernels in ("hexmap.cell._kernels", "hexmap.query._kernels", "hexmap.query._pass_kernels",
                    "hexmap.query._order_kernels",
                    "hexmap.mesh._kernels"):
        assert graph[kernels] <= {"hexmap.cell.reference", "hexmap._numba"}, graph[kernels]


def test_kernel_modules_take_only_njit_and_prange_from_numba():
    """A kernel that calls numba's runtime (``numba.get_num_threads()``: a ctypes pointer)
    cannot be cached: numba warns once and compiles it again in every process (a parallel
    spatial_order did, 3.8 s a process).  Kernel modules take ``njit`` and ``prange`` only;
    a thread count comes in as an argument."""
    for path in PACKAGE.rglob("*kernels.py"):
        tree = ast.parse(path.read_text())
        names = {a.asname or a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                 and n.module in ("hexmap._numba", "numba") for a in n.names}
        assert names <= {"njit", "prange"}, (path.name, names)
        plain = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        assert "numba" not in plain, path.name


def test_numba_is_imported_in_one_place():
    """Only hexmap._numba imports numba at module level (threading layer and the light BLAS
    check are set there once); other modules import it inside functions if at all."""
    for path in PACKAGE.rglob("*.py"):
        tree = ast.parse(path.read_text())
        top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
        names = {a.name for n in top if isinstance(n, ast.Import) for a in n.names} | {
            n.module for n in top if isinstance(n, ast.ImportFrom) and n.module}
        if any(name == "numba" or name.startswith("numba.") for name in names):
            assert path.name == "_numba.py", f"{path} imports numba at module level"

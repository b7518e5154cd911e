"""numba, set up once for every kernel module: ``from hexmap._numba import njit, prange``.

Two process-wide choices live here, so that each kernel module does not repeat them:

- **Threading layer** ``workqueue`` unless the user chose one (``NUMBA_THREADING_LAYER``).
  Measured on 2 busy cores: a parallel region costs ~0.3 ms to launch with workqueue and
  7-20 ms with omp (its threads spin), while 1e6-point locates run at the same speed
  (0.37 s with either, bench notes in docs/locate.md).  Read at the first parallel launch.
- **numba's BLAS check without all of scipy.linalg.**  At its first compilation or cache
  load in a process numba checks that BLAS is there with ``import scipy.linalg.cython_blas``,
  which imports the whole of ``scipy.linalg`` first: 0.4-1.1 s of every process that runs a
  kernel (``bench/bench_cold.py``), for kernels that call no BLAS.  The extension module
  itself loads in ~15 ms, so it is loaded alone from its file and registered under its own
  name: the same module object a later ``import scipy.linalg`` finds and keeps.  Where
  scipy's layout differs (no such file), nothing is done and numba imports it as usual.
"""

import importlib.machinery
import importlib.util
import os
import sys


def _blas_module_alone():
    name = "scipy.linalg.cython_blas"
    if name in sys.modules or "scipy.linalg" in sys.modules:
        return
    try:
        spec = importlib.util.find_spec("scipy")
        if spec is None or not spec.submodule_search_locations:
            return
        folder = os.path.join(list(spec.submodule_search_locations)[0], "linalg")
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = os.path.join(folder, "cython_blas" + suffix)
            if os.path.isfile(path):
                break
        else:
            return
        import scipy  # noqa: F401  (the package first, as a normal import would have it)
        loader = importlib.machinery.ExtensionFileLoader(name, path)
        blas_spec = importlib.util.spec_from_file_location(name, path, loader=loader)
        module = importlib.util.module_from_spec(blas_spec)
        blas_spec.loader.exec_module(module)
        sys.modules[name] = module
    except Exception:       # noqa: BLE001 - any surprise: numba's own import path instead
        sys.modules.pop(name, None)


_blas_module_alone()

import numba  # noqa: E402
from numba import njit, prange  # noqa: E402,F401

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

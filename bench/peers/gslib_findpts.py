"""ctypes wrapper of gslib's ``findpts`` (Nek5000/gslib, MIT) for Q1 hexahedra: a benchmark
peer only, never imported by the hexmap package.

Build the library first (see ``bench/peers/README.md``)::

    git clone https://github.com/Nek5000/gslib /path/to/gslib
    bash bench/peers/build_gslib.sh /path/to/gslib        # -> ~/.cache/hexmap-bench/gslib

The library is looked up as ``$HEXMAP_GSLIB_DIR/lib/libgs.so`` (default
``~/.cache/hexmap-bench/gslib``), or at ``$HEXMAP_GSLIB_LIB`` if that names the file.

The set-up is MFEM's ``FindPointsGSLIB::Setup`` (``fem/gslib.cpp``) for a first-order mesh:
``nr = 2`` GLL nodes per direction (each hex's 8 corners as a 2x2x2 lexicographic grid, VTK
hex order 0,1,3,2,4,5,7,6), ``mr = 2*nr`` (the bounding-box sampling of ``obbox_calc``),
``bbox_tol = 0.1``, ``newt_tol = 1e-12``, ``npt_max = 256``, local and global hash sizes =
the number of mesh nodes given to gslib (``8 * n_cells``).  gslib is built without MPI: its
``struct comm`` is then ``{uint id = 0, np = 1; int c}``, built here from Python (its
``comm_init`` is a static function of ``comm.h``, not exported).

gslib treats every cell as the trilinear (Q1) map of its corners and finds ``r`` by a
trust-region Newton search; ``code`` 0 = inside, 1 = on an element border (within the
tolerance of ``findpts``), 2 = not found (``el``/``r`` are then the closest guess and
``dist2`` the squared distance to it).
"""

import ctypes
import os

import numpy as np

VTK_TO_LEX = (0, 1, 3, 2, 4, 5, 7, 6)   # lexicographic node l = i + 2j + 4k -> VTK corner
CODE_INSIDE, CODE_BORDER, CODE_NOT_FOUND = 0, 1, 2

_u = ctypes.c_uint
_dp = ctypes.POINTER(ctypes.c_double)
_up = ctypes.POINTER(ctypes.c_uint)


class _Comm(ctypes.Structure):
    # gslib comm.h without GSLIB_USE_MPI: struct comm { uint id, np; comm_ext c; },
    # comm_ext = int; uint = unsigned int (no GSLIB_USE_LONG).
    _fields_ = [("id", ctypes.c_uint), ("np", ctypes.c_uint), ("c", ctypes.c_int)]


def library_path():
    lib = os.environ.get("HEXMAP_GSLIB_LIB")
    if lib:
        return lib
    root = os.environ.get("HEXMAP_GSLIB_DIR",
                          os.path.join(os.path.expanduser("~"), ".cache", "hexmap-bench", "gslib"))
    return os.path.join(root, "lib", "libgs.so")


_LIB = None


def load():
    """The ``ctypes.CDLL`` of libgs.so with the ``findpts`` signatures; raises OSError with
    the build instructions when it is missing."""
    global _LIB
    if _LIB is not None:
        return _LIB
    path = library_path()
    if not os.path.exists(path):
        raise OSError(f"gslib not built: {path} is missing.  git clone "
                      "https://github.com/Nek5000/gslib and run bench/peers/build_gslib.sh "
                      "on the checkout (see bench/peers/README.md).")
    lib = ctypes.CDLL(path)
    lib.gslib_findpts_setup_3.restype = ctypes.c_void_p
    lib.gslib_findpts_setup_3.argtypes = [
        ctypes.POINTER(_Comm), ctypes.POINTER(_dp * 3), ctypes.POINTER(_u * 3), _u,
        ctypes.POINTER(_u * 3), ctypes.c_double, _u, _u, _u, ctypes.c_double]
    lib.gslib_findpts_3.restype = None
    lib.gslib_findpts_3.argtypes = [
        _up, _u, _up, _u, _up, _u, _dp, _u, _dp, _u,
        ctypes.POINTER(_dp * 3), ctypes.POINTER(_u * 3), _u, ctypes.c_void_p]
    lib.gslib_findpts_eval_3.restype = None
    lib.gslib_findpts_eval_3.argtypes = [
        _dp, _u, _up, _u, _up, _u, _up, _u, _dp, _u, _u, _dp, ctypes.c_void_p]
    lib.gslib_findpts_free_3.restype = None
    lib.gslib_findpts_free_3.argtypes = [ctypes.c_void_p]
    _LIB = lib
    return lib


def _ptr(a, ctype):
    return a.ctypes.data_as(ctypes.POINTER(ctype))


def mfem_found(code, dist2, bdr_tol=1e-8):
    """MFEM's acceptance (``FindPointsGSLIB::FindPoints``): found where ``code`` is 0, or 1
    with ``dist2 <= bdr_tol`` (its default 1e-8, an absolute squared distance)."""
    return (code == CODE_INSIDE) | ((code == CODE_BORDER) & (dist2 <= bdr_tol))


def lexicographic_nodes(corners):
    """``(n, 8, 3)`` VTK-ordered hex corners -> ``(3, 8n)`` gslib node coordinates (one
    array per direction, element-major, lexicographic nodes within an element), as MFEM's
    ``gsl_mesh`` stores them."""
    corners = np.asarray(corners, dtype=np.float64)
    lex = corners[:, VTK_TO_LEX, :]                      # (n, 8, 3)
    return np.ascontiguousarray(lex.reshape(-1, 3).T)


class FindPts:
    """gslib ``findpts`` set up on ``(n, 8, 3)`` hex corners (VTK order).

    Parameters mirror ``FindPointsGSLIB::Setup``; ``hash_size`` None = MFEM's choice (the
    node count, ``8 n``) for both the local and the global hash.
    """

    def __init__(self, corners, bbox_tol=0.1, newt_tol=1e-12, npt_max=256, hash_size=None,
                 mr=4):
        lib = load()
        self._lib = lib
        self.nodes = lexicographic_nodes(corners)       # gslib keeps pointers into this
        self.n_cells = self.nodes.shape[1] // 8
        n_nodes = self.nodes.shape[1]
        hs = n_nodes if hash_size is None else int(hash_size)
        self._comm = _Comm(0, 1, 0)
        elx = (_dp * 3)(*(_ptr(self.nodes[d], ctypes.c_double) for d in range(3)))
        nr = (_u * 3)(2, 2, 2)
        m = (_u * 3)(mr, mr, mr)
        self._fd = lib.gslib_findpts_setup_3(ctypes.byref(self._comm), ctypes.byref(elx),
                                             ctypes.byref(nr), self.n_cells, ctypes.byref(m),
                                             float(bbox_tol), hs, hs, int(npt_max),
                                             float(newt_tol))
        if not self._fd:
            raise RuntimeError("gslib_findpts_setup_3 returned NULL")

    def close(self):
        if getattr(self, "_fd", None):
            self._lib.gslib_findpts_free_3(self._fd)
            self._fd = None

    def __del__(self):
        self.close()

    def find(self, points):
        """``(k, 3)`` points -> ``code (k,) uint32, el (k,) uint32, r (k, 3) in [-1, 1],
        dist2 (k,)``; ``r[:, 0]`` runs along the VTK edge 0->1, ``r[:, 1]`` along 0->3,
        ``r[:, 2]`` along 0->4."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        k = len(pts)
        code = np.empty(k, np.uint32)
        proc = np.empty(k, np.uint32)
        el = np.empty(k, np.uint32)
        r = np.empty((k, 3), np.float64)
        dist2 = np.empty(k, np.float64)
        base = pts.ctypes.data
        xb = (_dp * 3)(*(ctypes.cast(base + 8 * d, _dp) for d in range(3)))
        xs = (_u * 3)(24, 24, 24)
        self._lib.gslib_findpts_3(_ptr(code, ctypes.c_uint), 4, _ptr(proc, ctypes.c_uint), 4,
                                  _ptr(el, ctypes.c_uint), 4, _ptr(r, ctypes.c_double), 24,
                                  _ptr(dist2, ctypes.c_double), 8, ctypes.byref(xb),
                                  ctypes.byref(xs), k, self._fd)
        return code, el, r, dist2

    def eval(self, code, el, r, field):
        """Interpolate a nodal ``field`` given per cell in VTK corner order ``(n, 8)`` at
        points found by :meth:`find` (``findpts_eval``, Q1 interpolation)."""
        f = np.ascontiguousarray(np.asarray(field, np.float64)[:, VTK_TO_LEX]).ravel()
        k = len(code)
        code = np.ascontiguousarray(code, np.uint32)
        el = np.ascontiguousarray(el, np.uint32)
        r = np.ascontiguousarray(r, np.float64)
        proc = np.zeros(k, np.uint32)
        out = np.empty(k, np.float64)
        self._lib.gslib_findpts_eval_3(_ptr(out, ctypes.c_double), 8,
                                       _ptr(code, ctypes.c_uint), 4,
                                       _ptr(proc, ctypes.c_uint), 4, _ptr(el, ctypes.c_uint), 4,
                                       _ptr(r, ctypes.c_double), 24, k,
                                       _ptr(f, ctypes.c_double), self._fd)
        return out

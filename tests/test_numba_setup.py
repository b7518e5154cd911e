"""hexmap._numba: numba's BLAS check is served by scipy's cython_blas loaded alone, and
numba's BLAS (np.dot in a kernel) and a later ``import scipy.linalg`` still work."""

import subprocess
import sys

_SCRIPT = r"""
import sys
import numpy as np
import hexmap._numba
from numba import njit
assert "scipy.linalg" not in sys.modules, "scipy.linalg was imported"
blas = sys.modules["scipy.linalg.cython_blas"]

@njit
def matmul(a, b):
    return np.dot(a, b)

a = np.arange(6.0).reshape(2, 3)
assert np.array_equal(matmul(a, a.T), a @ a.T)
import scipy.linalg
import scipy.linalg.cython_blas
assert sys.modules["scipy.linalg.cython_blas"] is blas
assert np.allclose(scipy.linalg.inv(np.eye(3) * 2), np.eye(3) / 2)
print("ok")
"""


def test_blas_check_without_scipy_linalg():
    out = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"

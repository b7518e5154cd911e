"""hexmap._numba: numba's BLAS check is served by scipy's cython_blas loaded alone, and
numba's BLAS (np.dot in a kernel) and a later ``import scipy.linalg`` still work."""

import subprocess
import sys

import pytest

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


def test_precompile_runs_every_step_and_reports_failures(monkeypatch, capsys):
    # python -m hexmap.precompile: each step in its own try, a failure named on stderr and
    # the exit code 1; the others still run.  (The steps themselves run in CI, where the
    # suite starts them beside the tests: tests/conftest.py.)
    from hexmap import precompile
    names = [name for name, _ in precompile.steps()]
    # the order the suite (its first tests locate) and a first job need the kernels in
    assert names[:2] == ["locate", "transfer"] and {"cells", "nearest", "deform"} <= set(names)
    ran = []

    def boom():
        raise RuntimeError("no compiler")

    monkeypatch.setattr(precompile, "steps", lambda: [("a", lambda: ran.append("a")),
                                                       ("b", boom),
                                                       ("c", lambda: ran.append("c"))])
    assert precompile.main([]) == 1
    err = capsys.readouterr().err
    assert ran == ["a", "c"] and "b failed: RuntimeError: no compiler" in err
    assert "a kernels ready" in err and "done in" in err
    monkeypatch.setattr(precompile, "steps", lambda: [("a", lambda: None)])
    assert precompile.main(["-q"]) == 0 and capsys.readouterr().err == ""


def test_precompile_help_and_bad_arguments_compile_nothing(monkeypatch, capsys):
    # --help printed nothing and started the whole compile (minutes on an empty cache)
    from hexmap import precompile
    monkeypatch.setattr(precompile, "steps", lambda: pytest.fail("a step ran"))
    for argv, code in ((["--help"], 0), (["--bogus"], 2)):
        with pytest.raises(SystemExit) as exc:
            precompile.main(argv)
        assert exc.value.code == code
    out = capsys.readouterr()
    assert "--quiet" in out.out and "--bogus" in out.err

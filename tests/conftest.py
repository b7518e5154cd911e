"""Test-wide settings: Hypothesis runs derandomized, so CI sees the same examples every run."""

from hypothesis import settings

settings.register_profile("hexmap", derandomize=True, deadline=None)
settings.load_profile("hexmap")

# tests/cells.py (shared generators of random Configuration 1 cells) is imported as `cells`.
import os  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

# Subprocesses (`python -c`, `python -m hexmap.cli.main`) started from the checkout's root
# would import its source tree, not the installed hexmap the tests import: another copy of
# every module, whose numba kernels compile again into a cache of their own (a clean CI
# clone paid each compile twice).  PYTHONSAFEPATH (Python >= 3.11) keeps the working
# directory off their sys.path.
os.environ.setdefault("PYTHONSAFEPATH", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))

# The Locator's engine "auto" takes numpy on first use, while the kernels are neither cached
# nor compiled (hexmap._kernel_cache.ready): the cache fills while the suite runs (its
# background precompile, each test's compiles), so every test would take a path of its own
# timing.  The suite takes the kernels as ready (the compiled path, as after a precompile);
# the tests of the first-use rule set this to "0", and one reads the real cache.
os.environ.setdefault("_HEXMAP_KERNELS_READY", "1")


# numba compiles each kernel at its first call, about 5 minutes of CPU for all of them (a
# clean CI checkout pays it all).  When kernels are not cached yet, a second process
# compiles them (`python -m hexmap.precompile`, in the order the tests need them) beside
# the tests, on the other core; a test that reaches a kernel first compiles it itself, as
# without this.
_precompile = []


def pytest_sessionstart(session):
    import subprocess
    if os.environ.get("HEXMAP_TEST_PRECOMPILE", "1") == "0":
        return
    try:
        from hexmap._kernel_cache import KERNEL_GROUPS, uncached
        if not uncached(list(KERNEL_GROUPS)):
            return
    except Exception:                   # noqa: BLE001 - no precompile, nothing else lost
        return
    # The hexmap the tests import (an installed copy, a checkout, a worktree): numba keys its
    # cache by the source file's path, so another copy's compiles would not help.  Not run
    # from the checkout's root either, where `-m` would import the source tree instead.
    import tempfile

    import hexmap
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(Path(hexmap.__file__).resolve().parents[1]), env.get("PYTHONPATH"))
        if p)
    _precompile.append(subprocess.Popen([sys.executable, "-m", "hexmap.precompile", "-q"],
                                        cwd=tempfile.gettempdir(), env=env,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))


def pytest_sessionfinish(session, exitstatus):
    for proc in _precompile:
        if proc.poll() is None:
            proc.kill()
        proc.wait()

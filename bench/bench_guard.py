"""Cost of reading untrusted files safely: ``hexmap.read`` of a large valid ``.vtu`` with
the isolated child reader (default) against ``HEXMAP_ISOLATE=0`` (in-process VTK) and,
warm, against ``raw``: VTK's XML reader and ``from_pyvista`` with no protection at all
(no pre-check, no warning trap, no checks of what was read).

    python bench/bench_guard.py [--cells 1000000] [--repeat 5]

Settings, the runs of the modes alternating so that machine load hits them alike:
``warm`` reads repeatedly in this process (the library case): ``isolated`` is the default,
each read forked from the reader process (``hexmap.io._zygote``, up before the timed reads),
``forked`` each read forked from this process (``HEXMAP_ISOLATE=fork``, as a process's first
read is); ``fresh`` reads once per new interpreter as the CLI does (imports not timed), raw
included; ``cli`` runs ``hexmap locate`` as a whole process (imports, read, index, 1000
points), where the isolated read overlaps the loading of numba's kernels.  Prints each
mode's best and median time and the ratios of medians; ``warm cpu`` is the CPU time of this
process, the readers it forked, and the reader process with the readers it forked (taken
0.3 s after each read, once they have exited), which other load on the machine disturbs
less than the wall time.
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--warm-only", action="store_true", help="skip the fresh-process runs")
    args = ap.parse_args()
    import hexmap
    from hexmap.meshing.samples import box_grid
    n = round(args.cells ** (1 / 3))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "big.vtu"
        mesh = box_grid((n, n, n))
        mesh.structured_shape = None
        hexmap.write(path, mesh)
        print(f"{path.name}: {n ** 3:,} cells, {path.stat().st_size / 1e6:.1f} MB")
        results = {}
        results["warm"], results["warm cpu"] = _warm(path, args.repeat)
        if not args.warm_only:
            results["fresh"] = _fresh(path, args.repeat)
            results["cli"] = _cli(path, args.repeat)
    for setting, times in results.items():
        for mode, ts in times.items():
            print(f"{setting:>8} {mode:>10}: best {min(ts):.3f} s, median "
                  f"{statistics.median(ts):.3f} s")
        for base in ("forked", "in-process", "raw"):
            if base not in times:
                continue
            ratio = statistics.median(times["isolated"]) / statistics.median(times[base])
            print(f"{setting:>8} isolated / {base} (medians): {ratio:.3f} "
                  f"({100 * (ratio - 1):+.1f} %)")


def _raw(path):
    """The unprotected read: VTK's reader in this process, its output made a Mesh."""
    import vtk

    import hexmap
    reader = vtk.vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    return hexmap.io.from_pyvista(reader.GetOutput(), source=str(path))


def _cpu():
    """CPU seconds of this process, its reaped children (readers it forked) and the reader
    process with the children it reaped (the readers it forked for this process)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    total = own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
    from hexmap.io import _zygote
    server = _zygote._CLIENT
    if server is not None:
        try:
            with open(f"/proc/{server.proc.pid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            total += sum(int(f) for f in fields[11:15]) / os.sysconf("SC_CLK_TCK")
        except OSError:
            pass
    return total


#: Seconds after each warm read before its CPU time is taken: a reader child that sent its
#: arrays may still be exiting, and its time counts once it is reaped.
_SETTLE = 0.3


def _warm(path, repeat):
    import hexmap
    modes = [("isolated", "1"), ("forked", "fork"), ("in-process", "0"), ("raw", None)]
    times = {mode: [] for mode, _ in modes}
    cpu = {mode: [] for mode in times}
    hexmap.read(path)                                   # warm caches and imports
    hexmap.read(path)                                   # starts the reader process
    _raw(path)
    _wait_for_reader(path)
    for r in range(repeat):
        # each mode in each position in turn: a read after another one finds the heap that
        # one freed, which moves the times by tens of percent
        for mode, flag in modes[r % 4:] + modes[:r % 4]:
            if flag is not None:
                os.environ["HEXMAP_ISOLATE"] = flag
            c, t = _cpu(), time.perf_counter()
            _raw(path) if flag is None else hexmap.read(path)
            times[mode].append(time.perf_counter() - t)
            time.sleep(_SETTLE)
            cpu[mode].append(_cpu() - c)
    os.environ.pop("HEXMAP_ISOLATE")
    return times, cpu


def _wait_for_reader(path):
    """Read until the reader process is up (the warm setting is the reads after it)."""
    import hexmap
    from hexmap.io import _zygote
    for _ in range(100):
        if _zygote._CLIENT is not None and _zygote._CLIENT.ready:
            return
        time.sleep(0.1)
        hexmap.read(path)
    print("warning: the reader process did not start; 'isolated' forks each read")


# imports before the clock (also hexmap's own modules: with PYTHONDONTWRITEBYTECODE set, as
# on some machines, each process compiles them again)
_IMPORTS = "import time, sys, hexmap, vtk, pyvista, hexmap.io._vtk, hexmap.io._guard; "
_ONCE = (_IMPORTS + "t = time.perf_counter(); "
         "hexmap.read(sys.argv[1]); print(time.perf_counter() - t)")
_ONCE_RAW = (_IMPORTS + "sys.path.insert(0, sys.argv[2]); "
             "from bench_guard import _raw; t = time.perf_counter(); "
             "_raw(sys.argv[1]); print(time.perf_counter() - t)")


def _fresh(path, repeat):
    times = {"isolated": [], "in-process": [], "raw": []}
    here = str(Path(__file__).resolve().parent)
    for _ in range(repeat):
        for mode, flag in (("isolated", "1"), ("in-process", "0"), ("raw", None)):
            code = _ONCE if flag else _ONCE_RAW
            out = subprocess.run([sys.executable, "-c", code, str(path), here], check=True,
                                 capture_output=True, text=True,
                                 env={**os.environ, "HEXMAP_ISOLATE": flag or "0"})
            times[mode].append(float(out.stdout.split()[-1]))
    return times


def _cli(path, repeat):
    """``hexmap locate big.vtu points.npy -o out.npy`` as a whole process (1000 points),
    isolated against ``HEXMAP_ISOLATE=0``: with isolation the mesh is read in a child while
    this process loads numba's kernels (the CLI's read-ahead), so the protection can cost
    less than nothing here."""
    import numpy as np
    pts = path.parent / "points.npy"
    np.save(pts, np.random.default_rng(0).uniform(0, 1, (1000, 3)))
    times = {"isolated": [], "in-process": []}
    for r in range(repeat):
        for mode, flag in (("isolated", "1"), ("in-process", "0"))[::1 if r % 2 else -1]:
            out = path.parent / f"out_{mode}_{r}.npy"
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hexmap.cli.main", "locate", str(path),
                            str(pts), "-o", str(out), "-q"], check=True,
                           env={**os.environ, "HEXMAP_ISOLATE": flag})
            times[mode].append(time.perf_counter() - t)
    return times


if __name__ == "__main__":
    main()

"""Run the fuzz corpus through every verb, each case in a forked child under an
address-space cap and a timeout, and classify what happened.

    python -m tests.fuzz.run [--scale 4] [--seed 0] [--timeout 20] [--memory-gib 4]

(``--scale 1`` is what CI runs through ``tests/fuzz/test_corpus.py``; larger scales are
the by-hand run.)  Numba's threading layer is set to ``workqueue`` (fork-safe) for the
run; the child imports nothing new: it calls ``hexmap.cli.main.main(argv)``
as ``hexmap`` would, with stdout/stderr in files, so a case costs the verb's work, not an
interpreter start.

Outcomes, per case:

- ``clean error``: exit 2 and exactly one line on stderr, ``hexmap VERB: error: ...``;
- ``correct result``: exit 0 or 1 and, where the mutated input still reads, the output
  agrees with it (a truncated file that reads must read as its seed);
- ``signal``: the child died by a signal (not our timeout);
- ``traceback``: a traceback on stderr, an exit code outside {0, 1, 2}, or an exit 2
  without its one line;
- ``hang``: killed at the timeout;
- ``wrong data``: exit 0/1 on a truncated file that reads differently from its seed;
- ``lost output``: the previous output (a sentinel file at ``-o``) changed although the
  command failed, or a temporary file was left in the output folder.
"""

import argparse
import os

# Before numba loads: numba's GNU OpenMP pool kills forked children; workqueue is fork-safe.
os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")
import resource
import signal
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

from tests.fuzz.corpus import CATEGORIES, cases, seeds

OUTCOMES = ("clean error", "correct result", "signal", "traceback", "hang", "wrong data",
            "lost output")
SENTINEL = b"previous output: must survive a failed command\n"


def verb_commands(case_path, seed, s):
    """The argv lists that feed the mutated file ``case_path`` (a copy of ``seed``) to the
    verbs that take its kind; ``s`` maps seed names to valid companion files."""
    p, m, pts = str(case_path), str(s["mesh.vtu"]), str(s["points.csv"])
    if seed.startswith("points."):
        return [["locate", m, p, "-o", "{out}.csv"],
                ["parametric", m, p, "-o", "{out}.csv"],
                ["transfer", m, p, "-o", "{out}.csv"],
                ["deform", p, "--lattice", str(s["lattice_src.vts"]),
                 "--to", str(s["lattice_dst.vts"]), "-o", "{out}" + Path(p).suffix],
                ["physical", m, p, "-o", "{out}.csv"]]
    if seed == "tets.vtu":
        return [["mesh", p, "-o", "{out}.vtu"]]
    if seed == "image.vti":
        return [["pull", m, p, "-o", "{out}.vti"], ["push", m, p, pts, "-o", "{out}.csv"],
                ["check", p, "-o", "{out}.vtu"]]
    return [["check", p, "-o", "{out}.vtu"], ["weights", p, "-o", "{out}.vtu"],
            ["locate", p, pts, "-o", "{out}.csv"], ["transfer", p, pts, "-o", "{out}.csv"],
            ["parametric", p, pts, "-o", "{out}.csv"], ["planarize", p, "-o", "{out}.vtu"],
            ["lattice", "--refit", p, "-o", "{out}.vts"],
            ["physical", p, str(s["params.csv"]), "-o", "{out}.csv"]]


def _child(argv, out_dir, memory):
    """In the forked child: cap memory, redirect output, run the CLI; never returns."""
    code = 70
    try:
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
        for fd, name in ((1, "stdout"), (2, "stderr")):
            f = os.open(out_dir / name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            os.dup2(f, fd)
            os.close(f)
        os.environ["HEXMAP_FUZZ_CHILD"] = "1"
        from hexmap.cli.main import main
        code = main(argv + ["-q"])
    except BaseException:                   # noqa: BLE001 - a traceback is an outcome
        import traceback
        traceback.print_exc()
        code = 71
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code if isinstance(code, int) and 0 <= code < 256 else 72)


def run_case(argv, work, timeout, memory):
    """Run one command; returns ``(status, stderr text, seconds)`` with status an exit code,
    ``"signal:NAME"`` or ``"hang"``."""
    t = time.perf_counter()
    pid = os.fork()
    if pid == 0:
        _child(argv, work, memory)
    deadline = time.monotonic() + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return "hang", "", time.perf_counter() - t
        time.sleep(0.01)
    err = (work / "stderr").read_text(errors="replace")
    if os.WIFSIGNALED(status):
        return f"signal:{signal.Signals(os.WTERMSIG(status)).name}", err, time.perf_counter() - t
    return os.WEXITSTATUS(status), err, time.perf_counter() - t


def _reads_as_prefix(case_path, seed_path):
    """Whether a truncated file that a verb accepted reads as a prefix of its seed: text
    formats cut at a line end are valid shorter files (the last row may be cut inside a
    number), anything else must read as the whole seed."""
    import numpy as np

    import hexmap
    from hexmap.errors import HexmapError
    try:
        if case_path.suffix in (".csv", ".npy", ".vtp"):
            a, b = hexmap.io.read_points(case_path), hexmap.io.read_points(seed_path)
            k = max(len(a) - 1, 0)
            return len(a) <= len(b) and bool(np.array_equal(a[:k], b[:k]))
        (pa, ca), (pb, cb) = hexmap.io.read_cells(case_path), hexmap.io.read_cells(seed_path)
    except HexmapError:
        return False
    k = len(pa)
    return (k <= len(pb) and bool(np.array_equal(pa[:k - 1], pb[:k - 1]))
            and set(ca) <= set(cb) and all(len(ca[t]) <= len(cb[t]) for t in ca))


def classify(case, status, err, argv, out_path, work_dir, seed_path, case_path):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    verb = argv[0]
    if status == "hang":
        return "hang"
    if isinstance(status, str):
        return "signal"
    if "Traceback (most recent call last)" in err or status not in (0, 1, 2):
        return "traceback"
    leftovers = [p.name for p in work_dir.iterdir() if ".tmp" in p.name]
    if status == 2:
        if len(lines) != 1 or not lines[0].startswith(f"hexmap {verb}: error: "):
            return "traceback"
        if out_path.read_bytes() != SENTINEL or leftovers:
            return "lost output"
        return "clean error"
    if leftovers:
        return "lost output"
    if case.category == "truncate" and not _reads_as_prefix(case_path, seed_path):
        return "wrong data"
    return "correct result"


def _warm_up(s, tmp, timeout, memory):
    """Run every verb once on its valid seeds in this process, so the forked cases inherit
    compiled kernels and loaded modules; each must succeed (exit 0 or 1)."""
    import contextlib
    import io

    from hexmap.cli.main import main
    done = set()
    for name in ("mesh.vtu", "points.csv", "image.vti", "tets.vtu"):
        for argv in verb_commands(s[name], name, s):
            if argv[0] in done and argv[0] not in ("locate", "transfer"):
                continue
            done.add(argv[0])
            out = tmp / "warm"
            argv = [a.replace("{out}", str(out)) for a in argv]
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                code = main(argv + ["-q"])
            if code not in (0, 1):
                raise RuntimeError(f"the valid seed fails: hexmap {' '.join(argv)} -> {code}: "
                                   f"{err.getvalue()}")
            for p in tmp.glob("warm*"):
                p.unlink()


def run(scale=1, seed=0, timeout=20.0, memory_gib=4.0, limit=None, verbose=False,
        stream=sys.stdout):
    """Run the corpus; returns ``(table, failures)``: ``table[category][outcome]`` counts
    and a list of ``(case name, argv, outcome, stderr tail)`` for every bad outcome."""
    memory = int(memory_gib * 2**30)
    table = defaultdict(Counter)
    failures = []
    with tempfile.TemporaryDirectory(prefix="hexmap-fuzz-") as tmp:
        tmp = Path(tmp)
        seed_dir = tmp / "seeds"
        seed_dir.mkdir()
        s = seeds(seed_dir)
        _warm_up(s, tmp, timeout, memory)
        verb_turn = Counter()
        for i, case in enumerate(cases(s, scale=scale, seed=seed)):
            if limit is not None and i >= limit:
                break
            work = tmp / f"case{i}"
            work.mkdir()
            case_path = work / ("input" + Path(case.seed).suffix)
            case_path.write_bytes(case.data)
            commands = verb_commands(case_path, case.seed, s)
            argv = commands[verb_turn[case.seed] % len(commands)]
            verb_turn[case.seed] += 1
            out_template = str(work / "out")
            argv = [a.replace("{out}", out_template) for a in argv]
            out_path = Path(argv[argv.index("-o") + 1])
            out_path.write_bytes(SENTINEL)
            status, err, secs = run_case(argv, work, timeout, memory)
            for name in ("stdout", "stderr"):
                (work / name).unlink(missing_ok=True)
            outcome = classify(case, status, err, argv, out_path, work, s[case.seed], case_path)
            table[case.category]["tried"] += 1
            table[case.category][outcome] += 1
            if outcome not in ("clean error", "correct result"):
                failures.append((case.name, argv, outcome, err[-600:]))
            if verbose:
                print(f"{case.name:32s} {argv[0]:10s} {status!s:>12} {secs:6.2f}s {outcome}",
                      file=stream)
    return table, failures


def format_table(table):
    cols = ("tried",) + OUTCOMES
    rows = [f"| category | {' | '.join(cols)} |", "|" + "---|" * (len(cols) + 1)]
    total = Counter()
    for cat in CATEGORIES:
        total.update(table[cat])
        rows.append(f"| {cat} | " + " | ".join(str(table[cat][c]) for c in cols) + " |")
    rows.append("| **all** | " + " | ".join(str(total[c]) for c in cols) + " |")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=int, default=4, help="cases per seed and category, "
                    "times the CI count (default 4)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds per case")
    ap.add_argument("--memory-gib", type=float, default=4.0, help="address-space cap")
    ap.add_argument("--limit", type=int, default=None, help="stop after this many cases")
    ap.add_argument("-v", "--verbose", action="store_true", help="one line per case")
    args = ap.parse_args(argv)
    t = time.perf_counter()
    table, failures = run(args.scale, args.seed, args.timeout, args.memory_gib, args.limit,
                          args.verbose)
    print(format_table(table))
    print(f"{time.perf_counter() - t:.1f} s")
    for name, cmd, outcome, err in failures:
        print(f"\n{outcome}: {name}: hexmap {' '.join(cmd)}\n{err}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

"""CI's fuzz run: every seed format mutated in every category, through every verb, in a
fresh interpreter (``python -m tests.fuzz.run --scale 1``), a few hundred cases."""

import re
import subprocess
import sys
from pathlib import Path

from tests.fuzz.corpus import CATEGORIES, MUTATED, cases, seeds
from tests.fuzz.run import OUTCOMES

ROOT = Path(__file__).resolve().parents[2]


def test_corpus_is_deterministic_and_covers_every_category(tmp_path):
    s = seeds(tmp_path)
    first = [(c.name, c.data) for c in cases(s, seed=0)]
    again = [(c.name, c.data) for c in cases(s, seed=0)]
    assert first == again
    names = {n for n, _ in first}
    for seed in MUTATED:
        assert {n.split(":")[1] for n in names if n.startswith(seed + ":")} == set(CATEGORIES)
    assert len(first) >= 200


def test_corpus_run_has_no_crash_traceback_hang_wrong_data_or_lost_output():
    # the runner's package from the checkout, hexmap from where the tests import it (an
    # installed copy first: conftest keeps the working directory off sys.path)
    import os

    import hexmap
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(hexmap.__file__).resolve().parents[1]), str(ROOT)]))
    proc = subprocess.run([sys.executable, "-m", "tests.fuzz.run", "--scale", "1",
                           "--timeout", "60", "--memory-gib", "4"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)
    table = proc.stdout
    total = re.search(r"^\| \*\*all\*\* \| (.*) \|$", table, re.M)
    assert total, proc.stdout + proc.stderr
    counts = dict(zip(("tried",) + OUTCOMES, map(int, total.group(1).split(" | "))))
    print(table)
    assert counts["tried"] >= 200
    assert counts["clean error"] + counts["correct result"] == counts["tried"], table
    for bad in ("signal", "traceback", "hang", "wrong data", "lost output"):
        assert counts[bad] == 0, table
    assert proc.returncode == 0, table

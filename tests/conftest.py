"""Test-wide settings: Hypothesis runs derandomized, so CI sees the same examples every run."""

from hypothesis import settings

settings.register_profile("hexmap", derandomize=True, deadline=None)
settings.load_profile("hexmap")

# tests/cells.py (shared generators of random Configuration 1 cells) is imported as `cells`.
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

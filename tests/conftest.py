"""Test-wide settings: Hypothesis runs derandomized, so CI sees the same examples every run."""

from hypothesis import settings

settings.register_profile("hexmap", derandomize=True, deadline=None)
settings.load_profile("hexmap")

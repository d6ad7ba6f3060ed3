"""Test configuration: hypothesis runs derandomized, so CI sees the same examples every run."""

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile("ci")

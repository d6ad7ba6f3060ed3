"""Test configuration: hypothesis runs derandomized, so CI sees the same examples every run."""

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile("ci")


def pytest_collection_modifyitems(config, items):
    """Ray tests start a Ray instance (seconds): they are ``slow`` too, out of the fast subset."""
    import pytest

    for item in items:
        if item.get_closest_marker("ray") is not None:
            item.add_marker(pytest.mark.slow)

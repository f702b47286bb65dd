"""The tiny overrides that make any recipe train in seconds, as a fixture."""

import pytest

from commandline import TINY


@pytest.fixture
def tiny_overrides():
    """Overrides that make any control recipe train 200 frames (3 updates) in seconds."""
    return list(TINY)

"""Shared fixtures."""

import pytest

from avi_helpers.examples import isolator_example


@pytest.fixture
def iso():
    """The isolator worked example of notebook 01 (symmetric receiver)."""
    return isolator_example()

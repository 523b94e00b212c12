"""Shared fixtures."""

import pytest

from avi_helpers import reproduce
from avi_helpers.examples import isolator_example


@pytest.fixture
def iso():
    """The isolator worked example of notebook 01 (symmetric receiver)."""
    return isolator_example()


@pytest.fixture(scope="session")
def default_run(tmp_path_factory):
    """One headless run of every notebook in the paper's configuration, shared by the tests
    that need one (the baseline, determinism and provenance tests): the output folder."""
    out = tmp_path_factory.mktemp("default_run")
    status = reproduce.run(None, params={}, output_dir=out, html=False, progress=False,
                           log=lambda *a: None, jobs=2)
    failed = {k: v for k, v in status.items() if v}
    assert not failed, f"notebooks failed in the default run: {failed}"
    return out

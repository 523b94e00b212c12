"""Shared fixtures.

Every notebook is executed once per test session in the paper's configuration (the
``default_run`` fixture, two kernels at a time); the baseline, determinism, stray-output and
notebook-execution tests all read that one run. Under pytest-xdist (``make test`` runs two
workers) the run is made once for all workers: the first worker that needs it makes it in
the session's shared temporary folder while holding a lock, the others wait for it and read
it. The tests that need it are collected first, so that the run starts at once and the
other worker goes on with the rest meanwhile.

The tests compute everything: the cache of :mod:`avi_helpers.cache` is off for them
(``AVI_REPRO_NO_CACHE=1``) unless a test turns it on; the headless runs keep their own cache
in their own output folder, as ``make reproduce`` does.
"""

import contextlib
import json
import os

import pytest

from avi_helpers import reproduce
from avi_helpers.cache import ENV_DIR, ENV_OFF
from avi_helpers.examples import isolator_example


def pytest_configure(config):
    os.environ[ENV_OFF] = "1"
    os.environ.pop(ENV_DIR, None)


def pytest_collection_modifyitems(config, items):
    """The tests that read the default run first (a stable sort: the same order on every worker)."""
    items.sort(key=lambda item: "default_run" not in getattr(item, "fixturenames", ()))


@pytest.fixture
def iso():
    """The isolator worked example of notebook 01 (symmetric receiver)."""
    return isolator_example()


@contextlib.contextmanager
def _locked(path):
    """An exclusive lock on ``path`` (POSIX ``flock``), held inside the block."""
    import fcntl

    with open(path, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _make_default_run(out):
    status = reproduce.run(None, params={}, output_dir=out, html=False, progress=False,
                           log=lambda *a: None, jobs=2)
    (out / "test_status.json").write_text(json.dumps(status))
    return status


@pytest.fixture(scope="session")
def default_run(tmp_path_factory):
    """One headless run of every notebook in the paper's configuration, shared by the tests
    that need one (the baseline, determinism, provenance and execution tests) and by every
    xdist worker: the output folder. Its ``run.json`` records each notebook's status and error."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        out = tmp_path_factory.mktemp("default_run")
        status = _make_default_run(out)
    else:
        out = tmp_path_factory.getbasetemp().parent / "default_run"
        with _locked(out.with_name("default_run.lock")):
            if (out / "test_status.json").exists():
                status = json.loads((out / "test_status.json").read_text())
            else:
                out.mkdir(exist_ok=True)
                status = _make_default_run(out)
    failed = {k: v for k, v in status.items() if v}
    assert not failed, f"notebooks failed in the default run: {failed}"
    return out

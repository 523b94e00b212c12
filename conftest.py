"""The one execution of every notebook per test session, and nbval's pass over ``notebooks/``.

``default_run`` executes every notebook once in the paper's configuration, with the headless
runner (two kernels at a time, its cache in its own output folder); the baseline,
determinism, stray-output and execution tests read that run. Under pytest-xdist (``make
test`` runs two workers) it is made once for all workers: the first worker that needs it
makes it in the session's shared temporary folder while holding a lock, the others wait and
read it.

nbval then checks the notebooks as a reader opens them (``notebooks/``, each in a kernel of
its own, every cell run without error). Its kernels use the default run's cache, so that the
expensive products (the subject, the design procedure, the searches, the Monte Carlo) are
read back, verified, instead of computed a second time; they write their figures and values
to a folder of their own (``AVI_REPRO_INTERACTIVE_OUTPUT``), never into ``results/``.

Determinism: after nbval's last cell of a notebook, one more item of that notebook (``values
agree with the default run``) compares the values and verdicts its kernel saved with the
default run's, to the last digit. The two are separate processes; nbval's kernel reads the
expensive cached products back from the default run, and computes everything else again.

Order: the tests that read the default run first (the run starts at once, the other worker
goes on with the rest meanwhile), nbval's notebook cells last.
"""

import contextlib
import json
import os

import pytest

from avi_helpers import reproduce
from avi_helpers.baseline import run_differences
from avi_helpers.cache import ENV_DIR, ENV_OFF
from avi_helpers.paths import INTERACTIVE_ENV
from avi_helpers.progress import PROGRESS_ENV
from avi_helpers.values import load_values


class ValuesAgreeItem(pytest.Item):
    """The values and verdicts that nbval's run of a notebook saved equal the default run's."""

    def runtest(self):
        stem = self.path.stem
        out, _ = default_run_dir(self.config)
        mine = _shared_dir(self.config) / "nbval_output" / "values" / f"{stem}.json"
        assert mine.exists(), f"nbval's run of {stem} saved no values (did a cell fail?)"
        differ = run_differences(mine, out / "values" / f"{stem}.json")
        assert not differ, f"{stem}: two runs with the same parameters differ in {differ}"
        assert len(load_values(mine)["values"]) >= 5

    def reportinfo(self):
        return self.path, None, f"{self.path.name}: {self.name}"


def pytest_collection_modifyitems(config, items):
    """Default-run tests first, nbval's notebook cells last (a stable sort: the same order on
    every worker), each notebook's cells followed by its determinism item."""
    def rank(item):
        if item.path.suffix == ".ipynb":
            return 2
        return 0 if "default_run" in getattr(item, "fixturenames", ()) else 1
    items.sort(key=rank)
    last = {}
    for i, item in enumerate(items):
        if item.path.suffix == ".ipynb":
            last[item.parent] = i
    for parent, i in sorted(last.items(), key=lambda kv: -kv[1]):
        items.insert(i + 1, ValuesAgreeItem.from_parent(parent, name="values agree with the default run"))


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


def _shared_dir(config):
    """The folder shared by every xdist worker of this session (the session's base
    temporary folder without xdist)."""
    base = config._tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def default_run_dir(config):
    """The output folder of the session's default run, made on first use (under a lock)."""
    out = _shared_dir(config) / "default_run"
    with _locked(out.with_name("default_run.lock")):
        if (out / "test_status.json").exists():
            status = json.loads((out / "test_status.json").read_text())
        else:
            out.mkdir(exist_ok=True)
            status = reproduce.run(None, params={}, output_dir=out, html=False, progress=False,
                                   log=lambda *a: None, jobs=2)
            (out / "test_status.json").write_text(json.dumps(status))
    return out, status


@pytest.fixture(scope="session")
def default_run(request):
    """One headless run of every notebook in the paper's configuration: its output folder
    (``run.json`` records each notebook's status and error)."""
    out, status = default_run_dir(request.config)
    failed = {k: v for k, v in status.items() if v}
    assert not failed, f"notebooks failed in the default run: {failed}"
    return out


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    """An nbval notebook's kernel starts (in its file's setup) with the default run's cache on
    and an output folder of its own; the environment is restored right after."""
    if item.path.suffix != ".ipynb":
        yield
        return
    out, _ = default_run_dir(item.config)
    env = {ENV_DIR: str(out / "cache"), ENV_OFF: None, PROGRESS_ENV: "0",
           INTERACTIVE_ENV: str(_shared_dir(item.config) / "nbval_output")}
    with reproduce.kernel_environment(env):
        yield

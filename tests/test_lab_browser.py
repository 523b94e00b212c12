"""JupyterLab as a user meets it: a real server, a real headless Chromium, Run All Cells.

``lab_driver.py`` (run in a process of its own) starts JupyterLab on 127.0.0.1 on a copy of
``notebooks/`` with the project's environment and drives Debian's Chromium through Playwright
(the binary in ``AVI_REPRO_CHROMIUM``, default ``/usr/bin/chromium``; ``make test`` installs it
where it is missing). Each notebook must run to its end through the UI with every cell executed,
no error or stderr output, at least one figure and no page error; notebook 04's sliders,
switched on, must appear and redraw the figure when one moves. A browser or server that cannot
start fails the test.
"""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from avi_helpers.paths import NOTEBOOKS_DIR

pytestmark = pytest.mark.browser

NOTEBOOKS = sorted(p.name for p in NOTEBOOKS_DIR.glob("[0-9][0-9]_*.ipynb"))
DRIVER = Path(__file__).with_name("lab_driver.py")


@pytest.fixture(scope="module")
def lab_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("lab") / "report.json"
    proc = subprocess.run([sys.executable, str(DRIVER), str(out)], capture_output=True, text=True,
                          timeout=2400)
    assert out.exists(), f"the JupyterLab driver wrote no report:\n{proc.stdout}\n{proc.stderr}"
    report = json.loads(out.read_text())
    assert not report["fatal"], f"JupyterLab or Chromium could not be started:\n{report['fatal']}"
    return report["notebooks"]


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs_in_jupyterlab(lab_report, name):
    r = lab_report[name]
    assert r["error"] is None, f"{name}: {r['error']}"
    unran = [p for p in r["prompts"] if not re.match(r"\[\d+\]", p)]
    assert not unran, f"{name}: cells that did not run: {unran}"
    assert not r["stderr"], f"{name}: error or stderr output: {r['stderr']}"
    assert r["images"] >= 1, f"{name}: no figure"
    assert not r["page_errors"], f"{name}: page errors: {r['page_errors']}"
    if name.startswith("04_"):
        assert r.get("slider_redraw") is True, f"{name}: moving a slider did not redraw the figure"

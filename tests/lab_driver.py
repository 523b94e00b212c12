"""Drive JupyterLab in a real headless Chromium: the engine of ``test_lab_browser.py``.

Run as a script (``python tests/lab_driver.py REPORT.json [NOTEBOOK ...]``) in a process of its
own, so that Playwright's event loop never shares a process with the test runner. It starts a
JupyterLab server on 127.0.0.1 on a copy of ``notebooks/`` (nothing a run saves touches the
repository; interactive outputs go to the copy's folder), opens each notebook, runs all cells
through the UI and writes what it saw to the report: the prompts, stderr/error outputs, figure
count, page errors, and for notebook 04 (its sliders switched on) whether moving a slider
redrew the figure. Exit status 0 when the report was written, 2 when the browser or the
server could not be started (the report then says why).
"""

import json
import os
import re
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import traceback
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
NOTEBOOKS_DIR = REPO / "notebooks"
CHROMIUM = os.environ.get("AVI_REPRO_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-renderer-backgrounding", "--disable-background-timer-throttling",
                 "--disable-backgrounding-occluded-windows"]
RUN_TIMEOUT_S = 420


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _switch_on_widgets(path):
    nb = json.loads(path.read_text())
    cell = nb["cells"][2]
    src = "".join(cell["source"])
    new = re.sub(r"^interactive = False", "interactive = True ", src, flags=re.M)
    assert new != src, "notebook 04's parameters cell has no `interactive = False` line"
    cell["source"] = new.splitlines(keepends=True)
    path.write_text(json.dumps(nb, indent=1))


_STATE_JS = """() => {
  const nb = document.querySelector('.jp-NotebookPanel:not(.lm-mod-hidden) .jp-Notebook');
  if (!nb) return null;
  const prompts = [...nb.querySelectorAll('.jp-CodeCell .jp-InputPrompt')].map(p => p.textContent.trim());
  const status = document.querySelector('.jp-Notebook-ExecutionIndicator');
  return {prompts,
          busy: status ? status.getAttribute('data-status') : null,
          stderr: [...nb.querySelectorAll('[data-mime-type="application/vnd.jupyter.stderr"]')]
                  .map(e => e.textContent.slice(0, 400)),
          images: nb.querySelectorAll('.jp-RenderedImage img').length,
          sliders: nb.querySelectorAll('.widget-slider, .jupyter-widget-slider').length};
}"""


def _wait_js(page, js, timeout_s, arg=None, what="a condition"):
    """Poll ``js`` (a function of ``arg``) in the page until it is truthy."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if page.evaluate(js, arg):
            return
        page.wait_for_timeout(500)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def _click_select_kernel(page):
    btn = page.locator(".jp-Dialog button", has_text="Select")
    if btn.count():
        btn.first.click()


def _run_all(page):
    """Run All Cells through JupyterLab's command registry; wait until every cell has run and
    the kernel has been idle for three polls; return the notebook's state."""
    _wait_js(page, "() => !!(window.jupyterapp && document.querySelector('.jp-Notebook'))", 60,
             what="JupyterLab to open the notebook")
    page.wait_for_timeout(3000)              # let the kernel session settle
    _click_select_kernel(page)
    page.evaluate("() => { window.jupyterapp.commands.execute('notebook:run-all-cells'); return 1; }")
    t0, started, idle, state = time.monotonic(), False, 0, None
    while time.monotonic() - t0 < RUN_TIMEOUT_S:
        page.wait_for_timeout(1000)
        _click_select_kernel(page)
        state = page.evaluate(_STATE_JS)
        running = any(p.startswith("[*]") for p in state["prompts"])
        started = started or running or any(re.match(r"\[\d+\]", p) for p in state["prompts"])
        idle = idle + 1 if (started and not running and state["busy"] != "busy") else 0
        if idle >= 3:
            return state
    raise AssertionError(f"the notebook did not finish in {RUN_TIMEOUT_S} s; last state: {state}")


def _widget_image(page):
    return page.evaluate("""() => {
      const imgs = [...document.querySelectorAll('.jp-Notebook .widget-output img, .jp-Notebook .jupyter-widgets-output-area img')];
      return imgs.length ? imgs[imgs.length - 1].getAttribute('src') : null; }""")


def _check_sliders(page):
    _wait_js(page, "() => document.querySelectorAll('.jp-Notebook .widget-slider, "
                   ".jp-Notebook .jupyter-widget-slider').length > 0", 60, what="the sliders")
    _wait_js(page, "() => [...document.querySelectorAll('.jp-Notebook .widget-output img, "
                   ".jp-Notebook .jupyter-widgets-output-area img')].length > 0", 120,
             what="the slider cell's figure")
    before = _widget_image(page)
    handle = page.locator(".jp-Notebook .noUi-handle").first
    handle.scroll_into_view_if_needed()
    handle.focus()
    for _ in range(3):
        page.keyboard.press("ArrowRight")
    _wait_js(page, """(before) => { const imgs = [...document.querySelectorAll('.jp-Notebook .widget-output img, .jp-Notebook .jupyter-widgets-output-area img')];
                         return imgs.length > 0 && imgs[imgs.length - 1].getAttribute('src') !== before; }""",
             120, arg=before, what="the figure to redraw after the slider moved")


def start_lab(root):
    """Start JupyterLab on a copy of the notebooks under ``root``; return ``(proc, base, token)``."""
    nbdir = root / "notebooks"
    shutil.copytree(NOTEBOOKS_DIR, nbdir, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
    _switch_on_widgets(nbdir / "04_controller_design.ipynb")
    port, token = _free_port(), secrets.token_hex(16)
    bindir = str(Path(sys.executable).parent)
    env = dict(os.environ, PATH=bindir + os.pathsep + os.environ.get("PATH", ""),
               JUPYTER_PREFER_ENV_PATH="1", AVI_REPRO_INTERACTIVE_OUTPUT=str(root / "out"),
               JUPYTER_CONFIG_DIR=str(root / "config"), JUPYTER_RUNTIME_DIR=str(root / "runtime"))
    env.pop("MPLBACKEND", None)
    cmd = [sys.executable, "-m", "jupyterlab", "--no-browser", "--ServerApp.ip=127.0.0.1",
           f"--ServerApp.port={port}", "--ServerApp.port_retries=0",
           f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={nbdir}",
           "--expose-app-in-browser", "--LabApp.news_url=None",
           "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
    if os.geteuid() == 0:
        cmd.append("--allow-root")
    log = open(root / "server.log", "w")
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=root)
    base = f"http://127.0.0.1:{port}"
    for _ in range(120):
        try:
            urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2)
            return proc, base, token
        except OSError:
            if proc.poll() is not None:
                break
            time.sleep(0.5)
    proc.kill()
    raise RuntimeError("JupyterLab did not start:\n" + (root / "server.log").read_text()[-3000:])


def drive(names, report_path):
    from playwright.sync_api import sync_playwright

    report = {"fatal": None, "notebooks": {}}
    root = Path(tempfile.mkdtemp(prefix="avi-lab-"))
    proc = None
    try:
        if not Path(CHROMIUM).exists():
            raise RuntimeError(f"no Chromium at {CHROMIUM}: `make test` installs Debian's chromium "
                               "package (as root), or set AVI_REPRO_CHROMIUM to a Chromium binary")
        proc, base, token = start_lab(root)
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
            for name in names:
                page = browser.new_page(viewport={"width": 1400, "height": 1000})
                errors = []
                page.on("pageerror", lambda exc: errors.append(str(exc)))
                entry = {"error": None}
                t0 = time.monotonic()
                try:
                    page.goto(f"{base}/lab/tree/{name}?token={token}", wait_until="domcontentloaded")
                    entry.update(_run_all(page))
                    if name.startswith("04_"):
                        _check_sliders(page)
                        entry["slider_redraw"] = True
                except Exception:
                    entry["error"] = traceback.format_exc(limit=3)
                entry["page_errors"] = list(errors)
                entry["seconds"] = round(time.monotonic() - t0, 1)
                report["notebooks"][name] = entry
                page.close()
            browser.close()
    except Exception:
        report["fatal"] = traceback.format_exc(limit=3)
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
        shutil.rmtree(root, ignore_errors=True)
    Path(report_path).write_text(json.dumps(report, indent=1))
    return 2 if report["fatal"] else 0


if __name__ == "__main__":
    names = sys.argv[2:] or sorted(p.name for p in NOTEBOOKS_DIR.glob("[0-9][0-9]_*.ipynb"))
    sys.exit(drive(names, sys.argv[1]))

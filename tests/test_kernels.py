"""Kernels forked from a pre-imported process (avi_helpers.kernels) behave as ordinary kernels:
the same environment, working folder, parent, matplotlib backend and fresh random state; an
interrupted or killed client takes its kernel with it; without a server the kernel spec starts
an ordinary kernel."""

import json
import os
import signal
import subprocess
import sys
import time

import nbformat
import papermill as pm
import pytest

from avi_helpers import reproduce
from avi_helpers.kernels import KERNEL_NAME, SERVER_ENV, KernelServer, main

PROBE = """import os, sys, random, json, matplotlib
import numpy as np
print(json.dumps({"backend": matplotlib.get_backend(), "cwd": os.getcwd(), "probe": os.environ.get("AVI_PROBE"),
                  "parent": get_ipython().kernel.parent.parent_handle if hasattr(get_ipython().kernel, "parent") else None,
                  "path": [p for p in sys.path if p not in ("", os.getcwd())][:3], "pid": os.getpid(), "ppid": os.getppid(),
                  "random": random.random(), "np_random": float(np.random.rand())}))"""


def _probe(tmp_path, kernel_name, tag):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(PROBE)]
    src, out = tmp_path / f"probe_{tag}.ipynb", tmp_path / f"out_{tag}.ipynb"
    nbformat.write(nb, src)
    pm.execute_notebook(str(src), str(out), kernel_name=kernel_name, progress_bar=False, cwd=str(tmp_path))
    (o,) = [o for o in json.loads(out.read_text())["cells"][0]["outputs"] if o.get("name") == "stdout"]
    return json.loads("".join(o["text"]))


@pytest.fixture(scope="module")
def server():
    running = KernelServer.running()
    if running is not None:
        yield running
        return
    with KernelServer() as ks:
        yield ks


def test_a_forked_kernel_sees_what_an_ordinary_one_sees(server, tmp_path, monkeypatch):
    monkeypatch.setenv("AVI_PROBE", "forked-or-not")
    plain = _probe(tmp_path, "python3", "plain")
    a, b = _probe(tmp_path, KERNEL_NAME, "a"), _probe(tmp_path, KERNEL_NAME, "b")
    for k in ("backend", "cwd", "probe", "parent", "path"):
        assert a[k] == plain[k] == b[k], k
    assert plain["probe"] == "forked-or-not" and plain["cwd"] == str(tmp_path) and plain["parent"] == os.getpid()
    assert a["pid"] != b["pid"]                                   # a process per notebook
    assert a["ppid"] == b["ppid"] == server.proc.pid != plain["ppid"]   # forked by the server
    assert a["random"] != b["random"] and a["np_random"] != b["np_random"]   # fresh random states


def test_a_kernel_asked_for_while_the_server_imports_waits_for_it(tmp_path):
    outer = KernelServer.running()
    with KernelServer() as ks:                      # start() returns before the imports are done
        assert KernelServer.running() is ks
        out = _probe(tmp_path, KERNEL_NAME, "early")
        assert out["ppid"] == ks.proc.pid           # forked by it, not an ordinary kernel
        ks.wait_ready(10)
    assert KernelServer.running() is outer          # servers nest: the outer one is current again


def test_a_killed_client_takes_its_kernel_with_it(server, tmp_path):
    cf = tmp_path / "kernel.json"
    from jupyter_client.connect import write_connection_file

    write_connection_file(str(cf))
    env = dict(os.environ, **{SERVER_ENV: str(server.socket_path)})
    client = subprocess.Popen([sys.executable, "-m", "avi_helpers.kernels", "connect", "-f", str(cf)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids = []
    for _ in range(100):
        kids = subprocess.run(["pgrep", "-P", str(server.proc.pid)], capture_output=True, text=True).stdout.split()
        if kids:
            break
        time.sleep(0.1)
    assert kids, "no kernel was forked"
    client.send_signal(signal.SIGKILL)
    client.wait()
    for _ in range(100):
        gone = [k for k in kids if subprocess.run(["kill", "-0", k], capture_output=True).returncode != 0]
        if len(gone) == len(kids):
            break
        time.sleep(0.1)
    assert len(gone) == len(kids), "the forked kernel outlived its client"


def test_without_a_server_the_spec_starts_an_ordinary_kernel(tmp_path, monkeypatch):
    ks = KernelServer()
    ks.dir = str(tmp_path)                      # the spec, pointing at a socket nobody listens on
    ks.kernelspec_dir()
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "share"))
    out = _probe(tmp_path, KERNEL_NAME, "fallback")
    assert out["backend"].endswith("backend_inline") and out["cwd"] == str(tmp_path)


def test_bad_arguments_are_named(capsys, tmp_path):
    assert main(["serve"]) == 2 and "usage" in capsys.readouterr().err
    with pytest.raises(ValueError, match="kernels must be 'preimported' or 'plain'"):
        reproduce.run(["01"], output_dir=tmp_path, kernels="forked", log=lambda *a: None)

"""Notebook kernels forked from a process that has imported the scientific stack once.

A fresh IPython kernel spends about 2 s importing numpy, scipy, python-control, matplotlib
and IPython itself before a notebook's first cell has done anything; a run of many notebooks
(``make reproduce``, the tests) pays that for every notebook. :class:`KernelServer` starts one
process that imports them (:data:`PRELOAD`) and then forks a kernel for each notebook: every
notebook still runs in a process of its own, from an empty namespace, with the environment
and working folder its kernel manager gives it; only the imports are done already.

The kernel spec :data:`KERNEL_NAME` (written by :meth:`KernelServer.kernelspec_dir`) starts
``python -m avi_helpers.kernels connect -f <connection file>``: a small process that hands its
arguments, environment, working folder and standard streams to the server, forwards interrupt
and termination signals to the forked kernel and exits with its exit status. When no server
answers, it becomes an ordinary kernel (``ipykernel_launcher``), so the spec always works.

Differences from an ordinary kernel that a notebook could see: the modules of
:data:`PRELOAD` are imported before the notebook's environment is set (they read nothing of
it), and every forked kernel starts with the server's hash seed and ``random`` state (the
notebooks seed their random numbers themselves).
"""

import importlib
import json
import os
import selectors
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

__all__ = ["PRELOAD", "KERNEL_NAME", "SERVER_ENV", "SERVER_PID_ENV", "KernelServer", "serve", "connect", "main"]

#: Modules the server imports before it forks kernels: none of them hooks into a running
#: kernel when imported (``matplotlib_inline``'s backend and ``ipywidgets`` do, so they are
#: imported by the kernel itself, as in an ordinary one).
PRELOAD = ("numpy", "scipy.linalg", "scipy.signal", "scipy.sparse.linalg", "scipy.optimize",
           "scipy.integrate", "scipy.io", "control", "slycot", "matplotlib", "matplotlib.pyplot",
           "IPython", "IPython.display", "ipykernel.kernelapp", "ipykernel.ipkernel")
#: Name of the kernel spec whose kernels are forked from a :class:`KernelServer`.
KERNEL_NAME = "avi-preimported"
#: Environment variable holding the server's socket path (set in the kernel spec).
SERVER_ENV = "AVI_REPRO_KERNEL_SERVER"
#: Environment variable holding the server's process id (set in the kernel spec): a kernel
#: that starts before the server has finished its imports waits for it while it is alive.
SERVER_PID_ENV = "AVI_REPRO_KERNEL_SERVER_PID"

_HEADER = struct.Struct(">Q")


def _send(sock, obj, fds=()):
    data = json.dumps(obj).encode()
    msg = _HEADER.pack(len(data)) + data
    if fds:
        socket.send_fds(sock, [msg], list(fds))
    else:
        sock.sendall(msg)


def _recv(sock, maxfds=0):
    """One message (and up to ``maxfds`` file descriptors sent with it); None at end of file."""
    if maxfds:
        buf, fds, _, _ = socket.recv_fds(sock, 1 << 16, maxfds)
    else:
        buf, fds = sock.recv(1 << 16), []
    if not buf:
        return None, fds
    while len(buf) < _HEADER.size:
        more = sock.recv(1 << 16)
        if not more:
            return None, fds
        buf += more
    (n,) = _HEADER.unpack(buf[:_HEADER.size])
    buf = buf[_HEADER.size:]
    while len(buf) < n:
        more = sock.recv(1 << 16)
        if not more:
            return None, fds
        buf += more
    return json.loads(buf[:n]), fds


# --- the server --------------------------------------------------------------------------------

def serve(path, preload=PRELOAD):
    """Import ``preload``, listen on the Unix socket ``path`` and fork a kernel for every
    connection (runs until terminated). Prints ``ready`` once it listens."""
    for name in preload:
        importlib.import_module(name)
    if sys.path and sys.path[0] in ("", os.getcwd()):
        del sys.path[0]                      # as ipykernel_launcher does: the kernel adds its own
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    tmp = f"{path}.{os.getpid()}"
    listener.bind(tmp)
    listener.listen(64)
    os.replace(tmp, str(path))               # the socket's path exists once it accepts connections
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(0))
    print("ready", flush=True)
    sel = selectors.DefaultSelector()
    sel.register(listener, selectors.EVENT_READ)
    children = {}                            # pid -> connection to its client
    try:
        while True:
            for key, _ in sel.select(timeout=0.05):
                conn, _ = listener.accept()
                req, fds = _recv(conn, maxfds=3)
                if req is None or len(fds) != 3:
                    for fd in fds:
                        os.close(fd)
                    conn.close()
                    continue
                pid = os.fork()
                if pid == 0:
                    sel.close()
                    listener.close()
                    for other in children.values():
                        other.close()
                    _child(conn, req, fds)   # never returns
                for fd in fds:
                    os.close(fd)
                children[pid] = conn
                _send(conn, {"pid": pid})
            while children:
                pid, status = os.waitpid(-1, os.WNOHANG)
                if pid == 0:
                    break
                conn = children.pop(pid, None)
                if conn is not None:
                    try:
                        _send(conn, {"exit": os.waitstatus_to_exitcode(status)})
                    except OSError:
                        pass
                    conn.close()
    finally:
        for pid in children:
            try:
                os.kill(pid, signal.SIGTERM)
            except OSError:
                pass


def _child(conn, req, fds):
    """In the forked process: become the kernel described by ``req``; never returns."""
    code = 1
    try:
        for target, fd in zip((0, 1, 2), fds):
            os.dup2(fd, target)
            os.close(fd)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        os.environ.clear()
        os.environ.update(req["env"])
        os.chdir(req["cwd"])
        args = list(req["args"])
        # what an ordinary kernel reads from its environment when these modules are imported:
        # the parent to watch (a trait default of IPKernelApp) and matplotlib's backend (which
        # the kernel sets to the inline one unless MPLBACKEND says otherwise)
        if os.environ.get("JPY_PARENT_PID"):
            args.append(f"--IPKernelApp.parent_handle={int(os.environ['JPY_PARENT_PID'])}")
        os.environ.setdefault("MPLBACKEND", "module://matplotlib_inline.backend_inline")
        if "matplotlib" in sys.modules:
            sys.modules["matplotlib"].rcParams["backend"] = os.environ["MPLBACKEND"]
        sys.argv = ["ipykernel_launcher"] + args
        import random

        random.seed()                         # fresh entropy, as a new process would have
        if "numpy.random" in sys.modules:
            sys.modules["numpy.random"].seed()

        def watch():                          # the client went away (killed): so does the kernel
            while True:
                try:
                    if not conn.recv(1 << 12):
                        break
                except OSError:
                    break
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
        from ipykernel.kernelapp import IPKernelApp

        IPKernelApp.launch_instance(argv=args)
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:
        import traceback

        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


class KernelServer:
    """A running kernel server and its kernel spec; a context manager.

    ``with KernelServer() as ks:`` starts the server (its imports take about 1 s, while the
    caller goes on: a kernel asked for meanwhile waits for it), sets ``JUPYTER_PATH`` so that
    kernel managers find the spec :data:`KERNEL_NAME`, and stops the server and restores the
    environment on exit. Pass ``kernel_name=ks.kernel_name`` to papermill, or
    ``--nbval-kernel-name`` to nbval.
    """

    kernel_name = KERNEL_NAME
    _running = None

    @classmethod
    def running(cls):
        """The server started in this process and not stopped yet, or None."""
        return cls._running

    def __init__(self, startup_timeout=60.0):
        self.startup_timeout = startup_timeout
        self.dir = None
        self.proc = None
        self._saved_path = None

    @property
    def socket_path(self):
        return Path(self.dir) / "server.sock"

    def start(self):
        """Start the server process and write the kernel spec; returns at once."""
        self.dir = tempfile.mkdtemp(prefix="avi-kernels-")
        self.proc = subprocess.Popen([sys.executable, "-m", "avi_helpers.kernels", "serve", str(self.socket_path)],
                                     stdout=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)
        self.kernelspec_dir()
        self._saved_path = os.environ.get("JUPYTER_PATH")
        os.environ["JUPYTER_PATH"] = os.pathsep.join(p for p in (str(Path(self.dir) / "share"), self._saved_path) if p)
        self._previous, KernelServer._running = KernelServer._running, self
        return self

    def kernelspec_dir(self):
        """Write the kernel spec that connects to this server; return its folder."""
        spec = Path(self.dir) / "share" / "kernels" / KERNEL_NAME
        spec.mkdir(parents=True, exist_ok=True)
        (spec / "kernel.json").write_text(json.dumps({
            "argv": [sys.executable, "-m", "avi_helpers.kernels", "connect", "-f", "{connection_file}"],
            "display_name": "Python 3 (pre-imported)", "language": "python",
            "env": {SERVER_ENV: str(self.socket_path),
                    **({SERVER_PID_ENV: str(self.proc.pid)} if self.proc is not None else {})},
            "metadata": {"debugger": True}}, indent=1))
        return spec

    def wait_ready(self, timeout=None):
        """Wait until the server accepts connections; RuntimeError if it died or timed out."""
        line = _readline_with_timeout(self.proc.stdout, self.startup_timeout if timeout is None else timeout)
        if line.strip() != "ready":
            raise RuntimeError(f"the kernel server did not start (said {line!r}, exit status {self.proc.poll()})")
        return self

    def stop(self):
        if KernelServer._running is self:
            KernelServer._running = getattr(self, "_previous", None)
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self._saved_path is not None:
            os.environ["JUPYTER_PATH"] = self._saved_path
        elif self.proc is not None:
            os.environ.pop("JUPYTER_PATH", None)
        self.proc = None
        if self.dir is not None:
            import shutil

            shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def _readline_with_timeout(stream, timeout):
    out = []
    t = threading.Thread(target=lambda: out.append(stream.readline()), daemon=True)
    t.start()
    t.join(timeout)
    return out[0] if out else ""


# --- the client (the kernel spec's command) ----------------------------------------------------

def connect(args):
    """Hand ``args`` (``-f <connection file>`` ...) to the server named by :data:`SERVER_ENV`
    and wait for the forked kernel; without a server, become an ordinary kernel."""
    path = os.environ.get(SERVER_ENV)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        if not path:
            raise OSError("no server")
        _connect_waiting(sock, path, os.environ.get(SERVER_PID_ENV))
        _send(sock, {"args": list(args), "env": dict(os.environ), "cwd": os.getcwd()}, fds=(0, 1, 2))
        msg, _ = _recv(sock)
        if msg is None or "pid" not in msg:
            raise OSError("the server did not fork a kernel")
    except OSError:
        sock.close()
        os.execv(sys.executable, [sys.executable, "-m", "ipykernel_launcher", *args])
    pid = msg["pid"]

    def forward(signum, frame):
        try:
            os.kill(pid, signum)
        except OSError:
            pass

    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1, signal.SIGUSR2):
        signal.signal(s, forward)
    while True:
        try:
            msg, _ = _recv(sock)
        except InterruptedError:
            continue
        if msg is None:                       # the server went away: so does its kernel
            forward(signal.SIGTERM, None)
            return 1
        if "exit" in msg:
            return msg["exit"]


def _alive(pid):
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True


def _connect_waiting(sock, path, server_pid, timeout=60.0):
    """Connect to ``path``, waiting (up to ``timeout`` s) while the server is still importing."""
    import time

    deadline = time.monotonic() + timeout
    while True:
        try:
            sock.connect(path)
            return
        except (FileNotFoundError, ConnectionRefusedError):
            if not server_pid or not _alive(int(server_pid)) or time.monotonic() > deadline:
                raise
            time.sleep(0.02)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["serve"] and len(argv) == 2:
        serve(argv[1])
        return 0
    if argv[:1] == ["connect"]:
        return connect(argv[1:])
    print("usage: python -m avi_helpers.kernels serve SOCKET | connect -f CONNECTION_FILE", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())

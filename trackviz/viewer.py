"""Live viewers for a run: ``--serve`` (web viewer on 127.0.0.1) and ``--spawn`` (native window).

Both start the ``rerun`` CLI that ships with rerun-sdk as a child process and tee the recording to
it over gRPC (the file is written as well). ``--serve`` uses the CLI rather than
``rr.serve_grpc``/``rr.serve_web_viewer`` because those bind 0.0.0.0; the CLI takes
``--bind 127.0.0.1``.

A saved file (``trackviz view`` without a display, the browser tests, ``scripts/open_time.py``) is served
over plain HTTP (:class:`FileServer`, 127.0.0.1, in this process) to the web viewer of a ``rerun --serve-web``
started without a file, and the page is opened on ``?url=http://127.0.0.1:<port>/<name>.rrd``: the viewer
in the browser reads the file itself. ``rerun --serve-web FILE`` (:func:`serve_file_command`, what
``trackviz view --dry-run`` prints) serves it over its gRPC proxy instead, and in rerun 0.41 that server keeps
a core busy for as long as it runs once the file is read (a loop polling the finished file's closed channel,
``re_grpc_server::spawn_from_rx_set``: 0.66 of a core with no browser connected), which on a 2-core machine
the browser, drawing in software, has to share.

The viewer runs in its own session (a Ctrl-C at the terminal is handled by trackviz, which stops it) and
dies with trackviz however trackviz ends (:func:`trackviz.signals.die_with_parent`).
"""

from __future__ import annotations

import http.server
import importlib.util
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import quote, unquote

from .signals import die_with_parent, wait_for_stop


class ViewerError(RuntimeError):
    """The viewer could not be started (one-line message)."""


def rerun_executable() -> str:
    """The ``rerun`` binary of the installed rerun-sdk (not the Python wrapper script)."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        exe = Path(spec.origin).parent / "rerun"
        if exe.exists():
            return str(exe)
    found = shutil.which("rerun")
    if found is None:
        raise ViewerError("cannot find the rerun viewer executable (is rerun-sdk installed in this environment?)")
    return found


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_command(path: str | Path) -> list[str]:
    """The native viewer on a saved ``.rrd``, by the absolute path of the rerun-sdk's own binary."""
    return [rerun_executable(), str(Path(path).resolve())]


def serve_file_command(path: str | Path, web_port: int = 9090, grpc_port: int = 9876) -> list[str]:
    """The web viewer serving a saved ``.rrd`` on 127.0.0.1 only."""
    return [rerun_executable(), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web_port),
            "--port", str(grpc_port), str(Path(path).resolve())]


def view_hint(path: str | Path) -> str:
    """A command that opens ``path`` from any shell, whether or not the venv is activated."""
    exe = Path(sys.executable).with_name("trackviz")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "trackviz"]
    return shlex.join([*cmd, "view", str(Path(path).absolute())])  # runs from any folder too


def _wait_for_port(port: int, proc: subprocess.Popen, timeout: float = 20.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if proc.poll() is not None:
            raise ViewerError(f"the rerun viewer exited with code {proc.returncode} before listening on {port}")
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise ViewerError(f"the rerun viewer did not listen on 127.0.0.1:{port} within {timeout:g} s")


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) != 0


class FileServer:
    """One file over HTTP on 127.0.0.1 (a thread of this process): ``GET /<name>`` sends it (read when asked:
    a file recorded again is sent new), anything else is 404. ``origin``: the page allowed to read it (the web
    viewer's, a different port, so a cross-origin fetch; the same page as ``localhost`` too). ``port`` 0: any
    free port (:attr:`url`)."""

    def __init__(self, path: str | Path, origin: str, port: int = 0) -> None:
        self.path = Path(path).resolve()
        name = "/" + quote(self.path.name)
        file, origins = self.path, (origin, origin.replace("//127.0.0.1:", "//localhost:", 1))

        class Handler(http.server.BaseHTTPRequestHandler):
            def _head(self) -> bool:
                if unquote(self.path.split("?", 1)[0]) != unquote(name) or not file.is_file():
                    self.send_error(404)
                    return False
                self.send_response(200)
                self.send_header("Content-Type", "application/octet-stream")
                self.send_header("Content-Length", str(file.stat().st_size))
                asked = self.headers.get("Origin")
                self.send_header("Access-Control-Allow-Origin", asked if asked in origins else origins[0])
                self.send_header("Cache-Control", "no-cache")  # (a file recorded again under the same name)
                self.end_headers()
                return True

            def do_HEAD(self) -> None:
                self._head()

            def do_GET(self) -> None:
                if self._head():
                    with open(file, "rb") as f:
                        shutil.copyfileobj(f, self.wfile, 1 << 20)

            def log_message(self, *args) -> None:  # (no line per request on stderr)
                pass

        try:
            self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", port), Handler)
        except OSError as err:
            raise ViewerError(f"cannot serve {self.path.name} on 127.0.0.1:{port} ({err.strerror or err})") from None
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}{name}"
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="trackviz-file-server", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self._thread.join(timeout=5)


class Viewer:
    """A ``rerun`` child process; ``grpc_url`` is where to send data, ``web_url`` (serve only) to open."""

    def __init__(self, proc: subprocess.Popen, grpc_url: str, web_url: str | None,
                 files: FileServer | None = None) -> None:
        self.proc, self.grpc_url, self.web_url = proc, grpc_url, web_url
        self.files = files  #: the saved file's HTTP server (:meth:`serve_file`)

    @classmethod
    def serve(cls, web_port: int = 9090, grpc_port: int = 9876, memory_limit: str = "1GiB") -> Viewer:
        for p in (web_port, grpc_port):
            if not _port_free(p):
                raise ViewerError(f"port {p} on 127.0.0.1 is in use (choose another with --web-port / --grpc-port)")
        cmd = [rerun_executable(), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web_port),
               "--port", str(grpc_port), "--server-memory-limit", memory_limit]
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True, preexec_fn=die_with_parent)
        grpc = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        try:
            _wait_for_port(grpc_port, proc)
            _wait_for_port(web_port, proc)
        except BaseException:  # also Ctrl-C / SIGTERM during the wait: never leave the viewer behind
            cls(proc, grpc, None).stop()
            raise
        return cls(proc, grpc, f"http://127.0.0.1:{web_port}/?url={quote(grpc, safe='')}")

    @classmethod
    def spawn(cls, grpc_port: int = 9876) -> Viewer:
        if not has_display():
            raise ViewerError("--spawn needs a display (DISPLAY / WAYLAND_DISPLAY unset): use --serve instead")
        grpc = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        if not _port_free(grpc_port):  # a viewer is already running there: reuse it
            return cls(None, grpc, None)  # type: ignore[arg-type]
        proc = subprocess.Popen([rerun_executable(), "--port", str(grpc_port)], stdin=subprocess.DEVNULL,
                                start_new_session=True, preexec_fn=die_with_parent)
        try:
            _wait_for_port(grpc_port, proc)
        except BaseException:
            cls(proc, grpc, None).stop()
            raise
        return cls(proc, grpc, None)

    @classmethod
    def serve_file(cls, path: str | Path, web_port: int = 9090, grpc_port: int = 9876, *,
                   via: str = "http") -> Viewer:
        """Serve a saved ``.rrd`` in the web viewer on 127.0.0.1; ``web_url`` is the page to open. ``via="http"``:
        the viewer (``rerun --serve-web`` without a file) and the file over HTTP (:class:`FileServer`, any free
        port), which the page reads; ``via="grpc"``: ``rerun --serve-web FILE`` (:func:`serve_file_command`), the
        file through its gRPC proxy, whose server keeps a core busy (see the module's doc)."""
        if via not in ("http", "grpc"):
            raise ValueError(f"via must be 'http' or 'grpc', got {via!r}")
        if via == "http":
            if not Path(path).is_file():
                raise ViewerError(f"no such file: {path}")
            viewer = cls.serve(web_port=web_port, grpc_port=grpc_port)
            try:
                files = FileServer(path, origin=f"http://127.0.0.1:{web_port}")
            except BaseException:
                viewer.stop()
                raise
            viewer.files = files
            viewer.web_url = f"http://127.0.0.1:{web_port}/?url={quote(files.url, safe='')}"
            return viewer
        for p in (web_port, grpc_port):
            if not _port_free(p):
                raise ViewerError(f"port {p} on 127.0.0.1 is in use (choose another with --web-port / --grpc-port)")
        proc = subprocess.Popen(serve_file_command(path, web_port, grpc_port), stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                                preexec_fn=die_with_parent)
        grpc = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        try:
            _wait_for_port(grpc_port, proc)
            _wait_for_port(web_port, proc)
        except BaseException:
            cls(proc, grpc, None).stop()
            raise
        return cls(proc, grpc, f"http://127.0.0.1:{web_port}/?url={quote(grpc, safe='')}")

    def wait(self) -> None:
        """Block until the viewer exits or Ctrl-C."""
        if self.proc is None:
            return
        try:
            wait_for_stop(lambda: self.proc.poll() is not None)
        except KeyboardInterrupt:
            pass

    def stop(self) -> None:
        if self.files is not None:
            self.files.stop()
            self.files = None
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)

"""A saved recording served to the web viewer over HTTP (trackviz.viewer.FileServer, Viewer.serve_file): the
file's bytes to the viewer's page only, on 127.0.0.1, nothing else; the viewer's own page next to it."""

from __future__ import annotations

import urllib.error
import urllib.request
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import pytest

from trackviz.viewer import FileServer, Viewer, ViewerError
from trackviz.webshot import free_port

ORIGIN = "http://127.0.0.1:9"  #: the page allowed to read the file (any origin string: it is only sent back)


def _get(url: str, origin: str | None = None) -> tuple[int, bytes, dict[str, str]]:
    req = urllib.request.Request(url, headers={"Origin": origin} if origin else {})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as err:
        return err.code, b"", dict(err.headers)


def test_file_server_sends_the_file_as_it_is_now_to_the_viewer_page_only(tmp_path):
    f = tmp_path / "a run.rrd"
    f.write_bytes(b"first version")
    srv = FileServer(f, origin=ORIGIN)
    try:
        assert urlsplit(srv.url).hostname == "127.0.0.1"
        status, body, headers = _get(srv.url)
        assert status == 200 and body == b"first version"
        assert headers["Access-Control-Allow-Origin"] == ORIGIN
        assert int(headers["Content-Length"]) == len(body)
        f.write_bytes(b"recorded again, longer")  # the same name written again: the new bytes
        assert _get(srv.url)[1] == b"recorded again, longer"
        base = srv.url.rsplit("/", 1)[0]
        for other in ("/", "/other.rrd", "/..%2Fsecret"):
            assert _get(base + other)[0] == 404
        f.unlink()
        assert _get(srv.url)[0] == 404
    finally:
        srv.stop()


def test_file_server_port_in_use_is_a_viewer_error(tmp_path):
    f = tmp_path / "x.rrd"
    f.write_bytes(b"x")
    first = FileServer(f, origin=ORIGIN)
    try:
        port = int(urlsplit(first.url).port)
        with pytest.raises(ViewerError, match=f"127.0.0.1:{port}"):
            FileServer(f, origin=ORIGIN, port=port)
    finally:
        first.stop()


def test_serve_file_opens_the_viewer_on_the_file_url_and_stops_both(tmp_path):
    f = tmp_path / "run.rrd"
    f.write_bytes(b"bytes of a recording")
    web = free_port()
    v = Viewer.serve_file(f, web_port=web, grpc_port=free_port())
    try:
        q = parse_qs(urlsplit(v.web_url).query)
        file_url = q["url"][0]
        assert v.web_url.startswith(f"http://127.0.0.1:{web}/?url=")
        status, body, headers = _get(file_url)
        assert (status, body) == (200, b"bytes of a recording")
        assert headers["Access-Control-Allow-Origin"] == f"http://127.0.0.1:{web}"
        for page in (f"http://localhost:{web}", "http://evil.example.com"):  # the same page by name; another
            allowed = _get(file_url, origin=page)[2]["Access-Control-Allow-Origin"]
            assert allowed == (page if "localhost" in page else f"http://127.0.0.1:{web}")
        assert _get(f"http://127.0.0.1:{web}/")[0] == 200  # the viewer's page
    finally:
        v.stop()
    assert v.proc.poll() is not None
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(file_url, timeout=5)


def test_serve_file_of_a_missing_file_is_a_viewer_error(tmp_path):
    with pytest.raises(ViewerError, match="no such file"):
        Viewer.serve_file(Path(tmp_path / "none.rrd"), web_port=free_port(), grpc_port=free_port())
    with pytest.raises(ValueError, match="via"):
        Viewer.serve_file(tmp_path / "none.rrd", via="ftp")

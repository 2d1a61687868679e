"""Who may drive the panel: only pages the panel served itself, on an address this machine has.

* :func:`check_bindable` fails within a second, with one line, for a host that does not resolve
  or is not an address of this machine (viser would otherwise retry in its thread and the caller
  would wait for ever).
* :func:`own_origin_only` installs a websocket handshake check while the viser server starts:
  a browser sends the page's ``Origin`` with every websocket handshake, and only the panel's own
  (``http://127.0.0.1:<port>``, ``http://localhost:<port>``, or the host it was started on) is
  accepted; any other site gets HTTP 403 and no connection, so a page open in the same browser
  cannot change values, start runs or save. A client that sends no ``Origin`` is not a browser
  page (browsers always send it) and is let through.
* Beyond loopback (``--host`` other than 127.0.0.1, ::1 or localhost) anyone on the network could
  connect without an Origin, so the panel also needs a secret: :func:`new_token` makes a random one,
  the printed URL carries it (``?token=...``), and every HTTP request and websocket handshake must
  present it, in the URL or in the cookie the panel sets on the first page it serves with the token
  (``HttpOnly``, ``SameSite=Strict``: another site's page cannot send it). Without it: HTTP 403.
"""

from __future__ import annotations

import errno
import hmac
import http
import ipaddress
import secrets
import socket
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import websockets.asyncio.server as ws_server

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
TOKEN_COOKIE = "trackviz_token"


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only (127.0.0.0/8, ::1, localhost)."""
    name = host.strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A random secret for the panel's URL (128 bits)."""
    return secrets.token_urlsafe(16)


def presented_token(request: object) -> tuple[str | None, bool]:
    """The token a request presents, and whether it came in the URL (``?token=``) rather than the cookie."""
    from urllib.parse import parse_qs, urlsplit

    query = parse_qs(urlsplit(request.path).query)  # type: ignore[attr-defined]
    if query.get("token"):
        return query["token"][0], True
    for part in request.headers.get("Cookie", "").split(";"):  # type: ignore[attr-defined]
        name, _, value = part.strip().partition("=")
        if name == TOKEN_COOKIE:
            return value, False
    return None, False


def token_check(token: str | None) -> tuple[Callable, Callable]:
    """websockets ``process_request`` and ``process_response`` hooks: every request (HTTP or a websocket
    handshake) without ``token`` gets 403; a page requested with it in the URL sets the cookie.
    ``token=None``: no check."""

    def valid(request: object) -> tuple[bool, bool]:
        got, in_url = presented_token(request)
        return got is not None and hmac.compare_digest(got.encode(), str(token).encode()), in_url

    def check(connection: ws_server.ServerConnection, request: object) -> object:
        if token is None or valid(request)[0]:
            return None
        return connection.respond(http.HTTPStatus.FORBIDDEN, "trackviz panel: open the URL with the token that "
                                  "`trackviz serve` printed\n")

    def respond(connection: ws_server.ServerConnection, request: object, response: object) -> None:
        if token is not None and all(valid(request)):
            response.headers["Set-Cookie"] = (  # type: ignore[attr-defined]
                f"{TOKEN_COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/")

    return check, respond


def check_bindable(host: str, port: int) -> None:
    """A ``ValueError`` naming ``host``/``port`` unless a TCP server can listen there (a port in
    use is left to viser, which takes the next free one and reports it)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as err:
        raise ValueError(f"serve --host {host!r}: not a valid host name or address ({err})") from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as err:
            if err.errno == errno.EADDRINUSE:
                return
            raise ValueError(f"serve --host {host!r}: cannot listen there ({err.strerror}); "
                             "use an address of this machine, e.g. 127.0.0.1") from None


def allowed_origins(host: str, port: int) -> set[str]:
    names = set(LOOPBACK_NAMES) | {host if ":" not in host else f"[{host}]"}
    return {f"{scheme}://{name}:{port}" for name in names for scheme in ("http", "https")}


def origin_check(host: str) -> Callable:
    """A websockets ``process_request`` hook refusing handshakes from other origins."""

    def check(connection: ws_server.ServerConnection, request: object) -> object:
        headers = request.headers  # type: ignore[attr-defined]
        if headers.get("Upgrade", "").lower() != "websocket":
            return None
        origin = headers.get("Origin")
        port = connection.local_address[1]
        if origin is None or origin in allowed_origins(host, port):
            return None
        return connection.respond(http.HTTPStatus.FORBIDDEN, "trackviz panel: this origin may not connect\n")

    return check


@contextmanager
def own_origin_only(host: str, token: str | None = None) -> Iterator[None]:
    """While the block runs (construct the ``viser.ViserServer`` in it), websocket servers started
    through ``websockets.asyncio.server.serve`` refuse foreign origins, and without ``token`` (if
    given) any request, before viser's own request handler runs. viser 1.1 has no hook of its own for this."""
    original = ws_server.serve
    check = origin_check(host)
    secret, set_cookie = token_check(token)

    def serve(*args: object, process_request: Callable | None = None, process_response: Callable | None = None,
              **kwargs: object) -> object:
        def guarded(connection: ws_server.ServerConnection, request: object) -> object:
            refused = secret(connection, request) or check(connection, request)
            if refused is not None:
                return refused
            return process_request(connection, request) if process_request is not None else None

        def answered(connection: ws_server.ServerConnection, request: object, response: object) -> object:
            set_cookie(connection, request, response)
            return process_response(connection, request, response) if process_response is not None else None

        return original(*args, process_request=guarded, process_response=answered,  # type: ignore[arg-type]
                        **kwargs)

    ws_server.serve = serve  # type: ignore[assignment]
    try:
        yield
    finally:
        ws_server.serve = original  # type: ignore[assignment]

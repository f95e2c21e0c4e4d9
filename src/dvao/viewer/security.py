"""The viewer's request checks (docs/viewer.md, "Security"): the ``Host`` header, the token off
loopback, the origin of state-changing requests (:class:`Guard`), the headers of every reply
(:data:`COMMON_HEADERS`) and error messages fit for a reply (:func:`clean_message`).

Security (see docs/viewer.md, "Security"):

* binds to 127.0.0.1 by default (``::1`` and other addresses work too); off loopback every API
  call needs a per-start random token (``?token=``, the ``X-Dvao-Token`` header or the cookie the
  page sets when it is opened with the token), as Jupyter does;
* the ``Host`` header must name this server (DNS rebinding): on loopback 127.0.0.1, localhost or
  ::1, elsewhere an IP address, localhost or a name given with ``--allow-host``;
* a state-changing request (any method but GET, HEAD, OPTIONS) needs the ``X-Dvao-Client`` header
  and, from a browser, an ``Origin`` equal to the server's own origin (scheme, host and port), or
  without ``Origin`` a ``Sec-Fetch-Site`` of ``same-origin`` or ``none``; no CORS is ever granted;
* a reply to a request whose body was not read to its end closes the connection, so a body can
  never be parsed as a second request (h11 frames the body; the close makes sure);
* a request that carries both ``Content-Length`` and ``Transfer-Encoding`` is refused (400) and
  its connection closed, its body unread (RFC 9112 §6.1);
* bodies are bounded (``MAX_JSON``, ``max_upload``; 413 names the size sent), JSON is validated
  against ``protocol.schema.json`` (too deep → 400); error messages are short and never show the
  server's temporary paths;
* idle connections (no complete request head within ``idle_timeout``, also between keep-alive
  requests and between body chunks) are closed, and at most ``max_connections`` are open at once:
  a new one beyond closes the connection idle longest, and only when every one is busy with a
  request is it answered 503;
* serves only the files of its own ``static/`` folder (by exact name, no directory listing) and
  the volume the user opened; every reply has ``Cache-Control: no-store``, ``nosniff`` and a CSP
  with ``frame-ancestors 'none'``.
"""

from __future__ import annotations

import hmac
import ipaddress
import re
import tempfile
from urllib.parse import urlsplit

from starlette.requests import Request

from dvao.viewer.protocol import ProtocolError

MAX_ERROR = 300
"""Longest error message in a reply (characters)."""
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
LOOPBACK_NAMES = frozenset({"127.0.0.1", "localhost", "::1"})
CSP = (
    "default-src 'self'; img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'; "
    "frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
)
COMMON_HEADERS = {
    "Cache-Control": "no-store",
    "X-Content-Type-Options": "nosniff",
    "Content-Security-Policy": CSP,
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
    "Cross-Origin-Resource-Policy": "same-origin",
}
_TEMP_PATH = re.compile(re.escape(tempfile.gettempdir()) + r"[/\\][^\s'\":,;)]*")


class Guard:
    """The checks every request passes before routing, for one server: its loopback-ness, its
    token (None on loopback unless given), the extra host names it answers to and the name of
    its token cookie."""

    def __init__(
        self, loopback: bool, token: str | None, allow_hosts: frozenset[str], cookie: str
    ) -> None:
        self.loopback = loopback
        self.token = token
        self.allow_hosts = allow_hosts
        self.cookie = cookie

    def host_allowed(self, name: str) -> bool:
        name = name.lower().rstrip(".")
        if name in self.allow_hosts:
            return True
        if self.loopback:
            return name in LOOPBACK_NAMES
        if name == "localhost":
            return True
        try:
            ipaddress.ip_address(name)
        except ValueError:
            return False
        return True

    def token_ok(self, request: Request) -> bool:
        given = (
            request.headers.get("x-dvao-token")
            or request.query_params.get("token")
            or request.cookies.get(self.cookie)
        )
        return given is not None and hmac.compare_digest(
            given.encode("utf-8"), str(self.token).encode("utf-8")
        )

    def check(self, request: Request) -> None:
        """The checks every request passes before routing; a refusal raises ProtocolError(403)."""
        host, port = split_host(request.headers.get("host", ""))
        if port < 0:  # "127.0.0.1:8780@evil.example": a name the browser did not address
            raise ProtocolError(403, "the Host header is not a host and port")
        if not self.host_allowed(host):
            names = "127.0.0.1, localhost or ::1" if self.loopback else "an IP address, localhost"
            raise ProtocolError(
                403,
                f"requests must address this server as {names}"
                + ("" if self.loopback else " or a name given with --allow-host"),
            )
        path = request.url.path
        if self.token and path.startswith("/api/") and not self.token_ok(request):
            raise ProtocolError(
                403, "this server needs its token: open the address dvao view printed (…?token=…)"
            )
        if request.headers.get("sec-fetch-site") == "cross-site":
            # a page of another site, also for reads (a long-poll, a volume): the browser would
            # only hide the answer, the server need not compute it
            raise ProtocolError(403, "requests from another origin (cross-site) are refused")
        if request.method in SAFE_METHODS:
            return
        origin = request.headers.get("origin")
        if origin is not None:
            if not same_origin(origin, host, port):
                raise ProtocolError(403, f"requests from origin {origin[:100]!r} are refused")
        else:
            site = request.headers.get("sec-fetch-site")
            if site is not None and site not in ("same-origin", "none"):
                raise ProtocolError(403, f"requests from another origin ({site[:30]}) are refused")
        if not request.headers.get("x-dvao-client"):
            raise ProtocolError(
                403, f"{request.method[:20]} requests need the X-Dvao-Client header"
            )


def split_host(value: str) -> tuple[str, int]:
    """A Host header → (name without brackets, port; 80 when absent)."""
    value = value.strip()
    if value.startswith("["):
        name, _, rest = value[1:].partition("]")
        port = rest[1:] if rest.startswith(":") else ""
    elif value.count(":") == 1:
        name, port = value.split(":")
    else:
        name, port = value, ""
    try:
        number = int(port) if port else 80
    except ValueError:
        number = -1
    return name.lower(), number


def same_origin(origin: str, host: str, port: int) -> bool:
    """Whether ``Origin`` is ``http://host:port`` (the origin the browser addressed)."""
    try:
        parts = urlsplit(origin)
        origin_port = parts.port or 80
    except ValueError:
        return False
    return (
        parts.scheme == "http"
        and (parts.hostname or "").lower() == host
        and origin_port == port
        and not parts.path.strip("/")
        and not parts.username
    )


def clean_message(message: str, filename: str = "") -> str:
    """An error message fit for a reply: no server temporary paths, at most ``MAX_ERROR`` long."""
    shown = filename or "the uploaded file"
    message = _TEMP_PATH.sub(lambda _: shown, message)
    if filename:
        message = re.sub(
            r"\b(upload|tf)\.[A-Za-z0-9.]*[A-Za-z0-9]\b", lambda _: filename, message, count=1
        )
    if len(message) > MAX_ERROR:
        message = message[: MAX_ERROR - 1] + "…"
    return message


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False

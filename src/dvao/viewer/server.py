"""HTTP server of ``dvao view``: routes requests to the session, the protocol and the AO jobs.

Built on uvicorn (its h11 HTTP/1.1 implementation: framing, keep-alive, pipelining, HEAD) with
Starlette's request and response types; the route handlers are plain functions run on Starlette's
thread pool, because the session and the AO jobs are synchronous. ``serve_in_thread`` runs it on a
background thread for tests and benchmarks.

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

import asyncio
import hmac
import ipaddress
import json
import mimetypes
import re
import secrets
import socket
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import h11
import uvicorn
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import Response
from uvicorn.protocols.http.h11_impl import H11Protocol

from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction
from dvao.viewer import protocol, session
from dvao.viewer.protocol import ProtocolError

STATIC = Path(__file__).with_name("static")
MAX_JSON = 1 << 20
"""Largest JSON request body (1 MiB)."""
MAX_UPLOAD = 512 << 20
"""Default largest volume upload (512 MiB)."""
DRAIN_LIMIT = 64 << 20
"""A refused body up to this size is read and discarded before the reply (so that the client sees
the reply rather than a reset connection); a larger one is not read, the connection just closes."""
LONG_POLL_MAX = 30.0
IDLE_TIMEOUT = 20.0
"""Seconds a connection may wait for a complete request head, or for the next body chunk."""
MAX_CONNECTIONS = 64
"""Open connections at most: a new one beyond closes the longest-idle one, or is answered 503 and
closed when all are busy."""
SHUTDOWN_GRACE = 3.0
"""Seconds ``shutdown`` waits for running requests before cancelling them."""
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
_STATIC_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_TEMP_PATH = re.compile(re.escape(tempfile.gettempdir()) + r"[/\\][^\s'\":,;)]*")


@dataclass(frozen=True)
class ServerConfig:
    """How the server is reached and what it may open."""

    host: str = "127.0.0.1"
    """Address to bind; loopback unless the user says otherwise."""
    port: int = 0
    """Port; 0 picks a free one."""
    open_root: Path | None = None
    """Folder below which the browser may open server-side paths; None = opening paths is off."""
    max_upload: int = MAX_UPLOAD
    """Largest volume upload in bytes."""
    session: session.SessionConfig = session.SessionConfig()
    """Grids and AO settings of each opened volume."""
    allow_hosts: tuple[str, ...] = ()
    """Extra names the ``Host`` header may carry (``--allow-host``)."""
    token: str | None = None
    """API token; None: a random one per start off loopback, none on loopback."""
    idle_timeout: float = IDLE_TIMEOUT
    """See :data:`IDLE_TIMEOUT`."""
    max_connections: int = MAX_CONNECTIONS
    """See :data:`MAX_CONNECTIONS`."""


class _Disconnected(Exception):
    """The client went away while its request was read."""


class _Body:
    """The request body as the ASGI server delivers it, read at most once, with limits."""

    def __init__(self, scope: dict[str, Any], receive: Callable, idle: float) -> None:
        self._receive = receive
        self.idle = idle
        headers = {k.lower(): v for k, v in scope["headers"]}
        length = headers.get(b"content-length")
        self.length = int(length) if length is not None else None  # h11 checked it is a number
        self.chunked = b"transfer-encoding" in headers
        self.ambiguous = self.chunked and self.length is not None
        """Both framings (RFC 9112 §6.1: an error; the connection closes after the reply)."""
        self.done = not self.chunked and not self.length
        self.timed_out = False

    async def _next(self) -> bytes:
        try:
            message = await asyncio.wait_for(self._receive(), self.idle)
        except TimeoutError:
            self.timed_out = True
            raise ProtocolError(408, "the request body stopped arriving") from None
        if message["type"] == "http.disconnect":
            raise _Disconnected
        if not message.get("more_body", False):
            self.done = True
        return message.get("body", b"")

    async def read(self, limit: int) -> bytes:
        if self.length is None:
            raise ProtocolError(411, "a Content-Length header is required")
        if self.length > limit:
            if self.length <= DRAIN_LIMIT:
                await self.drain()
            raise ProtocolError(
                413, f"request body of {self.length} bytes exceeds the limit of {limit} bytes"
            )
        chunks = []
        while not self.done:
            chunks.append(await self._next())
        return b"".join(chunks)

    async def drain(self) -> None:
        """Read and discard what is left, up to ``DRAIN_LIMIT`` bytes."""
        seen = 0
        while not self.done and seen <= DRAIN_LIMIT:
            seen += len(await self._next())


class _Protocol(H11Protocol):
    """uvicorn's h11 protocol plus an idle deadline and a bound on open connections.

    The deadline runs from the moment the connection opens, or its last reply ends, until a complete
    request head has arrived: a client that trickles header bytes does not renew it (uvicorn's own
    keep-alive timer restarts on every byte and does not run before the first request).
    """

    idle: float = IDLE_TIMEOUT
    max_connections: int = MAX_CONNECTIONS
    _idle_timer: asyncio.TimerHandle | None = None
    _idle_since = 0.0  # when the connection last became idle (loop time)
    _refused = False

    def connection_made(self, transport) -> None:  # type: ignore[override]
        if len(self.server_state.connections) >= self.max_connections and not self._evict_idle():
            self._refused = True
            self.transport = transport
            body = b'{"error": "too many open connections"}'
            transport.write(
                b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\n"
                b"content-length: %d\r\nconnection: close\r\n\r\n%s" % (len(body), body)
            )
            transport.close()
            return
        super().connection_made(transport)
        self._sync_idle()

    def data_received(self, data: bytes) -> None:
        if self._refused:
            return
        super().data_received(data)
        self._sync_idle()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_idle()
        if not self._refused:
            super().connection_lost(exc)

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._sync_idle()

    def _busy(self) -> bool:
        return self.cycle is not None and not self.cycle.response_complete

    def _evict_idle(self) -> bool:
        """Make room for a new connection by closing the one idle longest (no request in
        progress: a keep-alive socket between requests, or one still sending its head), so that
        idle sockets, also a client's own, never lock anybody out; False when every connection is
        busy with a request (the new one is then refused)."""
        idle = [
            c
            for c in self.server_state.connections
            if isinstance(c, _Protocol) and not c._busy() and not c.transport.is_closing()
        ]
        if not idle:
            return False
        oldest = min(idle, key=lambda c: c._idle_since)
        oldest._close_idle()
        self.server_state.connections.discard(oldest)
        return True

    def _cancel_idle(self) -> None:
        if self._idle_timer is not None:
            self._idle_timer.cancel()
            self._idle_timer = None

    def _sync_idle(self) -> None:
        if self._busy():
            self._cancel_idle()
        elif self._idle_timer is None and not self.transport.is_closing():
            self._idle_since = self.loop.time()
            self._idle_timer = self.loop.call_later(self.idle, self._idle_expired)

    def _idle_expired(self) -> None:
        self._idle_timer = None
        if self._busy() or self.transport.is_closing():
            return
        self._close_idle()

    def _close_idle(self) -> None:
        self._cancel_idle()
        try:
            self.conn.send(h11.ConnectionClosed())
        except h11.LocalProtocolError:
            pass
        self.transport.close()


class ViewerServer:
    """The running viewer: the HTTP server plus the current :class:`session.Session`."""

    def __init__(
        self,
        viewer_session: session.Session,
        config: ServerConfig = ServerConfig(),
        initial_tf=None,
    ) -> None:
        self.config = config
        self.session = viewer_session
        self.initial_tf = initial_tf
        self.lock = threading.Lock()
        self.static_files = {p.name: p for p in STATIC.glob("*") if p.is_file()}
        self.loopback = is_loopback(config.host)
        self.token = config.token or (None if self.loopback else secrets.token_urlsafe(24))
        self.allow_hosts = frozenset(h.lower().rstrip(".") for h in config.allow_hosts)
        self.socket = _listen(config.host, config.port)
        self.server_address = self.socket.getsockname()[:2]
        self.cookie = f"dvao-token-{self.server_address[1]}"
        self.stopping = threading.Event()
        self._stopped = threading.Event()
        self._stopped.set()
        protocol_class = type(
            "ViewerProtocol",
            (_Protocol,),
            {"idle": float(config.idle_timeout), "max_connections": int(config.max_connections)},
        )
        self._uvicorn = uvicorn.Server(
            uvicorn.Config(
                _App(self),
                http=protocol_class,
                ws="none",
                lifespan="off",
                loop="asyncio",
                interface="asgi3",
                log_config=None,
                log_level="error",
                access_log=False,
                proxy_headers=False,
                server_header=False,
                timeout_keep_alive=max(1, int(config.idle_timeout)),
                timeout_graceful_shutdown=int(SHUTDOWN_GRACE),
            )
        )

    @property
    def url(self) -> str:
        """The address to open; off loopback it carries the token (``?token=…``). A server bound
        to every address (``0.0.0.0``, ``::``) is shown at the loopback address, which a browser
        can open; other machines use this machine's address with the same path."""
        host, port = self.server_address[:2]
        host = {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(str(host), host)
        shown = f"[{host}]" if ":" in str(host) else host
        return f"http://{shown}:{port}/" + (f"?token={self.token}" if self.token else "")

    def replace_session(self, new: session.Session, keep_initial_tf: bool = False) -> None:
        """Serve ``new`` from now on; the ``--tf`` TF is dropped unless the volume stays the same
        (``keep_initial_tf``: a settings change)."""
        with self.lock:
            old, self.session = self.session, new
            if not keep_initial_tf:
                self.initial_tf = None
        old.close()

    def serve_forever(self) -> None:
        """Serve until :meth:`shutdown`. Signals are left to the caller (KeyboardInterrupt on the
        main thread reaches it as usual)."""
        self._stopped.clear()
        if threading.current_thread() is threading.main_thread():
            # uvicorn takes over SIGINT/SIGTERM on the main thread and re-raises them after
            # stopping; the CLI wants one clean path for both, so it serves from a helper thread.
            worker = threading.Thread(target=self._serve, name="dvao-view-http", daemon=True)
            worker.start()
            while worker.is_alive():
                worker.join(0.2)
        else:
            self._serve()

    def _serve(self) -> None:
        try:
            self._uvicorn.run(sockets=[self.socket])
        finally:
            self._stopped.set()

    def shutdown(self) -> None:
        """Stop serving (running requests get ``SHUTDOWN_GRACE`` s), then close the session."""
        self.stopping.set()
        self._uvicorn.should_exit = True
        self._stopped.wait(SHUTDOWN_GRACE + 5)
        self.session.close()

    def server_close(self) -> None:
        self.socket.close()

    # ------------------------------------------------------------------ checks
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
        host, port = _split_host(request.headers.get("host", ""))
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
            if not _same_origin(origin, host, port):
                raise ProtocolError(403, f"requests from origin {origin[:100]!r} are refused")
        else:
            site = request.headers.get("sec-fetch-site")
            if site is not None and site not in ("same-origin", "none"):
                raise ProtocolError(403, f"requests from another origin ({site[:30]}) are refused")
        if not request.headers.get("x-dvao-client"):
            raise ProtocolError(
                403, f"{request.method[:20]} requests need the X-Dvao-Client header"
            )


def _split_host(value: str) -> tuple[str, int]:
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


def _same_origin(origin: str, host: str, port: int) -> bool:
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


def _clean(message: str, filename: str = "") -> str:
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


def _listen(host: str, port: int) -> socket.socket:
    """A listening TCP socket for ``host`` (IPv4 or IPv6; names are resolved)."""
    infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(128)
        sock.setblocking(False)
    except OSError:
        sock.close()
        raise
    return sock


# ------------------------------------------------------------------------- the app
class _App:
    """The ASGI application: checks, routing, bodies, errors."""

    def __init__(self, server: ViewerServer) -> None:
        self.server = server

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            return
        body = _Body(scope, receive, self.server.config.idle_timeout)
        request = Request(scope)
        refused = False
        try:
            try:
                if body.ambiguous:
                    raise ProtocolError(
                        400, "a request may not carry both Content-Length and Transfer-Encoding"
                    )
                self.server.check(request)
            except ProtocolError:
                refused = True
                raise
            response = await self.route(request, body)
        except ProtocolError as exc:
            response = error_reply(exc.status, exc.message, request)
        except DvaoError as exc:
            response = error_reply(400, str(exc), request)
        except _Disconnected:
            return
        except Exception as exc:
            traceback.print_exc()
            response = error_reply(500, f"internal error {type(exc).__name__}: {exc}", request)
        if refused or not body.done:
            # The body was not read to its end (refused, or the route takes none): close the
            # connection, so that no byte of it is ever taken for a request. Read small ones away
            # first, so that the client sees the reply and not a reset.
            try:
                small = body.length is not None and body.length <= DRAIN_LIMIT
                if not body.timed_out and not body.ambiguous and small:
                    await body.drain()
            except (ProtocolError, _Disconnected):
                pass
            response.headers["Connection"] = "close"
        await response(scope, receive, send)

    async def route(self, request: Request, body: _Body) -> Response:
        verb, path = request.method, request.url.path
        lookup = "GET" if verb == "HEAD" else verb
        if verb == "OPTIONS":
            allowed = _allowed(path)
            if not allowed:
                raise ProtocolError(404, "not found")
            return Response(status_code=204, headers={**COMMON_HEADERS, "Allow": allowed})
        found = _find(lookup, path)
        if found is None:
            allowed = _allowed(path)
            if allowed:
                response = error_reply(405, f"{verb[:20]} is not allowed on {path[:100]}", request)
                response.headers["Allow"] = allowed
                return response
            if path.startswith("/api/"):
                raise ProtocolError(404, f"no API route {verb[:20]} {path[:100]}")
            raise ProtocolError(404, "not found")
        handler, limit, arg = found
        data = None
        if limit is not None:
            data = await body.read(
                self.server.config.max_upload if limit == "upload" else int(limit)
            )
        return await run_in_threadpool(handler, Handler(self.server, request, data), arg)


def error_reply(status: int, message: str, request: Request | None = None) -> Response:
    filename = request.headers.get("x-dvao-filename", "")[:100] if request is not None else ""
    body = json.dumps({"error": _clean(message, filename)}).encode("utf-8")
    return Response(body, status, headers=COMMON_HEADERS, media_type="application/json")


class Handler:
    """One request's view of the server for the route functions (run on a worker thread)."""

    def __init__(self, server: ViewerServer, request: Request, body: bytes | None) -> None:
        self.server = server
        self.request = request
        self.headers = request.headers
        self.query = request.query_params
        self.body = body

    # --------------------------------------------------------------- replies
    def send_bytes(
        self,
        body: bytes,
        content_type: str,
        status: int = 200,
        headers: dict[str, str] | None = None,
    ) -> Response:
        return Response(
            body, status, headers={**COMMON_HEADERS, **(headers or {})}, media_type=content_type
        )

    def send_json(self, obj: Any, status: int = 200) -> Response:
        return self.send_bytes(json.dumps(obj).encode("utf-8"), "application/json", status)

    def read_json(self, name: str) -> Any:
        return protocol.parse_json(self.body or b"", name)

    # ----------------------------------------------------------------- routes
    def static(self, path: str) -> Response:
        name = "index.html" if path == "/" else path[len("/static/") :]
        file = self.server.static_files.get(name) if _STATIC_NAME.match(name) else None
        if file is None:
            raise ProtocolError(404, "not found")
        kind = mimetypes.guess_type(name)[0] or "application/octet-stream"
        if kind.startswith("text/") or kind.endswith("javascript"):
            kind += "; charset=utf-8"
        response = self.send_bytes(file.read_bytes(), kind)
        if path == "/" and self.server.token and self.server.token_ok(self.request):
            # Opened with ?token=…: the page's own API calls then carry it as a cookie, which
            # no other site's requests carry (SameSite=Strict) and no script can read (HttpOnly).
            response.set_cookie(
                self.server.cookie, self.server.token, httponly=True, samesite="strict", path="/"
            )
        return response

    def health(self, _=None) -> Response:
        return self.send_json({"status": "ok"})

    def info(self, _=None) -> Response:
        info = self.server.session.info()
        info["presets"] = session.preset_names()
        info["export_formats"] = sorted(session.EXPORT_FORMATS)
        info["open_path"] = self.server.config.open_root is not None
        info["max_upload"] = self.server.config.max_upload
        first = self.server.initial_tf
        info["first_tf"] = (
            f"the TF given with --tf ({first.name})"
            if first is not None
            else self.server.session.first_tf().meta.get("why", "")
        )
        return self.send_json(info)

    def histogram(self, _=None) -> Response:
        return self.send_json(self.server.session.histogram)

    def intensity(self, _=None) -> Response:
        body, headers = protocol.volume_payload(self.server.session.display)
        return self.send_bytes(body, "application/octet-stream", headers=headers)

    def initial_tf(self, _=None) -> Response:
        tf = self.server.session.page_tf(self.server.initial_tf)
        return self.send_json(protocol.tf_to_message(tf))

    def preset(self, name: str) -> Response:
        if name not in session.preset_names():
            raise ProtocolError(404, f"no preset {name[:100]!r}")
        current = self.server.session
        return self.send_json(
            protocol.tf_to_message(current.normalized_tf(session.preset_tf(name)))
        )

    def ao_submit(self, _=None) -> Response:
        request = self.read_json("AORequest")
        tf = protocol.tf_from_message(request["tf"])
        refine = request.get("refine", request["method"] in ("auto", "dvao"))
        job = self.server.session.jobs.submit(tf, request["method"], refine)
        return self.send_json({"job": job})

    def ao_events(self, _=None) -> Response:
        try:
            after = int(self.query.get("after", "0"))
            timeout = min(LONG_POLL_MAX, max(0.0, float(self.query.get("timeout", "0"))))
        except ValueError:
            raise ProtocolError(400, "after and timeout must be numbers") from None
        deadline = time.monotonic() + timeout
        while True:  # in slices, so that a shutdown does not wait for a 30 s poll
            jobs = self.server.session.jobs
            left = deadline - time.monotonic()
            events, last = jobs.events(after, max(0.0, min(0.5, left)))
            if events or left <= 0.5 or self.server.stopping.is_set():
                break
        return self.send_json(protocol.validate("AOEvents", {"events": events, "last": last}))

    def ao_volume(self, seq: str) -> Response:
        if not seq.isdigit():
            raise ProtocolError(404, "no such AO result")
        ao = self.server.session.jobs.result(int(seq))
        if ao is None:
            raise ProtocolError(404, f"AO result {seq[:20]} is gone or never existed")
        body, headers = protocol.volume_payload(ao)
        return self.send_bytes(body, "application/octet-stream", headers=headers)

    def tf_random(self, _=None) -> Response:
        request = self.read_json("RandomTFRequest")
        current = self.server.session
        tf = session.random_tf(
            current.volume.data, request["seed"], request.get("variant", "paper")
        )
        return self.send_json(protocol.tf_to_message(current.normalized_tf(tf)))

    def tf_import(self, _=None) -> Response:
        """A TF file: its TF; a preset list without ``X-Dvao-Preset``: the names to pick from
        (``TFChoices``); a colour map only: its colours (``ColorMapMessage``)."""
        filename = self.headers.get("X-Dvao-Filename") or ""
        picked = self.headers.get("X-Dvao-Preset") or None
        body = self.body or b""
        entries = session.tf_file_presets(body, filename)
        if picked is None and len(entries) > 1:
            reply = {
                "file": Path(filename).name[:200],
                "choices": [{"name": e.name, "colors_only": e.colors_only} for e in entries],
            }
            return self.send_json(protocol.validate("TFChoices", reply))
        entry = entries[0] if picked is None and entries else None  # a list of one
        entry = next((e for e in entries if e.name == picked), entry)
        current = self.server.session
        if entry is not None and entry.colors_only:
            cmap = session.read_colors_bytes(body, filename, picked)
            tf = TransferFunction([[0.0, 1.0]], cmap.points, data_range=cmap.data_range)
            color = protocol.tf_to_message(current.normalized_tf(tf))["color"]
            reply = {"name": cmap.name[:200], "colors_only": True, "color": color}
            return self.send_json(protocol.validate("ColorMapMessage", reply))
        tf = session.read_tf_bytes(body, filename, picked)
        return self.send_json(protocol.tf_to_message(current.normalized_tf(tf)))

    def tf_export(self, _=None) -> Response:
        request = self.read_json("ExportRequest")
        tf = self.server.session.in_data_values(protocol.tf_from_message(request["tf"]))
        body, filename = session.write_tf_bytes(tf, request["format"])
        return self.send_bytes(
            body,
            "application/octet-stream",
            headers={"Content-Disposition": f'attachment; filename="{filename}"'},
        )

    def volume_open(self, _=None) -> Response:
        request = self.read_json("OpenPathRequest")
        root = self.server.config.open_root
        if root is None:
            raise ProtocolError(
                403, "opening server-side paths is off; start dvao view with --open-root FOLDER"
            )
        root = root.resolve()
        target = (root / request["path"]).resolve()
        if not target.is_relative_to(root):
            raise ProtocolError(403, "that path is outside the folder this server may open")
        if not target.exists():
            raise ProtocolError(404, f"no such file below the open root: {request['path']}")
        self.server.replace_session(session.Session.open(target, self.server.config.session))
        return self.info()

    def settings(self, _=None) -> Response:
        request = self.read_json("SettingsRequest")
        current = self.server.session
        tf = protocol.tf_from_message(request["tf"]) if "tf" in request else None
        new = current.with_settings(
            window=request.get("window", "keep"),
            max_ao=request.get("ao_grid"),
            gt_rays=request.get("gt_rays"),
            lao_preset=request.get("lao"),
            tf=tf,
        )
        self.server.replace_session(new, keep_initial_tf=True)
        return self.info()

    def volume_upload(self, _=None) -> Response:
        name = self.headers.get("X-Dvao-Filename") or ""
        new = session.Session.from_upload(self.body or b"", name, self.server.config.session)
        self.server.replace_session(new)
        return self.info()


ROUTES: dict[tuple[str, str], tuple[Callable, int | str | None]] = {
    ("GET", "/api/health"): (Handler.health, None),
    ("GET", "/api/info"): (Handler.info, None),
    ("GET", "/api/histogram"): (Handler.histogram, None),
    ("GET", "/api/volume/intensity"): (Handler.intensity, None),
    ("GET", "/api/tf/initial"): (Handler.initial_tf, None),
    ("POST", "/api/ao"): (Handler.ao_submit, MAX_JSON),
    ("GET", "/api/ao/events"): (Handler.ao_events, None),
    ("POST", "/api/tf/random"): (Handler.tf_random, MAX_JSON),
    ("POST", "/api/tf/import"): (Handler.tf_import, MAX_JSON),
    ("POST", "/api/tf/export"): (Handler.tf_export, MAX_JSON),
    ("POST", "/api/volume/open"): (Handler.volume_open, MAX_JSON),
    ("POST", "/api/settings"): (Handler.settings, MAX_JSON),
    ("POST", "/api/volume/upload"): (Handler.volume_upload, "upload"),
}
"""(method, path) → (handler, body limit: bytes, "upload" for ``max_upload``, None = no body)."""
PREFIX_ROUTES: dict[tuple[str, str], Callable] = {
    ("GET", "/api/ao/volume/"): Handler.ao_volume,
    ("GET", "/api/presets/"): Handler.preset,
}
"""(method, path prefix) → handler of the last path segment."""


def _find(verb: str, path: str) -> tuple[Callable, int | str | None, Any] | None:
    if (verb, path) in ROUTES:
        handler, limit = ROUTES[verb, path]
        return handler, limit, None
    for (method, prefix), handler in PREFIX_ROUTES.items():
        if verb == method and path.startswith(prefix):
            return handler, None, path.rsplit("/", 1)[-1]
    if verb == "GET" and (path == "/" or path.startswith("/static/")):
        return Handler.static, None, path
    return None


def _allowed(path: str) -> str:
    """The Allow header for ``path`` ("" when nothing is served there)."""
    verbs = [v for v in ("GET", "POST") if _find(v, path) is not None]
    if "GET" in verbs:
        verbs.insert(verbs.index("GET") + 1, "HEAD")
    return ", ".join([*verbs, "OPTIONS"]) if verbs else ""


def serve_in_thread(
    viewer_session: session.Session, config: ServerConfig = ServerConfig(), initial_tf=None
) -> tuple[ViewerServer, threading.Thread]:
    """Start a server on a background thread (tests, benchmarks); stop it with ``server.shutdown()``."""
    server = ViewerServer(viewer_session, config, initial_tf)
    server._stopped.clear()  # shutdown() waits for this thread even if it has not started yet
    thread = threading.Thread(target=server.serve_forever, name="dvao-view", daemon=True)
    thread.start()
    return server, thread


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


__all__ = [
    "MAX_JSON",
    "MAX_UPLOAD",
    "ServerConfig",
    "ViewerServer",
    "is_loopback",
    "serve_in_thread",
]

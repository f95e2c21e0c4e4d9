"""HTTP server of ``dvao view``: routes requests to the session, the protocol and the AO jobs.

Standard library only (:class:`http.server.ThreadingHTTPServer`): the viewer is a local, single-user
tool with a dozen routes, long-polling covers AO updates, and no extra dependency has to be kept.

Security: binds to 127.0.0.1 by default; serves only the files of its own ``static/`` folder (by
exact name, no directory listing) and the volume the user opened; JSON bodies are bounded
(``MAX_JSON``) and validated against ``protocol.schema.json``; uploads are bounded (``max_upload``);
POSTs must carry the ``X-Dvao-Client`` header (a cross-site form cannot send it); the ``Host``
header must name this server (against DNS rebinding) when bound to loopback.
"""

from __future__ import annotations

import dataclasses
import json
import mimetypes
import re
import threading
import traceback
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from dvao.errors import DvaoError
from dvao.viewer import protocol, session
from dvao.viewer.protocol import ProtocolError

STATIC = Path(__file__).with_name("static")
MAX_JSON = 1 << 20
"""Largest JSON request body (1 MiB)."""
MAX_UPLOAD = 512 << 20
"""Default largest volume upload (512 MiB)."""
DRAIN_LIMIT = 64 << 20
"""Oversized bodies up to this size are read and discarded before the 413; larger ones are not."""
LONG_POLL_MAX = 30.0
_STATIC_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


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


class ViewerServer(ThreadingHTTPServer):
    """The running viewer: the HTTP server plus the current :class:`session.Session`."""

    daemon_threads = True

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
        super().__init__((config.host, config.port), Handler)

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        shown = f"[{host}]" if ":" in str(host) else host
        return f"http://{shown}:{port}/"

    def replace_session(self, new: session.Session) -> None:
        with self.lock:
            old, self.session = self.session, new
            self.initial_tf = None
        old.close()

    def shutdown(self) -> None:
        super().shutdown()
        self.session.close()


class Handler(BaseHTTPRequestHandler):
    server: ViewerServer
    protocol_version = "HTTP/1.1"
    server_version = "dvao-view"
    sys_version = ""

    def log_message(
        self, format: str, *args: Any
    ) -> None:  # quiet: the terminal shows the URL only
        pass

    # ---------------------------------------------------------------- dispatch
    def do_GET(self) -> None:
        self._dispatch("GET")

    def do_POST(self) -> None:
        self._dispatch("POST")

    def do_PUT(self) -> None:
        self._dispatch("PUT")

    def do_DELETE(self) -> None:
        self._dispatch("DELETE")

    def _dispatch(self, verb: str) -> None:
        url = urlsplit(self.path)
        path, query = url.path, parse_qs(url.query)
        try:
            self._check_host()
            if verb == "POST" and not self.headers.get("X-Dvao-Client"):
                raise ProtocolError(403, "POST requests need the X-Dvao-Client header")
            route = ROUTES.get((verb, path))
            if route is not None:
                route(self, query)
            elif verb == "GET" and path.startswith("/api/ao/volume/"):
                self.ao_volume(path.rsplit("/", 1)[-1])
            elif verb == "GET" and path.startswith("/api/presets/"):
                self.preset(path.rsplit("/", 1)[-1])
            elif verb == "GET" and (path == "/" or path.startswith("/static/")):
                self.static(path)
            elif path.startswith("/api/"):
                raise ProtocolError(404, f"no API route {verb} {path}")
            else:
                raise ProtocolError(404, "not found")
        except ProtocolError as exc:
            self.send_json({"error": exc.message}, exc.status)
        except DvaoError as exc:
            self.send_json({"error": str(exc)}, 400)
        except (BrokenPipeError, ConnectionResetError):
            pass
        except Exception as exc:  # noqa: BLE001 - a bug answers 500 with one line, the server lives on
            traceback.print_exc()
            self.send_json({"error": f"internal error {type(exc).__name__}: {exc}"}, 500)

    def _check_host(self) -> None:
        host = str(self.server.server_address[0])
        if host not in ("127.0.0.1", "::1", "localhost"):
            return
        name = (self.headers.get("Host") or "").rsplit(":", 1)[0].strip("[]")
        if name not in ("127.0.0.1", "localhost", "::1"):
            raise ProtocolError(403, "requests must address this server as 127.0.0.1 or localhost")

    # --------------------------------------------------------------- replies
    def send_bytes(
        self,
        body: bytes,
        content_type: str,
        status: int = 200,
        headers: dict[str, str] | None = None,
    ) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header(
            "Content-Security-Policy",
            "default-src 'self'; img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'",
        )
        for key, value in (headers or {}).items():
            self.send_header(key, value)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def send_json(self, obj: Any, status: int = 200) -> None:
        self.send_bytes(json.dumps(obj).encode("utf-8"), "application/json", status)

    def read_body(self, limit: int) -> bytes:
        length = self.headers.get("Content-Length")
        if length is None:
            raise ProtocolError(411, "a Content-Length header is required")
        try:
            n = int(length)
        except ValueError:
            raise ProtocolError(400, "Content-Length is not a number") from None
        if n < 0:
            raise ProtocolError(400, "Content-Length is negative")
        if n > limit:
            if n <= DRAIN_LIMIT:  # read it away, so the client sees the 413 and not a broken pipe
                while n > 0:
                    n -= len(self.rfile.read(min(n, 1 << 20)) or b"\0" * n)
            self.close_connection = True
            raise ProtocolError(
                413, f"request body of {n} bytes exceeds the limit of {limit} bytes"
            )
        return self.rfile.read(n)

    def read_json(self, name: str) -> Any:
        return protocol.parse_json(self.read_body(MAX_JSON), name)

    # ----------------------------------------------------------------- routes
    def static(self, path: str) -> None:
        name = "index.html" if path == "/" else path[len("/static/") :]
        file = self.server.static_files.get(name) if _STATIC_NAME.match(name) else None
        if file is None:
            raise ProtocolError(404, "not found")
        kind = mimetypes.guess_type(name)[0] or "application/octet-stream"
        if kind.startswith("text/") or kind.endswith("javascript"):
            kind += "; charset=utf-8"
        self.send_bytes(file.read_bytes(), kind)

    def health(self, query) -> None:
        self.send_json({"status": "ok"})

    def info(self, query) -> None:
        info = self.server.session.info()
        info["presets"] = session.preset_names()
        info["export_formats"] = sorted(session.EXPORT_FORMATS)
        info["open_path"] = self.server.config.open_root is not None
        info["max_upload"] = self.server.config.max_upload
        self.send_json(info)

    def histogram(self, query) -> None:
        self.send_json(self.server.session.histogram)

    def intensity(self, query) -> None:
        body, headers = protocol.volume_payload(self.server.session.display)
        self.send_bytes(body, "application/octet-stream", headers=headers)

    def initial_tf(self, query) -> None:
        current = self.server.session
        tf = self.server.initial_tf or session.default_tf()
        self.send_json(protocol.tf_to_message(current.normalized_tf(tf)))

    def preset(self, name: str) -> None:
        if name not in session.preset_names():
            raise ProtocolError(404, f"no preset {name!r}")
        current = self.server.session
        self.send_json(protocol.tf_to_message(current.normalized_tf(session.preset_tf(name))))

    def ao_submit(self, query) -> None:
        request = self.read_json("AORequest")
        tf = protocol.tf_from_message(request["tf"])
        refine = request.get("refine", request["method"] == "dvao")
        job = self.server.session.jobs.submit(tf, request["method"], refine)
        self.send_json({"job": job})

    def ao_events(self, query) -> None:
        try:
            after = int(query.get("after", ["0"])[0])
            timeout = min(LONG_POLL_MAX, max(0.0, float(query.get("timeout", ["0"])[0])))
        except ValueError:
            raise ProtocolError(400, "after and timeout must be numbers") from None
        events, last = self.server.session.jobs.events(after, timeout)
        self.send_json(protocol.validate("AOEvents", {"events": events, "last": last}))

    def ao_volume(self, seq: str) -> None:
        if not seq.isdigit():
            raise ProtocolError(404, "no such AO result")
        ao = self.server.session.jobs.result(int(seq))
        if ao is None:
            raise ProtocolError(404, f"AO result {seq} is gone or never existed")
        body, headers = protocol.volume_payload(ao)
        self.send_bytes(body, "application/octet-stream", headers=headers)

    def tf_random(self, query) -> None:
        request = self.read_json("RandomTFRequest")
        current = self.server.session
        tf = session.random_tf(
            current.volume.data, request["seed"], request.get("variant", "paper")
        )
        self.send_json(protocol.tf_to_message(current.normalized_tf(tf)))

    def tf_import(self, query) -> None:
        body = self.read_body(MAX_JSON)
        name = self.headers.get("X-Dvao-Filename") or ""
        tf = session.read_tf_bytes(body, name)
        self.send_json(protocol.tf_to_message(self.server.session.normalized_tf(tf)))

    def tf_export(self, query) -> None:
        request = self.read_json("ExportRequest")
        tf = protocol.tf_from_message(request["tf"])
        norm = self.server.session.volume.meta.get("normalization") or {}
        if norm.get("high", 0) > norm.get("low", 0):  # lets data-space formats export data values
            tf = dataclasses.replace(tf, data_range=(float(norm["low"]), float(norm["high"])))
        body, filename = session.write_tf_bytes(tf, request["format"])
        self.send_bytes(
            body,
            "application/octet-stream",
            headers={"Content-Disposition": f'attachment; filename="{filename}"'},
        )

    def volume_open(self, query) -> None:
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
        self.info(query)

    def volume_upload(self, query) -> None:
        body = self.read_body(self.server.config.max_upload)
        name = self.headers.get("X-Dvao-Filename") or ""
        new = session.Session.from_upload(body, name, self.server.config.session)
        self.server.replace_session(new)
        self.info(query)


ROUTES = {
    ("GET", "/api/health"): Handler.health,
    ("GET", "/api/info"): Handler.info,
    ("GET", "/api/histogram"): Handler.histogram,
    ("GET", "/api/volume/intensity"): Handler.intensity,
    ("GET", "/api/tf/initial"): Handler.initial_tf,
    ("POST", "/api/ao"): Handler.ao_submit,
    ("GET", "/api/ao/events"): Handler.ao_events,
    ("POST", "/api/tf/random"): Handler.tf_random,
    ("POST", "/api/tf/import"): Handler.tf_import,
    ("POST", "/api/tf/export"): Handler.tf_export,
    ("POST", "/api/volume/open"): Handler.volume_open,
    ("POST", "/api/volume/upload"): Handler.volume_upload,
}


def serve_in_thread(
    viewer_session: session.Session, config: ServerConfig = ServerConfig(), initial_tf=None
) -> tuple[ViewerServer, threading.Thread]:
    """Start a server on a background thread (tests, benchmarks); stop it with ``server.shutdown()``."""
    server = ViewerServer(viewer_session, config, initial_tf)
    thread = threading.Thread(target=server.serve_forever, name="dvao-view", daemon=True)
    thread.start()
    return server, thread


def is_loopback(host: str) -> bool:
    import ipaddress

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

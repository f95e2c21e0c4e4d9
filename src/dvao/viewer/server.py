"""HTTP server of ``dvao view``: the running viewer (:class:`ViewerServer`) and its
configuration (:class:`ServerConfig`).

Built on uvicorn (its h11 HTTP/1.1 implementation: framing, keep-alive, pipelining, HEAD) with
Starlette's request, response and routing types, in three parts: the transport
(:mod:`dvao.viewer.transport`: idle deadlines, the connection bound, bodies), the request checks
(:mod:`dvao.viewer.security`; docs/viewer.md, "Security") and the routes
(:mod:`dvao.viewer.routes`). ``serve_in_thread`` runs it on a background thread for tests and
benchmarks.
"""

from __future__ import annotations

import secrets
import threading
from dataclasses import dataclass
from pathlib import Path

import uvicorn

from dvao.viewer import session
from dvao.viewer.routes import MAX_JSON, STATIC, App
from dvao.viewer.security import Guard, is_loopback
from dvao.viewer.transport import IDLE_TIMEOUT, MAX_CONNECTIONS, ViewerProtocol, listen

MAX_UPLOAD = 512 << 20
"""Default largest volume upload (512 MiB)."""
SHUTDOWN_GRACE = 3.0
"""Seconds ``shutdown`` waits for running requests before cancelling them."""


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
        self.socket = listen(config.host, config.port)
        self.server_address = self.socket.getsockname()[:2]
        loopback = is_loopback(config.host)
        self.guard = Guard(
            loopback,
            config.token or (None if loopback else secrets.token_urlsafe(24)),
            frozenset(h.lower().rstrip(".") for h in config.allow_hosts),
            f"dvao-token-{self.server_address[1]}",
        )
        self.stopping = threading.Event()
        self._stopped = threading.Event()
        self._stopped.set()
        protocol_class = type(
            "ViewerProtocol",
            (ViewerProtocol,),
            {"idle": float(config.idle_timeout), "max_connections": int(config.max_connections)},
        )
        self._uvicorn = uvicorn.Server(
            uvicorn.Config(
                App(self),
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
    def token(self) -> str | None:
        """The API token (:class:`Guard` holds it): None on loopback unless one was given."""
        return self.guard.token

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


def serve_in_thread(
    viewer_session: session.Session, config: ServerConfig = ServerConfig(), initial_tf=None
) -> tuple[ViewerServer, threading.Thread]:
    """Start a server on a background thread (tests, benchmarks); stop it with ``server.shutdown()``."""
    server = ViewerServer(viewer_session, config, initial_tf)
    server._stopped.clear()  # shutdown() waits for this thread even if it has not started yet
    thread = threading.Thread(target=server.serve_forever, name="dvao-view", daemon=True)
    thread.start()
    return server, thread


__all__ = [
    "MAX_JSON",
    "MAX_UPLOAD",
    "ServerConfig",
    "ViewerServer",
    "is_loopback",
    "serve_in_thread",
]

"""The viewer's HTTP transport: uvicorn's h11 protocol with an idle deadline and a bound on open
connections (:class:`ViewerProtocol`), request bodies read once with limits (:class:`Body`), and
the listening socket (:func:`listen`)."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Callable
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from dvao.viewer.protocol import ProtocolError

DRAIN_LIMIT = 64 << 20
"""A refused body up to this size is read and discarded before the reply (so that the client sees
the reply rather than a reset connection); a larger one is not read, the connection just closes."""
IDLE_TIMEOUT = 20.0
"""Seconds a connection may wait for a complete request head, or for the next body chunk."""
MAX_CONNECTIONS = 64
"""Open connections at most: a new one beyond closes the longest-idle one, or is answered 503 and
closed when all are busy."""


class Disconnected(Exception):
    """The client went away while its request was read."""


class Body:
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
            raise Disconnected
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


class ViewerProtocol(H11Protocol):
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
            if isinstance(c, ViewerProtocol) and not c._busy() and not c.transport.is_closing()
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


def listen(host: str, port: int) -> socket.socket:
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

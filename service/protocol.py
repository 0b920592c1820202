"""uvicorn's HTTP protocol with a deadline and a size limit on request headers, and health
probes that are always let in.

uvicorn times out idle keep-alive connections (``--timeout-keep-alive``) but waits for the
headers of a request forever, of any size: a client that sends a byte now and then holds its
connection, and thousands of them hold the server's; one that sends megabytes of headers makes
it hold them. Here a request's headers must be complete ``REQUEST_HEADER_TIMEOUT_SECONDS`` after
its first byte (or after the connection opens), or the connection is closed, and within
``MAX_HEADER_BYTES`` (request line included), or it is answered 431 and closed. When
``LIMIT_CONCURRENCY`` connections are open (slow clients holding them, say), uvicorn answers
every request 503: ``/healthz`` and ``/readyz`` are served anyway, so an orchestrator sees a
busy service, not a dead one. Every answer given here (431, 400, and uvicorn's 503) carries
``X-Content-Type-Options: nosniff`` as the app's do (:class:`~service.middleware.SecurityHeaders`).
Request bodies have their own deadlines
(:class:`~service.middleware.BodyGuard`).

Outside ``shapespectra serve``: ``uvicorn service.asgi:app --http service.protocol:HttpProtocol``.
"""

from __future__ import annotations

import asyncio
import json

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from .settings import get_service_settings

PROBES = (b"/healthz", b"/readyz")
"""Paths served whatever the number of open connections."""

NOSNIFF = (b"x-content-type-options", b"nosniff")
"""The header of every answer: its content type is what it is (no browser guesses another)."""

LINGER_SECONDS = 1.0
"""How long a connection answered 431 is read (and what it sends dropped) before it is closed."""


class _HeadersTooLarge(Exception):
    """Raised from the parser's callbacks: httptools turns it into an ``HttpParserError``, for
    which uvicorn calls :meth:`HttpProtocol.send_400_response`, which answers 431 instead."""


class HttpProtocol(HttpToolsProtocol):
    """httptools' protocol; a request's headers get :attr:`header_timeout` seconds and
    :attr:`max_header_bytes` bytes.

    The bytes are counted twice: as they arrive, before the parser holds them (a connection
    that sends megabytes without the end of its headers is answered before they are buffered),
    and as the parser hands each request's line and headers over (a request pipelined behind a
    complete one in the same read was counted with the first, then forgotten when it
    completed: a 70 kB header passed)."""

    header_timeout: float = float(get_service_settings().request_header_timeout_seconds)
    max_header_bytes: int = int(get_service_settings().max_header_bytes)

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._header_timer: asyncio.TimerHandle | None = None
        self._in_headers = True
        self._discarding = False
        self._header_bytes = 0
        self._parsed_header_bytes = 0
        self._too_large = False
        self._tail = b""
        super().connection_made(transport)
        self._arm()

    def data_received(self, data: bytes) -> None:
        if self._discarding:
            return
        if self._in_headers:
            room = self.max_header_bytes - self._header_bytes
            if len(data) > room and b"\r\n\r\n" not in (self._tail + data[: room + 4]):
                self._headers_too_large()
                return
            self._header_bytes += len(data)
            self._tail = (self._tail + data[-3:])[-3:]
        super().data_received(data)

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._parsed_header_bytes = 0
        if self._header_timer is None:
            self._arm()  # the next request on a kept-alive connection

    def on_url(self, url: bytes) -> None:
        self._count_parsed(len(url))
        super().on_url(url)

    def on_header(self, name: bytes, value: bytes) -> None:
        self._count_parsed(len(name) + len(value) + 4)  # (": " and the line's end)
        super().on_header(name, value)

    def _count_parsed(self, size: int) -> None:
        self._parsed_header_bytes += size
        if self._parsed_header_bytes > self.max_header_bytes:
            self._too_large = True
            raise _HeadersTooLarge

    def send_400_response(self, msg: str) -> None:
        if self._too_large:
            self._headers_too_large()
            return
        self._refuse("400 Bad Request", f"the request is not valid HTTP ({msg})", linger=False)

    def on_headers_complete(self) -> None:
        self._disarm()
        self._in_headers = False
        limit = self.limit_concurrency
        if limit is not None and self.url.split(b"?", 1)[0] in PROBES:
            self.limit_concurrency = None
            try:
                super().on_headers_complete()
            finally:
                self.limit_concurrency = limit
            return
        shed = limit is not None and (len(self.connections) >= limit or len(self.tasks) >= limit)
        super().on_headers_complete()
        if shed:  # uvicorn's own 503, answered by the cycle made just now
            self.cycle.default_headers = [*self.cycle.default_headers, NOSNIFF]

    def on_message_complete(self) -> None:
        super().on_message_complete()
        self._in_headers, self._header_bytes, self._tail = True, 0, b""

    def _headers_too_large(self) -> None:
        self._refuse(
            "431 Request Header Fields Too Large",
            f"the request's headers are larger than {self.max_header_bytes:,} bytes (MAX_HEADER_BYTES); "
            "send fewer or smaller headers",
            linger=True,
        )

    def _refuse(self, status: str, detail: str, linger: bool) -> None:
        """Answer ``status`` with a JSON ``detail`` and close; with ``linger``, read and drop
        what the client still sends for :data:`LINGER_SECONDS` first (closing on unread bytes
        would reset the connection and lose the answer)."""
        body = json.dumps({"detail": detail}).encode()
        head = (
            f"HTTP/1.1 {status}\r\ncontent-type: application/json\r\n{NOSNIFF[0].decode()}: {NOSNIFF[1].decode()}\r\n"
            f"content-length: {len(body)}\r\nconnection: close\r\n\r\n"
        )
        self._in_headers = False
        self._discarding = True
        self._disarm()
        if self.cycle is not None and not self.cycle.response_complete:
            # a request before this one, still being answered (pipelined): its answer is dropped,
            # as uvicorn drops it when the connection is lost (it would write after this one's EOF)
            self.cycle.disconnected = True
            self.cycle.message_event.set()
        if self.transport.is_closing():
            return
        self.transport.write(head.encode() + body)
        if not linger:
            self.transport.close()
            return
        if self.transport.can_write_eof():
            self.transport.write_eof()
        self.loop.call_later(LINGER_SECONDS, self.transport.close)

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def _arm(self) -> None:
        self._header_timer = self.loop.call_later(self.header_timeout, self._headers_too_slow)

    def _disarm(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _headers_too_slow(self) -> None:
        self._header_timer = None
        if not self.transport.is_closing():
            self.transport.close()


def protocol_with(header_timeout: float, max_header_bytes: int) -> type[HttpProtocol]:
    """:class:`HttpProtocol` with another header deadline and size limit."""
    return type(
        "HttpProtocol",
        (HttpProtocol,),
        {"header_timeout": float(header_timeout), "max_header_bytes": int(max_header_bytes)},
    )

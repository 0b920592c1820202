"""uvicorn's HTTP protocol with a deadline on request headers.

uvicorn times out idle keep-alive connections (``--timeout-keep-alive``) but waits for the
headers of a request forever: a client that sends a byte now and then holds its connection, and
thousands of them hold the server's. Here a request's headers must be complete
``REQUEST_HEADER_TIMEOUT_SECONDS`` after its first byte (or after the connection opens), or the
connection is closed. Request bodies have their own deadline (:class:`~service.middleware.BodyGuard`).

Outside ``shapespectra serve``: ``uvicorn service.asgi:app --http service.protocol:HttpProtocol``.
"""

from __future__ import annotations

import asyncio

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from store import get_settings


class HttpProtocol(HttpToolsProtocol):
    """httptools' protocol; a request's headers get :attr:`header_timeout` seconds."""

    header_timeout: float = float(get_settings().request_header_timeout_seconds)

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._header_timer: asyncio.TimerHandle | None = None
        super().connection_made(transport)
        self._arm()

    def on_message_begin(self) -> None:
        super().on_message_begin()
        if self._header_timer is None:
            self._arm()  # the next request on a kept-alive connection

    def on_headers_complete(self) -> None:
        self._disarm()
        super().on_headers_complete()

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


def protocol_with(header_timeout: float) -> type[HttpProtocol]:
    """:class:`HttpProtocol` with another header deadline."""
    return type("HttpProtocol", (HttpProtocol,), {"header_timeout": float(header_timeout)})

"""``GET /api/events``: the daemon's status pushed to the operator page as Server-Sent Events.

The events (docs/daemon.md, "The live stream", is the contract the HMI builds on):

- ``status``: the whole ``GET /api/status`` body as JSON (the very bytes, `cell.daemon.status_body`).
  Sent at once to a new client, then whenever one of `WATCHED` changes (looked at every `SAMPLE_S`), and
  at least every `REFRESH_S` so tick
  statistics and ``tick_age_s`` stay fresh and a silent stream means a dead daemon;
- ``bye``: ``{"reason": ...}`` when the daemon closes the stream (it is shutting down).

Each event has an increasing ``id``; the stream starts with ``retry: 2000`` (reconnect after 2 s).

One sampler task reads the status for every client (not one read per client). Each client has a
queue of `QUEUE_SIZE` events; a client that falls that far behind is dropped (its connection
closed), so a slow reader costs nothing but its own stream, and nothing here ever waits on the tick
thread: the status comes from the snapshots the tick thread publishes.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections.abc import Awaitable, Callable
from http import HTTPStatus
from typing import Any

from aiohttp import web

from cell.daemon.status_body import StatusBody

log = logging.getLogger("cell.daemon")

SAMPLE_S = 0.1        # how often the sampler looks for a change
REFRESH_S = 1.0       # a status at least this often, changed or not
QUEUE_SIZE = 16       # events a client may be behind before it is dropped
MAX_CLIENTS = 64
WRITE_TIMEOUT_S = 5.0
RETRY_MS = 2000


def sse(event: str, data: dict[str, Any] | bytes, event_id: int) -> bytes:
    """One Server-Sent Event (WHATWG HTML, "Server-sent events": id, event and one data line). `data`
    as bytes is JSON already encoded on one line (json.dumps escapes every newline in a string)."""
    encoded = data if isinstance(data, bytes) else json.dumps(data, default=str).encode()
    return f"id: {event_id}\nevent: {event}\ndata: ".encode() + encoded + b"\n\n"


class _Client:
    def __init__(self, transport: asyncio.Transport | None) -> None:
        self.queue: asyncio.Queue[bytes | None] = asyncio.Queue(QUEUE_SIZE)
        self.transport = transport
        self.done = asyncio.Event()


class StatusStream:
    """The clients of ``/api/events`` and the sampler that feeds them (all on the service loop)."""

    def __init__(self, read_status: Callable[[], Awaitable[StatusBody]]) -> None:
        self._read = read_status
        self._clients: set[_Client] = set()
        self._sampler: asyncio.Task[None] | None = None
        self._next_id = 0
        self._closing = False
        self.dropped = 0

    @property
    def clients(self) -> int:
        return len(self._clients)

    async def serve(self, request: web.Request) -> web.StreamResponse:
        if self._closing:
            raise web.HTTPServiceUnavailable(text="the daemon is shutting down")
        if len(self._clients) >= MAX_CLIENTS:
            return web.json_response({"error": f"at most {MAX_CLIENTS} live streams; poll /api/status"},
                                     status=HTTPStatus.SERVICE_UNAVAILABLE, headers={"Retry-After": "5"})
        response = web.StreamResponse(headers={"Content-Type": "text/event-stream", "Cache-Control": "no-store",
                                               "X-Content-Type-Options": "nosniff"})
        await response.prepare(request)
        client = _Client(request.transport)
        self._clients.add(client)
        try:
            await response.write(f"retry: {RETRY_MS}\n\n".encode())
            try:
                client.queue.put_nowait(self._status_event(await self._read()))
            except Exception as exc:   # the sampler's next read sends it; /api/status reports the error
                log.debug("the live stream could not read the status: %s: %s", type(exc).__name__, exc)
            self._ensure_sampler()
            while True:
                event = await client.queue.get()
                if event is None:
                    break
                async with asyncio.timeout(WRITE_TIMEOUT_S):
                    await response.write(event)
        except (ConnectionError, TimeoutError):
            # The client went away, stopped reading, or was dropped: this connection is done.
            if client.transport is not None:
                client.transport.abort()
        finally:
            self._clients.discard(client)
            client.done.set()
        return response

    async def close(self) -> None:
        """End every stream with a ``bye`` event (the daemon is shutting down)."""
        self._closing = True
        if self._sampler is not None:
            self._sampler.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._sampler
        bye = self._event("bye", {"reason": "the daemon is shutting down"})
        for client in list(self._clients):
            self._offer(client, bye)
            self._offer(client, None)
        waiting = [client.done.wait() for client in self._clients]
        if waiting:
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(WRITE_TIMEOUT_S):
                    await asyncio.gather(*waiting)

    # -- the sampler --------------------------------------------------------------------------------------
    def _ensure_sampler(self) -> None:
        if self._sampler is None or self._sampler.done():
            self._sampler = asyncio.create_task(self._sample(), name="cell-status-stream")

    async def _sample(self) -> None:
        loop = asyncio.get_running_loop()
        shown, sent_at = "", loop.time()
        while self._clients:
            await asyncio.sleep(SAMPLE_S)
            try:
                status = await self._read()
            except Exception as exc:   # the status is also served (and its error reported) by /api/status
                log.debug("the live stream could not read the status: %s: %s", type(exc).__name__, exc)
                continue
            key = status.watched
            now = loop.time()
            if key != shown or now - sent_at >= REFRESH_S:
                shown, sent_at = key, now
                self._publish(self._status_event(status))

    def _status_event(self, status: StatusBody) -> bytes:
        return self._event("status", status.body)

    def _event(self, name: str, data: dict[str, Any] | bytes) -> bytes:
        self._next_id += 1
        return sse(name, data, self._next_id)

    def _publish(self, event: bytes) -> None:
        for client in list(self._clients):
            self._offer(client, event)

    def _offer(self, client: _Client, event: bytes | None) -> None:
        try:
            client.queue.put_nowait(event)
        except asyncio.QueueFull:
            # Too far behind: drop it rather than buffer without bound or slow the others down. Aborting
            # the connection wakes its writer, however stuck, with a ConnectionError.
            self._clients.discard(client)
            self.dropped += 1
            log.info("a live-stream client fell %d events behind and was dropped", QUEUE_SIZE)
            if client.transport is not None:
                client.transport.abort()

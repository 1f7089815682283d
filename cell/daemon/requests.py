"""Requests into the tick thread: operator commands, acknowledgements and test hooks from other threads.

Only the tick thread touches the station, its trees and the lifecycle. The HTTP threads and the signal
handler put a `Request` on the queue; the tick thread applies every queued request at the start of a
tick and answers through the request's future. A caller waits for that answer with a bound and gives
up with `TickThreadBusy` (HTTP 503); a request the tick thread had not started by then is cancelled,
so a command that was answered 503 never takes effect later.

`queue.SimpleQueue.put` is reentrant, so the signal handler may submit while the tick thread is in
the middle of draining.
"""

from __future__ import annotations

import queue
from concurrent.futures import CancelledError, Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from typing import Any

from cell.errors import CellError


class TickThreadBusy(CellError):
    """The tick thread did not answer in time (HTTP 503)."""


class NotFound(CellError):
    """The request names something that does not exist (an alarm id, a device; HTTP 404)."""


class BadRequest(CellError):
    """The request is malformed (HTTP 400)."""


@dataclass
class Request:
    kind: str                    # "command", "ack", "sim_hook"
    origin: str                  # who asked: "http 127.0.0.1", "signal SIGTERM", "autostart"
    args: dict[str, Any] = field(default_factory=dict)
    reply: Future[Any] | None = None


class RequestQueue:
    def __init__(self) -> None:
        self._queue: queue.SimpleQueue[Request] = queue.SimpleQueue()

    def post(self, kind: str, origin: str, **args: Any) -> None:
        """Queue a request nobody waits for (a signal handler's Stop)."""
        self._queue.put(Request(kind, origin, args))

    def ask(self, kind: str, origin: str, timeout_s: float, **args: Any) -> Any:
        """Queue a request and wait up to `timeout_s` for the tick thread's answer (or its exception)."""
        future: Future[Any] = Future()
        self._queue.put(Request(kind, origin, args, future))
        try:
            return future.result(timeout=timeout_s)
        except FutureTimeout:
            if future.cancel():
                raise TickThreadBusy(f"the tick thread did not take the request within {timeout_s:g} s; "
                                     "it was not applied") from None
        # Started just now: the answer is moments away, but never wait unbounded.
        try:
            return future.result(timeout=max(1.0, timeout_s))
        except (FutureTimeout, CancelledError):
            raise TickThreadBusy(f"the tick thread took the request but did not finish it within "
                                 f"{timeout_s:g} s") from None

    def drain(self, limit: int = 100) -> list[Request]:
        """Up to `limit` waiting requests, oldest first; cancelled ones are dropped."""
        taken: list[Request] = []
        while len(taken) < limit:
            try:
                request = self._queue.get_nowait()
            except queue.Empty:
                break
            if request.reply is not None and not request.reply.set_running_or_notify_cancel():
                continue
            taken.append(request)
        return taken


class Answers:
    """Replies held back until the tick's snapshot is out, then sent together (`send`): a client that
    reads the status after the answer to its command sees what the command did."""

    def __init__(self) -> None:
        self._held: list[tuple[Future[Any], Any, BaseException | None]] = []

    def hold(self, request: Request, result: Any = None, error: BaseException | None = None) -> None:
        if request.reply is not None:
            self._held.append((request.reply, result, error))

    def send(self) -> None:
        held, self._held = self._held, []
        for reply, result, error in held:
            if error is not None:
                reply.set_exception(error)
            else:
                reply.set_result(result)

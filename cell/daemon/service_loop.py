"""One asyncio event loop on its own thread for the daemon's network services (the control API today).

The tick thread never runs on this loop and never waits on it: it only reads snapshots the services
ask for through the runner. Other asyncio services of the daemon (an OPC UA server, say) can share the
loop: `run(coro, timeout_s)` runs a coroutine on it from any other thread and waits, bounded.

The loop is uvloop's (libuv) where it is installed, asyncio's own otherwise (`new_loop`). Why: the control
API's cost under many clients is the event loop's own work per connection (accept, read, write, close),
and uvloop does it in C. bench/daemon_load.py (--event-loop asyncio|uvloop), 200 clients on a new
connection per request on the same 2 cores, all asking at once, on a quiet machine: the API process spent
6.1 s of CPU per 25,000 requests on asyncio's loop and 4.4 s on uvloop, and the status p99 went from 86 ms
to 55 ms (docs/daemon.md, "Control API"). aiohttp serves the same on either loop; uvloop has no Windows
build, where asyncio's loop serves.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import os
import threading
from collections.abc import Coroutine
from typing import Any, TypeVar

from cell.errors import CellError

T = TypeVar("T")


EVENT_LOOP_ENV = "CELL_EVENT_LOOP"   # "asyncio" forces asyncio's loop (a comparison, or a platform uvloop fails on)


def new_loop() -> asyncio.AbstractEventLoop:
    """A new event loop: uvloop's where it is installed, else asyncio's (see the module's docstring);
    ``CELL_EVENT_LOOP=asyncio`` in the environment chooses asyncio's."""
    choice = os.environ.get(EVENT_LOOP_ENV, "uvloop")
    if choice not in ("uvloop", "asyncio"):
        raise CellError(f"{EVENT_LOOP_ENV}={choice!r}: expected uvloop or asyncio")
    if choice == "asyncio":
        return asyncio.new_event_loop()
    try:
        import uvloop
    except ImportError:
        return asyncio.new_event_loop()
    return uvloop.new_event_loop()


def loop_name(loop: asyncio.AbstractEventLoop) -> str:
    """``uvloop`` or ``asyncio``: which loop serves, for logs and benchmarks."""
    return "uvloop" if type(loop).__module__.startswith("uvloop") else "asyncio"


class ServiceLoop:
    """An event loop running on the ``cell-net`` thread from `start()` until `close()`."""

    def __init__(self, name: str = "cell-net") -> None:
        self.loop = new_loop()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> ServiceLoop:
        if not self._thread.is_alive():
            self._thread.start()
        return self

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def run(self, coro: Coroutine[Any, Any, T], timeout_s: float) -> T:
        """Run `coro` on the loop and wait at most `timeout_s` for its result (from another thread)."""
        if threading.current_thread() is self._thread:
            coro.close()
            raise RuntimeError("ServiceLoop.run() called on its own thread: await the coroutine instead")
        future = asyncio.run_coroutine_threadsafe(coro, self.loop)
        try:
            return future.result(timeout=timeout_s)
        except concurrent.futures.TimeoutError:
            future.cancel()
            raise CellError(f"the network services did not answer within {timeout_s:g} s") from None

    def close(self, timeout_s: float = 10.0) -> None:
        """Stop the loop (tasks still running are cancelled) and join its thread."""
        if self._thread.is_alive():
            self.loop.call_soon_threadsafe(self.loop.stop)
            self._thread.join(timeout=timeout_s)
        if not self._thread.is_alive() and not self.loop.is_closed():
            self.loop.close()

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        try:
            self.loop.run_forever()
        finally:
            pending = [t for t in asyncio.all_tasks(self.loop) if not t.done()]
            for task in pending:
                task.cancel()
            if pending:
                self.loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
            self.loop.run_until_complete(self.loop.shutdown_asyncgens())

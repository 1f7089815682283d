"""Image processing that never holds up a tick on the cell, and never makes a simulated run vary.

Locating or measuring one frame takes 10-30 ms of CPU: on the daemon's 50 Hz loop (20 ms a tick)
that is an overrun every photo if it runs on the tick thread. So on a wall clock the work runs on a
short-lived thread of its own and the skill polls it, as the paper's station runs its image
acquisition apart from the main loop (seed 004, section 3). On a simulated clock it runs at once, in
the tick that starts it, and its result is read on the next tick: the same on every machine however
fast it is.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class VisionJob(Generic[T]):
    """One piece of image work: started at construction, polled through `done` and `result()`."""

    def __init__(self, work: Callable[[], T], *, inline: bool, name: str = "vision") -> None:
        self._work = work
        self._value: T | None = None
        self._error: BaseException | None = None
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        if inline:
            self._run()
        else:
            # A daemon thread: a halted skill abandons its job, which ends on its own a few ms later.
            self._thread = threading.Thread(target=self._run, name=f"{name} job", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        try:
            self._value = self._work()
        except BaseException as exc:  # handed to the tick thread, which turns it into a failure
            self._error = exc
        finally:
            self._done.set()

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def result(self) -> T:
        """The work's value; re-raises its exception. Only once `done`."""
        if not self._done.is_set():
            raise RuntimeError("the vision job is not finished")
        if self._error is not None:
            raise self._error
        return self._value  # type: ignore[return-value]

"""SIGTERM and SIGINT: stop the station in order, then exit; a second signal aborts; a third exits now.

1. First signal: Stop (the Stopping tree runs: finish or stop the move, outputs safe). The daemon
   exits 0 once the station is Stopped, or at once if it already rests (Stopped, Aborted). A station
   that is Clearing or Aborting is let finish (Stop is not allowed there).
2. Not Stopped within ``stop_timeout_s``, or a second signal: Abort (the Aborting tree runs). The
   daemon exits 1 once Aborted, or after ``abort_timeout_s`` whatever the state.
3. A third signal: exit 1 now (the trees are still halted and the devices closed on the way out).

SIGHUP asks for a reload check (``systemctl reload``). The handlers only queue requests for the tick
thread (`RequestQueue.post` is reentrant) and set flags; the tick thread does the rest in `check`.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from types import FrameType
from typing import Any

from cell.daemon.logs import station_log
from cell.daemon.requests import RequestQueue
from cell.lifecycle import PackMLState

S = PackMLState


class ShutdownSequence:
    def __init__(self, requests: RequestQueue, *, stop_timeout_s: float, abort_timeout_s: float,
                 on_reload: Callable[[], None] | None = None, log_name: str | None = None) -> None:
        self.requests = requests
        self.log = station_log(log_name)   # the station's name in the log under a line daemon
        self.stop_timeout_s = stop_timeout_s
        self.abort_timeout_s = abort_timeout_s
        self.on_reload = on_reload
        self.phase: str | None = None        # None, "stopping", "aborting", "now"
        self.cause = ""
        self.deadline = 0.0
        self.we_aborted = False
        self._signals: list[str] = []
        self._previous: dict[int, Any] = {}

    # -- signal handlers (main thread, between any two bytecodes of a tick) ---------------------------------
    def install(self) -> None:
        for signum in (signal.SIGTERM, signal.SIGINT):
            self._previous[signum] = signal.signal(signum, self._on_signal)
        self._previous[signal.SIGHUP] = signal.signal(signal.SIGHUP, self._on_hangup)

    def restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        # Only note it: `check` (end of the tick) turns it into a Stop or an Abort request, so a second
        # signal that comes while the first one's Stop is still queued cannot abort a station that
        # reaches Stopped in the same tick.
        self._signals.append(signal.Signals(signum).name)

    def _on_hangup(self, signum: int, frame: FrameType | None) -> None:
        if self.on_reload is not None:
            self.on_reload()

    def request(self, cause: str) -> None:
        """Start the sequence as a first signal would (from the tick thread: a test, a fatal condition)."""
        self._signals.append(cause)

    # -- the tick thread ------------------------------------------------------------------------------
    def check(self, state: PackMLState, now: float | None = None) -> int | None:
        """After each tick: the exit code once the daemon should exit, else None."""
        now = time.monotonic() if now is None else now
        count = len(self._signals)
        if count == 0:
            return None
        if self.phase is None:
            self.phase, self.cause = "stopping", self._signals[0]
            self.deadline = now + self.stop_timeout_s
            if state in (S.Stopped, S.Aborted):
                self.log.info("shutdown: %s: the station is %s: exit 0", self.cause, state.name)
                return 0
            self.log.info("shutdown: %s: stopping the station (exit once Stopped, at most %g s)", self.cause,
                     self.stop_timeout_s)
            self.requests.post("command", f"signal {self.cause}", command="stop")
        if count >= 3 and self.phase != "now":
            self.phase = "now"
            self.log.warning("shutdown: third signal (%s): exiting now", self._signals[2])
            return 1
        if count >= 2 and self.phase == "stopping" and state not in (S.Stopped, S.Aborted):
            self._abort(now, f"second signal ({self._signals[1]})")
        if self.phase == "stopping":
            if state is S.Stopped or state is S.Aborted:
                self.log.info("shutdown: the station is %s: exit 0", state.name)
                return 0
            if now >= self.deadline:
                self._abort(now, f"not Stopped within {self.stop_timeout_s:g} s")
            return None
        if self.phase == "aborting":
            if state is S.Aborted or state is S.Stopped:
                self.log.warning("shutdown: the station is %s after an abort: exit 1", state.name)
                return 1
            if now >= self.deadline:
                self.log.error("shutdown: not Aborted within %g s (state %s): exit 1", self.abort_timeout_s, state.name)
                return 1
        return None

    def _abort(self, now: float, why: str) -> None:
        self.phase = "aborting"
        self.we_aborted = True
        self.deadline = now + self.abort_timeout_s
        self.log.warning("shutdown: %s: aborting the station (at most %g s)", why, self.abort_timeout_s)
        self.requests.post("command", f"shutdown: {why}", command="abort")

    def status(self) -> dict[str, Any] | None:
        if self.phase is None and not self._signals:
            return None
        return {"phase": self.phase or "stopping", "cause": self.cause or self._signals[0],
                "signals": list(self._signals)}

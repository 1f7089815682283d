"""The fixed-rate tick loop and what it measures about itself.

Tick k is due at ``start + k * period`` on `time.monotonic()`: the schedule is computed, never
accumulated, so a slow tick delays only itself and nothing drifts over a shift. A tick's *lateness* is
how long after its slot it started. A tick later than `late_after_s` counts as late; when a tick is
more than a whole period late (a stall: the disk, the garbage collector, a swapped-out page), the slots
it missed are skipped and counted instead of being run back to back, because a burst of catch-up ticks
would only feed the tree a series of stale, identical inputs.

`TickStats` keeps the counts and the worst lateness since start, and the lateness and duration of the
last `window` ticks for the percentiles the status shows. Its reader is another thread (the HTTP
status), so the samples live in numpy ring buffers behind a lock held only for a copy.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np


class TickStats:
    """Counts and lateness/duration statistics of a tick loop; thread-safe."""

    def __init__(self, period_s: float, late_after_s: float, window: int) -> None:
        self.period_s = period_s
        self.late_after_s = late_after_s
        self._lock = threading.Lock()
        self._lateness = np.zeros(window)
        self._duration = np.zeros(window)
        self._n = 0
        self.ticks = 0
        self.late = 0
        self.skipped = 0
        self.worst_lateness_s = 0.0
        self.worst_duration_s = 0.0

    def record(self, lateness_s: float, duration_s: float, skipped: int) -> None:
        with self._lock:
            i = self._n % len(self._lateness)
            self._lateness[i] = lateness_s
            self._duration[i] = duration_s
            self._n += 1
            self.ticks += 1
            self.skipped += skipped
            if lateness_s > self.late_after_s:
                self.late += 1
            self.worst_lateness_s = max(self.worst_lateness_s, lateness_s)
            self.worst_duration_s = max(self.worst_duration_s, duration_s)

    def summary(self) -> dict[str, Any]:
        """What the status shows: rates, counts, lateness and duration in ms (p50/p99 over the window)."""
        with self._lock:
            n = min(self._n, len(self._lateness))
            lateness = self._lateness[:n].copy()
            duration = self._duration[:n].copy()
            counts = (self.ticks, self.late, self.skipped, self.worst_lateness_s, self.worst_duration_s)
        ticks, late, skipped, worst_late, worst_duration = counts

        def ms(values: np.ndarray, q: float) -> float | None:
            return round(float(np.percentile(values, q)) * 1000.0, 4) if len(values) else None

        return {
            "rate_hz": round(1.0 / self.period_s, 3), "period_ms": round(self.period_s * 1000.0, 4),
            "ticks": ticks, "late": late, "skipped": skipped,
            "late_after_ms": round(self.late_after_s * 1000.0, 4), "window": n,
            "lateness_ms": {"p50": ms(lateness, 50), "p99": ms(lateness, 99),
                            "max": round(worst_late * 1000.0, 4)},
            "duration_ms": {"p50": ms(duration, 50), "p99": ms(duration, 99),
                            "max": round(worst_duration * 1000.0, 4)},
        }


class FixedRateLoop:
    """Call a body at a fixed rate until `stop()`; see the module docstring for the schedule."""

    def __init__(self, rate_hz: float, *, late_after_s: float | None = None, window_s: float = 60.0,
                 clock: Callable[[], float] = time.monotonic,
                 wait: Callable[[float], bool] | None = None) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"tick rate must be a positive number, got {rate_hz!r}")
        self.period_s = 1.0 / rate_hz
        late = late_after_s if late_after_s is not None else self.period_s / 10.0
        self.stats = TickStats(self.period_s, late, window=max(100, int(window_s * rate_hz)))
        self._stop = threading.Event()
        # The time base and the wait are seams for a test with a fake clock; the daemon uses the
        # defaults: monotonic time, and Event.wait so that stop() ends a wait at once.
        self._clock = clock
        self._wait = wait if wait is not None else self._stop.wait

    def stop(self) -> None:
        """End the loop after the current tick (from any thread, or the body itself)."""
        self._stop.set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def run(self, body: Callable[[], None]) -> None:
        """Tick `body` until `stop()`; an exception from the body ends the loop and propagates."""
        period = self.period_s
        clock = self._clock
        start = clock()
        k = 0
        while not self._stop.is_set():
            due = start + k * period
            now = clock()
            if now < due:
                if self._wait(due - now):
                    break
                now = clock()
            lateness = now - due
            missed = int(lateness // period) if lateness >= period else 0
            k += missed
            body()
            self.stats.record(lateness, clock() - now, missed)
            k += 1

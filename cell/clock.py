"""The station clock: the one source of time for skills, built-in timers and simulated devices.

`SimClock` advances a fixed step per tick, so a simulated run is reproducible and runs as fast as
the CPU allows; `WallClock` reads `time.monotonic()` for the daemon on real devices. Both satisfy
`devices.base.Clock`, the protocol devices are written against.
"""

from __future__ import annotations

import time


class SimClock:
    """Simulated time that moves only when the tick loop calls `advance()`."""

    simulated = True

    def __init__(self, step_s: float = 0.01, start_s: float = 0.0) -> None:
        if not step_s > 0:
            raise ValueError(f"clock step must be positive, got {step_s!r}")
        self.step_s = float(step_s)
        self._ticks = 0
        self._start = float(start_s)

    def now(self) -> float:
        # Computed from the tick count, not accumulated, so 10 000 steps of 0.01 s are exactly 100 s.
        return self._start + self._ticks * self.step_s

    def advance(self, steps: int = 1) -> float:
        self._ticks += steps
        return self.now()

    @property
    def ticks(self) -> int:
        return self._ticks


class WallClock:
    """Real monotonic time; `advance()` is a no-op so the same tick loop drives both clocks."""

    simulated = False

    def __init__(self, step_s: float = 0.02) -> None:
        self.step_s = float(step_s)
        self._origin = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._origin

    def advance(self, steps: int = 1) -> float:
        return self.now()


Clock = SimClock | WallClock

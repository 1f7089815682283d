"""The station clock: the one source of time for skills, built-in timers and simulated devices.

`SimClock` advances a fixed step per tick, so a simulated run is reproducible and runs as fast as
the CPU allows; `WallClock` reads `time.monotonic()` for real devices (its `advance()` keeps the tick
rate; the daemon paces its own loop and never calls it). Both satisfy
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
    """Real monotonic time. `advance()` waits for the next tick boundary, so the same tick loop that
    runs a simulation flat out runs real devices at the station's tick rate (one tick per `step_s`)."""

    simulated = False

    def __init__(self, step_s: float = 0.02, speed: float = 1.0) -> None:
        if not step_s > 0:
            raise ValueError(f"clock step must be positive, got {step_s!r}")
        if not speed > 0:
            raise ValueError(f"clock speed must be positive, got {speed!r}")
        self.step_s = float(step_s)
        # A simulated cell may run faster than real time (`cell daemon --sim --sim-speed K`): its station
        # seconds pass K times as fast as the wall's, and its loop ticks K times as often.
        self.speed = float(speed)
        self._origin = time.monotonic()
        self._next: float | None = None

    def now(self) -> float:
        return (time.monotonic() - self._origin) * self.speed

    def advance(self, steps: int = 1) -> float:
        """Sleep until the next boundary of a fixed schedule (at most `steps` periods). A tick that
        overran by more than a period starts the next one at once and the schedule restarts from now:
        late ticks are not made up in a burst."""
        now = time.monotonic()
        due = (now if self._next is None else self._next) + self.step_s * steps
        if due - now > 0:
            time.sleep(due - now)
            self._next = due
        else:
            self._next = now if now - due > self.step_s else due
        return self.now()


Clock = SimClock | WallClock

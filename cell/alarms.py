"""Alarms and the station's event log.

A device fault or a refused operation becomes an `Alarm` with the device (or node), the reason, a
short code and the station time. The alarm's *class* says what the station does about it (the
daemon maps it to a PackML command): ``abort`` (stop now: Aborting), ``hold`` (finish safely and wait
for the operator: Holding), ``stop`` (Stopping), ``info`` (only shown). Alarms stay active until the
operator acknowledges them and the cause is gone (``Clear``).

The event log is one line per event (state changes, alarms, part fates), for stderr and the operator
page; the recorder reads both.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

ALARM_CLASSES = ("abort", "hold", "stop", "info")


@dataclass
class Alarm:
    id: int
    source: str                 # device role or node path
    reason: str
    code: str
    alarm_class: str
    time: float                 # station clock
    acknowledged: bool = False
    active: bool = True
    data: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    def __str__(self) -> str:
        return f"[{self.alarm_class}] {self.source}: {self.reason} ({self.code})"


class AlarmLog:
    """Active and past alarms; thread-safe (the daemon's HTTP thread acknowledges)."""

    def __init__(self, clock: Callable[[], float], history: int = 500) -> None:
        self._now = clock
        self._lock = threading.Lock()
        self._next = 1
        self._alarms: deque[Alarm] = deque(maxlen=history)
        self._listeners: list[Callable[[Alarm], None]] = []

    def subscribe(self, listener: Callable[[Alarm], None]) -> None:
        self._listeners.append(listener)

    def raise_alarm(self, source: str, reason: str, *, code: str = "fault", alarm_class: str = "abort",
                    **data: Any) -> Alarm:
        if alarm_class not in ALARM_CLASSES:
            raise ValueError(f"alarm class must be one of {ALARM_CLASSES}, got {alarm_class!r}")
        with self._lock:
            for alarm in self._alarms:
                # One active alarm per source and code: a fault that repeats (a move refused again with
                # other coordinates) updates it instead of flooding the operator with copies.
                if alarm.active and alarm.source == source and alarm.code == code:
                    alarm.reason = reason
                    alarm.data.update(data)
                    return alarm
            alarm = Alarm(self._next, source, reason, code, alarm_class, self._now(), data=dict(data))
            self._next += 1
            self._alarms.append(alarm)
        for listener in self._listeners:
            listener(alarm)
        return alarm

    def active(self) -> list[Alarm]:
        with self._lock:
            return [a for a in self._alarms if a.active]

    def all(self) -> list[Alarm]:
        with self._lock:
            return list(self._alarms)

    def acknowledge(self, alarm_id: int | None = None) -> int:
        """Acknowledge one alarm (or all with None); returns how many changed."""
        changed = 0
        with self._lock:
            for alarm in self._alarms:
                if alarm.active and not alarm.acknowledged and (alarm_id is None or alarm.id == alarm_id):
                    alarm.acknowledged = True
                    changed += 1
        return changed

    def clear(self) -> int:
        """Deactivate acknowledged alarms (PackML Clear); unacknowledged ones stay."""
        cleared = 0
        with self._lock:
            for alarm in self._alarms:
                if alarm.active and alarm.acknowledged:
                    alarm.active = False
                    cleared += 1
        return cleared

    def worst_class(self) -> str | None:
        order = {c: i for i, c in enumerate(ALARM_CLASSES)}
        classes = [a.alarm_class for a in self.active()]
        return min(classes, key=lambda c: order[c]) if classes else None


@dataclass
class Event:
    time: float
    source: str
    message: str
    kind: str = "info"          # info | alarm | state | part | warning

    def __str__(self) -> str:
        return f"t={self.time:.3f} {self.kind} {self.source}: {self.message}"


class EventLog:
    """The last events, and listeners (stderr, recorder, operator page)."""

    def __init__(self, clock: Callable[[], float], history: int = 1000) -> None:
        self._now = clock
        self.events: deque[Event] = deque(maxlen=history)
        self._listeners: list[Callable[[Event], None]] = []

    def subscribe(self, listener: Callable[[Event], None]) -> None:
        self._listeners.append(listener)

    def log(self, source: str, message: str, kind: str = "info") -> Event:
        event = Event(self._now(), source, message, kind)
        self.events.append(event)
        for listener in self._listeners:
            listener(event)
        return event

"""What a scenario run saw, kept for the expectations: states entered, alarms raised, events fired,
how the station process ended, and (after the run) the part records and the world's ground truth.

The runner fills it as the run goes; expectations read it. Times are station seconds, ticks count
every station tick of the scenario (across restarts of the station process).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from cell.records import PartRecord


@dataclass(frozen=True)
class StateEntry:
    time: float
    tick: int
    state: str
    command: str = ""
    cause: str = ""


@dataclass(frozen=True)
class AlarmEntry:
    time: float
    tick: int
    id: int
    source: str
    code: str
    alarm_class: str
    reason: str

    def __str__(self) -> str:
        return f"[{self.alarm_class}] {self.source}: {self.reason} ({self.code})"


@dataclass
class Moment:
    """The run at the end of one tick: what an expectation checks during the run."""

    tick: int
    time: float
    read: Callable[[str], Any]           # a signal's value now (`cell.scenario.signals`)
    state: str | None                    # the PackML state, None without a lifecycle or a process
    running: bool                        # the station process is up


@dataclass
class Trace:
    states: list[StateEntry] = field(default_factory=list)
    alarms: list[AlarmEntry] = field(default_factory=list)
    fired: dict[str, list[tuple[float, int]]] = field(default_factory=dict)   # event id -> (time, tick)
    exit_code: int | None = None
    exit_time: float | None = None
    ended_by: str = ""
    records: list[PartRecord] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    record_counts: dict[str, int] = field(default_factory=dict)
    final_time: float = 0.0
    final_tick: int = 0

    def state_at(self, time: float) -> str | None:
        current = None
        for entry in self.states:
            if entry.time > time:
                break
            current = entry.state
        return current

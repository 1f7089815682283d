"""The station's PackTags: what a line controller reads of a PackML unit (ISA-TR88.00.02, OPC 30050).

`PackTagsTracker` lives on the tick thread. It listens to the lifecycle, the alarms and the part
records, and `tags()` returns an immutable `UnitTags` snapshot; call it after every tick (a unit mode
change, which has no listener, is timed from the first call that sees it). The OPC UA server only ever
sees those snapshots, never the controller.

What each tag means here (OPC 30050 §6.3.3 Status, §6.3.4 Admin):

- ``StateCurrent``: the PackML state number (`PackMLState`), ``UnitModeCurrent``: the unit mode number.
- ``MachSpeed``: the speed setpoint in parts per minute (``SetMachSpeed``; ``[plant] design_speed`` at
  start). The station has no speed override, so the setpoint is shown, not applied.
  ``CurMachSpeed``: parts finished in the last 60 s of station time while in Execute, per minute.
- ``EquipmentBlocked``: an alarm of a code in ``[plant] blocked_alarms`` is active (a full storage).
  ``EquipmentStarved``: in Execute, the node named ``[plant] starved_node`` is running (waiting for a part).
  A cell of a line adds its handoff's (`blocked_by`, `starved_by`: a full buffer, an empty entry).
- ``ProdProcessedCount`` / ``ProdDefectiveCount``: one `PackMLCountDataType` each, ``Count`` this
  daemon run, ``AccCount`` every run of the station's records; defective = not accepted
  (`cell.daemon.counters.ACCEPTED_VERDICTS`).
- ``StopReason``: the first-out alarm: the first moving alarm (abort, stop, hold) raised since the
  station was last in Execute. It stays readable after Execute is entered again, with ``Trigger`` false.
- Times (Int32 seconds, OPC 30050 §6.3.4): ``StateCurrentTime[mode][state]`` the time in the current
  state (0 for every other cell), ``StateCumulativeTime[mode][state]`` the total since the daemon
  started, ``ModeCurrentTime[mode]`` / ``ModeCumulativeTime[mode]`` the same per mode,
  ``AccTimeSinceReset`` since the daemon started. Arrays are indexed by number (row 0, mode 0: unused).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from cell.alarms import Alarm
from cell.daemon.counters import ACCEPTED_VERDICTS
from cell.lifecycle import PackMLState, StateChange, UnitMode

S = PackMLState
STATE_SLOTS = max(s.value for s in PackMLState) + 1     # 0 .. 17
MODE_SLOTS = max(m.value for m in UnitMode) + 1         # 0 .. 3
# PackMLAlarmDataType.Category: how the alarm moved the station (cell's own numbering, docs/plant.md).
ALARM_CATEGORY = {"info": 0, "hold": 1, "stop": 2, "abort": 3}
MOVING = frozenset({"hold", "stop", "abort"})
SPEED_WINDOW_S = 60.0


@dataclass(frozen=True)
class StopReason:
    """An alarm as OPC 30050's PackMLAlarmDataType carries it."""

    id: int
    value: int            # the alarm's category (ALARM_CATEGORY) again: the standard leaves it to the builder
    message: str
    category: int
    wall: float           # when it was raised (Unix time)
    trigger: bool         # still the reason the station is out of Execute


@dataclass(frozen=True)
class UnitTags:
    station: str
    state: int
    state_name: str
    mode: int
    mach_speed: float
    cur_mach_speed: float
    blocked: bool
    starved: bool
    processed: int
    processed_acc: int
    defective: int
    defective_acc: int
    stop_reason: StopReason | None
    acc_time_s: int
    state_current_s: tuple[tuple[int, ...], ...]
    state_cumulative_s: tuple[tuple[int, ...], ...]
    mode_current_s: tuple[int, ...]
    mode_cumulative_s: tuple[int, ...]
    design_speed: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)


def _int32(seconds: float) -> int:
    # The standard's times roll over to 0 at 2**31 - 1 s (OPC 30050 §6.3.4).
    return int(seconds) % 2_147_483_647


class PackTagsTracker:
    """Builds `UnitTags` from the controller's lifecycle, the station's alarms and its part records."""

    def __init__(self, controller: Any, records: Any, *, blocked_alarms: tuple[str, ...] = (),
                 starved_node: str | None = None, design_speed: float = 60.0) -> None:
        self.controller = controller
        station = controller.station
        self.clock = station.clock
        self.station_name = station.config.name
        self.blocked_alarms = frozenset(blocked_alarms)
        self.starved_node = starved_node
        self.blocked_by: list[Any] = []     # more reasons, each a callable -> bool (cell.line.handoff)
        self.starved_by: list[Any] = []
        self.design_speed = float(design_speed)
        self._lock = threading.Lock()   # mach_speed is set from the OPC UA thread
        self._mach_speed = float(design_speed)
        acc_total, acc_bad = records.count_finished(ACCEPTED_VERDICTS)
        self._acc_base = (acc_total, acc_bad)
        self._processed = 0
        self._defective = 0
        self._finished_at: deque[float] = deque()
        self._started = self.clock.now()
        self._cumulative = [[0.0] * STATE_SLOTS for _ in range(MODE_SLOTS)]
        self._mode_cumulative = [0.0] * MODE_SLOTS
        life = controller.lifecycle
        self._entered = life.entered_at
        self._mode = life.mode.value
        self._mode_entered = self._entered
        self._stop_reason: StopReason | None = None
        self._latched = False
        life.subscribe(self._on_state)
        station.alarms.subscribe(self._on_alarm)
        records.finish_listeners.append(self._on_finished)

    # -- listeners (tick thread) ----------------------------------------------------------------------
    def _on_state(self, change: StateChange) -> None:
        self._cumulative[self._mode][change.old.value] += change.time - self._entered
        self._entered = change.time
        if change.new is S.Execute and self._stop_reason is not None:
            reason = self._stop_reason
            self._stop_reason = StopReason(reason.id, reason.value, reason.message, reason.category, reason.wall,
                                           trigger=False)
            self._latched = False

    def _on_alarm(self, alarm: Alarm) -> None:
        if self._latched or alarm.alarm_class not in MOVING or getattr(alarm, "caused_by", None) is not None:
            return        # a consequence (ISA-18.2 grouping, cell.daemon.consequences) is never the first out
        category = ALARM_CATEGORY[alarm.alarm_class]
        self._stop_reason = StopReason(alarm.id, category, f"{alarm.source}: {alarm.reason} ({alarm.code})",
                                       category, time.time(), trigger=True)
        self._latched = True

    def _on_finished(self, record: Any) -> None:
        self._processed += 1
        if str(record.verdict or "").lower() not in ACCEPTED_VERDICTS:
            self._defective += 1
        self._finished_at.append(self.clock.now())

    # -- from the OPC UA thread -----------------------------------------------------------------------
    def set_mach_speed(self, value: float) -> None:
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"MachSpeed {value}: a speed is a finite number >= 0 (parts per minute)")
        with self._lock:
            self._mach_speed = float(value)

    # -- after each tick ------------------------------------------------------------------------------
    def tags(self) -> UnitTags:
        controller = self.controller
        life = controller.lifecycle
        now = self.clock.now()
        state = life.state
        mode = life.mode.value
        if mode != self._mode:
            # A mode change happens only in a resting state (cell.lifecycle): close the old mode's slot.
            self._cumulative[self._mode][state.value] += now - self._entered
            self._mode_cumulative[self._mode] += now - self._mode_entered
            self._entered = self._mode_entered = now
            self._mode = mode
        while self._finished_at and self._finished_at[0] < now - SPEED_WINDOW_S:
            self._finished_at.popleft()
        in_state = now - self._entered
        current = [[0] * STATE_SLOTS for _ in range(MODE_SLOTS)]
        current[mode][state.value] = _int32(in_state)
        cumulative = tuple(tuple(_int32(v + (in_state if (m, s) == (mode, state.value) else 0.0))
                                 for s, v in enumerate(row)) for m, row in enumerate(self._cumulative))
        mode_current = [0] * MODE_SLOTS
        mode_current[mode] = _int32(now - self._mode_entered)
        mode_cumulative = tuple(_int32(v + (now - self._mode_entered if m == mode else 0.0))
                                for m, v in enumerate(self._mode_cumulative))
        window = min(SPEED_WINDOW_S, max(now - self._started, 1e-9))
        speed = len(self._finished_at) * 60.0 / window if state is S.Execute else 0.0
        with self._lock:
            mach_speed = self._mach_speed
        return UnitTags(
            station=self.station_name, state=state.value, state_name=state.name, mode=mode,
            mach_speed=mach_speed, cur_mach_speed=round(speed, 1),
            blocked=self._blocked(), starved=self._starved(state),
            processed=self._processed, processed_acc=self._acc_base[0] + self._processed,
            defective=self._defective, defective_acc=self._acc_base[1] + self._defective,
            stop_reason=self._stop_reason, acc_time_s=_int32(now - self._started),
            state_current_s=tuple(tuple(row) for row in current), state_cumulative_s=cumulative,
            mode_current_s=tuple(mode_current), mode_cumulative_s=mode_cumulative,
            design_speed=self.design_speed)

    def _blocked(self) -> bool:
        if any(check() for check in self.blocked_by):
            return True
        if not self.blocked_alarms:
            return False
        return any(a.code in self.blocked_alarms for a in self.controller.station.alarms.active())

    def _starved(self, state: PackMLState) -> bool:
        if state is S.Execute and any(check() for check in self.starved_by):
            return True
        if self.starved_node is None or state is not S.Execute:
            return False
        tree = self.controller.station.tree
        return tree is not None and any(node.name == self.starved_node for node in tree.active_path())

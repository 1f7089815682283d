"""What survives a crash or a power loss, and what the operator is told after a restart.

The part records already hold what matters most: every finished part is committed the moment its
fate is known, and the in-flight part with its last completed step (`cell.records`). The daemon adds
its own line in the records' ``station_state`` table: the lifecycle state (written at every change),
whether it shut down cleanly, and the parts it left unfinished at an orderly exit.

After a restart the daemon is always in Stopped (OPC 30050's initial state: nothing moves until the
operator resets), and each part an earlier run left unfinished is an alarm saying where it was and
what is known. That alarm *needs acknowledging*: Reset is refused until the operator has checked the
cell (a part may still hang in the gripper) and acknowledged it.
"""

from __future__ import annotations

import logging
import os
import time
from typing import Any

from cell.alarms import Alarm, AlarmLog
from cell.records import PartRecord, PartRecords
from devices.interfaces import VacuumGripper

log = logging.getLogger("cell.daemon")


HEARTBEAT_S = 5.0   # station time between two heartbeats: how precisely a crash's time is known


class StatePersistence:
    """The daemon's line in the part-record database.

    ``wall`` is when the daemon was last known alive: written at every state change and, as a
    heartbeat, every `HEARTBEAT_S` (`heartbeat` is a station tick listener), so after a kill -9 or a
    power loss the next start can say when the daemon died (to within a heartbeat), not when its state
    last changed. ``state_since_wall`` is when it entered that state."""

    def __init__(self, records: PartRecords) -> None:
        self.records = records
        self.previous: dict[str, Any] | None = records.load_state()
        self._line: dict[str, Any] | None = None
        self._next_beat: float | None = None

    def save(self, state: str, *, clean_exit: bool = False, open_parts: list[str] | None = None,
             wall: float | None = None) -> None:
        """Write the daemon's line; `wall` keeps an earlier time of life (default: now)."""
        now = time.time()
        since = now if self._line is None or self._line["state"] != state else self._line["state_since_wall"]
        self._line = {"state": state, "wall": now if wall is None else wall, "state_since_wall": since,
                      "pid": os.getpid(), "run_id": self.records.run_id, "clean_exit": clean_exit,
                      "open_parts": open_parts or []}
        self.records.save_state(self._line)

    def heartbeat(self, station: Any) -> None:
        """Tick listener: rewrite the line with the time now, every `HEARTBEAT_S` of station time."""
        line = self._line
        if line is None or line["clean_exit"]:
            return
        now = station.clock.now()
        if self._next_beat is None or now >= self._next_beat:
            if self._next_beat is not None:
                self.records.save_state({**line, "wall": time.time()})
            self._next_beat = now + HEARTBEAT_S


def parts_in_hand(devices: dict[str, Any]) -> list[str]:
    """The roles of the grippers that sense a part now (read before the devices are closed)."""
    held = []
    for role, device in devices.items():
        if isinstance(device, VacuumGripper):
            try:
                if device.part_detected():
                    held.append(role)
            except Exception as exc:   # a gripper that cannot tell leaves the record's place as it was
                log.warning("at exit, %s could not tell whether it holds a part: %s", role, exc)
    return held


def interrupt_at_exit(records: PartRecords, in_hand: list[str]) -> list[PartRecord]:
    """Mark this run's unfinished parts interrupted, each with its last known place, at an orderly exit.

    The tree records a part's place after each step, so a Hold between the grip and the record of the
    pick leaves the record saying "feeder" with the part in the gripper. When one part is unfinished
    and one gripper senses a part, that part is in that gripper: its record says so (a step "held at
    exit") before it is marked interrupted. With several parts or grippers the records keep what the
    tree last wrote, since which part is where cannot be told from the sensors alone.
    """
    unfinished = records.parts(run_id=records.run_id, status="in_progress")
    if len(unfinished) == 1 and len(in_hand) == 1 and unfinished[0].location != in_hand[0]:
        part = unfinished[0]
        records.step(part.id, "held at exit", location=in_hand[0], previous_location=part.location)
        log.info("%s: in the %s at exit (its record said %s)", part.id, in_hand[0], part.location or "nothing")
    return records.interrupt_open()


def close_at_exit(station: Any, records: PartRecords, reconnector: Any = None) -> list[str]:
    """Close a station's devices at an orderly exit, and mark this run's unfinished parts interrupted with
    their last known place (`interrupt_at_exit`); the ids of those parts. What the station daemon and each
    station of a line daemon do on the way out. A reconnect still running (`reconnector`) is ended first:
    it must not race the close; the grippers are asked before the devices close."""
    if reconnector is not None:
        reconnector.close()
    in_hand = parts_in_hand(station.devices)
    station.close()
    return [p.id for p in interrupt_at_exit(records, in_hand)]


def report_interrupted(records: PartRecords, previous: dict[str, Any] | None, alarms: AlarmLog,
                       alarm_class: str) -> list[Alarm]:
    """One alarm per part an earlier run left unfinished, and one if that run did not shut down cleanly."""
    raised: list[Alarm] = []
    if records.found_empty:
        raised.append(alarms.raise_alarm("records", records.empty_file_message, code="empty_database",
                                         alarm_class=alarm_class, needs_ack=True))
    parts: dict[str, PartRecord] = {p.id: p for p in records.recovered}
    left_at_exit = (previous or {}).get("open_parts") or []
    if left_at_exit:
        for part in records.parts(status="interrupted"):
            if part.id in left_at_exit:
                parts.setdefault(part.id, part)
    for part in parts.values():
        what = f"part {part.id}"
        if part.part_type:
            what += f" ({part.part_type})"
        known = []
        if part.located is not None:
            known.append("it was located")
        if part.measurement is not None:
            known.append("it was measured")
        reason = (f"{what} was interrupted after step '{part.last_step}'; last known place: "
                  f"{part.location or 'unknown'}{'; ' + ' and '.join(known) if known else ''}. "
                  "Check the cell (the gripper, the fixtures) and acknowledge before Reset")
        raised.append(alarms.raise_alarm(
            "records", reason, code="interrupted_part", alarm_class=alarm_class, needs_ack=True, part_id=part.id,
            last_step=part.last_step, location=part.location, part_type=part.part_type,
            started_wall=part.started_wall, run_id=part.run_id))
    if previous is not None and not previous.get("clean_exit", False):
        died = float(previous.get("wall") or 0.0)
        since = previous.get("state_since_wall")
        in_state = f"in state {previous.get('state')}"
        if since is not None:
            in_state += f" (since {_local(float(since))})"
        raised.append(alarms.raise_alarm(
            "daemon", f"the previous run (pid {previous.get('pid')}) ended without shutting down, {in_state}; "
                      f"last heard of at {_local(died)}: the daemon comes back in Stopped",
            code="unclean_exit", alarm_class="info", previous_state=previous.get("state"), last_alive_wall=died,
            state_since_wall=since))
    return raised


def _local(wall: float) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(wall))

"""What happens now and then: alarms, the event log, PackML states, parts and their measurements.

These arrive from listeners (the station's alarm and event logs, the telemetry bus, the daemon's
lifecycle) at any moment and from any thread, so each row takes the batch lock. They are rare next
to the tick rate, so each is one row, sent with the next flush.

Entities:

- ``log/events``: the station's event log (state changes, part fates, warnings) and PackML commands;
- ``log/alarms``: every alarm raised (``WARN`` for ``info`` alarms, ``ERROR`` otherwise);
- ``packml/state``: `rr.StateChange` with the state name; ``packml/state_number``: its PackTags number;
- ``parts/measurements/NAME``: `rr.Scalars` per measured value (mm, deg), with a ``part_id``
  component on the same row, so the part record in SQLite and the recording point at each other;
- ``parts/verdicts``: `rr.TextLog` ``P0003 bracket: reject (hole 2: +0.42 mm)``, tagged with ``part_id``;
- ``parts/located`` and ``parts/steps``: where the flange camera found a part, and each step of it;
- ``cell/ROBOT/target``: `rr.Transform3D` of the last commanded tool target (``robot/ROBOT/target_joints``
  for a joint target);
- ``telemetry/TOPIC/KEY``: numbers of any other topic (``ibvs``, ``laser``, ...), and one text line
  per message for the rest of its payload.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from typing import Any

import rerun as rr

from algo.geometry import Pose
from cell.alarms import Alarm, Event
from cell.recording.columns import ColumnBatch
from cell.tree.blackboard import json_value

Now = Callable[[], tuple[int, float]]

EVENT_LEVELS = {"alarm": "ERROR", "warning": "WARN", "state": "INFO", "part": "INFO", "info": "INFO"}


def esc(part: Any) -> str:
    return rr.escape_entity_path_part(str(part))


class EventRecorder:
    """Turns listener callbacks into rows; `now()` gives the (tick, station time) of the moment."""

    def __init__(self, batch: ColumnBatch, now: Now) -> None:
        self.batch = batch
        self.now = now
        self.enabled = True

    # -- station logs -------------------------------------------------------------------------------
    def on_alarm(self, alarm: Alarm) -> None:
        if not self.enabled:
            return
        level = "WARN" if alarm.alarm_class == "info" else "ERROR"
        tick, t = self.now()
        with self.batch.lock:
            self.batch.text_log("log/alarms").add(tick, t, str(alarm), level)

    def on_event(self, event: Event) -> None:
        if not self.enabled:
            return
        tick, t = self.now()
        with self.batch.lock:
            self.batch.text_log("log/events").add(tick, t, f"{event.source}: {event.message}",
                                                  EVENT_LEVELS.get(event.kind, "INFO"))

    def record_state(self, name: str, number: int, command: str | None = None) -> None:
        """A PackML state change (the daemon's lifecycle listener calls this through the recorder)."""
        if not self.enabled:
            return
        tick, t = self.now()
        with self.batch.lock:
            self.batch.state("packml/state").add(tick, t, name)
            self.batch.scalar("packml/state_number").add(tick, t, float(number))
            text = f"PackML {command} -> {name} ({number})" if command else f"PackML -> {name} ({number})"
            self.batch.text_log("log/events").add(tick, t, text, "INFO")

    # -- telemetry ----------------------------------------------------------------------------------
    def on_measurement(self, payload: Mapping[str, Any]) -> None:
        part_id = str(payload.get("part_id", ""))
        part = payload.get("part")
        verdict = str(payload.get("verdict", ""))
        reasons = payload.get("reasons") or []
        tick, t = self.now()
        with self.batch.lock:
            for name, value in dict(payload.get("values") or {}).items():
                number = finite(value)
                if number is not None:
                    self.batch.scalar(f"parts/measurements/{esc(name)}").add(tick, t, number, part_id=part_id)
            why = f" ({'; '.join(str(r) for r in reasons)})" if reasons else ""
            level = "INFO" if verdict.lower() in ("accept", "accepted", "ok", "pass") else "WARN"
            self.batch.text_log("parts/verdicts").add(tick, t, f"{part_id} {part or '?'}: {verdict}{why}", level,
                                                      part_id=part_id)

    def on_located(self, payload: Mapping[str, Any]) -> None:
        part_id = str(payload.get("part_id", ""))
        fields = ", ".join(f"{k}={_short(payload[k])}" for k in ("part", "x_mm", "y_mm", "angle_deg", "score",
                                                                  "camera") if k in payload)
        tick, t = self.now()
        with self.batch.lock:
            self.batch.text_log("parts/located").add(tick, t, f"{part_id} located: {fields}", "INFO", part_id=part_id)

    def on_part(self, payload: Mapping[str, Any]) -> None:
        part_id = str(payload.get("part_id", ""))
        tick, t = self.now()
        with self.batch.lock:
            self.batch.text_log("parts/steps").add(
                tick, t, f"{part_id} {payload.get('step', '')} -> {payload.get('location', '')}", "INFO",
                part_id=part_id)

    def on_target(self, payload: Mapping[str, Any]) -> None:
        robot = esc(payload.get("robot", "robot"))
        pose = payload.get("pose")
        joints = payload.get("joints")
        tick, t = self.now()
        with self.batch.lock:
            if isinstance(pose, Pose) or (isinstance(pose, list | tuple) and len(pose) == 6):
                self.batch.pose(f"cell/{robot}/target").add(tick, t, tuple(float(v) for v in pose))
                self.batch.text_log("log/events").add(tick, t, f"{robot}: target {pose}", "DEBUG")
            elif joints is not None:
                values = [float(v) for v in joints]
                self.batch.scalar(f"robot/{robot}/target_joints", len(values)).add(tick, t, values)
                self.batch.text_log("log/events").add(tick, t, f"{robot}: joint target "
                                                      f"{' '.join(f'{v:.4f}' for v in values)}", "DEBUG")

    def on_other(self, topic: str, payload: Mapping[str, Any]) -> None:
        """Any other topic: its numbers as scalars, everything else as one line of JSON."""
        tick, t = self.now()
        rest: dict[str, Any] = {}
        with self.batch.lock:
            for key, value in payload.items():
                number = finite(value)
                if number is not None and not isinstance(value, bool):
                    self.batch.scalar(f"telemetry/{esc(topic)}/{esc(key)}").add(tick, t, number)
                elif _is_vector(value):
                    values = [float(v) for v in value]
                    column = self.batch.scalar(f"telemetry/{esc(topic)}/{esc(key)}/{len(values)}", len(values))
                    column.add(tick, t, values)
                else:
                    rest[key] = value
            if rest:
                text = json.dumps(json_value(rest), separators=(",", ":"), sort_keys=True, default=str)
                self.batch.text_log(f"telemetry/{esc(topic)}").add(tick, t, text[:1000], "DEBUG")


def finite(value: Any) -> float | None:
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, int | float) and math.isfinite(value):
        return float(value)
    return None


def _is_vector(value: Any) -> bool:
    return (isinstance(value, list | tuple) and 0 < len(value) <= 16
            and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value))


def _short(value: Any) -> str:
    return f"{value:.3f}" if isinstance(value, float) else str(value)

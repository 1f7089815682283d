"""The cell's devices in a recording: digital I/O, robots, and zone handshakes from telemetry.

Read after every tick, written only when something changed, so a cell waiting for a part costs a
few reads and comparisons per tick and nothing on disk.

Entities (roles as in the station file):

- ``io/ROLE/SIGNAL``: `rr.Scalars` 0/1 at each change, drawn as a staircase (a static
  `rr.SeriesLines` with ``StepAfter``), and every signal's value at the start of each segment.
- ``cell/ROBOT/tcp``: `rr.Transform3D` of the tool in the robot base frame (``cell/ROBOT``), in
  metres, whenever the pose changed; ``robot/ROBOT/joints``: `rr.Scalars`, one series per joint
  (rad, or mm for a prismatic joint), when they changed (see `SignalLog`); ``robot/ROBOT/state``:
  `rr.StateChange` of the controller's mode and safety state (``RUNNING / NORMAL``, ``IDLE / PROTECTIVE_STOP``).
- ``zones/ZONE/SIDE/state`` (`rr.StateChange`) and ``zones/ZONE/SIDE/SIGNAL`` (`rr.Scalars`) from
  the ``zone`` telemetry topic.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import rerun as rr

from cell.recording.columns import ColumnBatch
from devices.base import Device
from devices.interfaces import DigitalIO, Robot

log = logging.getLogger("cell.recording")

STEP = rr.SeriesLines(interpolation_mode="StepAfter")


def esc(part: str) -> str:
    return rr.escape_entity_path_part(str(part))


@dataclass
class WatchedIO:
    role: str
    signals: list[str]
    read: Callable[[str], bool]
    entities: list[str]
    last: list[float | None] = field(default_factory=list)


@dataclass
class WatchedRobot:
    role: str
    robot: Robot
    joints_entity: str
    tcp_entity: str
    state_entity: str
    last_pose: tuple[float, ...] | None = None
    last_joints: tuple[float, ...] | None = None
    last_state: str | None = None
    next_joints_s: float = 0.0
    was_moving: bool = False
    failed: bool = False


def unique_devices(devices: Mapping[str, Device], kind: type) -> list[tuple[str, Any]]:
    """(role, device) for each distinct device of `kind`; an alias (``io = "robot"``) is recorded once,
    under the first role that names it."""
    seen: set[int] = set()
    out: list[tuple[str, Any]] = []
    for role, device in devices.items():
        if id(device) in seen or not isinstance(device, kind):
            continue
        seen.add(id(device))
        out.append((role, device))
    return out


class SignalLog:
    """Reads the devices after each tick. `joints_s` > 0 reads a moving robot's joints at most that
    often (and always when a motion starts or ends); 0 reads them every tick."""

    def __init__(self, batch: ColumnBatch, devices: Mapping[str, Device], *, joints_s: float = 0.0) -> None:
        self.batch = batch
        self.joints_s = joints_s
        self.io: list[WatchedIO] = []
        self.robots: list[WatchedRobot] = []
        self._zone_last: dict[str, Any] = {}
        for role, device in unique_devices(devices, DigitalIO):
            try:
                names = list(device.signals())
            except Exception as exc:  # a device that cannot list its signals is simply not recorded
                log.warning("recording: cannot list the signals of %s: %s", role, exc)
                continue
            entities = [f"io/{esc(role)}/{esc(name)}" for name in names]
            self.io.append(WatchedIO(role, names, device.read, entities, [None] * len(names)))
        for role, device in unique_devices(devices, Robot):
            self.robots.append(WatchedRobot(role, device, f"robot/{esc(role)}/joints", f"cell/{esc(role)}/tcp",
                                            f"robot/{esc(role)}/state"))

    @property
    def robot_roles(self) -> list[str]:
        return [r.role for r in self.robots]

    def log_static(self, rec: rr.RecordingStream) -> None:
        for io in self.io:
            for entity in io.entities:
                rec.log(entity, STEP, static=True)
        for robot in self.robots:
            rec.log(robot.tcp_entity, rr.TransformAxes3D(0.08, show_frame=False), static=True)
            try:
                count = robot.robot.joint_count()
            except Exception:
                count = 0
            if count:
                rec.log(robot.joints_entity, rr.SeriesLines(names=[f"j{i}" for i in range(count)]), static=True)

    def full_state(self, tick: int, t: float) -> None:
        """Every signal and robot value now, at the start of a segment."""
        for io in self.io:
            io.last = [None] * len(io.signals)
        for robot in self.robots:
            robot.last_pose = robot.last_joints = None
            robot.last_state = None
            robot.next_joints_s = 0.0
        self.on_tick(tick, t)

    def on_tick(self, tick: int, t: float) -> None:
        for io in self.io:
            last = io.last
            read = io.read
            for i, name in enumerate(io.signals):
                try:
                    value = 1.0 if read(name) else 0.0
                except Exception:
                    continue
                old = last[i]
                if old == value:
                    continue
                last[i] = value
                self.batch.scalar(io.entities[i]).add(tick, t, value)
        for robot in self.robots:
            if not robot.failed:
                self._robot(robot, tick, t)

    def _robot(self, robot: WatchedRobot, tick: int, t: float) -> None:
        try:
            pose = tuple(robot.robot.tcp_pose())
            state = robot.robot.state()
            joints: tuple[float, ...] | None = None
            # The simulated arm computes its joints by IK on demand during a linear move (about 2 ms);
            # a real controller reports them every cycle. So joints are read every tick only when
            # asked (joints_s = 0), else at most every joints_s while moving, and at each start and stop.
            if (self.joints_s <= 0 or t >= robot.next_joints_s or state.moving != robot.was_moving
                    or robot.last_joints is None):
                joints = tuple(robot.robot.joint_positions())
                robot.next_joints_s = t + self.joints_s
            robot.was_moving = state.moving
        except Exception as exc:
            # A robot that cannot report (link down) is an alarm elsewhere; here it just stops the
            # per-tick reads so a dead link is not retried (and logged) 50 times a second.
            robot.failed = True
            self.batch.text_log("log/events").add(tick, t, f"{robot.role}: recording stopped reading it: {exc}",
                                                  "WARN")
            return
        if pose != robot.last_pose:
            robot.last_pose = pose
            self.batch.pose(robot.tcp_entity).add(tick, t, pose)
        if joints is not None and joints != robot.last_joints:
            robot.last_joints = joints
            self.batch.scalar(robot.joints_entity, len(joints)).add(tick, t, joints)
        text = f"{state.mode} / {state.safety}"
        if text != robot.last_state:
            robot.last_state = text
            self.batch.state(robot.state_entity).add(tick, t, text)

    # -- zone telemetry -------------------------------------------------------------------------------
    def on_zone(self, tick: int, t: float, payload: Mapping[str, Any]) -> None:
        base = f"zones/{esc(payload.get('zone', 'zone'))}/{esc(payload.get('side', 'side'))}"
        state = str(payload.get("state", ""))
        if self._zone_last.get(base) != state:
            self._zone_last[base] = state
            self.batch.state(f"{base}/state").add(tick, t, state)
        signals = payload.get("signals") or {}
        for name, value in dict(signals).items():
            entity = f"{base}/{esc(name)}"
            number = float(bool(value)) if isinstance(value, bool) else _number(value)
            if number is None or self._zone_last.get(entity) == number:
                continue
            self._zone_last[entity] = number
            self.batch.scalar(entity).add(tick, t, number)


def _number(value: Any) -> float | None:
    if isinstance(value, int | float):
        return float(value)
    return None

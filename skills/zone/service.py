"""The station's collision zones at run time: one `ZoneSide` per zone, polled at the start of every tick.

The zone machines (`skills.zone.protocol`) must keep answering whatever the station's tree does: the
arbiter grants the neighbour while our tree waits for a part, a stopped station still watches its
robot leave the zone. So they do not live in a skill but in the station service ``zones``, started when the station is
built (`start`, in the ``cell.services`` entry points; or by the first zone skill's ``setup()`` where
no station started it) and polled by the station before each tree tick (``Station.pollers``), also on
the daemon's ticks without a tree.

Per tick and zone, after the machines' poll:

- a release asked while the robot may still be in the zone completes (``left()``) once the whole
  robot (every link, its tool and the part it holds: `devices.collision.arms`) is out of the zone's
  volume and the arm is at rest (a robot stopped on its way in coasts while braking),
  so a station stopped inside keeps the zone until the robot has left;
- a zone lost while the robot may be in it (grant withdrawn, the peer's CLR falling: FAULT) stops
  the robot, and every FAULT raises an alarm with its reason (``zone_timeout`` or ``zone_fault``);
- a robot found in the box without holding the zone is stopped and alarmed (``zone_intrusion``);
- the state and every signal of each machine go to the ``zone`` telemetry topic when they change,
  and every transition to the event log, so a recording shows them per tick.
"""

from __future__ import annotations

from collections.abc import Mapping, MutableMapping
from dataclasses import dataclass
from typing import Any

from cell.alarms import AlarmLog, EventLog
from cell.errors import ConfigError
from cell.telemetry import Telemetry
from cell.tree.node import Node, NodeError, TreeContext
from devices.base import Clock
from devices.collision.arms import body_for, robot_capsules
from devices.collision.shapes import Capsule
from devices.interfaces import DigitalIO, Robot
from skills.zone.config import ZoneSpec, check_zone_against_line, read_zones
from skills.zone.guard import GuardedRobot, guard
from skills.zone.protocol import (
    ZoneArbiter,
    ZoneConfigError,
    ZonePeer,
    ZoneRequester,
    ZoneState,
    ZoneTransition,
)

# The protocol's timeout reasons (`ZoneRequester._grant_timeout`, `_clear_timeout`,
# `_release_timed_out`) against its faults without a wait; the summary counts the two apart.
_TIMEOUT_MARKS = ("no grant from", "did not clear the zone within", "kept the grant", "not steady for",
                  "zone still granted to", "did not fall within", "was already high at the request")


def is_timeout(reason: str) -> bool:
    """True for a FAULT reason that is a timeout (a wait that ran out), False for a broken hold or I/O."""
    return any(mark in reason for mark in _TIMEOUT_MARKS)


@dataclass
class ZoneCounts:
    requests: int = 0
    visits: int = 0
    faults: int = 0
    timeouts: int = 0
    intrusions: int = 0


class ZoneSide:
    """One zone as this station sees it: its machines, its robot, and the watch on the robot's exit."""

    def __init__(self, spec: ZoneSpec, io: DigitalIO, robot: Robot | None, clock: Clock, *,
                 alarms: AlarmLog | None, events: EventLog | None, telemetry: Telemetry | None) -> None:
        self.spec = spec
        self.name = spec.name
        self.io = io
        self.robot = robot
        # The robot's volumes from its own kinematics (a UR5's links, a SCARA's, a gantry's tool).
        self.body = body_for(robot, spec.volumes) if robot is not None else None
        self.clock = clock
        self.alarms = alarms
        self.events = events
        self.telemetry = telemetry
        self.counts = ZoneCounts()
        self.holder: str | None = None        # the node path that holds the reservation
        self.exit_pending = False             # released with the robot maybe inside: left() once it is out
        self.peer_side: ZonePeer | None = None
        self.requester: ZoneRequester | None = None
        self.arbiter: ZoneArbiter | None = None
        try:
            if spec.requests and spec.arbitrates:
                self.peer_side = ZonePeer(spec.name, io, spec.signals, clock, spec.timing, wins_ties=spec.wins_ties,
                                          peer=spec.peer)
                self.requester, self.arbiter = self.peer_side.requester, self.peer_side.arbiter
            elif spec.requests:
                self.requester = ZoneRequester(spec.name, io, spec.signals, clock, spec.timing, peer=spec.peer,
                                               wins_ties=spec.wins_ties)
            else:
                self.arbiter = ZoneArbiter(spec.name, io, spec.signals, clock, spec.timing, peer=spec.peer,
                                           wins_ties=spec.wins_ties)
        except ZoneConfigError as exc:
            raise spec.error(None, str(exc)) from None
        for machine in (self.requester, self.arbiter):
            if machine is not None:
                machine.subscribe(self._on_transition)
        self._published: dict[str, Any] = {}
        self._intruding = False

    # -- what the skills use ----------------------------------------------------------------------------
    def need_requester(self) -> ZoneRequester:
        if self.requester is None:
            raise KeyError(f"zone {self.name!r} of this station only grants (no request_out / grant_in): its "
                           "robot never enters it")
        return self.requester

    def robot_in_zone(self) -> bool:
        """Any part of the robot (a link, its tool, a part) is inside the zone's volume now (the truth the
        exit watch and intrusions use)."""
        return self.volume_inside() is not None

    def volume_inside(self) -> Capsule | None:
        """The first of the robot's volumes found inside the zone, or None."""
        if self.robot is None or self.spec.box is None or self.body is None:
            return None
        return self.spec.box.intrudes(robot_capsules(self.robot, self.body))

    def held(self) -> bool:
        """The zone is ours to be in: entered (INSIDE) or on the way out (LEAVING)."""
        req = self.requester
        return req is not None and req.state in (ZoneState.INSIDE, ZoneState.LEAVING)

    def robot_out(self) -> bool:
        """The robot is out of the zone and stays out: all of it outside the zone's volume and the arm at
        rest (a robot stopped on its way in still coasts while it brakes)."""
        if self.robot is None:
            return True
        return not self.robot_in_zone() and not self.robot.state().moving

    def finish_visit(self) -> bool:
        """The visit is over (the child finished, a halt, a release): give the zone back. With the robot
        out (`robot_out`) it is released now (CLR up, REQ down); with the robot still in the box, or still
        moving, it stays held and is released by `poll` once the robot is out and at rest. Returns True
        when the robot was out."""
        req = self.need_requester()
        self.holder = None
        state = req.state
        if state is ZoneState.INSIDE:
            req.leaving()
        elif state in (ZoneState.REQUESTED, ZoneState.GRANTED):
            req.release()
        if req.robot_clear:
            self.exit_pending = False
            return True
        if not self.robot_out():
            self.exit_pending = True
            return False
        req.left()
        self.exit_pending = False
        return True

    # -- per tick ---------------------------------------------------------------------------------------
    def poll(self, now: float) -> None:
        if self.peer_side is not None:
            self.peer_side.poll(now)
        elif self.requester is not None:
            self.requester.poll(now)
        elif self.arbiter is not None:
            self.arbiter.poll(now)
        req = self.requester
        if req is not None:
            if self.exit_pending and self.robot_out():
                self.exit_pending = False
                req.left()
            inside = self.volume_inside() if req.robot_clear else None
            if inside is not None and not self._intruding:
                self._intrusion(inside)
            self._intruding = inside is not None
        self._publish()

    def _intrusion(self, volume: Capsule) -> None:
        # Part of the robot is in the zone but the zone is not ours: a move that bypassed the handshake.
        # Stop it, once: moving it out again must stay possible.
        assert self.robot is not None
        self.robot.stop()
        self.counts.intrusions += 1
        self._alarm(f"{self.robot.name} is in zone {self.name} without holding it (its {volume.name}): stopped",
                    "zone_intrusion", "abort")

    def _on_transition(self, change: ZoneTransition) -> None:
        if self.events is not None:
            reason = f": {change.reason}" if change.reason else ""
            self.events.log(f"zone {self.name}", f"{change.side} {change.old} -> {change.new} "
                                                 f"({change.trigger}){reason}", "state")
        req = self.requester
        if change.side == "requester" and req is not None:
            if change.new == "REQUESTED" and change.old == "FREE":
                self.counts.requests += 1
            elif change.new == "INSIDE":
                self.counts.visits += 1
            elif change.new == "FAULT" and change.old != "FAULT":
                self._on_fault(req, change.reason)
        self._publish(change)

    def _on_fault(self, req: ZoneRequester, reason: str) -> None:
        timeout = is_timeout(reason)
        self.counts.faults += 1
        self.counts.timeouts += timeout
        if not req.robot_clear and self.robot is not None:
            self.robot.stop()   # the zone is no longer ours while the robot may be in it
            reason = f"{reason}; {self.robot.name} stopped"
        self._alarm(reason, "zone_timeout" if timeout else "zone_fault", self.spec.alarm_class)

    def _alarm(self, reason: str, code: str, alarm_class: str) -> None:
        if self.alarms is not None:
            self.alarms.raise_alarm(f"zone {self.name}", reason, code=code, alarm_class=alarm_class)

    def status(self) -> list[dict[str, Any]]:
        return [m.status() for m in (self.requester, self.arbiter) if m is not None]

    def _publish(self, change: ZoneTransition | None = None) -> None:
        telemetry = self.telemetry
        if telemetry is None or not telemetry.active:
            return
        for status in self.status():
            side = status["side"]
            key = (status["state"], tuple(sorted(status["signals"].items())))
            if change is None and self._published.get(side) == key:
                continue
            self._published[side] = key
            payload = dict(status)
            if change is not None and change.side == side:
                payload["transition"] = change.as_dict()
            telemetry.publish("zone", **payload)


class ZoneService:
    """Every zone of one station (the ``zones`` service); `poll` is one of the station's pollers."""

    def __init__(self, sides: Mapping[str, ZoneSide]) -> None:
        self.sides = dict(sides)

    def side(self, name: str) -> ZoneSide:
        try:
            return self.sides[name]
        except KeyError:
            known = ", ".join(sorted(self.sides)) or "none"
            raise KeyError(f"no zone {name!r} in the station's [zones] (zones: {known})") from None

    def poll(self, now: float) -> None:
        for side in self.sides.values():
            side.poll(now)

    def run_summary(self) -> dict[str, Any]:
        """What `cell run` reports: timeouts and other faults, visits, intrusions (all zones)."""
        sides = self.sides.values()
        return {"zone_timeouts": sum(s.counts.timeouts for s in sides),
                "zone_faults": sum(s.counts.faults - s.counts.timeouts for s in sides),
                "zone_intrusions": sum(s.counts.intrusions for s in sides),
                "zone_visits": {s.name: s.counts.visits for s in sides}}

    @classmethod
    def build(cls, specs: Mapping[str, ZoneSpec], devices: Mapping[str, Any], clock: Clock, *,
              alarms: AlarmLog | None = None, events: EventLog | None = None,
              telemetry: Telemetry | None = None) -> ZoneService:
        """The sides for `specs` on the station's devices; a missing or wrong device is a config error."""
        sides: dict[str, ZoneSide] = {}
        for name, spec in specs.items():
            io = _device(spec, "io", spec.io, devices, DigitalIO, "a digital I/O")
            robot = _device(spec, "robot", spec.robot, devices, Robot, "a robot") if spec.robot else None
            sides[name] = ZoneSide(spec, io, robot, clock, alarms=alarms, events=events, telemetry=telemetry)
        return cls(sides)


def _device(spec: ZoneSpec, key: str, role: str, devices: Mapping[str, Any], kind: type, what: str) -> Any:
    device = devices.get(role)
    if device is None:
        raise spec.error(key, f"no device '{role}' in the station's [devices] (roles: "
                              f"{', '.join(sorted(devices)) or 'none'})")
    if not isinstance(device, kind):
        raise spec.error(key, f"device '{role}' is not {what}")
    return device


def start(context: TreeContext) -> None:
    """The ``zones`` station service (entry point in ``cell.services``): started when the station is
    built, whatever its tree is, for a station with a ``[zones]`` table."""
    station = context.services.station
    if station is not None and station.table("zones").data:
        zone_service_for(context)


def zone_service_for(context: TreeContext) -> ZoneService:
    """The station's zone service, made on first use from its ``[zones]`` table (checked against the
    line when the station runs in one) and added to the station's pollers."""
    services = context.services
    service = services.plugins.get("zones")
    if isinstance(service, ZoneService):
        return service
    station, pollers, line = services.station, services.pollers, services.line
    if station is None or pollers is None:
        raise LookupError("zone skills need a station ([zones] table, pollers): run the tree in one")
    tick_s = line.tick_s if line is not None else 1.0 / station.tick_hz
    specs = read_zones(station.table("zones"), tick_s=tick_s)
    service = ZoneService.build(specs, context.devices, context.clock, alarms=services.alarms,
                                events=services.events, telemetry=services.telemetry)
    if line is not None:
        for spec in specs.values():
            check_zone_against_line(spec, line.station, line)
    services.plugins["zones"] = service
    pollers.append(service.poll)
    _guard_robots(service, context.devices)
    return service


def _guard_robots(service: ZoneService, devices: Any) -> None:
    """Put each zone robot behind its zones (`skills.zone.guard`) under its role, so that every skill's
    move is checked against the zones the station does not hold."""
    if not isinstance(devices, MutableMapping):
        return
    by_robot: dict[str, list[ZoneSide]] = {}
    for side in service.sides.values():
        if side.robot is not None and side.spec.robot is not None:
            by_robot.setdefault(side.spec.robot, []).append(side)
    for role, sides in by_robot.items():
        device = devices.get(role)
        if device is not None and not isinstance(device, GuardedRobot):
            guarded = guard(device, sides)
            # Every role of that one device (``io = "robot"``) gets the guard: the station keeps one
            # device under both roles, polled and alarmed once (`cell.daemon.health`).
            for alias in [r for r, d in devices.items() if d is device]:
                devices[alias] = guarded


def zone_service(node: Node) -> ZoneService:
    """`zone_service_for` the node's station; a `NodeError` outside a station."""
    try:
        return zone_service_for(node.ctx)
    except LookupError as exc:
        raise NodeError(node, str(exc)) from None


__all__ = ["ConfigError", "ZoneService", "ZoneSide", "is_timeout", "start", "zone_service", "zone_service_for"]

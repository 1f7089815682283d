"""Vacuum gripper skills: Pick, Place, PartHeld, SetVacuum.

Pick and Place run their steps one after the other without blocking a tick (approach above, go down,
vacuum on/off, wait for the vacuum sensor, go up). The vacuum sensor is the truth: a pick that does not
seal is a failure, a part that is lost on the way up or before it is released is a fault with an alarm,
never a silent success. On a halt the robot stops and the vacuum is left as it is: a part held stays
held (vacuum kept on while a part is held).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from algo.geometry import Pose
from cell.tree.ports import FLOAT, INT, DevicePort, InputPort
from cell.tree.skill import ConditionSkill, Skill
from cell.tree.status import IDLE, RUNNING, SUCCESS, Status
from devices.base import OpStatus
from devices.interfaces import Robot, VacuumGripper
from skills.targets import POSE_REF, TARGET_TABLES, StationTargets, announce_target, station_targets

WAIT = "wait"


@dataclass
class Step:
    """One step of a pick or place. `start` returns the status to poll (None: nothing to wait for);
    `during` runs on every tick while that status is pending and `after` once it is done: each returns
    None (fine), `WAIT` (not yet) or a failure reason."""

    name: str
    start: Callable[[], OpStatus[None] | None]
    after: Callable[[], str | None] | None = None
    during: Callable[[], str | None] | None = None


class _GripperMove(Skill):
    """Shared machinery of Pick and Place: a short list of steps, each polled to completion."""

    PORTS = (
        InputPort("pose", POSE_REF, description="where the part is (pick) or goes (place): pose, {key} or name"),
        InputPort("approach_mm", FLOAT, 50.0, "height above the pose to approach from and leave to"),
        InputPort("speed", FLOAT, 0.0, "linear speed mm/s; 0 = the station's default"),
        InputPort("accel", FLOAT, 0.0, "linear acceleration mm/s^2; 0 = the station's default"),
        InputPort("vacuum_timeout_ms", INT, 1000, "time allowed for the vacuum sensor to change"),
        InputPort("timeout_ms", INT, 60000, "time allowed for the whole pick or place"),
    )
    DEVICES = (DevicePort("robot", Robot, "the robot carrying the gripper"),
               DevicePort("gripper", VacuumGripper, "the vacuum gripper"))
    TABLES = TARGET_TABLES

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.steps: list[Step] = []
        self.index = 0
        self.current: OpStatus[None] | None = None
        self.step_started = 0.0
        self.deadline = 0.0
        self.problem: str | None = None
        self.targets = StationTargets.empty()

    def setup(self, **kwargs: Any) -> None:
        self.targets = station_targets(self)

    def plan(self, robot: Robot, gripper: VacuumGripper, pose: Pose, above: Pose) -> list[Step]:
        raise NotImplementedError

    def initialise(self) -> None:
        super().initialise()
        self.problem = None
        self.index = 0
        self.current = None
        robot: Robot = self.dev("robot")
        gripper: VacuumGripper = self.dev("gripper")
        for device in (robot, gripper):
            standing = device.fault()
            if standing is not None:
                self.raise_alarm(standing.device, standing.reason, code=standing.code)
                self.problem = f"{standing.device}: {standing.reason}"
                return
        try:
            pose = self.targets.pose(self.get_input("pose"))
        except KeyError as exc:
            self.problem = str(exc.args[0])
            return
        above = pose.moved(dz=self.get_input("approach_mm"))
        for target in (pose, above):
            problem = self.targets.check_pose(robot, target)
            if problem:
                self.problem = f"not moving: {problem}"
                return
        self.deadline = self.clock.now() + self.get_input("timeout_ms") / 1000.0
        self.steps = self.plan(robot, gripper, pose, above)
        self._start_step()

    def _start_step(self) -> None:
        self.step_started = self.clock.now()
        self.current = self.steps[self.index].start()

    def move(self, robot: Robot, pose: Pose) -> Callable[[], OpStatus[None]]:
        speed = self.get_input("speed") or self.targets.motion.linear_speed
        accel = self.get_input("accel") or self.targets.motion.linear_accel

        def start() -> OpStatus[None]:
            announce_target(self, robot, pose=pose)
            return robot.move_linear(pose, speed, accel)
        return start

    def wait_vacuum(self, gripper: VacuumGripper, detected: bool, what: str) -> Callable[[], str | None]:
        """Passes once the sensor reads `detected`; `what` after the vacuum timeout."""

        def check() -> str | None:
            if gripper.part_detected() == detected:
                return None
            if (self.clock.now() - self.step_started) * 1000.0 >= self.get_input("vacuum_timeout_ms"):
                return what
            return WAIT
        return check

    @staticmethod
    def still_held(gripper: VacuumGripper, what: str) -> Callable[[], str | None]:
        return lambda: None if gripper.part_detected() else what

    def update(self) -> Status:
        if self.problem is not None:
            return self.fail(self.problem)
        while self.index < len(self.steps):
            step = self.steps[self.index]
            current = self.current
            if current is not None and not current.done:
                if self.clock.now() > self.deadline:
                    self.dev("robot").stop()
                    return self.fail(f"{step.name}: not finished within {self.get_input('timeout_ms')} ms")
                reason = step.during() if step.during is not None else None
                if reason is not None:
                    self.dev("robot").stop()
                    return self.part_lost(reason)
                return RUNNING
            if current is not None and current.error is not None:
                return self.fault(current.error)
            if step.after is not None:
                reason = step.after()
                if reason == WAIT:
                    return RUNNING
                if reason is not None:
                    return self.on_check_failed(step.name, reason)
            self.index += 1
            if self.index < len(self.steps):
                self._start_step()
        return SUCCESS

    def on_check_failed(self, step: str, reason: str) -> Status:
        return self.fail(reason)

    def part_lost(self, reason: str) -> Status:
        self.raise_alarm(self.path, reason, code="part_dropped", alarm_class="abort")
        return self.fail(reason)

    def terminate(self, new_status: Status) -> None:
        if new_status is IDLE and self.current is not None and not self.current.done:
            self.dev("robot").stop()
            self.log("halted: robot stopped, vacuum left as it is")


class Pick(_GripperMove):
    """Pick a part with the vacuum gripper: approach above `pose`, go down, vacuum on, wait for the vacuum
    sensor, go up, check the part is still there. No seal: vacuum off, back up, FAILURE. Lost on the way
    up: a fault with an alarm."""

    def plan(self, robot: Robot, gripper: VacuumGripper, pose: Pose, above: Pose) -> list[Step]:
        dropped = "part dropped while lifting"
        return [
            Step("approach", self.move(robot, above)),
            Step("descend", self.move(robot, pose)),
            Step("vacuum on", lambda: gripper.set_vacuum(True)),
            Step("seal", lambda: None,
                 self.wait_vacuum(gripper, True, "no part under the cup: the vacuum did not seal")),
            Step("lift", self.move(robot, above), self.still_held(gripper, dropped), self.still_held(gripper, dropped)),
        ]

    def on_check_failed(self, step: str, reason: str) -> Status:
        if step == "lift":
            return self.part_lost(reason)
        if step == "seal":
            # Nothing to hold: release the vacuum and leave the robot where it is (above the part is next).
            self.dev("gripper").set_vacuum(False)
        return self.fail(reason)


class Place(_GripperMove):
    """Place the held part at `pose`: approach above, go down (the part must stay held), vacuum off, wait
    for the sensor to clear, go up. No part held at the start: FAILURE without moving."""

    def initialise(self) -> None:
        gripper: VacuumGripper = self.dev("gripper")
        super().initialise()
        if self.problem is None and not gripper.part_detected():
            self.problem = "no part held: nothing to place"

    def plan(self, robot: Robot, gripper: VacuumGripper, pose: Pose, above: Pose) -> list[Step]:
        held = self.still_held(gripper, "part dropped before it was placed")
        return [
            Step("approach", self.move(robot, above), during=held),
            Step("descend", self.move(robot, pose), during=held),
            Step("vacuum off", lambda: gripper.set_vacuum(False)),
            Step("release", lambda: None, self.wait_vacuum(gripper, False, "the part did not release: vacuum "
                                                                           "sensor still on after vacuum off")),
            Step("leave", self.move(robot, above)),
        ]


class PartHeld(ConditionSkill):
    """SUCCESS while the vacuum sensor says a part is held. Put it first in a ReactiveSequence around a move
    to stop the robot as soon as a carried part is lost."""

    DEVICES = (DevicePort("gripper", VacuumGripper, "the vacuum gripper"),)

    def update(self) -> Status:
        if self.dev("gripper").part_detected():
            return SUCCESS
        return self.fail("no part held")


class SetVacuum(Skill):
    """Switch the vacuum on or off and wait for the device to confirm."""

    PORTS = (InputPort("on", bool, True, "vacuum on (true) or off (false)"),)
    DEVICES = (DevicePort("gripper", VacuumGripper, "the vacuum gripper"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.write: OpStatus[None] | None = None

    def initialise(self) -> None:
        super().initialise()
        self.write = self.dev("gripper").set_vacuum(self.get_input("on"))

    def update(self) -> Status:
        assert self.write is not None
        if not self.write.done:
            return RUNNING
        return SUCCESS if self.write.error is None else self.fault(self.write.error)


def register(registry: Any) -> None:
    for cls in (Pick, Place, PartHeld, SetVacuum):
        registry.register(cls, origin="skills.gripper")


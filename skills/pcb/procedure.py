"""Skills written as one procedure: the steps of a repair operation in order, every wait a ``yield``.

A PCB repair skill is a short sequence of device operations (move, switch the hot air, dwell, grab a
frame, ...), each waited for. `ProcedureSkill` runs it as a generator: ``update()`` resumes it once
per tick, so a step that waits is ``yield from self.wait(status, ...)`` and the code reads in the
order the cell acts, while no tick ever blocks. Every wait is bounded twice: by its own time limit
and by the skill's ``timeout_ms``.

A step that cannot go on raises `StepFailed` with a short code and a reason; the skill returns
FAILURE with both, writes them to its ``failure`` output (the part record's reason) and raises an
alarm when the cause is a device fault. ``terminate()`` closes the procedure and calls `cleanup`
on every way out (success, failure, halt); an unexpected exception calls it too before it
propagates, so what must be switched off (the hot-air gun) is switched off whatever happens.
"""

from __future__ import annotations

import math
from collections.abc import Generator
from typing import Any, ClassVar, TypeVar

from algo.geometry import Pose
from cell.station.tables import Table
from cell.tree.ports import ANY, FLOAT, INT, InputPort, OutputPort
from cell.tree.skill import Skill
from cell.tree.status import FAILURE, RUNNING, SUCCESS, Status
from devices.base import Device, DeviceFault, OpStatus
from devices.interfaces import Camera, Robot
from skills.pcb.mount import END_EFFECTOR
from skills.targets import TARGET_TABLES, StationTargets, announce_target, station_targets

T = TypeVar("T")
Steps = Generator[None, None, T]

FAILURE_PORT = OutputPort("failure", ANY, "{failure}",
                          "why it failed: {step, code, reason}, for the part record (cleared by NextComponent)")
TIMEOUT_HELP = "time allowed for the whole skill (ms of the station clock)"


class StepFailed(Exception):
    """A step of a procedure cannot go on: `code` is a short word, `reason` says it to a person."""

    def __init__(self, code: str, reason: str, fault: DeviceFault | None = None) -> None:
        super().__init__(f"{code}: {reason}")
        self.code = code
        self.reason = reason
        self.fault = fault


class ProcedureSkill(Skill):
    """Base of the PCB skills: `procedure()` is the skill; it yields while it waits."""

    TABLES: ClassVar[tuple[Table[Any], ...]] = (*TARGET_TABLES, END_EFFECTOR)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self._steps: Steps[None] | None = None
        self.started = 0.0
        self.deadline = math.inf
        self.moving: tuple[Robot, OpStatus[None]] | None = None
        self.targets = StationTargets.empty()

    def setup(self, **kwargs: Any) -> None:
        self.targets = station_targets(self)

    # -- what a skill implements ------------------------------------------------------------------
    def procedure(self) -> Steps[None]:
        raise NotImplementedError

    def cleanup(self, new_status: Status) -> None:
        """Runs on every way out (SUCCESS, FAILURE, halted: ``IDLE``) and before an exception escapes."""

    # -- lifecycle ----------------------------------------------------------------------------------
    def initialise(self) -> None:
        super().initialise()
        self.started = self.clock.now()
        timeout_ms = self.get_input("timeout_ms") if "timeout_ms" in self.inputs else 0
        self.deadline = self.started + timeout_ms / 1000.0 if timeout_ms > 0 else math.inf
        self.moving = None
        self._steps = self.procedure()

    def update(self) -> Status:
        steps = self._steps
        assert steps is not None
        try:
            if self.clock.now() > self.deadline:
                raise StepFailed("timeout", f"not finished within {self.get_input('timeout_ms')} ms")
            next(steps)
        except StopIteration:
            return SUCCESS
        except StepFailed as failed:
            return self.failed(failed.code, failed.reason, failed.fault)
        except BaseException:
            # A bug or a device that raised: switch off what must be off before the station sees it.
            self._steps = None
            self._stop_robot()
            self.cleanup(FAILURE)
            raise
        return RUNNING

    def terminate(self, new_status: Status) -> None:
        steps, self._steps = self._steps, None
        if steps is not None:
            steps.close()
        self._stop_robot()         # halted, or failed (a timeout) in the middle of a move
        self.cleanup(new_status)

    def _stop_robot(self) -> None:
        if self.moving is not None:
            robot, motion = self.moving
            self.moving = None
            if not motion.done:
                robot.stop()
                self.log("robot stopped")

    def failed(self, code: str, reason: str, fault: DeviceFault | None = None) -> Status:
        """FAILURE with the code and reason (on ``failure`` too); a device fault also raises an alarm."""
        self.set_output("failure", {"step": self.name, "code": code, "reason": reason})
        if fault is not None and fault.code != "stopped":
            self.raise_alarm(fault.device, fault.reason, code=fault.code)
        return self.fail(f"{code}: {reason}")

    # -- steps --------------------------------------------------------------------------------------
    def ready(self, *devices: Device) -> None:
        """Fail at once on a device with a standing fault (link lost, protective stop)."""
        for device in devices:
            standing = device.fault()
            if standing is not None:
                raise StepFailed(standing.code, f"{standing.device}: {standing.reason}", standing)

    def wait(self, op: OpStatus[T], what: str, timeout_s: float = math.inf) -> Steps[T]:
        """Wait for a device operation; its fault (or no answer in `timeout_s`) fails the step."""
        deadline = self.clock.now() + timeout_s
        while not op.done:
            if self.clock.now() > deadline:
                raise StepFailed("timeout", f"{what}: not done within {timeout_s:g} s")
            yield
        if op.error is not None:
            raise StepFailed(op.error.code, f"{what}: {op.error.reason}", op.error)
        return op.result

    def pause(self, seconds: float) -> Steps[None]:
        """Let `seconds` of station time pass."""
        until = self.clock.now() + seconds
        while self.clock.now() + 1e-9 < until:
            yield

    def grab(self, camera: Camera, timeout_s: float = 2.0) -> Steps[Any]:
        """One camera frame's image."""
        frame = yield from self.wait(camera.grab(), f"grab from {getattr(camera, 'name', 'camera')}", timeout_s)
        return frame.image

    def move(self, robot: Robot, pose: Pose, what: str, speed: float = 0.0, accel: float = 0.0) -> Steps[None]:
        """A linear move to `pose`, checked against the workspace and the robot's reach first."""
        problem = self.targets.check_pose(robot, pose)
        if problem:
            raise StepFailed("not_moving", f"{what}: {problem}")
        motion = self.targets.motion
        announce_target(self, robot, pose=pose)
        status = robot.move_linear(pose, speed or motion.linear_speed, accel or motion.linear_accel)
        self.moving = (robot, status)
        # The robot's own timeouts bound the move; the skill's timeout_ms bounds it again.
        yield from self.wait(status, what)
        self.moving = None

    def travel(self, robot: Robot, x: float, y: float, z: float, travel_z: float, what: str,
               speed: float = 0.0) -> Steps[None]:
        """Go to (x, y, z) keeping the yaw: up to `travel_z` first when below it, across, then down,
        so nothing is dragged across the board."""
        here = robot.tcp_pose()
        high = max(travel_z, z, here.z) if travel_z > 0 else max(z, here.z)
        if here.z < high - 1e-6:
            yield from self.move(robot, Pose(here.x, here.y, high, here.rx, here.ry, here.rz), f"{what} (up)", speed)
            here = robot.tcp_pose()
        if math.hypot(x - here.x, y - here.y) > 1e-6:
            yield from self.move(robot, Pose(x, y, high, here.rx, here.ry, here.rz), f"{what} (across)", speed)
            here = robot.tcp_pose()
        if abs(here.z - z) > 1e-6:
            yield from self.move(robot, Pose(x, y, z, here.rx, here.ry, here.rz), f"{what} (down)", speed)

    def publish(self, topic: str, **payload: Any) -> None:
        telemetry = self.ctx.services.telemetry
        if telemetry is not None:
            telemetry.publish(topic, **payload)

    def optional(self, name: str) -> Any:
        """An input's value, or None when it has none (a blackboard entry not written yet)."""
        return self.get_input(name) if self.has_input(name) else None


TIMEOUT_PORT = InputPort("timeout_ms", INT, 60000, TIMEOUT_HELP)
SPEED_PORT = InputPort("speed", FLOAT, 0.0, "linear speed mm/s; 0 = the station's [motion] default")

"""The device interfaces skills program against.

Each is a `typing.Protocol`: the real adapter and the simulator implement the same one, and one
contract suite in ``tests/contract/`` runs against every implementation. Rules every implementation
keeps:

- Reads (`tcp_pose`, `read`, `part_detected`, ...) return the latest known value at once; they never
  wait on the wire. A value that has gone stale is reported through `fault()`, not by blocking.
- Long operations (`move_*`, `write`, `set_vacuum`, `grab`) return an `OpStatus` at once; a refused
  request (bad target, unknown signal, link down) returns an already-failed status, it does not raise.
- `stop()` never blocks and is safe to call at any time, including when nothing moves.
- Sim-only test hooks are named ``sim_*`` (ophyd's convention) and are not part of these interfaces.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from algo.geometry import Pose
from devices.base import Device, OpStatus

Direction = Literal["in", "out"]


@dataclass(frozen=True, slots=True)
class RobotState:
    """The robot's own words for its condition (UR: robot mode and safety mode names)."""

    mode: str                    # e.g. "RUNNING", "IDLE", "POWER_OFF", "DISCONNECTED"
    safety: str                  # e.g. "NORMAL", "PROTECTIVE_STOP", "ROBOT_EMERGENCY_STOP"
    protective_stop: bool = False
    emergency_stop: bool = False
    program_running: bool = True
    moving: bool = False
    timestamp: float = 0.0       # controller time in s (stops advancing when the link is lost)


@runtime_checkable
class Robot(Device, Protocol):
    """A motion device with a tool pose: a UR arm, a SCARA, a simulated arm.

    Linear speeds are mm/s and mm/s^2; joint speeds are in joint units per s (rad/s, mm/s).
    """

    def joint_count(self) -> int: ...

    def joint_limits(self) -> Sequence[tuple[float, float]]:
        """(low, high) per joint, in joint units."""
        ...

    def reach_error(self, pose: Pose) -> str | None:
        """Why `pose` cannot be reached (outside the reach, no IK solution), or None. Local, never blocks."""
        ...

    def move_joints(self, joints: Sequence[float], speed: float, accel: float) -> OpStatus[None]: ...

    def move_linear(self, pose: Pose, speed: float, accel: float) -> OpStatus[None]: ...

    def stop(self) -> None:
        """Decelerate to a stop now; any running move's status finishes failed with code ``stopped``."""
        ...

    def tcp_pose(self) -> Pose: ...

    def joint_positions(self) -> tuple[float, ...]: ...

    def state(self) -> RobotState: ...


@runtime_checkable
class DigitalIO(Device, Protocol):
    """Named digital signals. UR names: ``digital_in0..7``, ``digital_out0..7``, ``tool_in0..1``,
    ``tool_out0..1``; other adapters document theirs."""

    def signals(self) -> Mapping[str, Direction]: ...

    def read(self, signal: str) -> bool:
        """Latest known value of an input or of an output; `KeyError` for an unknown name."""
        ...

    def write(self, signal: str, value: bool) -> OpStatus[None]: ...


@runtime_checkable
class VacuumGripper(Device, Protocol):
    """A suction cup with an ejector and a vacuum sensor (piCOBOT in the QC station)."""

    def set_vacuum(self, on: bool) -> OpStatus[None]: ...

    def vacuum_commanded(self) -> bool: ...

    def part_detected(self) -> bool:
        """The vacuum sensor: true only while a part seals the cup."""
        ...


@dataclass(frozen=True, slots=True)
class Frame:
    """One grabbed image. `image` is uint8, HxW (mono) or HxWx3 (BGR, OpenCV's order)."""

    image: np.ndarray
    timestamp: float             # station clock at exposure
    camera: str
    seq: int


@runtime_checkable
class Camera(Device, Protocol):
    def resolution(self) -> tuple[int, int]:
        """(width, height) in px."""
        ...

    def grab(self) -> OpStatus[Frame]:
        """Start one grab; the status fails with code ``no_frame`` when no frame comes within the timeout."""
        ...

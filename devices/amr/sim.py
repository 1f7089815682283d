"""A simulated mobile robot (an Omron LD-90 in seed 004, section 6) as a planar `Robot`, stepped.

The cell only needs what the UR5 station sees of it: where the platform is, when it moves and when it
stands at the dock. So the AMR is a point on the floor (x, y in mm in the line's map frame, z = 0)
that drives in a straight line to a goal with a trapezoidal profile (`devices.cartesian.sim`): a
`MoveTo` to a named pose is "go to this goal". Path planning and obstacles are out of scope. Its top
speed defaults to the LD-90's 1350 mm/s (Omron LD-60/90 datasheet); the parts on its deck are the
world's business (`worlds.line.world`).
"""

from __future__ import annotations

from algo.geometry import Pose
from devices.base import Clock
from devices.cartesian.sim import Limits, SimCartesianRobot
from devices.interfaces import Robot
from devices.kinds import DeviceKind

LD90_MAX_SPEED_MM_S = 1350.0


class SimAMR(SimCartesianRobot):
    """A mobile platform on the floor: joints (x, y, 0); poses with z = 0 and no tilt."""

    AXES = ("x", "y", "z")

    def __init__(self, clock: Clock, *, name: str = "amr",
                 area: tuple[tuple[float, float], tuple[float, float]] = ((-5000.0, 5000.0), (-5000.0, 5000.0)),
                 start: Pose | None = None, max_speed: float = LD90_MAX_SPEED_MM_S, max_accel: float = 1000.0) -> None:
        limits: Limits = (area[0], area[1], (0.0, 0.0))
        super().__init__(clock, name=name, limits=limits, start=start or Pose(0.0, 0.0, 0.0), max_speed=max_speed,
                         max_accel=max_accel)

    def reach_error(self, pose: Pose) -> str | None:
        if pose.is_finite() and (abs(pose.rx) > 1e-9 or abs(pose.ry) > 1e-9):
            return f"target {pose}: a mobile robot cannot tilt (rx, ry must be 0)"
        problem = super().reach_error(pose)
        if problem is not None and "z =" in problem:
            return f"target {pose}: a mobile robot drives on the floor (z must be 0)"
        if problem is not None:
            return problem.replace("axis travel", "mapped area")
        return None


# Simulated only (no real adapter yet): a station names it and runs under --sim.
KIND = DeviceKind("amr", simulated_as="simulate_amr", provides=(Robot,))

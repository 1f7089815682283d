"""The simplest simulated cell: a UR5 with its controller I/O, a vacuum cup, and a part source.

A part appears at `pick` every `part_every_s` seconds once the previous one was taken; `digital_in0`
is true while a part waits. Parts put down anywhere else are counted as placed where they landed.
This is the world of the starter station `cell new` writes, and of the skill tests: small enough to
reason about, real enough that a pick that misses the part does not seal.

Device kinds it builds (``--sim``, or ``kind = "sim"`` with ``model = ...``): ``ur_rtde`` / model
``ur5`` -> `SimUR5`; ``io_vacuum`` / model ``vacuum`` -> `SimVacuumGripper` on the robot's tool.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from devices.base import Device
from devices.factory import BuildContext, World, WorldContext
from devices.geometry import Pose
from devices.sim.ur5 import SimUR5
from devices.sim.vacuum import SimVacuumGripper


@dataclass
class SimPart:
    id: str
    pose: Pose
    where: str                  # "source", "gripper", "placed", "dropped"


class BasicCellWorld(World):
    def __init__(self, ctx: WorldContext) -> None:
        p = ctx.params
        self.clock = ctx.clock
        self.part_every_s = p.get_float("part_every_s", 5.0, positive=True)
        self.pick = Pose.from_seq(p.get_floats("pick", [400.0, -200.0, 100.0]))
        self.catch_mm = p.get_float("catch_mm", 5.0, positive=True)
        self.max_parts = p.get_int("parts", 0, min=0)
        p.mark_read("parts")
        p.finish()
        self.parts: list[SimPart] = []
        self.robot: SimUR5 | None = None
        self.gripper: SimVacuumGripper | None = None
        self._last_taken = ctx.clock.now() - self.part_every_s

    def device(self, ctx: BuildContext) -> Device:
        model = ctx.params.get_str("model", None) if ctx.kind == "sim" else None
        kind = model or ctx.kind
        for key in list(ctx.params.keys()):
            ctx.params.mark_read(key)  # the real device's parameters (host, port, ...) do not apply here
        if kind in ("ur_rtde", "ur5"):
            if self.robot is None:
                self.robot = SimUR5(self.clock, name=ctx.role)
            return self.robot
        if kind in ("io_vacuum", "vacuum"):
            if self.robot is None:
                # The gripper rides on the robot: build it first through its role.
                ctx.device(ctx.params.data.get("io", "robot"))
            assert self.robot is not None
            robot = self.robot
            self.gripper = SimVacuumGripper(self.clock, robot.tcp_pose, pick=self._pick_part,
                                            release=self._release_part, name=ctx.role)
            return self.gripper
        raise ValueError(f"the basic simulated cell has no '{kind}' device (it has ur5 and vacuum)")

    def _waiting(self) -> SimPart | None:
        return next((part for part in self.parts if part.where == "source"), None)

    def _pick_part(self, tool: Pose) -> str | None:
        part = self._waiting()
        if part is not None and tool.distance_to(part.pose) <= self.catch_mm:
            part.where = "gripper"
            self._last_taken = self.clock.now()
            return part.id
        return None

    def _release_part(self, part_id: str, tool: Pose) -> None:
        part = next(p for p in self.parts if p.id == part_id)
        part.pose = tool
        part.where = "placed" if tool.z <= self.pick.z + self.catch_mm else "dropped"

    def step(self, now: float) -> None:
        if self.robot is not None:
            self.robot.step(now)
        if self.gripper is not None:
            self.gripper.step(now)
        more = self.max_parts == 0 or len(self.parts) < self.max_parts
        if self._waiting() is None and more and now - self._last_taken >= self.part_every_s:
            self.parts.append(SimPart(f"P{len(self.parts) + 1:04d}", self.pick, "source"))
        if self.robot is not None:
            self.robot.sim_set_input("digital_in0", self._waiting() is not None)

    def finished(self) -> bool:
        return self.max_parts > 0 and len(self.parts) >= self.max_parts and self._waiting() is None and (
            self.gripper is None or self.gripper.held_part is None)

    def summary(self) -> dict[str, Any]:
        counts: dict[str, int] = {}
        for part in self.parts:
            counts[part.where] = counts.get(part.where, 0) + 1
        return {"parts_in": len(self.parts), "where": counts}


def build(ctx: WorldContext) -> BasicCellWorld:
    return BasicCellWorld(ctx)

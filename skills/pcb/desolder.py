"""`Desolder`: heat an SMD component's joints with the hot-air nozzle and lift it off with the vacuum
(the end-effector of the paper's future work, section 4: a hot-air gun and a vacuum pick-up).

The nozzle goes over the component's measured X/Y at the travel height, then down to each stage's
stand-off above the part's top (the board surface from `LaserDepth` plus the body height), with the
hot air on through the dwell profile (`skills.pcb.profile`). Then it goes down to the pick gap,
switches the vacuum on, waits for the vacuum switch to see the seal, switches the hot air off and
lifts. The vacuum switch after the lift is the truth: a part still held came off; a seal that is
lost on the way up means the joints were not molten (more heat, or a longer dwell).

The hot-air gun is switched off in `cleanup`, which runs on every way out: success, failure, a
halt (by a reactive parent, a Timeout, a Stop or Abort of the whole tree), a device fault and an
exception. If the gun cannot be told to switch off, an alarm says so.

The vacuum is let go of too when the skill is left while the nozzle is sealed on a part that has
not left its pads (a halt between the seal and the lift): the part is still soldered down, so
nothing is dropped, and the next move (a Hold's Unhold does the component again, `skills.pcb.resume`)
must not drag a part whose joints froze again. Once the lift has moved the nozzle, the vacuum
stays on whatever happens, as it does in every skill: the part may be on it.
"""

from __future__ import annotations

from typing import Any, ClassVar

from algo.geometry import Pose
from cell.tree.node import NodeError
from cell.tree.ports import ANY, BOOL, FLOAT, FLOATS, INT, STR, DevicePort, InputPort, OutputPort, Port
from cell.tree.status import SUCCESS, Status
from devices.interfaces import DigitalIO, Robot, VacuumGripper
from skills.pcb.procedure import FAILURE_PORT, ProcedureSkill, StepFailed, Steps
from skills.pcb.profile import PROFILE, DwellProfile

# How far above its pick height the nozzle must have risen before the part may be on it.
LIFT_STARTED_MM = 0.2


class Desolder(ProcedureSkill):
    """Heat the component at `target` (x;y, robot frame) on the surface at `surface_z` with the dwell
    `profile`, pick it with the vacuum and lift it; FAILURE with the reason when it does not come off."""

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("target", FLOATS, description="x;y of the component's centre, robot frame, mm"),
        InputPort("surface_z", FLOAT, description="the board surface's height (measured), robot frame, mm"),
        InputPort("height_mm", FLOAT, 1.0, "the component's body height above the board, mm"),
        InputPort("profile", PROFILE, DwellProfile.parse("8:4, 1.5:9"),
                  "hot-air dwell: STANDOFF:SECONDS stages, stand-off above the part's top in mm"),
        InputPort("pick_gap_mm", FLOAT, 0.5, "nozzle gap above the part's top when the vacuum goes on"),
        InputPort("lift_mm", FLOAT, 30.0, "how far above the part's top the nozzle lifts it"),
        InputPort("travel_z", FLOAT, 0.0, "tool height to cross at; 0 = the higher of where it is and where it goes"),
        InputPort("hot_air_signal", STR, "hot_air", "tool output switching the hot-air gun"),
        InputPort("approach_speed", FLOAT, 20.0, "speed of the last mm down to the part, mm/s"),
        InputPort("vacuum_timeout_ms", INT, 1000, "time allowed for the vacuum switch to see the seal"),
        InputPort("timeout_ms", INT, 180000, "time allowed for the whole desoldering"),
        OutputPort("lifted", BOOL, None, "true when the part is on the nozzle after the lift"),
        OutputPort("result", ANY, None, "heights, profile and outcome, for the part record"),
        FAILURE_PORT,
    )
    DEVICES = (DevicePort("robot", Robot, "the SCARA carrying the nozzle"),
               DevicePort("io", DigitalIO, "the tool I/O with the hot-air gun's output", default_role="tool_io"),
               DevicePort("gripper", VacuumGripper, "the vacuum pick-up in the nozzle", default_role="vacuum"))

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.hot_air_on = False
        self.stage = ""
        self.seal_z: float | None = None      # the pick height while the nozzle may be sealed on the part

    def setup(self, **kwargs: Any) -> None:
        super().setup()
        io = self.device.get("io")
        if io is not None and self.inputs["hot_air_signal"].is_literal:
            signal = self.get_input("hot_air_signal")
            if io.signals().get(signal) != "out":
                raise NodeError(self, f"the tool I/O has no output {signal!r} for the hot-air gun "
                                      f"(signals: {', '.join(io.signals())})")

    def procedure(self) -> Steps[None]:
        robot: Robot = self.dev("robot")
        io: DigitalIO = self.dev("io")
        gripper: VacuumGripper = self.dev("gripper")
        self.ready(robot, io, gripper)
        target = self.get_input("target")
        if len(target) != 2:
            raise StepFailed("bad_target", f"target is x;y (2 numbers), got {len(target)}")
        x, y = float(target[0]), float(target[1])
        profile: DwellProfile = self.get_input("profile")
        top = self.get_input("surface_z") + self.get_input("height_mm")
        pick_z = top + self.get_input("pick_gap_mm")
        lift_z = top + self.get_input("lift_mm")
        here = robot.tcp_pose()
        # Every height this will go to, checked before anything moves or heats.
        for z in [pick_z, lift_z, *(top + s for s, _ in profile.stages)]:
            problem = self.targets.check_pose(robot, Pose(x, y, z, here.rx, here.ry, here.rz))
            if problem:
                raise StepFailed("not_moving", f"not desoldering: {problem}")
        result: dict[str, Any] = {"x_mm": round(x, 4), "y_mm": round(y, 4), "top_z_mm": round(top, 4),
                                  "profile": str(profile)}
        self.set_output("result", result)
        self.stage = "approach"
        first = top + profile.stages[0][0]
        yield from self.travel(robot, x, y, first, max(self.get_input("travel_z"), lift_z), "to the component")
        self.stage = "hot air on"
        signal = self.get_input("hot_air_signal")
        self.hot_air_on = True            # from here on, cleanup switches it off whatever happens
        yield from self.wait(io.write(signal, True), "hot air on", 1.0)
        self.publish("desolder", node=self.path, stage="hot_air_on", z_mm=first)
        approach = self.get_input("approach_speed")
        for i, (standoff, seconds) in enumerate(profile.stages, start=1):
            self.stage = f"dwell {i}/{len(profile.stages)} at {standoff:g} mm"
            here = robot.tcp_pose()
            yield from self.move(robot, Pose(x, y, top + standoff, here.rx, here.ry, here.rz), self.stage, approach)
            self.publish("desolder", node=self.path, stage=f"dwell_{i}", standoff_mm=standoff, seconds=seconds)
            yield from self.pause(seconds)
        self.stage = "down to the part"
        here = robot.tcp_pose()
        yield from self.move(robot, Pose(x, y, pick_z, here.rx, here.ry, here.rz), self.stage, approach)
        self.stage = "vacuum on"
        self.seal_z = pick_z              # from here until the lift moves it, cleanup lets go of the part
        yield from self.wait(gripper.set_vacuum(True), "vacuum on", 1.0)
        deadline = self.clock.now() + self.get_input("vacuum_timeout_ms") / 1000.0
        while not gripper.part_detected():
            if self.clock.now() > deadline:
                self.seal_z = None
                gripper.set_vacuum(False)
                raise StepFailed("no_seal", f"the vacuum did not seal on the part at ({x:.2f}, {y:.2f}) mm, nozzle "
                                            f"{self.get_input('pick_gap_mm'):g} mm above its expected top: the part "
                                            "is not there, or its position or height is off")
            yield
        self.stage = "hot air off"
        yield from self.hot_air_off(io)
        self.stage = "lift"
        here = robot.tcp_pose()
        yield from self.move(robot, Pose(x, y, lift_z, here.rx, here.ry, here.rz), "lift")
        self.seal_z = None
        lifted = gripper.part_detected()
        self.set_output("lifted", lifted)
        result["lifted"] = lifted
        self.set_output("result", result)
        if not lifted:
            gripper.set_vacuum(False)
            raise StepFailed("not_released", "the part did not come off: the vacuum sealed on it but lost it on "
                                             f"the lift, so its joints were not molten (profile {profile}: more heat "
                                             "or a longer dwell)")
        self.log(f"lifted the part at ({x:.2f}, {y:.2f}) mm after {profile.total_s:g} s of hot air")

    def hot_air_off(self, io: DigitalIO) -> Steps[None]:
        status = io.write(self.get_input("hot_air_signal"), False)
        yield from self.wait(status, "hot air off", 1.0)
        self.hot_air_on = False

    def cleanup(self, new_status: Status) -> None:
        try:
            self.gun_off_now(new_status)
        finally:
            self.release_unlifted(new_status)     # after the gun, whatever the gun's write did

    def gun_off_now(self, new_status: Status) -> None:
        if not self.hot_air_on:
            return
        # Whichever way the skill is left, the gun goes off now (no waiting in terminate: the write
        # is sent, and a write that fails at once is an alarm).
        self.hot_air_on = False
        io: DigitalIO = self.dev("io")
        status = io.write(self.get_input("hot_air_signal"), False)
        if status.done and status.error is not None:
            self.raise_alarm(status.error.device, f"hot air may still be on: {status.error.reason}",
                             code="hot_air_on")
        elif new_status is not SUCCESS:
            self.log(f"hot air switched off ({'halted' if new_status.name == 'INVALID' else 'failed'} "
                     f"at '{self.stage}')", "warning")

    def release_unlifted(self, new_status: Status) -> None:
        """Let go of a part the nozzle is sealed on but has not lifted off its pads yet."""
        seal_z, self.seal_z = self.seal_z, None
        if seal_z is None or new_status is SUCCESS:
            return
        try:
            risen = self.dev("robot").tcp_pose().z - seal_z
        except Exception:
            return     # where the nozzle is is unknown: keep the vacuum, as every skill does
        # The vacuum seals within 1.5 mm of the part's top and the pick gap is 0.5 mm: until the
        # nozzle has risen from its pick height the part is still on its pads.
        if risen > LIFT_STARTED_MM:
            return
        status = self.dev("gripper").set_vacuum(False)
        how = "halted" if new_status.name == "INVALID" else "failed"
        if status.done and status.error is not None:
            self.log(f"vacuum not released ({how} at '{self.stage}'): {status.error.reason}", "warning")
        else:
            self.log(f"vacuum released, the part still on its pads ({how} at '{self.stage}')", "warning")

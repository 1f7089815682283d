"""A simulated SCARA stepped on the station clock: `Robot`, `DigitalIO` and `Steppable`, no threads.

For fast ``--sim`` station runs. It moves with the same motion model as the simulated ClearCore
(`devices.scara.motion`), refuses the same targets with the same reasons (`devices.scara.kinematics`)
and has the ClearCore's signal names (outputs ``io0``..``io5``, inputs ``di6``..``di8``,
``a9``..``a12``); only the serial line is missing. Everything is a function of the injected clock
and the seeded generator: the same commands at the same ticks give the same run.

`repeatability_mm` adds a seeded Gaussian error (per axis, mm) to where a linear move ends, for a
station that wants the arm's placement scatter in its results; it is 0 (exact, up to whole motor
counts) unless configured.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from algo.geometry import Pose
from devices.base import Clock, DeviceFault, OpStatus
from devices.factory import BuildContext
from devices.interfaces import DigitalIO, Direction, Robot
from devices.kinds import DeviceKind
from devices.scara import protocol as p
from devices.scara.adapter import read_link_settings
from devices.scara.kinematics import ScaraConfig, ScaraKinematics
from devices.scara.motion import ScaraMotion, check_joint_target, check_linear_target, check_rates
from devices.sim_arm import SimArm, Target


class SimulatedScara(SimArm):
    """A SCARA and its controller I/O, simulated on `clock`: `SimArm` over the SCARA's kinematics and the
    ClearCore's motion model. Call `step(now)` every tick.

    A move asked for while the arm still brakes from a `stop()` starts once it is at rest (as the
    ClearCore adapter does); a move while another runs is refused with code ``busy``.
    """

    protective_stop_reason = "protective stop: the safety input DI-6 is asserted"
    kinematics: ScaraKinematics

    def __init__(self, clock: Clock, config: ScaraConfig | None = None, *, name: str = "robot",
                 start_joints: Sequence[float] | None = None, rng: np.random.Generator | None = None,
                 repeatability_mm: float = 0.0) -> None:
        kinematics = ScaraKinematics(config)
        super().__init__(clock, kinematics, name=name)
        start = tuple(start_joints) if start_joints is not None else self.kinematics.home_joints()
        error = self.kinematics.joints_error(start)
        if error is not None:
            raise ValueError(f"start joints: {error}")
        self.motion = ScaraMotion(self.kinematics, start)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.repeatability_mm = repeatability_mm
        self._inputs = 0
        self._outputs = 0

    @classmethod
    def from_context(cls, ctx: BuildContext) -> SimulatedScara:
        """The ``scara_sim`` device kind. Reads the same table as ``clearcore`` (the link keys are
        accepted and unused, so a station runs ``--sim`` unchanged) plus ``repeatability_mm``."""
        settings = read_link_settings(ctx.params, need_port=False)
        repeatability = ctx.params.get_float("repeatability_mm", 0.0, min=0.0)
        ctx.params.finish()
        seed = getattr(ctx.world, "seed", 0) if ctx.world is not None else 0
        return cls(ctx.clock, settings.config, name=ctx.role, rng=np.random.default_rng(seed),
                   repeatability_mm=repeatability)

    # -- the motion model (SimArm) ---------------------------------------------------------------------
    def _check(self, target: Target, speed: float, accel: float) -> Target:
        # The same checks as the ClearCore adapter, with the same codes.
        check_rates(speed, accel, linear=isinstance(target, Pose))
        if isinstance(target, Pose):
            check_linear_target(self.kinematics, self.motion.joints, target)
        else:
            check_joint_target(self.kinematics, target)
        return target

    def _plan(self, target: Target, speed: float, accel: float, now: float) -> None:
        if isinstance(target, Pose):
            self.motion.plan_linear(self._scattered(target), speed, accel, now)
        else:
            self.motion.plan_joints(target, speed, accel, now)

    def _advance(self, now: float) -> bool | None:
        return self.motion.result == "done" if self.motion.advance(now) else None

    def _brake(self, now: float) -> None:
        self.motion.stop(now)

    def _braking(self) -> bool:
        return self.motion.moving

    def _scattered(self, pose: Pose) -> Pose:
        if self.repeatability_mm <= 0:
            return pose
        dx, dy = self.rng.normal(0.0, self.repeatability_mm, size=2)
        moved = pose.moved(float(dx), float(dy))
        # Scatter never makes a reachable target unreachable: keep the exact one then.
        return moved if self.kinematics.reach_error(moved) is None else pose

    def tcp_pose(self) -> Pose:
        return self.kinematics.forward(self.motion.joints)

    def joint_positions(self) -> tuple[float, ...]:
        return self.motion.joints

    # -- DigitalIO -------------------------------------------------------------------------------------
    def signals(self) -> Mapping[str, Direction]:
        return p.signal_directions()

    def read(self, signal: str) -> bool:
        if signal in p.OUTPUT_PINS:
            return bool(self._outputs >> p.OUTPUT_PINS[signal] & 1)
        if signal in p.INPUT_PINS:
            return bool(self._inputs >> p.INPUT_PINS[signal] & 1)
        raise KeyError(f"{self.name}: unknown signal {signal!r} (known: {', '.join(self.signals())})")

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        description = f"write {signal} = {int(bool(value))}"
        if signal not in p.OUTPUT_PINS:
            known = signal in p.INPUT_PINS
            reason = "is an input" if known else "is not a signal of this controller"
            return OpStatus.failed(DeviceFault(self.name, f"{description}: {signal!r} {reason}",
                                               code="not_an_output" if known else "unknown_signal"), description)
        if not self._connected:
            return OpStatus.failed(DeviceFault(self.name, "not connected", code="not_connected"), description)
        bit = 1 << p.OUTPUT_PINS[signal]
        self._outputs = (self._outputs | bit) if value else (self._outputs & ~bit)
        return OpStatus.finished(None, description)

    # -- test hooks ------------------------------------------------------------------------------------
    def sim_set_input(self, signal: str, value: bool) -> None:
        bit = 1 << p.INPUT_PINS[signal]
        self._inputs = (self._inputs | bit) if value else (self._inputs & ~bit)

    def sim_servo_fault(self, axis: int) -> None:
        """A ClearPath fault: the arm stops dead, the running move fails, moves are refused."""
        self.motion.halt()
        self._fault = DeviceFault(self.name, f"ClearPath servo fault on axis "
                                  f"{self.kinematics.config.axes[axis].name}", code="servo_fault")
        self._fail_active(self._fault)

    def sim_protective_stop(self) -> None:
        """The protective-stop input (DI-6) opens: the arm brakes along its path, the running move
        fails with ``protective_stop`` and motion is refused until `sim_clear_fault`."""
        self.sim_set_input("di6", True)
        super().sim_protective_stop()

    def sim_clear_fault(self) -> None:
        if self._fault is not None and self._fault.code == "protective_stop":
            self.sim_set_input("di6", False)
        super().sim_clear_fault()


def build(ctx: BuildContext) -> SimulatedScara:
    """The ``scara_sim`` device kind (see `SimulatedScara.from_context`)."""
    return SimulatedScara.from_context(ctx)


# A simulator registered as a real kind: deprecated, --sim is the one way to a simulator.
KIND = DeviceKind("scara_sim", build=build, simulated_as="simulate_scara",
                  replaced_by='write kind = "clearcore" and run with --sim', provides=(Robot, DigitalIO))

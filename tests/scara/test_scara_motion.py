"""The shared SCARA motion model and the stepped simulator built on it (station clock, no threads)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from algo.geometry import Pose
from cell.clock import SimClock
from devices.base import Steppable
from devices.interfaces import DigitalIO, Robot
from devices.scara.kinematics import ScaraKinematics
from devices.scara.motion import MoveRefused, ScaraMotion
from devices.scara.sim_robot import SimulatedScara

KIN = ScaraKinematics()
AXES = KIN.config.axes
DT = 0.01


def _run(sim: SimulatedScara, clock: SimClock, seconds: float) -> list[tuple[float, ...]]:
    trace = []
    for _ in range(round(seconds / DT)):
        clock.advance()
        sim.step(clock.now())
        trace.append(sim.joint_positions())
    return trace


def _sim(**kwargs: object) -> tuple[SimulatedScara, SimClock]:
    clock = SimClock(DT)
    sim = SimulatedScara(clock, **kwargs)  # type: ignore[arg-type]
    sim.connect(1.0)
    return sim, clock


def test_it_is_a_robot_a_digital_io_and_steppable() -> None:
    sim, _ = _sim()
    assert isinstance(sim, Robot) and isinstance(sim, DigitalIO) and isinstance(sim, Steppable)


joint_targets = st.tuples(st.floats(-2.5, 2.5), st.floats(0.3, 2.5), st.floats(0.0, 200.0))


@settings(max_examples=30, deadline=None)
@given(target=joint_targets, speed=st.floats(0.5, 5.0), accel=st.floats(2.0, 20.0))
def test_joint_moves_arrive_exactly_and_respect_every_axis_limit(target: tuple[float, float, float],
                                                                  speed: float, accel: float) -> None:
    motion = ScaraMotion(KIN)
    motion.plan_joints(target, speed, accel, 0.0)
    previous, t = motion.joints, 0.0
    while motion.moving:
        t += DT * 5
        motion.advance(t)
        for axis, a, b in zip(AXES, previous, motion.joints):
            limit = min(speed, axis.max_speed) if axis.revolute else axis.max_speed
            assert abs(b - a) / (DT * 5) <= limit * (1 + 1e-9) + 1e-12
        previous = motion.joints
    assert motion.result == "done"
    assert motion.joints == KIN.quantized(target)
    for axis, q, wanted in zip(AXES, motion.joints, target):
        assert abs(q - wanted) <= 0.5 / axis.steps_per_unit + 1e-12      # the nearest motor count


@settings(max_examples=30, deadline=None)
@given(target=joint_targets, stop_at=st.floats(0.0, 1.0))
def test_a_stop_never_passes_the_target(target: tuple[float, float, float], stop_at: float) -> None:
    motion = ScaraMotion(KIN)
    start = motion.joints
    motion.plan_joints(target, 2.0, 8.0, 0.0)
    motion.stop(stop_at * motion.time_left(0.0))
    t = 0.0
    while motion.moving:
        t += DT
        motion.advance(t)
    for a, q, b in zip(start, motion.joints, KIN.quantized(target)):
        assert min(a, b) - 1e-12 <= q <= max(a, b) + 1e-12
    assert motion.result in ("stopped", "done")


def test_a_linear_move_stays_on_the_line() -> None:
    sim, clock = _sim()
    start = sim.tcp_pose()
    target = Pose(300.0, -150.0, 40.0)
    status = sim.move_linear(target, 200.0, 1000.0)
    trace = _run(sim, clock, 5.0)
    assert status.success
    p0, p1 = start.position(), target.position()
    direction = (p1 - p0) / np.linalg.norm(p1 - p0)
    for joints in trace:
        p = KIN.forward(joints).position()
        off_line = np.linalg.norm((p - p0) - np.dot(p - p0, direction) * direction)
        assert off_line < 0.05      # the line, up to whole motor counts at the end
    assert sim.tcp_pose().distance_to(target) < 0.1


def test_stepped_sim_moves_on_the_station_clock_and_is_deterministic() -> None:
    def run() -> list[tuple[float, ...]]:
        sim, clock = _sim(rng=np.random.default_rng(7), repeatability_mm=0.05)
        statuses = [sim.move_joints((0.5, 1.0, 20.0), 1.5, 6.0)]
        trace = _run(sim, clock, 2.0)
        statuses.append(sim.move_linear(Pose(350.0, 50.0, 10.0), 250.0, 1500.0))
        trace += _run(sim, clock, 3.0)
        assert all(s.success for s in statuses)
        return trace

    assert run() == run()


def test_repeatability_scatter_depends_on_the_seed() -> None:
    ends = []
    for seed in (1, 2):
        sim, clock = _sim(rng=np.random.default_rng(seed), repeatability_mm=0.2)
        sim.move_linear(Pose(350.0, 50.0, 10.0), 250.0, 1500.0)
        _run(sim, clock, 3.0)
        ends.append(sim.tcp_pose())
    assert ends[0] != ends[1]
    assert all(e.distance_to(Pose(350.0, 50.0, 10.0)) < 1.5 for e in ends)


def test_stop_then_move_starts_when_the_arm_is_at_rest() -> None:
    sim, clock = _sim()
    first = sim.move_joints((2.0, -1.0, 150.0), 1.0, 4.0)
    _run(sim, clock, 0.5)
    sim.stop()
    assert first.error is not None and first.error.code == "stopped"
    assert sim.state().moving                       # still braking
    second = sim.move_joints((0.0, 1.0, 0.0), 2.0, 8.0)
    assert not second.done
    busy = sim.move_joints((0.1, 1.0, 0.0), 2.0, 8.0)
    assert busy.error is not None and busy.error.code == "busy"
    _run(sim, clock, 3.0)
    assert second.success and sim.joint_positions() == pytest.approx((0.0, 1.0, 0.0), abs=1e-3)


def test_refusals_match_the_kinematics() -> None:
    sim, _ = _sim()
    far = Pose(800.0, 0.0, 0.0)
    assert sim.reach_error(far) == KIN.reach_error(far)
    refused = sim.move_linear(far, 100.0, 100.0)
    assert refused.error is not None and refused.error.code == "unreachable"
    assert sim.move_joints((0.0, 0.01, 0.0), 1.0, 1.0).error is not None     # inside the singularity margin
    assert sim.move_joints((0.0, 1.0, 0.0), 0.0, 1.0).error is not None
    with pytest.raises(MoveRefused):
        ScaraMotion(KIN).plan_joints((0.0, 1.0, 0.0), math.nan, 1.0, 0.0)


def test_servo_fault_and_io_in_the_stepped_sim() -> None:
    sim, clock = _sim()
    status = sim.move_joints((1.0, 1.0, 0.0), 1.0, 4.0)
    _run(sim, clock, 0.2)
    sim.sim_servo_fault(0)
    assert status.error is not None and status.error.code == "servo_fault"
    fault = sim.fault()
    assert fault is not None and "t1" in fault.reason and not sim.state().moving
    assert sim.move_joints((0.0, 1.0, 0.0), 1.0, 4.0).error is fault
    sim.sim_clear_fault()
    assert sim.write("io1", True).success and sim.read("io1")
    sim.sim_set_input("di8", True)
    assert sim.read("di8") and not sim.read("di7")
    assert sim.write("di8", False).error is not None

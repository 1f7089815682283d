"""Trapezoidal profiles: the commanded speed and acceleration are never exceeded, the move ends at
rest at the target, stops brake along the path; joint moves are synchronised, linear ones straight."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from algo.geometry import Pose
from devices.motion import Braking, JointMotion, LinearMotion, LinearPath, Trapezoid

positive = st.floats(min_value=1e-3, max_value=1e4, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(length=st.floats(0, 5000), speed=positive, accel=positive, start=st.floats(-100, 100))
def test_a_trapezoid_respects_speed_and_acceleration_and_ends_at_rest(length: float, speed: float,
                                                                     accel: float, start: float) -> None:
    p = Trapezoid.plan(length, speed, accel, start)
    assert p.peak <= speed * (1 + 1e-9)
    assert p.at(start - 1.0) == (0.0, 0.0)
    assert p.at(p.end + 1.0) == (length, 0.0)
    times = np.linspace(start, p.end, 200)
    prev_s, prev_v = 0.0, 0.0
    for t in times[1:]:
        s, v = p.at(float(t))
        assert s >= prev_s - 1e-9 * max(1.0, length)           # never goes back
        assert 0.0 <= v <= speed * (1 + 1e-9)
        dt = float(times[1] - times[0])
        if dt > 0:
            assert abs(v - prev_v) <= accel * dt * (1 + 1e-6) + 1e-9
        prev_s, prev_v = s, v
    assert p.at(p.end)[0] == pytest.approx(length, rel=1e-9, abs=1e-9)


def test_a_long_move_cruises_at_the_speed_and_a_short_one_is_a_triangle() -> None:
    long = Trapezoid.plan(1000.0, 100.0, 500.0, 0.0)
    assert long.peak == 100.0 and long.t_cruise > 0
    assert long.duration == pytest.approx(1000.0 / 100.0 + 100.0 / 500.0)
    short = Trapezoid.plan(10.0, 100.0, 500.0, 0.0)
    assert short.t_cruise == 0 and short.peak == pytest.approx(math.sqrt(500.0 * 10.0))


@settings(max_examples=200, deadline=None)
@given(length=st.floats(1, 2000), speed=positive, accel=positive, at=st.floats(0, 1), decel=positive)
def test_braking_stops_on_the_path_never_beyond_its_end(length: float, speed: float, accel: float, at: float,
                                                        decel: float) -> None:
    p = Trapezoid.plan(length, speed, accel, 0.0)
    t = at * p.end
    s0, v0 = p.at(t)
    b = Braking(t, s0, v0, decel, length)
    s_end, v_end = b.at(b.end + 1.0)
    assert v_end == 0.0
    assert s0 - 1e-9 <= s_end <= length
    if v0 * v0 / (2 * decel) + s0 < length:
        assert s_end == pytest.approx(s0 + v0 * v0 / (2 * decel), rel=1e-9, abs=1e-9)


def test_joint_moves_are_synchronised() -> None:
    start, target = [0.0, 0.0, 0.0], [1.0, -0.5, 0.25]
    m = JointMotion(start, target, speed=0.5, accel=1.0, start=0.0)
    for t in np.linspace(0, m.end, 50):
        q = m.joints_at(float(t))
        fractions = [(qi - si) / (ti - si) for qi, si, ti in zip(q, start, target)]
        assert max(fractions) - min(fractions) < 1e-12       # every joint the same fraction of its way
    assert list(m.joints_at(m.end)) == target


def test_a_stopped_joint_move_ends_short_of_the_target() -> None:
    m = JointMotion([0.0], [2.0], speed=0.5, accel=1.0, start=0.0)
    m.stop(1.0)
    assert m.stopping and m.done(m.end) and not m.reached_target(m.end)
    assert 0.0 < m.joints_at(m.end)[0] < 2.0


def test_a_linear_move_stays_on_the_line_and_turns_by_slerp() -> None:
    a = Pose(100.0, 0.0, 300.0, 0.0, math.pi, 0.0)
    b = Pose(300.0, 200.0, 200.0, 0.0, math.pi * 0.8, 0.3)
    m = LinearMotion(a, b, speed=100.0, accel=500.0, start=0.0)
    direction = b.position() - a.position()
    for t in np.linspace(0, m.end, 40):
        p = m.pose_at(float(t))
        off_line = np.cross(p.position() - a.position(), direction)
        assert float(np.linalg.norm(off_line)) / float(np.linalg.norm(direction)) < 1e-9
    assert m.pose_at(m.end) == b
    path = LinearPath(a, b)
    halfway = path.at(0.5)
    from devices.ur.kinematics import rotation_between
    assert rotation_between(a, halfway) == pytest.approx(rotation_between(halfway, b), abs=1e-9)


def test_a_pure_reorientation_still_takes_time() -> None:
    a = Pose(100.0, 0.0, 300.0, 0.0, math.pi, 0.0)
    b = Pose(100.0, 0.0, 300.0, 0.0, math.pi / 2, 0.0)
    m = LinearMotion(a, b, speed=100.0, accel=500.0, start=0.0, orientation_radius_mm=100.0)
    assert m.end > (math.pi / 2) * 100.0 / 100.0       # the arc at 100 mm, covered at 100 mm/s

"""UR5 forward / analytic inverse kinematics: round trips over the whole joint space, reach checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from algo.geometry import Pose
from devices.ur.kinematics import URKinematics, pose_error, rotation_between

angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
joint_sets = st.lists(angles, min_size=6, max_size=6)
TCP = Pose(0.0, 0.0, 150.0, 0.0, 0.0, 0.0)


def test_the_zero_pose_matches_the_dh_table() -> None:
    # All joints at 0: the arm lies along -x (a2 + a3), the flange at d1 - d5 height, offset d4 + d6
    # sideways (UR "DH parameters" article, UR5 row).
    pose = URKinematics().forward([0.0] * 6)
    assert pose.x == pytest.approx(-(425.0 + 392.25))
    assert pose.y == pytest.approx(-(109.15 + 82.3))
    assert pose.z == pytest.approx(89.159 - 94.65)


@settings(max_examples=300, deadline=None)
@given(q=joint_sets)
def test_every_inverse_solution_lands_on_the_pose_and_one_is_the_start(q: list[float]) -> None:
    kin = URKinematics(tcp_offset=TCP)
    pose = kin.forward(q)
    # At the wrist singularity (q5 = 0) only q4 + q6 matters; the hint picks q6.
    solutions = kin.inverse_all(pose, q6_hint=q[5])
    assert solutions
    wrapped = [np.angle(np.exp(1j * (s - np.asarray(q)))) for s in solutions]
    # Near the wrist (q5 = 0) and elbow (q3 = 0 or pi) singularities the angles lose precision.
    singular = abs(math.sin(q[4])) < 1e-2 or abs(math.sin(q[2])) < 1e-2
    assert min(float(np.max(np.abs(w))) for w in wrapped) < (1e-3 if singular else 1e-6)
    for s in solutions:
        back = kin.forward(s)
        # Within 1e-6 rad of the wrist singularity q4 and q6 are split by the hint: a few urad off.
        wrist = abs(math.sin(s[4])) < 1e-5
        assert back.distance_to(pose) < (1e-2 if wrist else 1e-3)
        assert rotation_between(back, pose) < (1e-5 if wrist else 1e-6)


@settings(max_examples=200, deadline=None)
@given(q=joint_sets)
def test_inverse_near_the_start_returns_the_start(q: list[float]) -> None:
    kin = URKinematics(tcp_offset=TCP)
    found = kin.inverse(kin.forward(q), q)
    assert found is not None
    assert kin.forward(found).distance_to(kin.forward(q)) < 1e-3
    # Away from the wrist and elbow singularities the branch is unique and precise.
    if abs(math.sin(q[4])) > 1e-3 and abs(math.sin(q[2])) > 1e-2:
        assert float(np.max(np.abs(found - np.asarray(q)))) < 1e-6


def test_joint_limits_are_respected_by_the_inverse() -> None:
    q = [2.5, -1.2, 1.3, -1.6, -1.5, 0.4]
    tight = URKinematics(joint_limits=[(-1.0, 1.0)] + [(-2 * math.pi, 2 * math.pi)] * 5)
    pose = URKinematics().forward(q)
    assert tight.inverse(pose, q) is None or abs(tight.inverse(pose, q)[0]) <= 1.0  # type: ignore[index]
    assert "limits" in (tight.joints_error(q) or "")


@pytest.mark.parametrize(("pose", "words"), [
    (Pose(1500.0, 0.0, 100.0), "out of reach"),
    (Pose(0.0, 0.0, 500.0, 0.0, math.pi, 0.0), "out of reach"),       # on the base axis
    (Pose(math.nan, 0.0, 100.0), "not finite"),
])
def test_reach_errors_say_why(pose: Pose, words: str) -> None:
    error = URKinematics().reach_error(pose)
    assert error is not None and words in error


def test_pose_error_catches_non_numbers() -> None:
    assert pose_error(Pose("1", 0, 0)) is not None        # type: ignore[arg-type]
    assert pose_error((1, 2, 3)) is not None
    assert pose_error(Pose(1, 2, 3)) is None


def test_a_straight_line_through_the_base_axis_is_refused() -> None:
    kin = URKinematics()
    q = (0.2, -1.7, 1.9, -1.8, -1.57, 0.3)
    start = kin.forward(q)
    across = Pose(-start.x, -start.y, start.z, start.rx, start.ry, start.rz)
    assert kin.reach_error(across, q) is None               # the end is reachable...
    error = kin.linear_path_error(q, across)
    assert error is not None and ("singularity" in error or "leaves the reach" in error)   # ...the line is not
    assert kin.linear_path_error(q, start.moved(dx=50.0, dz=-50.0)) is None

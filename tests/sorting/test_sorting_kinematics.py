"""The parallelogram arm's kinematics (paper 002, section III): closed-form inverse, refusals with reasons."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from algo.geometry import Pose
from devices.sorting.kinematics import ArmGeometry, ParallelArmKinematics, ReachError

ARM = ParallelArmKinematics()


@settings(max_examples=300, deadline=None)
@given(st.floats(-250.0, 350.0), st.floats(-350.0, 350.0), st.floats(-60.0, 260.0))
def test_inverse_puts_the_cup_where_asked_or_says_why_not(x: float, y: float, z: float) -> None:
    pose = Pose(x, y, z)
    try:
        q = ARM.inverse(pose)
    except ReachError as exc:
        assert str(exc).strip()
        return
    assert ARM.joints_error(q) is None
    assert ARM.forward(q).distance_to(pose) < 1e-6


@settings(max_examples=200, deadline=None)
@given(st.floats(-2.3, 2.3), st.floats(-0.08, 1.48), st.floats(-0.17, 1.65))
def test_forward_then_inverse_gives_the_same_cup_position(q1: float, q2: float, q3: float) -> None:
    q = (q1, q2, q3)
    if ARM.joints_error(q) is not None:
        return
    pose = ARM.forward(q)
    if ARM.reach_error(pose) is not None:
        return      # inside the keep-out radius around the base
    assert ARM.forward(ARM.inverse(pose)).distance_to(pose) < 1e-6


def test_the_home_of_the_joints_is_the_documented_tool_point() -> None:
    g = ArmGeometry()
    tool = ARM.forward((0.0, 0.0, 0.0))
    # Lower arm vertical, upper arm level: the cup is l3 + offset forward, base + l2 - drop up.
    assert tool.x == pytest.approx(g.upper_arm_mm + g.tool_offset_mm)
    assert tool.z == pytest.approx(g.base_height_mm + g.lower_arm_mm - g.tool_drop_mm)
    assert (tool.rx, tool.ry, tool.rz) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(("pose", "words"), [
    (Pose(600.0, 0.0, 50.0), "beyond the arm's reach"),
    (Pose(50.0, 20.0, 50.0), "from the base axis"),
    (Pose(250.0, 0.0, 50.0, 0.3, 0.0, 0.0), "cannot tilt"),
    (Pose(-250.0, -10.0, 50.0), "joint 1"),
    (Pose(math.nan, 0.0, 0.0), "not finite"),
])
def test_an_unreachable_pose_is_refused_with_its_reason(pose: Pose, words: str) -> None:
    reason = ARM.reach_error(pose)
    assert reason is not None and words in reason


def test_a_turn_about_z_is_not_a_joint_and_is_ignored() -> None:
    assert ARM.inverse(Pose(250.0, 30.0, 40.0, 0.0, 0.0, 1.2)) == ARM.inverse(Pose(250.0, 30.0, 40.0))

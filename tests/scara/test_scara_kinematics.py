"""Closed-form SCARA kinematics: FK(IK(p)) = p over the workspace, every unreachable point refused."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from algo.geometry import Pose
from devices.params import ConfigError, TomlSource
from devices.scara.kinematics import ScaraConfig, ScaraKinematics, UnreachableError, wrap_angle

KIN = ScaraKinematics()
CFG = KIN.config
T1, T2, D3 = CFG.axes[0], CFG.axes[1], CFG.axes[2]
M = CFG.singularity_margin
WRIST_KIN = ScaraKinematics(ScaraConfig(axes=ScaraConfig.make_axes(
    belt_ratio=5.0, counts_per_rev=6400, lead_mm=8.0, wrist=True)))

t1s = st.floats(T1.low, T1.high)
t2_abs = st.floats(M, T2.high)
zs = st.floats(D3.low, D3.high)


def _close(a: Pose, b: Pose, tol: float) -> bool:
    return a.distance_to(b) <= tol


@settings(max_examples=400, deadline=None)
@given(t1=t1s, t2=t2_abs, sign=st.sampled_from([1.0, -1.0]), z=zs)
def test_fk_of_ik_is_the_target_over_the_workspace(t1: float, t2: float, sign: float, z: float) -> None:
    joints = (t1, sign * t2, z)
    target = KIN.forward(joints)
    for elbow in (KIN.elbow_of(joints), "nearest"):
        solution = KIN.inverse(target, elbow, near=joints)
        assert _close(KIN.forward(solution), target, 1e-9)
    # In its own elbow the solution is the joint vector the point came from.
    solution = KIN.inverse(target, KIN.elbow_of(joints))
    assert max(abs(a - b) for a, b in zip(solution, joints)) < 1e-9


@settings(max_examples=200, deadline=None)
@given(t1=t1s, t2=t2_abs, z=zs, wrist=st.floats(-3.0, 3.0))
def test_wrist_sets_the_tool_yaw(t1: float, t2: float, z: float, wrist: float) -> None:
    joints = (t1, t2, z, wrist)
    target = WRIST_KIN.forward(joints)
    solution = WRIST_KIN.inverse(target, "right")
    reached = WRIST_KIN.forward(solution)
    assert _close(reached, target, 1e-9)
    assert abs(wrap_angle(reached.rz - target.rz)) < 1e-9


def test_without_a_wrist_the_yaw_follows_the_arm() -> None:
    q = KIN.inverse(Pose(300.0, 100.0, 10.0, 0.0, 0.0, 2.0))
    assert KIN.forward(q).rz == pytest.approx(wrap_angle(q[0] + q[1]))


def _reason(pose: Pose, elbow: str | None = None) -> str:
    with pytest.raises(UnreachableError) as info:
        KIN.inverse(pose, elbow)  # type: ignore[arg-type]
    assert str(info.value)           # every refusal says why to a person
    return info.value.reason


@given(r=st.floats(KIN.r_max + 1e-6, KIN.r_max + 2000.0), angle=st.floats(-math.pi, math.pi), z=zs)
def test_beyond_the_reach_is_too_far(r: float, angle: float, z: float) -> None:
    assert _reason(Pose(r * math.cos(angle), r * math.sin(angle), z)) == "too_far"


@given(r=st.floats(0.0, KIN.r_min - 1e-6), angle=st.floats(-math.pi, math.pi), z=zs)
def test_inside_the_inner_limit_is_too_close(r: float, angle: float, z: float) -> None:
    assert _reason(Pose(r * math.cos(angle), r * math.sin(angle), z)) == "too_close"


@given(t1=t1s, t2=st.floats(-M * 0.999, M * 0.999), z=zs)
def test_near_the_straight_arm_is_refused_as_singular(t1: float, t2: float, z: float) -> None:
    assert _reason(KIN.forward((t1, t2, z)), "nearest") == "singularity"


@given(t1=t1s, t2=st.floats(T2.high + 1e-6, math.pi - M - 1e-6), sign=st.sampled_from([1.0, -1.0]), z=zs)
def test_an_elbow_beyond_its_limit_is_refused(t1: float, t2: float, sign: float, z: float) -> None:
    # Symmetric t2 limits: the other elbow needs the same |t2|, so no solution exists at all.
    assert _reason(KIN.forward((t1, sign * t2, z)), "nearest") == "joint_limit"


@given(t1=st.floats(T1.high + 1e-3, 2 * math.pi + T1.low - 1e-3), t2=t2_abs, z=zs)
def test_a_shoulder_beyond_its_limit_is_refused_in_that_elbow(t1: float, t2: float, z: float) -> None:
    target = KIN.forward((t1, t2, z))
    assert _reason(target, "right") == "joint_limit"


@given(z=st.one_of(st.floats(-1000.0, D3.low - 1e-6), st.floats(D3.high + 1e-6, 1000.0)))
def test_z_outside_the_stroke_is_refused(z: float) -> None:
    assert _reason(Pose(300.0, 100.0, z)) == "joint_limit"


def test_tilt_and_nan_are_refused() -> None:
    assert _reason(Pose(300.0, 100.0, 10.0, math.pi, 0.0, 0.0)) == "tilt"
    assert _reason(Pose(math.nan, 100.0, 10.0)) == "not_finite"


@settings(max_examples=400, deadline=None)
@given(x=st.floats(-600.0, 600.0), y=st.floats(-600.0, 600.0), z=st.floats(-50.0, 250.0))
def test_any_point_is_either_reached_exactly_or_refused_for_its_geometric_reason(x: float, y: float,
                                                                                 z: float) -> None:
    target = Pose(x, y, z)
    r = math.hypot(x, y)
    try:
        solution = KIN.inverse(target, "nearest")
    except UnreachableError as exc:
        expected = {"too_far": r > KIN.r_max, "too_close": r < KIN.r_min,
                    "singularity": KIN.r_usable_max < r <= KIN.r_max or KIN.r_min <= r < KIN.r_usable_min}
        if exc.reason in expected:
            assert expected[exc.reason]
        else:
            assert exc.reason == "joint_limit"
        assert KIN.reach_error(target, "nearest") == str(exc)
        return
    assert KIN.r_usable_min - 1e-9 <= r <= KIN.r_usable_max + 1e-9
    assert D3.within(z)
    assert _close(KIN.forward(solution), target, 1e-9)
    assert KIN.joints_error(solution) is None


def test_belt_ratio_turns_the_motor_five_times_per_joint_turn() -> None:
    home = KIN.home_joints()
    turns = KIN.motor_turns((home[0] + 2 * math.pi, home[1], home[2] + CFG.lead_mm))
    assert turns == pytest.approx((5.0, 0.0, 1.0))
    q = (0.3, 1.2, 42.0)
    assert KIN.joints_from_counts(KIN.motor_counts(q)) == pytest.approx(q)


def test_a_linear_path_through_the_inner_hole_is_refused() -> None:
    start = KIN.inverse(Pose(200.0, 5.0, 0.0))
    # The straight line from (200, 5) to (-200, 5) passes 5 mm from the base: inside r_usable_min.
    error = KIN.linear_path_error(start, Pose(-200.0, 5.0, 0.0))
    assert error is not None and "straight line" in error
    assert KIN.linear_path_error(start, Pose(200.0, 150.0, 30.0)) is None


def _params(text: str) -> ScaraConfig:
    source = TomlSource.from_text(text, "station.toml")
    table = source.params().table("kinematics")
    config = ScaraConfig.from_params(table)
    table.finish()
    return config


def test_config_is_read_from_the_station_file() -> None:
    config = _params("""
[kinematics]
l1 = 300.0
l2 = 200.0
belt_ratio = 4.0
counts_per_rev = 800
wrist = true
t2 = { low = -2.0, high = 2.0, offset = 1.0 }
wrist_axis = { max_speed = 3.0 }
""")
    assert (config.l1, config.l2, config.has_wrist) == (300.0, 200.0, True)
    assert config.axes[1].low == -2.0 and config.axes[1].offset == 1.0
    assert config.axes[0].steps_per_unit == pytest.approx(800 * 4.0 / (2 * math.pi))
    assert config.axes[3].max_speed == 3.0


@pytest.mark.parametrize(("text", "needle"), [
    ("[kinematics]\nl1 = -3.0\n", "station.toml:2: error: kinematics.l1"),
    ("[kinematics]\nlength1 = 3.0\n", "station.toml:2: error: kinematics.length1: unknown key"),
    ("[kinematics]\nt1 = { low = 2.0, high = 1.0 }\n", "must be below"),
    ("[kinematics]\nelbow = \"up\"\n", "kinematics.elbow"),
    ("[kinematics]\nwrist_axis = { low = -1.0 }\n", "wrist = false"),
])
def test_bad_config_names_the_file_line_and_key(text: str, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        _params(text)
    assert needle in str(info.value)

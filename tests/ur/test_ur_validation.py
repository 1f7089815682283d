"""Every target is checked before it reaches ur-rtde: in the adapter (finite, joint limits, reach,
a straight line clear of singularities) and again in the worker process (finite numbers, six of
them), so a malformed pose can never crash the library."""

from __future__ import annotations

import math
import threading
import time
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from algo.geometry import Pose
from devices.ur.adapter import URRobot
from devices.ur.emulator import URControllerEmulator
from devices.ur.link import WorkerLink

MOVEL, MOVEJ = 3, 1

bad_numbers = st.sampled_from([math.nan, math.inf, -math.inf])
numbers = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6)


@st.composite
def malformed_poses(draw: st.DrawFn) -> Pose:
    values = draw(st.lists(numbers, min_size=6, max_size=6))
    for i in draw(st.sets(st.integers(0, 5), min_size=1)):
        values[i] = draw(bad_numbers)
    return Pose(*values)


@st.composite
def malformed_joints(draw: st.DrawFn) -> list[Any]:
    kind = draw(st.sampled_from(["length", "non_finite", "limits", "not_a_number"]))
    if kind == "length":
        return draw(st.lists(st.floats(-1, 1), min_size=0, max_size=12).filter(lambda v: len(v) != 6))
    values: list[Any] = draw(st.lists(st.floats(-3, 3), min_size=6, max_size=6))
    i = draw(st.integers(0, 5))
    values[i] = {"non_finite": draw(bad_numbers), "limits": draw(st.sampled_from([7.0, -7.0, 1e9])),
                 "not_a_number": "1.0"}[kind]
    return values


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pose=malformed_poses())
def test_a_malformed_pose_is_refused_before_the_library(emulator: URControllerEmulator, robot: URRobot,
                                                        pose: Pose) -> None:
    status = robot.move_linear(pose, 100.0, 1000.0)
    assert status.done and status.error is not None and status.error.code == "bad_target"
    assert MOVEL not in emulator.commands_seen()
    assert robot.fault() is None


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(joints=malformed_joints())
def test_a_malformed_joint_target_is_refused_before_the_library(emulator: URControllerEmulator, robot: URRobot,
                                                                joints: list[Any]) -> None:
    status = robot.move_joints(joints, 1.0, 2.0)
    assert status.done and status.error is not None
    assert status.error.code in ("bad_target", "joint_limit")
    assert MOVEJ not in emulator.commands_seen()


def test_unreachable_targets_and_lines_through_singularities_are_refused(emulator: URControllerEmulator,
                                                                         robot: URRobot) -> None:
    home = robot.tcp_pose()
    for target in (Pose(1200.0, 0.0, 200.0, home.rx, home.ry, home.rz),     # beyond the reach
                   Pose(0.0, 0.0, 600.0, home.rx, home.ry, home.rz),        # on the base axis
                   Pose(-home.x, -home.y, home.z, home.rx, home.ry, home.rz)):  # the line crosses the base axis
        status = robot.move_linear(target, 100.0, 1000.0)
        assert status.done and status.error is not None and status.error.code == "unreachable", target
        assert robot.reach_error(target) is not None or "line" in status.error.reason
    assert MOVEL not in emulator.commands_seen()


def test_the_worker_itself_refuses_a_non_finite_target(emulator: URControllerEmulator) -> None:
    # Bypass the adapter's checks: the worker process must still never hand NaN to the library.
    states: list[dict[str, Any]] = []
    lost: list[tuple[str, str]] = []
    link = WorkerLink("robot", on_state=states.append, on_lost=lambda reason, code: lost.append((reason, code)))
    link.start()
    try:
        replies: dict[str, tuple[bool, Any]] = {}
        done = threading.Event()

        def reply(name: str) -> Any:
            def on_reply(ok: bool, value: Any) -> None:
                replies[name] = (ok, value)
                done.set()
            return on_reply

        assert link.request("connect", {"host": emulator.host}, 5.0, reply("connect"))
        assert done.wait(6.0) and replies["connect"][0], replies
        for name, target in (("nan", [0.1, math.nan, 0.3, 0.0, 3.1, 0.0]), ("short", [0.1, 0.2, 0.3]),
                             ("text", ["0.1", 0.2, 0.3, 0.0, 3.1, 0.0]), ("inf", [math.inf] * 6)):
            done.clear()
            assert link.request("move_linear", {"target": target, "speed": 0.1, "accel": 1.0}, 2.0, reply(name))
            assert done.wait(3.0), name
            ok, value = replies[name]
            assert not ok and value["kind"] == "bad_target", (name, value)
        time.sleep(0.05)
        assert MOVEL not in emulator.commands_seen()
        assert not lost and link.pid is not None      # still alive and well
    finally:
        link.close(0.5)

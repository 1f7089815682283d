"""A move's end and its cause come on two RTDE streams (the control interface's async word, the receive
interface's safety mode): a protective stop whose end arrives a package before its cause is still a
protective stop.

The states are fed to the adapter as its worker sends them (`URRobot._on_state`), in the order a loaded
run saw: logic above the link, so no library here; tests/contract runs the same case on ur-rtde."""

from __future__ import annotations

from typing import Any

from devices.base import OpStatus
from devices.ur.adapter import CAUSE_GRACE_S, URRobot, URSettings, _Move

TARGET = (1.0, -1.7, 1.9, -1.8, -1.57, 0.3)
SHORT = (0.6, -1.7, 1.9, -1.8, -1.57, 0.3)
OPERATION = 5
RUNNING_WORD, ENDED_WORD = (OPERATION << 24) | 0x8000, OPERATION << 24
SAFETY_NORMAL, SAFETY_PROTECTIVE_STOP = 1, 3
PROTECTIVE_STOPPED_BIT = 1 << 2


def _state(stamp: float, word: int, stopped: bool = False, q: tuple[float, ...] = SHORT) -> dict[str, Any]:
    return {"connected": True, "timestamp": stamp, "q": list(q), "tcp": [0.4, 0.0, 0.3, 0.0, 3.14, 0.0],
            "din": 0, "dout": 0, "robot_mode": 7, "safety_mode": SAFETY_PROTECTIVE_STOP if stopped else SAFETY_NORMAL,
            "runtime_state": 3 if stopped else 2, "safety_status_bits": PROTECTIVE_STOPPED_BIT if stopped else 1,
            "protective_stop": stopped, "emergency_stop": False, "program_running": True, "async": word,
            "control": True}


def _moving_robot() -> tuple[URRobot, OpStatus[None]]:
    robot = URRobot("robot", URSettings(host="127.0.0.1"))
    status: OpStatus[None] = OpStatus("move_joints")
    robot._on_state(_state(10.000, RUNNING_WORD))
    robot._move = _Move(status, "joints", TARGET, 6.0, operation=OPERATION)
    robot._on_state(_state(10.008, RUNNING_WORD))
    assert not status.done
    return robot, status


def test_a_move_ended_by_a_protective_stop_whose_cause_comes_a_package_later_is_a_protective_stop() -> None:
    robot, status = _moving_robot()
    robot._on_state(_state(10.016, ENDED_WORD))                  # the end, on the stream that is ahead
    assert not status.done                                       # short of the target: wait for a cause
    robot._on_state(_state(10.024, ENDED_WORD, stopped=True))    # the cause, on the other stream
    assert status.done and status.error is not None
    assert status.error.code == "protective_stop", status.error


def test_a_move_ended_short_with_no_cause_fails_as_stopped_after_the_grace_in_controller_time() -> None:
    robot, status = _moving_robot()
    stamp = 10.016
    robot._on_state(_state(stamp, ENDED_WORD))
    while stamp < 10.016 + CAUSE_GRACE_S - 0.008:
        stamp += 0.008
        robot._on_state(_state(stamp, ENDED_WORD))
        assert not status.done
    robot._on_state(_state(10.016 + CAUSE_GRACE_S + 0.001, ENDED_WORD))
    assert status.done and status.error is not None and status.error.code == "stopped"
    assert "short of the joint target" in status.error.reason


def test_a_move_that_arrived_finishes_at_once() -> None:
    robot, status = _moving_robot()
    robot._on_state(_state(10.016, ENDED_WORD, q=TARGET))
    assert status.done and status.error is None

"""The ur-rtde failure modes of issue 5, reproduced with the emulator, each answered within its bound.

ur-rtde 1.6.5 blocks forever in its constructors against a silent peer, keeps returning stale values
after the link drops, can hang in moveL after a link loss; the adapter must turn each into a
`DeviceFault` within a bounded, configurable time and never reconnect by itself.
"""

from __future__ import annotations

import os
import signal
import time

import pytest
from conftest import fast_settings

from devices.base import DeviceFault
from devices.ur.adapter import URRobot
from devices.ur.emulator import URControllerEmulator

# Margin on top of a configured bound: process start and scheduling on a loaded 2-core machine.
MARGIN_S = 1.5


def wait_for(condition, timeout_s: float) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return condition()


def connect_fails(host: str, timeout_s: float) -> tuple[DeviceFault, float]:
    robot = URRobot("robot", fast_settings(host))
    started = time.monotonic()
    try:
        with pytest.raises(DeviceFault) as caught:
            robot.connect(timeout_s)
    finally:
        robot.close()
    return caught.value, time.monotonic() - started


def test_a_silent_peer_that_accepts_and_never_writes_fails_connect_in_time(silent_peer: str) -> None:
    fault, took = connect_fails(silent_peer, 1.5)
    assert fault.code == "timeout"
    assert fault.device == "robot" and silent_peer in fault.reason
    assert "RTDE" in fault.reason                   # says which stage got no answer
    assert took < 1.5 + MARGIN_S


def test_the_emulator_going_silent_after_accept_fails_connect_in_time(emulator: URControllerEmulator) -> None:
    emulator.set_silent(True)
    fault, took = connect_fails(emulator.host, 1.5)
    assert fault.code == "timeout"
    assert took < 1.5 + MARGIN_S
    assert emulator.accepted("rtde") >= 1          # it did accept: the silence came after


def test_a_refused_port_fails_connect_at_once(refused_address: str) -> None:
    fault, took = connect_fails(refused_address, 3.0)
    assert fault.code == "refused"
    assert "refused" in fault.reason
    assert took < 3.0


def test_a_dead_address_fails_connect_in_time(dead_address: str) -> None:
    fault, took = connect_fails(dead_address, 1.5)
    assert fault.code == "timeout" and "did not answer" in fault.reason
    assert took < 1.5 + MARGIN_S


def test_a_dropped_link_is_a_fault_not_stale_values(emulator: URControllerEmulator, robot: URRobot) -> None:
    assert robot.fault() is None
    emulator.drop_link()
    assert wait_for(lambda: robot.fault() is not None, 0.3 + MARGIN_S)
    fault = robot.fault()
    assert fault is not None and fault.code in ("link_lost", "stale")
    assert emulator.host in fault.reason
    assert robot.state().mode == "DISCONNECTED"


def test_a_stalled_stream_is_detected_as_stale(emulator: URControllerEmulator, robot: URRobot) -> None:
    frozen_at = robot.state().timestamp
    emulator.stall_stream(True)
    assert wait_for(lambda: robot.fault() is not None, 0.3 + MARGIN_S)
    fault = robot.fault()
    assert fault is not None and fault.code == "stale"
    assert "stale" in fault.reason
    assert robot.state().timestamp == pytest.approx(frozen_at, abs=0.5)


def test_move_linear_after_a_link_loss_fails_within_the_request_timeout(
        emulator: URControllerEmulator, robot: URRobot) -> None:
    target = robot.tcp_pose().moved(dz=-20.0)
    emulator.drop_link()
    started = time.monotonic()
    status = robot.move_linear(target, 100.0, 1000.0)
    assert wait_for(lambda: status.done, 0.6 + MARGIN_S)
    assert not status.success and status.error is not None
    assert status.error.code in ("link_lost", "stale", "timeout")
    assert time.monotonic() - started < 0.6 + MARGIN_S


def test_move_linear_to_a_controller_gone_silent_times_out_and_kills_the_worker(
        emulator: URControllerEmulator, robot: URRobot) -> None:
    # The library would wait for the script's handshake (3 s) and then reconnect (forever, against a
    # silent peer); the request's own timeout ends it.
    target = robot.tcp_pose().moved(dz=-20.0)
    emulator.set_silent(True)
    status = robot.move_linear(target, 100.0, 1000.0)
    assert wait_for(lambda: status.done, 0.6 + MARGIN_S)
    assert status.error is not None and status.error.code in ("timeout", "stale")
    fault = robot.fault()
    assert fault is not None and "reconnect to retry" in fault.reason
    assert robot.worker_pid is None                 # the worker (and its library) are gone


def test_a_crashed_worker_is_a_fault(robot: URRobot) -> None:
    pid = robot.worker_pid
    assert pid is not None
    os.kill(pid, signal.SIGSEGV)                     # what a malformed pose once did to the library
    assert wait_for(lambda: robot.fault() is not None, 0.3 + MARGIN_S)
    fault = robot.fault()
    assert fault is not None and fault.code in ("link_lost", "timeout")
    assert "crashed" in fault.reason or "ended" in fault.reason


def test_no_hidden_reconnect_only_on_request(emulator: URControllerEmulator, robot: URRobot) -> None:
    emulator.drop_link()
    assert wait_for(lambda: robot.fault() is not None, 0.3 + MARGIN_S)
    emulator.restore_link()
    accepted = emulator.accepted("rtde")
    time.sleep(1.0)
    assert emulator.accepted("rtde") == accepted    # nobody knocked while we waited
    assert robot.fault() is not None                # still faulted: reconnecting is the station's call
    robot.connect(5.0)
    assert emulator.accepted("rtde") > accepted
    assert robot.fault() is None
    status = robot.move_linear(robot.tcp_pose().moved(dz=-10.0), 100.0, 1000.0)
    assert wait_for(lambda: status.done, 3.0) and status.success, status.error

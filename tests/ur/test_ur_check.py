"""`check_device` returns within its timeout whatever the peer does: a dead address, a refused
port, a peer that accepts and never answers, a driver whose connect never returns."""

from __future__ import annotations

import threading
import time

from conftest import fast_settings

from devices.base import DeviceFault
from devices.cameras import OpenCVCamera
from devices.check import check_device, check_devices
from devices.ur.adapter import URRobot
from devices.ur.emulator import URControllerEmulator

GRACE_S = 0.3          # thread start and the result hand-over


def timed_check(host: str, timeout_s: float):  # type: ignore[no-untyped-def]
    robot = URRobot("robot", fast_settings(host, probe_timeout_s=5.0))
    started = time.monotonic()
    result = check_device(robot, timeout_s, kind="ur_rtde")
    return result, time.monotonic() - started


def test_a_reachable_controller_is_ok(emulator: URControllerEmulator) -> None:
    result, took = timed_check(emulator.host, 5.0)
    assert result.ok and result.error is None, result
    assert (result.role, result.kind) == ("robot", "ur_rtde")
    assert 0 < result.seconds <= took


def test_a_dead_address_fails_within_the_timeout(dead_address: str) -> None:
    result, took = timed_check(dead_address, 1.0)
    assert not result.ok and result.error
    assert took < 1.0 + GRACE_S


def test_a_refused_port_fails_at_once(refused_address: str) -> None:
    result, took = timed_check(refused_address, 3.0)
    assert not result.ok and "refused" in (result.error or "")
    assert took < 3.0


def test_a_silent_peer_fails_within_the_timeout(silent_peer: str) -> None:
    result, took = timed_check(silent_peer, 1.0)
    assert not result.ok and "no answer" in (result.error or "")
    assert took < 1.0 + GRACE_S


def test_a_robot_in_protective_stop_connects_but_is_not_ok(emulator: URControllerEmulator) -> None:
    emulator.protective_stop()
    result, _ = timed_check(emulator.host, 5.0)
    assert not result.ok and "PROTECTIVE_STOP" in (result.error or "")


class HangingDevice:
    """A device whose driver ignores its connect timeout (what a blocking camera driver can do)."""

    def __init__(self) -> None:
        self.name = "stuck"
        self.release = threading.Event()

    def connect(self, timeout_s: float) -> None:
        self.release.wait(30.0)

    def close(self) -> None:
        pass

    def fault(self) -> DeviceFault | None:
        return None


def test_a_connect_that_never_returns_is_abandoned_at_the_timeout() -> None:
    device = HangingDevice()
    started = time.monotonic()
    result = check_device(device, 0.3, kind="opencv")
    took = time.monotonic() - started
    device.release.set()                      # let the abandoned thread end before the leak check
    assert not result.ok and "no answer within 0.3 s" in (result.error or "")
    assert took < 0.3 + GRACE_S


def test_several_devices_are_checked_at_once(emulator: URControllerEmulator, silent_peer: str) -> None:
    devices = {"robot": (URRobot("robot", fast_settings(emulator.host)), "ur_rtde"),
               "other": (URRobot("other", fast_settings(silent_peer)), "ur_rtde"),
               "camera": (OpenCVCamera("camera", 57, None), "opencv")}   # type: ignore[arg-type]
    started = time.monotonic()
    results = {r.role: r for r in check_devices(devices, 1.5)}
    assert time.monotonic() - started < 1.5 + 2 * GRACE_S       # in parallel, not one after the other
    assert results["robot"].ok
    assert not results["other"].ok
    assert not results["camera"].ok and "not plugged in" in (results["camera"].error or "")

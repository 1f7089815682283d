"""`devices.ur.worker.package_snapshot`: the fields of one RTDE package, though ur-rtde locks each getter
alone and a package can land between two of them.

A stand-in for the receive interface stands here, not the library: the race is a new package landing
between two getter calls, which a test can only place on purpose with a stand-in. The real library and
the emulator are the contract suite's (tests/contract/test_ur_rtde_contract.py)."""

from __future__ import annotations

from typing import Any

from devices.ur.worker import ROBOT_STATUS_PROGRAM_RUNNING, package_snapshot

SAFETY_NORMAL, SAFETY_PROTECTIVE_STOP = 1, 3
RUNNING = 7                              # the robot mode stays RUNNING through a protective stop


def _package(stamp: float, stopped: bool) -> dict[str, Any]:
    return {"timestamp": stamp, "q": [0.0] * 6, "tcp": [0.0] * 6, "din": 0, "dout": 0, "robot_mode": RUNNING,
            "safety_mode": SAFETY_PROTECTIVE_STOP if stopped else SAFETY_NORMAL, "runtime_state": 2,
            "status": 0 if stopped else ROBOT_STATUS_PROGRAM_RUNNING, "safety_bits": 4 if stopped else 1}


class StandInReceive:
    """Answers each getter from the current package; the next package lands after `land_after` calls."""

    def __init__(self, packages: list[dict[str, Any]], land_after: list[int]) -> None:
        self.packages, self.land_after = packages, land_after
        self.current, self.calls, self.stamps = 0, 0, 0

    def _field(self, name: str) -> Any:
        self.calls += 1
        value = self.packages[self.current][name]
        if self.land_after and self.calls >= self.land_after[0] and self.current + 1 < len(self.packages):
            self.land_after.pop(0)
            self.current += 1
            self.calls = 0
        return value

    def getTimestamp(self) -> float:
        self.stamps += 1
        return float(self._field("timestamp"))

    def isConnected(self) -> bool:
        return True

    def isEmergencyStopped(self) -> bool:
        return False

    def isProtectiveStopped(self) -> bool:
        return bool(self._field("safety_bits") & 4)

    def __getattr__(self, getter: str) -> Any:
        """The other getters: each reads one field of the current package."""
        if getter not in GETTERS:
            raise AttributeError(getter)
        field = GETTERS[getter]
        return lambda: self._field(field)


# ur-rtde's getter -> the stand-in package's field
GETTERS = {"getRobotStatus": "status", "getActualQ": "q", "getActualTCPPose": "tcp",
           "getActualDigitalInputBits": "din", "getActualDigitalOutputBits": "dout", "getRobotMode": "robot_mode",
           "getSafetyMode": "safety_mode", "getRuntimeState": "runtime_state", "getSafetyStatusBits": "safety_bits"}


def _consistent(state: dict[str, Any]) -> bool:
    stopped = state["safety_mode"] == SAFETY_PROTECTIVE_STOP
    return state["protective_stop"] == stopped and state["program_running"] == (not stopped)


def test_a_protective_stop_landing_between_two_reads_is_read_whole() -> None:
    """The loaded run's case: the status bits read after the stop, the safety mode before it."""
    receive = StandInReceive([_package(1.000, False), _package(1.008, True)], land_after=[2])
    state = package_snapshot(receive)
    assert _consistent(state)
    assert state["safety_mode"] == SAFETY_PROTECTIVE_STOP and state["timestamp"] == 1.008


def test_one_read_alone_would_have_mixed_the_two_packages() -> None:
    """What the snapshot did before: a single pass over the getters gives the torn state."""
    receive = StandInReceive([_package(1.000, False), _package(1.008, True)], land_after=[2])
    state = package_snapshot(receive, tries=1)
    assert not _consistent(state)       # program stopped (new package), safety NORMAL (old)


def test_packages_landing_on_every_pass_end_the_reads_after_the_tries() -> None:
    packages = [_package(1.0 + 0.008 * k, k % 2 == 1) for k in range(40)]
    receive = StandInReceive(packages, land_after=[3] * 39)
    state = package_snapshot(receive, tries=5)
    assert receive.stamps == 2 * 5             # five passes, then the last one as it is: no endless loop
    assert state["timestamp"] in {p["timestamp"] for p in packages}


def test_a_quiet_stream_is_read_once() -> None:
    receive = StandInReceive([_package(2.0, True)], land_after=[])
    state = package_snapshot(receive)
    assert _consistent(state) and state["timestamp"] == 2.0
    assert receive.calls == 12 and receive.stamps == 2   # one pass: the fields, and the timestamp again

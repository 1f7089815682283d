"""The controller emulator against the RTDE guide's wire format (a raw socket client), its dashboard
and script ports, and the real ur-rtde library through the adapter on CB3 and e-Series settings."""

from __future__ import annotations

import itertools
import re
import socket
import struct
import time
from collections.abc import Callable, Iterator

import pytest
from conftest import HOME, fast_settings

from devices.ur.adapter import URRobot
from devices.ur.emulator import URControllerEmulator


def wait_for(condition: Callable[[], bool], timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return condition()


class RawRTDE:
    """A minimal RTDE client written from the guide, to test the emulator's side of the protocol."""

    def __init__(self, host: str) -> None:
        self.sock = socket.create_connection((host, 30004), timeout=2.0)
        self.buffer = b""

    def send(self, kind: str, payload: bytes = b"") -> None:
        self.sock.sendall(struct.pack(">HB", 3 + len(payload), ord(kind)) + payload)

    def receive(self) -> tuple[str, bytes]:
        while len(self.buffer) < 3 or len(self.buffer) < struct.unpack(">H", self.buffer[:2])[0]:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("closed")
            self.buffer += chunk
        size, kind = struct.unpack(">HB", self.buffer[:3])
        body, self.buffer = self.buffer[3:size], self.buffer[size:]
        return chr(kind), body

    def request(self, kind: str, payload: bytes = b"") -> bytes:
        self.send(kind, payload)
        got, body = self.receive()
        assert got == kind
        return body

    def setup_outputs(self, names: list[str], frequency: float = 125.0) -> bytes:
        return self.request("O", struct.pack(">d", frequency) + ",".join(names).encode())

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def raw(emulator: URControllerEmulator) -> Iterator[RawRTDE]:
    client = RawRTDE(emulator.host)
    yield client
    client.close()


def test_version_negotiation_and_controller_version(emulator: URControllerEmulator, raw: RawRTDE) -> None:
    assert raw.request("V", struct.pack(">H", 2)) == b"\x01"
    assert raw.request("V", struct.pack(">H", 9)) == b"\x00"
    assert struct.unpack(">IIII", raw.request("v")) == emulator.model.version


def test_output_setup_types_and_not_found(raw: RawRTDE) -> None:
    ok = raw.setup_outputs(["timestamp", "actual_q", "actual_digital_input_bits", "runtime_state"])
    assert ok[0] == 1 and ok[1:].decode() == "DOUBLE,VECTOR6D,UINT64,UINT32"
    bad = raw.setup_outputs(["timestamp", "no_such_field"])
    assert bad[0] == 0 and bad[1:].decode() == "DOUBLE,NOT_FOUND"


def test_a_started_stream_sends_packages_at_the_controller_rate(raw: RawRTDE) -> None:
    raw.setup_outputs(["timestamp", "actual_q", "robot_mode", "safety_mode"], 125.0)
    assert raw.request("S") == b"\x01"
    stamps = []
    for _ in range(20):
        kind, body = raw.receive()
        assert kind == "U" and body[0] == 1
        timestamp, *q = struct.unpack(">d6d", body[1:57])
        robot_mode, safety_mode = struct.unpack(">ii", body[57:65])
        stamps.append(timestamp)
        assert q == pytest.approx(list(HOME)) and robot_mode == 7 and safety_mode == 1
    steps = [b - a for a, b in itertools.pairwise(stamps)]
    # Controller time advances one 8 ms cycle per package (CB3: 125 Hz), give or take scheduling.
    assert sum(steps) / len(steps) == pytest.approx(1 / 125, rel=0.25)
    raw.send("P")
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        kind, body = raw.receive()
        if kind == "P":
            assert body == b"\x01"
            break
    else:
        raise AssertionError("no pause reply")


def test_an_e_series_controller_streams_at_500_hz() -> None:
    with URControllerEmulator.on_free_address(eseries=True) as emulator:
        client = RawRTDE(emulator.host)
        try:
            client.setup_outputs(["timestamp"], 500.0)
            client.request("S")
            stamps = [struct.unpack(">d", client.receive()[1][1:9])[0] for _ in range(100)]
        finally:
            client.close()
    assert (stamps[-1] - stamps[0]) / 99 == pytest.approx(1 / 500, rel=0.3)


def test_inputs_owned_by_another_client_are_in_use(emulator: URControllerEmulator, raw: RawRTDE) -> None:
    assert raw.request("I", b"input_int_register_0,standard_digital_output_mask,standard_digital_output")[0] == 1
    other = RawRTDE(emulator.host)
    try:
        reply = other.request("I", b"input_int_register_0")
        assert reply[0] == 0 and reply[1:] == b"IN_USE"
        assert other.request("I", b"input_int_register_5")[0] == 1
    finally:
        other.close()
    raw.close()

    def free_again() -> bool:
        client = RawRTDE(emulator.host)
        try:
            return client.request("I", b"input_int_register_0")[0] == 1
        finally:
            client.close()

    assert wait_for(free_again)              # released when its owner disconnected


def test_a_data_package_sets_masked_outputs(emulator: URControllerEmulator, raw: RawRTDE) -> None:
    raw.request("I", b"standard_digital_output_mask,standard_digital_output,tool_digital_output_mask,"
                     b"tool_digital_output")
    raw.send("U", bytes([1, 0b00000101, 0b00000100, 0b01, 0b01]))
    assert wait_for(lambda: emulator.digital_output("digital_out2") and emulator.digital_output("tool_out0"))
    assert not emulator.digital_output("digital_out0")          # in the mask, written false
    assert not emulator.digital_output("digital_out1")          # not in the mask: untouched


def dashboard(host: str, *lines: str) -> list[str]:
    with socket.create_connection((host, 29999), timeout=2.0) as sock:
        stream = sock.makefile("rw", newline="\n")
        answers = [stream.readline().strip()]
        for line in lines:
            stream.write(line + "\n")
            stream.flush()
            answers.append(stream.readline().strip())
        return answers


def test_the_dashboard_answers_in_its_line_protocol(emulator: URControllerEmulator) -> None:
    greeting, version, mode, safety, running = dashboard(emulator.host, "PolyscopeVersion", "robotmode",
                                                         "safetymode", "running")
    assert greeting == "Connected: Universal Robots Dashboard Server"
    assert re.search(r"\d+\.\d+\.\d+\.\d+", version)
    assert mode == "Robotmode: RUNNING" and safety == "Safetymode: NORMAL"
    assert running == "Program running: false"
    emulator.protective_stop()
    _, safety, unlock, again = dashboard(emulator.host, "safetymode", "unlock protective stop", "safetymode")
    assert safety == "Safetymode: PROTECTIVE_STOP"
    assert unlock == "Protective stop releasing" and again == "Safetymode: NORMAL"
    assert dashboard(emulator.host, "frobnicate")[1].startswith("could not understand")


def test_programs_on_the_script_port_replace_each_other(emulator: URControllerEmulator) -> None:
    with socket.create_connection((emulator.host, 30002), timeout=2.0) as sock:
        sock.sendall(b"def my_prog():\n  textmsg(\"hi\")\nend\n")
        assert wait_for(lambda: "my_prog" in emulator.model.uploads)
        assert emulator.runtime_state() == "STOPPED"          # not interpreted: it ends at once
        sock.sendall(b"def rtde_control():\n    global reg_offset_int = 24\n    sync()\nend\n")
        assert wait_for(lambda: emulator.runtime_state() == "PLAYING")
    assert emulator.model.script is not None and emulator.model.script.offset == 24
    assert emulator.model.out_int[24] == 1                      # the script signals "ready"


def test_several_emulators_run_side_by_side() -> None:
    emulators = [URControllerEmulator.on_free_address(home=HOME) for _ in range(3)]
    robots = [URRobot(f"robot{i}", fast_settings(e.host)) for i, e in enumerate(emulators)]
    try:
        for robot in robots:
            robot.connect(5.0)
        moves = [robot.move_linear(robot.tcp_pose().moved(dz=-10.0 * (i + 1)), 100.0, 1000.0)
                 for i, robot in enumerate(robots)]
        assert wait_for(lambda: all(m.done for m in moves), 5.0)
        assert all(m.success for m in moves), [m.error for m in moves]
        heights = [e.tcp_pose().z for e in emulators]
        assert heights[0] > heights[1] > heights[2]             # each arm moved by its own command
    finally:
        for robot in robots:
            robot.close()
        for emulator in emulators:
            emulator.close()


def test_the_library_drives_an_e_series_controller_and_checks_remote_control() -> None:
    with URControllerEmulator.on_free_address(eseries=True, home=HOME) as emulator:
        robot = URRobot("robot", fast_settings(emulator.host))
        try:
            robot.connect(5.0)
            status = robot.move_linear(robot.tcp_pose().moved(dx=15.0), 100.0, 1000.0)
            assert wait_for(lambda: status.done, 3.0) and status.success, status.error
            robot.close()
            emulator.model.remote_control = False               # PolyScope 5.6+: "local control" on the pendant
            with pytest.raises(Exception, match="remote control"):
                robot.connect(3.0)
        finally:
            robot.close()

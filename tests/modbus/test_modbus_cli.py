"""``cell modbus write-angles`` / ``write-type`` against a simulated bus over a pty pair."""

from __future__ import annotations

import json

import pytest
from pymodbus.framer import FramerRTU

from cell.cli.main import main
from cell.clock import SimClock
from devices.modbus.sim_slaves import SimSlaveLine


def with_crc(body: bytes) -> bytes:
    return body + FramerRTU.compute_CRC(body).to_bytes(2, "big")


def test_write_angles_prints_the_frame_and_the_round_trip(line: SimSlaveLine,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["modbus", "write-angles", "--port", line.master_port, "--baud", "115200", "--unit", "2",
                 "--json", "--", "10.5", "-20.25", "90"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    sent = with_crc(bytes.fromhex("02 10 00 01 00 03 06 04 1a f8 17 23 28"))
    assert bytes.fromhex(out["sent"]) == sent
    assert bytes.fromhex(out["received"]) == with_crc(bytes.fromhex("02 10 00 01 00 03"))
    assert out["function"] == 16 and out["unit"] == 2 and out["attempts"] == 1
    assert out["round_trip_ms"] > 0
    assert line.arms[2].target() == (10.5, -20.25, 90.0)


def test_write_type_plain_output(line: SimSlaveLine, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["modbus", "write-type", "--port", line.master_port, "--unit", "3", "--type", "S"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("unit 3 FC06: sent 03 06 00 04 00 53")
    assert line.arms[3].type_code() == "S"


def test_a_silent_unit_is_an_error_line(line: SimSlaveLine, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["modbus", "write-type", "--port", line.master_port, "--unit", "9", "--type", "S",
                 "--timeout", "0.1", "--json"])
    captured = capsys.readouterr()
    assert code == 1
    message = json.loads(captured.out)["error"]
    assert "unit 9" in message and "FC06" in message
    assert captured.err.startswith("error: ")


def test_an_exception_response_is_an_error_line(clock: SimClock, capsys: pytest.CaptureFixture[str]) -> None:
    with SimSlaveLine(clock, units=(4,), joint_limits_deg=((-10.0, 10.0),) * 3) as limited:
        code = main(["modbus", "write-angles", "--port", limited.master_port, "--unit", "4", "--", "0", "0",
                     "45"])
    err = capsys.readouterr().err
    assert code == 1
    assert "unit 4 FC16" in err and "exception response 3 (illegal value)" in err


@pytest.mark.parametrize(("argv", "message"), [
    (["write-type", "--port", "/dev/no-such-modbus-port", "--unit", "1", "--type", "A"],
     "cannot open serial port /dev/no-such-modbus-port"),
    (["write-type", "--port", "/dev/null", "--unit", "0", "--type", "A"], "--unit must be 1..247"),
    (["write-angles", "--port", "/dev/null", "--unit", "1", "--", "0", "200", "0"], "joint 2 angle 200"),
    (["write-angles", "--port", "/dev/null", "--unit", "1", "--", "1", "2"],
     "write-angles needs the three joint angles in degrees (after --), got 2"),
])
def test_bad_input_is_a_clean_error(argv: list[str], message: str, line: SimSlaveLine,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    if argv[0] == "write-angles":
        argv = [a if a != "/dev/null" else line.master_port for a in argv]
    assert main(["modbus", *argv]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err

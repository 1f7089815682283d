"""`IOVacuumGripper`: the piCOBOT ejector on a tool output and its vacuum switch on a tool input, over
the simulated UR5's I/O and over the real adapter (ur-rtde's setToolDigitalOut to the emulator)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from cell.clock import SimClock
from devices.base import Device, DeviceFault
from devices.factory import BuildContext
from devices.gripper import IOVacuumGripper, build
from devices.params import Params, TomlSource
from devices.ur.adapter import URRobot
from devices.ur.emulator import URControllerEmulator
from devices.ur.sim import SimUR5


def sim_io() -> SimUR5:
    robot = SimUR5(SimClock())
    robot.connect(1.0)
    return robot


def test_vacuum_switches_the_output_and_the_sensor_reads_the_input() -> None:
    io = sim_io()
    gripper = IOVacuumGripper("gripper", io, output="tool_out0", sensor="tool_in0")
    gripper.connect(1.0)
    assert gripper.set_vacuum(True).success
    assert io.read("tool_out0") and gripper.vacuum_commanded()
    assert not gripper.part_detected()
    io.sim_set_input("tool_in0", True)
    assert gripper.part_detected()
    assert gripper.set_vacuum(False).success and not io.read("tool_out0")


def test_an_active_low_ejector_is_inverted() -> None:
    io = sim_io()
    gripper = IOVacuumGripper("gripper", io, output="digital_out3", sensor="digital_in1", active_high=False)
    gripper.connect(1.0)
    gripper.set_vacuum(True)
    assert not io.read("digital_out3")
    gripper.set_vacuum(False)
    assert io.read("digital_out3")


def test_wrong_signals_fail_connect_with_the_name() -> None:
    gripper = IOVacuumGripper("gripper", sim_io(), output="tool_in0", sensor="tool_in1")
    with pytest.raises(DeviceFault) as caught:
        gripper.connect(1.0)
    assert caught.value.device == "gripper" and "tool_in0" in caught.value.reason


def test_the_gripper_reports_its_io_link_fault() -> None:
    io = sim_io()
    gripper = IOVacuumGripper("gripper", io)
    gripper.connect(1.0)
    io.sim_emergency_stop()
    fault = gripper.fault()
    assert fault is not None and fault.code == "emergency_stop" and fault.device == "gripper"


def test_the_ur_tool_output_drives_the_ejector_through_ur_rtde(emulator: URControllerEmulator,
                                                              robot: URRobot) -> None:
    gripper = IOVacuumGripper("gripper", robot)
    gripper.connect(1.0)
    status = gripper.set_vacuum(True)
    deadline = time.monotonic() + 2.0
    while not status.done and time.monotonic() < deadline:
        time.sleep(0.01)
    assert status.success, status.error
    assert emulator.digital_output("tool_out0")
    emulator.set_digital_input("tool_in0", True)       # the vacuum switch closes: a part seals the cup
    deadline = time.monotonic() + 2.0
    while not gripper.part_detected() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert gripper.part_detected()


def build_context(table: str, tmp_path: Path, devices: dict[str, Device]) -> BuildContext:
    source = TomlSource.from_text(f"[devices.gripper]\n{table}\n", path=tmp_path / "cell.toml")
    params = Params(dict(source.data["devices"]["gripper"]), source=source, prefix=("devices", "gripper"))
    return BuildContext(role="gripper", kind="io_vacuum", params=params, clock=SimClock(), station_dir=tmp_path,
                        lookup=devices.__getitem__)


def test_build_takes_the_io_from_another_role(tmp_path: Path) -> None:
    io = sim_io()
    gripper = build(build_context('io = "arm"\noutput = "tool_out1"\nsensor = "digital_in4"', tmp_path, {"arm": io}))
    assert gripper.io is io and gripper.output == "tool_out1" and gripper.sensor == "digital_in4"


def test_build_rejects_a_signal_the_io_does_not_have(tmp_path: Path) -> None:
    with pytest.raises(Exception, match=r"cell.toml:3: error: devices.gripper.sensor: 'tool_in7' is not an input"):
        build(build_context('io = "arm"\nsensor = "tool_in7"', tmp_path, {"arm": sim_io()}))

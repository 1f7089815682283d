"""Contract tests of the Modbus master adapter against real pymodbus RTU servers over a pty pair.

Every fault is produced on the wire or in the slave (never by mocking pymodbus), and every fault's
message must name the unit id and the function code.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable

import pytest
from modbus_waits import wait_until
from pymodbus.framer import FramerRTU
from pymodbus.pdu import DecodePDU, ModbusPDU
from pymodbus.pdu.register_message import (
    ReadHoldingRegistersRequest,
    ReadInputRegistersRequest,
    WriteMultipleRegistersRequest,
    WriteSingleRegisterRequest,
)

from cell.clock import SimClock
from devices.base import DeviceFault, OpStatus
from devices.factory import BuildContext
from devices.modbus.master import BusSettings, SlaveArmBus, build
from devices.modbus.sim_slaves import REQUESTS, RESPONSES, SimSlaveLine
from devices.modbus.slave_arm import BusExchange, SlaveArm
from devices.params import ConfigError, TomlSource

OpenBus = Callable[..., SlaveArmBus]


def finished(status: OpStatus[BusExchange]) -> OpStatus[BusExchange]:
    assert wait_until(lambda: status.done, timeout_s=5.0), f"{status} never finished"
    return status


def assert_fault(status: OpStatus[BusExchange], code: str, unit: int, function: int) -> DeviceFault:
    assert status.done and not status.success, status
    fault = status.error
    assert fault is not None
    assert fault.code == code, fault
    assert f"unit {unit}" in str(fault)
    assert f"FC{function:02d}" in str(fault)
    return fault


def rtu_frame(pdu: ModbusPDU) -> bytes:
    """The standard RTU frame of a request, built by pymodbus' own framer (address, PDU, CRC)."""
    return FramerRTU(DecodePDU(False)).buildFrame(pdu)


def times_sent(line: SimSlaveLine, pdu: ModbusPDU) -> int:
    return line.faults.wire(REQUESTS).count(rtu_frame(pdu))


def test_the_adapter_is_a_slave_arm(open_bus: OpenBus) -> None:
    bus = open_bus()
    assert isinstance(bus.arm("conveyor_2"), SlaveArm)
    assert bus.fault() is None


def test_joint_angles_reach_the_slave_and_status_goes_busy_then_done(
        open_bus: OpenBus, line: SimSlaveLine, clock: SimClock) -> None:
    arm = open_bus().arm("conveyor_2")
    status = finished(arm.write_angles(45.0, -30.25, 12.5))
    assert status.success
    assert status.result.attempts == 1
    assert line.arms[2].target() == (45.0, -30.25, 12.5)
    assert line.arms[1].target() == (0.0, 0.0, 0.0)          # only unit 2 was addressed
    assert arm.status().busy                                  # counts as moving from the acknowledgement on
    # Polls after the write still read busy from the slave while the clock stands still.
    line.faults.clear()
    poll = ReadInputRegistersRequest(address=0, count=1, dev_id=2)
    assert wait_until(lambda: times_sent(line, poll) >= 2)
    assert arm.status().busy and line.arms[2].busy()
    clock.advance(100)                                       # 1 s at 90 deg/s: 45 deg are done after 0.5 s
    assert wait_until(lambda: arm.status().done)
    assert line.arms[2].angles() == (45.0, -30.25, 12.5)


def test_object_type_reaches_the_slave(open_bus: OpenBus, line: SimSlaveLine) -> None:
    arm = open_bus().arm("conveyor_3")
    assert finished(arm.write_type("L")).success
    assert line.arms[3].type_code() == "L"
    assert [c.type_code for c in line.arms[3].commands()] == ["L"]


def test_proximity_sensor_is_polled(open_bus: OpenBus, line: SimSlaveLine) -> None:
    bus = open_bus()
    assert not bus.arm("conveyor_1").proximity()
    line.arms[1].sim_set_proximity(True)
    assert wait_until(lambda: bus.arm("conveyor_1").proximity())
    assert not bus.arm("conveyor_2").proximity()
    line.arms[1].sim_set_proximity(False)
    assert wait_until(lambda: not bus.arm("conveyor_1").proximity())


def test_a_refused_write_fails_at_once_and_sends_nothing(open_bus: OpenBus, line: SimSlaveLine) -> None:
    arm = open_bus(poll_interval_s=0.0).arm("conveyor_2")
    line.faults.clear()
    status = arm.write_angles(0.0, 181.0, 0.0)
    assert status.done
    fault = assert_fault(status, "bad_request", unit=2, function=16)
    assert "joint 2" in fault.reason
    assert finished(arm.write_type("")).error is not None
    assert line.faults.wire(REQUESTS) == b""
    assert arm.fault() is None                                # the unit itself is fine


def test_timeout_without_retries(open_bus: OpenBus, line: SimSlaveLine) -> None:
    arm = open_bus(retries=0, timeout_s=0.15, poll_interval_s=0.0).arm("conveyor_2")
    line.sim_delay(0.6)                                      # answers come long after the timeout
    fault = assert_fault(finished(arm.write_angles(1.0, 2.0, 3.0)), "timeout", unit=2, function=16)
    assert "0.15 s" in fault.reason
    assert arm.fault() is fault


def test_retries_are_bounded_and_then_exhausted(open_bus: OpenBus, line: SimSlaveLine) -> None:
    arm = open_bus(retries=2, poll_interval_s=0.0).arm("conveyor_2")
    line.faults.clear()
    line.sim_silence(2)
    fault = assert_fault(finished(arm.write_type("A")), "retries_exhausted", unit=2, function=6)
    assert "3 attempts" in fault.reason
    # first try + 2 retries, no more
    assert times_sent(line, WriteSingleRegisterRequest(address=4, registers=[ord("A")], dev_id=2)) == 3


def test_one_lost_response_is_recovered_by_a_retry(open_bus: OpenBus, line: SimSlaveLine) -> None:
    arm = open_bus(retries=2, poll_interval_s=0.0).arm("conveyor_2")
    line.faults.drop_next(RESPONSES, 1, unit=2)
    status = finished(arm.write_angles(5.0, 6.0, 7.0))
    assert status.success
    assert status.result.attempts == 2
    assert arm.fault() is None


def test_a_corrupted_byte_is_a_crc_error(open_bus: OpenBus, line: SimSlaveLine) -> None:
    arm = open_bus(retries=1, poll_interval_s=0.0).arm("conveyor_2")
    line.faults.corrupt_next(RESPONSES, 2, unit=2)           # every attempt's answer is damaged
    fault = assert_fault(finished(arm.write_angles(5.0, 6.0, 7.0)), "crc_error", unit=2, function=16)
    assert "CRC" in fault.reason
    # A single damaged answer is retried and succeeds.
    line.faults.corrupt_next(RESPONSES, 1, unit=2)
    assert finished(arm.write_angles(5.0, 6.0, 7.0)).result.attempts == 2
    assert arm.fault() is None


def test_exception_response_names_the_exception(clock: SimClock) -> None:
    limits = ((-90.0, 90.0),) * 3
    with SimSlaveLine(clock, units=(2,), joint_limits_deg=limits) as line:
        bus = SlaveArmBus("slave_bus", BusSettings(port=line.master_port, timeout_s=0.25, retries=2,
                                                   poll_interval_s=0.0), {"conveyor_2": 2}, clock)
        try:
            bus.connect(3.0)
            arm = bus.arm("conveyor_2")
            fault = assert_fault(finished(arm.write_angles(0.0, 120.0, 0.0)), "exception_response",
                                 unit=2, function=16)
            assert "exception response 3 (illegal value)" in fault.reason
            assert line.arms[2].target() == (0.0, 0.0, 0.0)
            sent = WriteMultipleRegistersRequest(address=1, registers=[0, 12000, 0], dev_id=2)
            assert times_sent(line, sent) == 1               # an exception is an answer: no retry
        finally:
            bus.close()


def test_status_in_a_holding_register_is_read_with_fc03(clock: SimClock) -> None:
    # A slave whose firmware keeps its busy flag in holding register 20, bit 2 ([registers] status =
    # { function = 3, address = 20, mask = 4 }): the master polls it with FC03 on the wire.
    from devices.modbus.registers import FC_READ_HOLDING_REGISTERS, ReadPoint, RegisterMap

    registers = RegisterMap(status=ReadPoint(FC_READ_HOLDING_REGISTERS, 20, 0x0004))
    with SimSlaveLine(clock, units=(2,), registers=registers) as line:
        bus = SlaveArmBus("slave_bus", BusSettings(port=line.master_port, timeout_s=0.25, retries=1,
                                                   poll_interval_s=0.005, registers=registers),
                          {"conveyor_2": 2}, clock)
        try:
            bus.connect(3.0)
            arm = bus.arm("conveyor_2")
            assert finished(arm.write_angles(30.0, 0.0, 0.0)).success
            poll = ReadHoldingRegistersRequest(address=20, count=1, dev_id=2)
            assert wait_until(lambda: times_sent(line, poll) >= 2)
            assert times_sent(line, ReadInputRegistersRequest(address=0, count=1, dev_id=2)) == 0
            assert arm.status().busy
            clock.advance(100)                               # 30 deg at 90 deg/s are done after 1 s
            assert wait_until(lambda: arm.status().done)
            assert line.arms[2].angles() == (30.0, 0.0, 0.0)
        finally:
            bus.close()


def test_an_unmapped_register_is_an_illegal_address(clock: SimClock, line: SimSlaveLine) -> None:
    from devices.modbus.registers import RegisterMap

    bus = SlaveArmBus("slave_bus", BusSettings(port=line.master_port, timeout_s=0.25, retries=0, probe=False,
                                               poll_interval_s=0.0, registers=RegisterMap(type_address=40)),
                      {"conveyor_1": 1}, clock)
    try:
        bus.connect(3.0)
        fault = assert_fault(finished(bus.arm("conveyor_1").write_type("A")), "exception_response",
                             unit=1, function=6)
        assert "exception response 2 (illegal address)" in fault.reason
    finally:
        bus.close()


def test_an_absent_slave_is_named_and_the_others_connect(open_bus: OpenBus) -> None:
    bus = open_bus({"conveyor_1": 1, "conveyor_7": 7}, retries=0, poll_interval_s=0.0)
    absent = bus.arm("conveyor_7").fault()
    assert absent is not None and absent.code == "absent"
    assert "unit 7" in str(absent) and "FC04" in str(absent)
    assert bus.arm("conveyor_1").fault() is None
    assert bus.fault() is None
    assert_fault(finished(bus.arm("conveyor_7").write_angles(1.0, 1.0, 1.0)), "absent", unit=7, function=16)
    assert finished(bus.arm("conveyor_1").write_angles(1.0, 1.0, 1.0)).success


def test_connect_fails_when_no_unit_answers(line: SimSlaveLine, clock: SimClock) -> None:
    bus = SlaveArmBus("slave_bus", BusSettings(port=line.master_port, timeout_s=0.2, retries=0),
                      {"ghost": 9}, clock)
    with pytest.raises(DeviceFault, match="unit 9") as info:
        bus.connect(2.0)
    assert info.value.code == "absent"
    bus.close()


def test_a_port_that_does_not_open_is_a_link_fault(clock: SimClock) -> None:
    bus = SlaveArmBus("slave_bus", BusSettings(port="/dev/does-not-exist-modbus"), {"c": 1}, clock)
    with pytest.raises(DeviceFault, match="cannot open serial port /dev/does-not-exist-modbus") as info:
        bus.connect(1.0)
    assert info.value.code == "link_lost"
    status = bus.arm("c").write_type("A")
    assert status.done and status.error is not None and status.error.code == "not_connected"


def test_build_reads_the_station_table(clock: SimClock) -> None:
    text = ('[devices.slave_bus]\nkind = "modbus_slave_arms"\nport = "/dev/ttyUSB0"\nbaud = 9600\n'
            'retries = 1\nunits = { conveyor_1 = 1, conveyor_2 = 2 }\n'
            '[devices.slave_bus.registers]\ntype_address = 8\n')
    params = TomlSource.from_text(text, path="sorting_line.toml").params().table("devices").table("slave_bus")
    params.mark_read("kind")
    bus = build(BuildContext(role="slave_bus", kind="modbus_slave_arms", params=params, clock=clock,
                             station_dir=pathlib.Path(".")))
    assert bus.settings.baud == 9600 and bus.settings.retries == 1
    assert bus.settings.registers.type_address == 8
    assert {name: arm.unit for name, arm in bus.arms().items()} == {"conveyor_1": 1, "conveyor_2": 2}


@pytest.mark.parametrize(("table", "message"), [
    ('port = "/dev/x"\nunits = { a = 1, b = 1 }\n', "sorting_line.toml:3: error: devices.bus.units.b: "
                                                   "unit id 1 is already 'a'"),
    ('port = "/dev/x"\nunits = { a = 300 }\n', "devices.bus.units.a: expected a value <= 247"),
    ('port = "/dev/x"\nunits = { a = 1 }\ntimeout = 1\n', "devices.bus.timeout: unknown key"),
    ('units = { a = 1 }\n', "devices.bus.port: missing (required)"),
])
def test_build_rejects_bad_tables(clock: SimClock, table: str, message: str) -> None:
    params = TomlSource.from_text("[devices.bus]\n" + table, path="sorting_line.toml").params()
    ctx = BuildContext(role="bus", kind="modbus_slave_arms",
                       params=params.table("devices").table("bus"), clock=clock, station_dir=pathlib.Path("."))
    with pytest.raises(ConfigError) as info:
        build(ctx)
    assert message in str(info.value)

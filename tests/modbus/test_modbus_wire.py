"""Byte-level check: the frames on the wire are exactly the standard RTU frames of the paper's two
messages (paper 002 section V), captured with the null modem's manipulator.

The expected frames are written out from the paper's field layout and their CRCs checked with
pymodbus' own CRC routine; pymodbus' framer is itself checked against a published Modbus example.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from modbus_waits import wait_until
from pymodbus.framer import FramerRTU
from pymodbus.pdu import DecodePDU
from pymodbus.pdu.register_message import ReadHoldingRegistersRequest

from cell.clock import SimClock
from devices.modbus.master import BusSettings, SlaveArmBus
from devices.modbus.sim_slaves import REQUESTS, RESPONSES, SimSlaveLine


def with_crc(body: bytes) -> bytes:
    # Modbus RTU sends the CRC low byte first; pymodbus' compute_CRC returns it already swapped.
    return body + FramerRTU.compute_CRC(body).to_bytes(2, "big")


def test_pymodbus_crc_matches_a_published_example() -> None:
    # The read-holding-registers example of the Modbus serial line guides: 01 03 00 00 00 0A C5 CD.
    frame = FramerRTU(DecodePDU(False)).buildFrame(ReadHoldingRegistersRequest(address=0, count=10, dev_id=1))
    assert frame == bytes.fromhex("01 03 00 00 00 0A C5 CD")


@pytest.fixture
def quiet_bus() -> Iterator[tuple[SimSlaveLine, SlaveArmBus]]:
    """Master without polling or probing, so only the messages under test cross the wire."""
    clock = SimClock()
    with SimSlaveLine(clock, units=(1, 2, 3)) as line:
        bus = SlaveArmBus("slave_bus", BusSettings(port=line.master_port, retries=0, poll_interval_s=0.0,
                                                   probe=False), {"c1": 1, "c2": 2, "c3": 3}, clock)
        bus.connect(2.0)
        try:
            yield line, bus
        finally:
            bus.close()


@pytest.mark.parametrize(("unit", "angles", "words"), [
    (1, (10.5, -20.25, 90.0), (0x041A, 0xF817, 0x2328)),
    (2, (-180.0, 180.0, -0.01), (0xB9B0, 0x4650, 0xFFFF)),
    (3, (0.0, 0.0, 0.0), (0x0000, 0x0000, 0x0000)),
])
def test_write_angles_is_the_papers_fc16_frame(quiet_bus: tuple[SimSlaveLine, SlaveArmBus], unit: int,
                                               angles: tuple[float, float, float],
                                               words: tuple[int, int, int]) -> None:
    line, bus = quiet_bus
    status = bus.arm(f"c{unit}").write_angles(*angles)
    assert wait_until(lambda: status.done) and status.success, status
    # Addr 0x10 0x0001 0x0003 0x06 T1 T2 T3 CRC (request), each T big-endian.
    request = with_crc(bytes([unit, 0x10, 0x00, 0x01, 0x00, 0x03, 0x06])
                       + b"".join(w.to_bytes(2, "big") for w in words))
    # Addr 0x10 0x0001 0x0003 CRC (response; the paper's listing shows a stray byte count 0x06 here,
    # which the standard FC16 response does not have).
    response = with_crc(bytes([unit, 0x10, 0x00, 0x01, 0x00, 0x03]))
    assert line.faults.wire(REQUESTS) == request
    assert line.faults.wire(RESPONSES) == response
    assert len(request) == 15 and len(response) == 8
    assert status.result.request == request and status.result.response == response
    assert line.arms[unit].target() == angles


@pytest.mark.parametrize("code", ["A", "S", "z"])
def test_write_type_is_the_standard_fc06_frame(quiet_bus: tuple[SimSlaveLine, SlaveArmBus], code: str) -> None:
    line, bus = quiet_bus
    status = bus.arm("c2").write_type(code)
    assert wait_until(lambda: status.done) and status.success, status
    # Addr 0x06 0x0004 P CRC with P as a 16-bit register value (8 bytes); the paper's Arduino reads a
    # shortened 7-byte form with a one-byte P, which standard Modbus RTU does not have.
    frame = with_crc(bytes([2, 0x06, 0x00, 0x04, 0x00, ord(code)]))
    assert line.faults.wire(REQUESTS) == frame
    assert line.faults.wire(RESPONSES) == frame              # FC06 echoes the request
    assert line.arms[2].type_code() == code

"""One slave failing holds only its own conveyor (``fault_scope = "unit"``), or the whole line
(``fault_scope = "bus"``), as the station configures it."""

from __future__ import annotations

from collections.abc import Callable

from modbus_waits import wait_until

from cell.clock import SimClock
from devices.modbus.master import SlaveArmBus
from devices.modbus.sim_slaves import SimSlaveLine

OpenBus = Callable[..., SlaveArmBus]


def test_a_silent_unit_does_not_stop_the_others(open_bus: OpenBus, line: SimSlaveLine,
                                               clock: SimClock) -> None:
    bus = open_bus(retries=1, timeout_s=0.3, poll_interval_s=0.01, fault_poll_s=0.5)
    one, two, three = (bus.arm(f"conveyor_{i}") for i in (1, 2, 3))
    line.sim_silence(1)
    assert wait_until(lambda: one.fault() is not None)
    assert one.fault() is not None and "unit 1" in str(one.fault())
    # The others keep taking commands and reporting their sensors.
    for k in range(3):
        writes = [two.write_angles(10.0 * k, 0.0, 0.0), three.write_type("ABC"[k])]
        assert wait_until(lambda ws=writes: all(w.done for w in ws))
        assert all(w.success for w in writes), writes
    line.arms[3].sim_set_proximity(True)
    assert wait_until(three.proximity)
    assert line.arms[2].target() == (20.0, 0.0, 0.0) and line.arms[3].type_code() == "C"
    assert two.fault() is None and three.fault() is None and bus.fault() is None
    # Unit 1 comes back after its silence: its fault clears on the next poll.
    line.sim_restore(1)
    assert wait_until(lambda: one.fault() is None, timeout_s=5.0)


def test_a_unit_silent_for_a_time_recovers_on_the_clock(open_bus: OpenBus, line: SimSlaveLine,
                                                        clock: SimClock) -> None:
    bus = open_bus(retries=1, timeout_s=0.3, poll_interval_s=0.01, fault_poll_s=0.05)
    arm = bus.arm("conveyor_2")
    line.sim_silence(2, duration_s=1.0)
    assert wait_until(lambda: arm.fault() is not None)
    clock.advance(101)                                       # 1.01 s of station time later
    assert wait_until(lambda: arm.fault() is None)
    status = arm.write_type("Q")
    assert wait_until(lambda: status.done) and status.success


def test_bus_scope_holds_every_arm(open_bus: OpenBus, line: SimSlaveLine) -> None:
    bus = open_bus(retries=1, timeout_s=0.3, poll_interval_s=0.01, fault_poll_s=0.05, fault_scope="bus")
    line.sim_silence(1)
    two = bus.arm("conveyor_2")
    assert wait_until(lambda: two.fault() is not None)
    assert "unit 1" in str(two.fault())
    refused = two.write_type("A")
    assert refused.done and refused.error is not None and refused.error.code == "held"
    assert bus.fault() is not None
    line.sim_restore(1)
    assert wait_until(lambda: two.fault() is None)
    status = two.write_type("A")
    assert wait_until(lambda: status.done) and status.success

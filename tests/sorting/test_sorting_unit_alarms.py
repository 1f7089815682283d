"""A slave in fault holds its own conveyor, not the station: its alarm says it is one unit's (with the
bus's ``fault_scope = "unit"``), and the daemon's alarm policy gives such an alarm the station's
``unit_fault`` class (``info`` unless the station says otherwise), so under the daemon the line stays
in Execute while that slave's tree waits. A fault of the whole bus still holds the station."""

from __future__ import annotations

import shutil
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sorting_kit import STATION, skill_tree, station_config, tick_until_done

from cell.alarms import Alarm, AlarmLog
from cell.clock import SimClock
from cell.daemon.alarm_policy import read_alarm_policy
from cell.station.config import load_station_config
from cell.tree.status import FAILURE
from devices.modbus.master import BusSettings, SlaveArmBus
from devices.modbus.sim_slaves import SimSlaveLine

UNITS = {"conveyor_1": 1, "conveyor_2": 2, "conveyor_3": 3}


def _wall_tick() -> None:
    time.sleep(0.002)   # the bus works in wall time on its own thread


@pytest.fixture(params=["unit", "bus"])
def scoped_bus(request: pytest.FixtureRequest) -> Iterator[tuple[SimClock, SimSlaveLine, SlaveArmBus]]:
    clock = SimClock(0.05)
    with SimSlaveLine(clock, units=(1, 2, 3)) as line:
        bus = SlaveArmBus("slave_bus", BusSettings(port=line.master_port, timeout_s=0.2, retries=1,
                                                   poll_interval_s=0.005, fault_scope=request.param), UNITS, clock)
        bus.connect(3.0)
        try:
            yield clock, line, bus
        finally:
            bus.close()


def test_a_silent_slave_raises_an_alarm_that_says_whose_fault_it_is(
        scoped_bus: tuple[SimClock, SimSlaveLine, SlaveArmBus]) -> None:
    clock, line, bus = scoped_bus
    line.sim_silence(2)
    alarms = AlarmLog(clock.now)
    tree = skill_tree('<TellSlave slave="conveyor_2" pose="ready" timeout_ms="600000"/>', {"slave_bus": bus},
                      station_config(), clock, alarms=alarms)
    assert tick_until_done(tree, clock, _wall_tick) is FAILURE
    (alarm,) = alarms.active()
    assert alarm.source == "slave_bus.conveyor_2" and alarm.alarm_class == "hold"
    assert alarm.code == "retries_exhausted" and "unit 2 FC16" in alarm.reason
    if bus.settings.fault_scope == "unit":
        # Only this unit failed and the bus serves the others: the alarm is the unit's.
        assert bus.fault() is None
        assert alarm.data["fault_scope"] == "unit" and alarm.data["unit"] == "conveyor_2"
    else:
        # The bus holds every slave for one unit's fault: the station's alarm, not the unit's.
        assert bus.fault() is not None
        assert "fault_scope" not in alarm.data


def _alarm(source: str, code: str, alarm_class: str = "hold", **data: object) -> Alarm:
    return Alarm(1, source, "unit 2 FC04 (read input registers: status): no response", code, alarm_class, 0.0,
                 data=dict(data))


def test_the_shipped_line_keeps_running_on_a_unit_fault() -> None:
    config = station_config()
    policy = read_alarm_policy(config)
    assert policy.warnings == ()
    roles = list(config.devices)
    unit = {"fault_scope": "unit", "unit": "conveyor_2"}
    for code in ("retries_exhausted", "crc_error", "exception_response", "timeout"):
        assert policy.class_of(_alarm("slave_bus.conveyor_2", code, **unit), roles) == "info", code
    # The same codes for the whole bus (a device role's standing fault, or a bus-scoped one) still move it.
    assert policy.class_of(_alarm("slave_bus", "retries_exhausted", "abort"), roles) == "abort"
    assert policy.class_of(_alarm("slave_bus.conveyor_2", "retries_exhausted"), roles) == "hold"
    # The master's own faults are untouched.
    assert policy.class_of(_alarm("master", "timeout", "abort"), roles) == "abort"


def test_a_station_can_hold_on_every_unit_fault_or_on_one_code(tmp_path: Path) -> None:
    text = STATION.read_text(encoding="utf-8")
    assert "\nunit_fault = " in text, "the shipped station says what a unit's fault does"
    copy = tmp_path / "sorting_line.toml"
    shutil.copy(STATION.with_suffix(".xml"), copy.with_suffix(".xml"))
    unit = {"fault_scope": "unit", "unit": "conveyor_1"}
    copy.write_text(text.replace('\nunit_fault = "info"', '\nunit_fault = "hold"'), encoding="utf-8")
    policy = read_alarm_policy(load_station_config(copy))
    assert policy.class_of(_alarm("slave_bus.conveyor_1", "crc_error", **unit), []) == "hold"
    # A code's own entry comes first, as it does before device_fault.
    copy.write_text(text.replace('\nunit_fault = "info"', '\nunit_fault = "info"\ncrc_error = "stop"'),
                    encoding="utf-8")
    policy = read_alarm_policy(load_station_config(copy))
    assert policy.class_of(_alarm("slave_bus.conveyor_1", "crc_error", **unit), []) == "stop"
    assert policy.class_of(_alarm("slave_bus.conveyor_1", "retries_exhausted", **unit), []) == "info"
    assert policy.warnings == ()

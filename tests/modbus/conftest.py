"""Fixtures for the Modbus tests: a simulated RS485 line (real pymodbus server on a pty pair) and a
connected master on it. Both are closed after each test, so no thread outlives it."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from cell.clock import SimClock
from devices.modbus.master import BusSettings, SlaveArmBus
from devices.modbus.sim_slaves import SimSlaveLine

UNITS = {"conveyor_1": 1, "conveyor_2": 2, "conveyor_3": 3}


@pytest.fixture
def clock() -> SimClock:
    return SimClock(step_s=0.01)


@pytest.fixture
def line(clock: SimClock) -> Iterator[SimSlaveLine]:
    with SimSlaveLine(clock, units=(1, 2, 3), joint_speed_deg_s=90.0) as sim:
        yield sim


@pytest.fixture
def open_bus(line: SimSlaveLine, clock: SimClock) -> Iterator[Callable[..., SlaveArmBus]]:
    """Factory: a connected master on `line` with settings overridden by keyword."""
    buses: list[SlaveArmBus] = []

    def make(units: dict[str, int] | None = None, **overrides: object) -> SlaveArmBus:
        options: dict[str, object] = {"timeout_s": 0.25, "retries": 2, "poll_interval_s": 0.01}
        options.update(overrides)
        bus = SlaveArmBus("slave_bus", BusSettings(port=line.master_port, **options),  # type: ignore[arg-type]
                          units or UNITS, clock)
        buses.append(bus)
        bus.connect(timeout_s=3.0)
        return bus

    yield make
    for bus in buses:
        bus.close()

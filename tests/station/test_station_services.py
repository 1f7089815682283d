"""The station's services as its trees' nodes see them (`cell.services.Services`, docs/architecture.md):
made once by the station from its logs and its options, shared by every node, typed and frozen."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from cell.clock import SimClock
from cell.records import PartRecords
from cell.services import Services
from cell.station.config import load_station_config
from cell.station.runtime import Station, StationOptions
from cell.tree.node import TreeContext
from cell.tree.registry import NodeRegistry

STARTER = Path(__file__).resolve().parents[1] / "scenarios" / "stations" / "starter.toml"


def _station(tmp_path: Path) -> tuple[Station, PartRecords]:
    config = load_station_config(STARTER)
    clock = SimClock(1.0 / config.tick_hz)
    records = PartRecords(tmp_path / "parts.sqlite", config.name, clock=clock, sim=True)
    station = Station(config, NodeRegistry.default(), StationOptions(sim=True, seed=1, clock=clock, records=records))
    station.build()
    return station, records


def test_every_node_sees_the_services_the_station_made_from_its_logs_and_options(tmp_path: Path) -> None:
    station, records = _station(tmp_path)
    try:
        services = station.context.services
        assert services.station is station.config
        assert services.alarms is station.alarms and services.events is station.events
        assert services.telemetry is station.telemetry
        assert services.records is records
        assert services.world is station.world is not None
        assert services.pollers is station.pollers
        assert services.line is None          # a station alone is in no line of several
        assert station.tree is not None
        assert {id(node.ctx) for node in station.tree.nodes} == {id(station.context)}
        with pytest.raises(dataclasses.FrozenInstanceError):
            services.records = None  # type: ignore[misc]
    finally:
        station.close()
        records.close()


def test_a_restarted_station_keeps_its_own_logs_on_the_world_the_last_one_left(tmp_path: Path) -> None:
    first, records = _station(tmp_path)
    second = Station(first.config, first.registry, StationOptions(sim=True, seed=1, clock=first.clock))
    try:
        second.build(restart_of=first)
        services = second.context.services
        assert services.world is first.context.services.world
        assert second.devices == first.devices
        assert services.alarms is second.alarms is not first.alarms
        assert services.records is None       # the restarted run hands in its own, here none
    finally:
        first.close()
        records.close()


def test_a_tree_without_a_station_has_no_services_and_says_so() -> None:
    services = TreeContext(clock=SimClock()).services
    assert services == Services()
    assert (services.station, services.alarms, services.records, services.world, services.pollers) == (
        None, None, None, None, None)
    assert services.counters() == []

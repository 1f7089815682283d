"""Helpers for the sorting-line tests: run the shipped station on its simulated line, build one-skill trees."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cell.alarms import Alarm, AlarmLog
from cell.clock import SimClock
from cell.records import PartRecords
from cell.services import Services
from cell.station.config import StationConfig, load_station_config
from cell.station.runtime import Station, StationOptions
from cell.tree.document import load_document
from cell.tree.loader import load_tree
from cell.tree.node import TreeContext
from cell.tree.registry import NodeRegistry
from cell.tree.status import RUNNING, TickResult
from cell.tree.tree import Tree
from worlds.sorting.world import SortingLineWorld

ROOT = Path(__file__).resolve().parents[2]
STATION = ROOT / "trees" / "sorting_line.toml"


@dataclass
class LineRun:
    summary: dict[str, Any]
    sim_time_s: float
    ticks: int
    alarms: list[Alarm]
    records_done: int
    world: SortingLineWorld


def run_line(tmp_path: Path, *, parts: int, seed: int = 7, before: Callable[[SortingLineWorld], None] | None = None,
             max_sim_s: float = 600.0, overrides: dict[str, Any] | None = None) -> LineRun:
    """Run the shipped sorting_line station on its simulated world until the world says it is done."""
    config = load_station_config(STATION)
    clock = SimClock(1.0 / config.tick_hz)
    records = PartRecords(tmp_path / f"records-{seed}-{parts}.sqlite", config.name, clock=clock, sim=True)
    station = Station(config, NodeRegistry.default(), StationOptions(
        sim=True, seed=seed, clock=clock, sim_overrides={"parts": parts, **(overrides or {})}, records=records))
    try:
        station.build()
        world = station.world
        assert isinstance(world, SortingLineWorld)
        station.connect()
        if before is not None:
            before(world)
        station.run(until=lambda s: world.finished(), max_sim_s=max_sim_s)
    finally:
        station.close()
    done = len([p for p in records.parts(run_id=records.run_id) if p.status == "done"])
    records.close()
    return LineRun(world.summary(), station.clock.now(), station.tick_count, station.alarms.all(), done, world)


def station_config() -> StationConfig:
    return load_station_config(STATION)


def skill_tree(xml_body: str, devices: dict[str, Any], station: StationConfig, clock: Any,
               alarms: AlarmLog | None = None, initial: dict[str, Any] | None = None) -> Tree:
    """A one-tree document around `xml_body`, built with the default registry against `devices`."""
    text = f'<root BTCPP_format="4" main_tree_to_execute="Main"><BehaviorTree ID="Main">{xml_body}</BehaviorTree></root>'
    doc = load_document(ROOT / "trees" / "_test_.xml", text=text)
    ctx = TreeContext(clock=clock, devices=devices, services=Services(station=station, alarms=alarms))
    tree = load_tree(doc, NodeRegistry.default(), ctx, initial=initial,
                     device_roles={role: type(dev) for role, dev in devices.items()})
    tree.setup()
    return tree


def tick_until_done(tree: Tree, clock: Any, step: Callable[[], None] | None = None, limit: int = 2000) -> TickResult:
    for _ in range(limit):
        if step is not None:
            step()
        result = tree.tick()
        if result is not RUNNING:
            return result
        clock.advance()
    raise AssertionError(f"the tree was still running after {limit} ticks")

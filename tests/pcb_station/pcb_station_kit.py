"""Helpers of the PCB station tests: the shipped station (trees/pcb_repair.toml) copied into a test
folder, with its own board file and tree, built on its simulated world and ticked."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cell.clock import SimClock
from cell.records import PartRecords
from cell.station.config import load_station_config
from cell.station.runtime import Station, StationOptions
from cell.tree.loader import load_tree
from cell.tree.node import Node
from cell.tree.registry import NodeRegistry
from cell.tree.status import RUNNING, TickResult
from cell.tree.tree import Tree
from worlds.pcb.world import PcbWorld

ROOT = Path(__file__).resolve().parents[2]
TREES = ROOT / "trees"
STATION_TOML = TREES / "pcb_repair.toml"

# One chip resistor and one SOIC: a board the station clears in a few seconds of simulated time.
SMALL_BOARD = ("ref,x_mm,y_mm,size_x_mm,size_y_mm,rotation_deg,package,remove\n"
               "R1,30,30,2.0,1.25,0,0805,yes\n"
               "U2,62,40,4.9,3.9,90,SOIC-8,yes\n")


def tree_xml(body: str) -> str:
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<root BTCPP_format="4" main_tree_to_execute="Main">\n'
            f'  <BehaviorTree ID="Main">\n{body}\n  </BehaviorTree>\n</root>\n')


def write_station(folder: Path, *, xml: str | None = None, board: str | None = None,
                  replace: dict[str, str] | None = None, name: str = "pcb_test") -> Path:
    """The shipped station under `name` in `folder`: its tree (or `xml`), its board (or `board`, CSV
    text), its laser calibration; `replace` edits lines of its TOML (old text -> new text)."""
    shutil.copytree(TREES / "pcb_repair", folder / "pcb_repair", dirs_exist_ok=True)
    if board is not None:
        (folder / "pcb_repair" / "demo_board.csv").write_text(board, encoding="utf-8")
    text = STATION_TOML.read_text(encoding="utf-8")
    for old, new in (replace or {}).items():
        assert old in text, f"not in the station file: {old!r}"
        text = text.replace(old, new)
    (folder / f"{name}.toml").write_text(text, encoding="utf-8")
    tree = xml if xml is not None else (TREES / "pcb_repair.xml").read_text(encoding="utf-8")
    (folder / f"{name}.xml").write_text(tree, encoding="utf-8")
    return folder / f"{name}.toml"


@dataclass
class PcbStation:
    """A built, connected station on the PCB world, with its part records."""

    station: Station
    records: PartRecords

    @property
    def world(self) -> PcbWorld:
        world = self.station.world
        assert isinstance(world, PcbWorld)
        return world

    @property
    def blackboard(self) -> Any:
        assert self.station.tree is not None
        return self.station.tree.blackboard

    def node(self, name: str) -> Node:
        assert self.station.tree is not None
        found = [n for n in self.station.tree.nodes if n.name == name]
        assert len(found) == 1, f"{len(found)} nodes named {name!r}"
        return found[0]

    def build_tree(self, folder: Path, xml: str) -> Tree:
        """Another tree on this station's devices and services, built and set up as the station does."""
        path = folder / "other.xml"
        path.write_text(xml, encoding="utf-8")
        tree = load_tree(path, self.station.registry, self.station.context,
                         device_roles={r: type(d) for r, d in self.station.devices.items()})
        tree.setup()
        return tree

    def tick(self) -> TickResult:
        result = self.station.tick()
        self.station.advance()
        return result

    def run(self, *, until: Callable[[PcbStation], bool] | None = None, max_s: float = 300.0) -> TickResult:
        """Tick until the tree stops RUNNING, `until` holds, or `max_s` of station time pass."""
        start = self.station.clock.now()
        while True:
            result = self.tick()
            if result is not RUNNING or (until is not None and until(self)):
                return result
            assert self.station.clock.now() - start < max_s, f"still running after {max_s} s"

    def close(self) -> None:
        self.station.close()
        self.records.close()


def open_station(toml: Path, *, seed: int = 1, blackboard: dict[str, Any] | None = None) -> PcbStation:
    config = load_station_config(toml)
    clock = SimClock(1.0 / config.tick_hz)
    records = PartRecords(toml.parent / "parts.sqlite", config.name, clock=clock, sim=True)
    station = Station(config, NodeRegistry.default(), StationOptions(sim=True, seed=seed, clock=clock, records=records,
                                                                     blackboard=blackboard or {}))
    try:
        station.build()
        station.connect()
    except BaseException:
        records.close()
        raise
    return PcbStation(station, records)

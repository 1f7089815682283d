"""Shared pieces of the QC station tests: the shipped station on its simulated cell, with part records
in a temporary database, ticked until a condition holds, with the world's bookkeeping checked on
every tick."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from cell.clock import SimClock
from cell.records import PartRecord, PartRecords
from cell.station.config import load_station_config, shipped_trees_dir
from cell.station.runtime import Station, StationOptions
from cell.tree.registry import NodeRegistry
from cell.tree.status import RUNNING, TickResult
from worlds.qc.world import QCCellWorld


@dataclass
class Cell:
    station: Station
    records: PartRecords
    problems: list[str] = field(default_factory=list)   # world bookkeeping errors seen at any tick
    result: TickResult = RUNNING

    @property
    def world(self) -> QCCellWorld:
        world = self.station.world
        assert isinstance(world, QCCellWorld)
        return world

    def run(self, until: Callable[[Cell], bool], max_sim_s: float = 300.0) -> TickResult:
        """Tick until `until(cell)` holds, the tree stops, or `max_sim_s` of station time passed."""
        self.result = self.station.run(until=lambda _: until(self), max_sim_s=max_sim_s)
        return self.result

    def parts(self, status: str | None = None) -> list[PartRecord]:
        return self.records.parts(run_id=self.records.run_id, status=status)

    def done(self) -> list[PartRecord]:
        return self.parts("done")

    def alarms(self) -> list[Any]:
        return self.station.alarms.active()

    def blackboard(self, key: str) -> Any:
        tree = self.station.tree
        assert tree is not None
        return tree.blackboard.get(key)

    def finish(self) -> list[PartRecord]:
        """Stop as `cell run` does: halt, close the devices, mark unfinished records interrupted."""
        self.station.close()
        return self.records.interrupt_open()

    def step_of(self, part_id: str) -> str | None:
        return next((p.last_step for p in self.parts() if p.id == part_id), None)


def station_with_records(station: str | Path, db: Path, options: StationOptions) -> tuple[Station, PartRecords]:
    """The station built as a run builds it: its part records (in `db`) handed in with its options."""
    config = load_station_config(station)
    clock = options.clock or SimClock(1.0 / config.tick_hz)
    records = PartRecords(db, config.name, clock=clock, sim=options.sim)
    built = Station(config, NodeRegistry.default(), replace(options, clock=clock, records=records))
    built.build()
    return built, records


def open_cell(tmp_path: Path, *, seed: int = 1, parts: int = 0, **sim: Any) -> Cell:
    """The shipped qc_station on its simulated cell, connected, with records in `tmp_path`."""
    overrides: dict[str, Any] = dict(sim)
    if parts:
        overrides["parts"] = parts
    station, records = station_with_records("qc_station", tmp_path / f"qc-{seed}.sqlite",
                                            StationOptions(sim=True, seed=seed, sim_overrides=overrides))
    station.connect()
    cell = Cell(station, records)

    def check(st: Station) -> None:
        if len(cell.problems) < 10:
            cell.problems.extend(cell.world.check())

    station.tick_listeners.append(check)
    return cell


def station_copy(directory: Path, *replacements: tuple[str, str]) -> Path:
    """The shipped qc_station copied into `directory` (with its catalog and calibration), its TOML
    edited by (old, new) text replacements; returns the copy's TOML."""
    src = shipped_trees_dir()
    for name in ("qc_station.xml", "qc_subtrees.xml", "qc_parts.toml"):
        (directory / name).write_bytes((src / name).read_bytes())
    (directory / "qc_calibration").mkdir(exist_ok=True)
    for f in (src / "qc_calibration").iterdir():
        (directory / "qc_calibration" / f.name).write_bytes(f.read_bytes())
    text = (src / "qc_station.toml").read_text(encoding="utf-8")
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    toml = directory / "qc_station.toml"
    toml.write_text(text, encoding="utf-8")
    return toml


def all_done(cell: Cell) -> bool:
    """The world's parts are all at their fate and no record is open (what `cell run` waits for)."""
    return cell.world.finished() and not cell.parts("in_progress")


def mid_move(cell: Cell, node_name: str, *, held: bool = True) -> bool:
    """The move of the node called `node_name` is running and between 30 and 70 % of its way (with a
    part in the gripper when `held`)."""
    tree = cell.station.tree
    robot = cell.world.robot
    assert tree is not None and robot is not None
    if not any(node.name == node_name and node.status is RUNNING for node in tree.nodes):
        return False
    if held and (cell.world.cup is None or cell.world.cup.held_part is None):
        return False
    motion = robot.sim_motion
    return motion is not None and 0.3 <= motion.fraction(cell.station.clock.now()) <= 0.7

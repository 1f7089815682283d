"""The QC station's lifecycle trees under the daemon's controller, in this process on the simulated clock:
Stop mid-carry keeps the part held and the cycle resumes after Reset and Start; Abort stops the robot
now; a Place halted after "vacuum off" lets the part land in its slot before anything moves, and its
record is finished when the station starts again; a protective stop holds; the [lifecycle] and
[alarms] tables are valid."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from cell.clock import SimClock
from cell.daemon.acting_trees import read_acting_trees
from cell.daemon.alarm_policy import read_alarm_policy
from cell.daemon.controller import StationController
from cell.lifecycle import CommandRefused, PackMLState
from cell.records import PartRecords
from cell.station.runtime import Station, StationOptions
from cell.tree.document import load_document
from cell.tree.status import RUNNING
from worlds.qc.places import GRIPPER, storage_place
from worlds.qc.world import QCCellWorld

S = PackMLState


class Daemon:
    """qc_station on its simulated cell under the daemon's controller, ticked by the test."""

    def __init__(self, tmp_path: Path, *, parts: int = 2) -> None:
        clock = SimClock(0.02)
        self.records = PartRecords(tmp_path / "qc.sqlite", "qc_station", clock=clock, sim=True)
        self.station = Station.open("qc_station", options=StationOptions(
            sim=True, seed=3, clock=clock, sim_overrides={"parts": parts, "defect_rate": 0.0}, records=self.records))
        config = self.station.config
        acting = read_acting_trees(config, load_document(config.tree_path))
        self.controller = StationController(self.station, acting_ids=acting, policy=read_alarm_policy(config),
                                            sim_hooks=True)
        self.station.connect()
        self.problems: list[str] = []

    @property
    def world(self) -> QCCellWorld:
        world = self.station.world
        assert isinstance(world, QCCellWorld)
        return world

    @property
    def state(self) -> PackMLState:
        return self.controller.lifecycle.state

    def tick(self) -> None:
        self.controller.tick()
        if len(self.problems) < 10:
            self.problems.extend(self.world.check())
        self.station.advance()

    def until(self, predicate: Callable[[], bool], max_s: float) -> None:
        end = self.station.clock.now() + max_s
        while not predicate():
            assert self.station.clock.now() < end, (f"not reached within {max_s} s: {self.state.name}, alarms "
                                                    f"{[str(a) for a in self.station.alarms.active()]}")
            self.tick()

    def command(self, name: str) -> None:
        self.controller.command(name, "test")

    def produce(self) -> None:
        self.command("reset")
        self.until(lambda: self.state is S.Idle, 5.0)
        self.command("start")
        self.until(lambda: self.state is S.Execute, 5.0)

    def running(self, node_name: str) -> Any:
        """The node of the main tree called `node_name` while it runs, else None."""
        tree = self.station.tree
        assert tree is not None
        return next((n for n in tree.nodes if n.name == node_name and n.status is RUNNING), None)

    def mid_carry(self) -> bool:
        robot, cup = self.world.robot, self.world.cup
        assert robot is not None and cup is not None
        motion = robot.sim_motion
        return (self.running("over the backlight") is not None and cup.held_part is not None and motion is not None
                and 0.3 <= motion.fraction(self.station.clock.now()) <= 0.7)

    def close(self) -> None:
        self.station.close()
        self.records.close()


@pytest.fixture
def daemon(tmp_path: Path) -> Any:
    made: list[Daemon] = []

    def make(**kwargs: Any) -> Daemon:
        made.append(Daemon(tmp_path, **kwargs))
        return made[-1]

    yield make
    for d in made:
        d.close()


def test_the_lifecycle_and_alarm_tables_are_valid() -> None:
    station = Station.open("qc_station", options=StationOptions(sim=True))
    config = station.config
    acting = read_acting_trees(config, load_document(config.tree_path))
    assert {s.name: t for s, t in acting.items()} == {"Stopping": "Stopping", "Holding": "Holding",
                                                      "Aborting": "Aborting"}
    policy = read_alarm_policy(config)
    assert policy.warnings == ()
    assert policy.codes["protective_stop"] == "hold" and policy.codes["emergency_stop"] == "abort"
    station.close()


def test_stop_mid_carry_keeps_the_part_held_and_the_cycle_goes_on_after_reset_and_start(daemon: Any) -> None:
    d = daemon(parts=1)
    d.produce()
    d.until(d.mid_carry, 40.0)
    robot, cup = d.world.robot, d.world.cup
    held = cup.held_part
    part_id = d.station.tree.blackboard.get("part_id")
    d.command("stop")
    assert d.state is S.Stopping and robot.state().moving      # the halt stopped the move: it brakes
    d.until(lambda: d.state is S.Stopped, 5.0)
    # The Stopping tree waited for the arm, kept the vacuum on: the part is still in the gripper.
    assert not robot.state().moving
    assert cup.held_part == held and robot.read("tool_out0") and d.world.sim_part(held).place == GRIPPER
    d.produce()
    d.until(lambda: bool(d.records.parts(status="done")), 40.0)
    (record,) = d.records.parts(status="done")
    assert record.id == part_id and record.verdict == "accept" and record.destination == "storage:0"
    assert d.world.sim_part(held).place == storage_place(0)
    assert d.world.audit(d.records.parts()) == {"lost": 0, "disagreements": []}
    assert d.problems == []


def test_abort_stops_the_robot_now_and_leaves_the_part_held(daemon: Any) -> None:
    d = daemon(parts=1)
    d.produce()
    d.until(d.mid_carry, 40.0)
    robot, cup = d.world.robot, d.world.cup
    assert robot.state().moving
    d.command("abort")
    ticks = 0
    while d.state is not S.Aborted:
        d.tick()
        ticks += 1
        assert ticks < 100, d.state.name
    # The Aborting tree ends only once the arm stands still: braked within a second, never re-commanded.
    assert not robot.state().moving and robot.sim_motion is None
    assert ticks * 0.02 < 1.0
    assert cup.held_part is not None and robot.read("tool_out0")
    states = [c.new.name for c in d.controller.lifecycle.history()]
    assert states[-2:] == ["Aborting", "Aborted"]


def test_a_place_halted_after_vacuum_off_lets_the_part_land_in_its_slot(daemon: Any) -> None:
    d = daemon(parts=2)
    d.produce()
    place = None

    def vacuum_off() -> bool:
        nonlocal place
        place = d.running("put it down")
        return place is not None and place.index >= 3    # Place's steps: approach, descend, vacuum off, release

    d.until(vacuum_off, 40.0)
    robot, cup = d.world.robot, d.world.cup
    part = cup.held_part
    assert part is not None and not robot.read("tool_out0")    # the vacuum is off, the part still under the cup
    part_id = d.station.tree.blackboard.get("part_id")
    d.command("stop")
    d.until(lambda: d.state is S.Stopped, 5.0)
    # Nothing moved before it fell: it lies in the slot it was routed to, and nothing is held.
    assert d.world.sim_part(part).place == storage_place(0) and cup.held_part is None
    assert d.station.tree.blackboard.get("put_down_cut") is True
    (open_record,) = d.records.parts(status="in_progress")
    assert open_record.id == part_id
    # Started again, the station finishes the record of the part it put down, then goes on with the next.
    d.produce()
    d.until(lambda: len(d.records.parts(status="done")) == 2, 60.0)
    first, second = sorted(d.records.parts(status="done"), key=lambda r: r.started_station)
    assert (first.id, first.destination, first.verdict) == (part_id, "storage:0", "accept")
    assert second.destination == "storage:1"
    assert d.world.audit(d.records.parts()) == {"lost": 0, "disagreements": []}
    assert d.problems == []


def test_a_protective_stop_holds_with_the_part_and_unhold_waits_for_the_unlock(daemon: Any) -> None:
    d = daemon(parts=1)
    d.produce()
    d.until(d.mid_carry, 40.0)
    robot, cup = d.world.robot, d.world.cup
    d.world.sim_protective_stop("light curtain")
    d.until(lambda: d.state is S.Held, 5.0)
    alarm = next(a for a in d.station.alarms.active() if a.code == "protective_stop" and a.source == "robot")
    assert alarm.alarm_class == "hold"
    assert cup.held_part is not None and robot.read("tool_out0")
    with pytest.raises(CommandRefused, match="a cause is still present"):
        d.command("unhold")
    robot.sim_unlock_protective_stop()
    d.tick()
    d.command("unhold")
    d.until(lambda: bool(d.records.parts(status="done")), 40.0)
    assert d.records.parts(status="done")[0].destination == "storage:0"
    assert d.problems == []

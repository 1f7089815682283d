"""The real QC station in the line (trees/line.toml: qc_line between the SCARA and the AMR).

A short run with every kind of part: none lost, never two robots in the zone, the QC cell's places and
the line's agree at every tick, and the part records agree with the truth (accepted parts truly good
and on their way to the start of the line, rejected ones in the bin with their true reasons). The QC
station's carries keep out of the zone (its geometry). And the QC station held under the daemon's
controller while its robot is inside the zone: the robot comes to rest, its Holding tree brings it out,
the zone is given back only then, the SCARA goes on, and after Unhold the part is finished."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cell.clock import SimClock
from cell.daemon.acting_trees import read_acting_trees
from cell.daemon.alarm_policy import read_alarm_policy
from cell.daemon.controller import StationController
from cell.lifecycle import PackMLState
from cell.records import PartRecords
from cell.station.config import StationConfig, shipped_trees_dir
from cell.station.line import Line, LineOptions, load_line_config
from cell.tree.document import load_document
from cell.tree.status import RUNNING
from skills.targets import StationTargets
from skills.zone.protocol import ZoneState
from skills.zone.service import ZoneService, ZoneSide
from worlds.line.world import ZoneLineWorld
from worlds.qc.world import QCCellWorld

S = PackMLState
Z = ZoneState
LINE = shipped_trees_dir() / "line.toml"


class QCLine:
    """trees/line.toml on its simulated world with part records per station; the QC station (`ur5`)
    optionally under the daemon's PackML controller. Checks the world's bookkeeping every tick."""

    def __init__(self, tmp_path: Path, *, parts: int, seed: int = 1, lifecycle: bool = False,
                 blackboard: dict[str, dict[str, Any]] | None = None) -> None:
        self.records: dict[str, PartRecords] = {}
        clock = SimClock(0.02)

        def records(key: str, station: StationConfig) -> PartRecords:
            self.records[key] = PartRecords(tmp_path / f"{key}.sqlite", station.name, clock=clock, sim=True)
            return self.records[key]

        self.line = Line(load_line_config(LINE), options=LineOptions(
            sim=True, seed=seed, sim_overrides={"parts": parts}, records=records, blackboard=blackboard or {}))
        self.line.clock = clock
        self.line.build()
        self.line.connect()
        world = self.line.world
        assert isinstance(world, ZoneLineWorld) and isinstance(world.qc, QCCellWorld)
        self.world = world
        self.qc: QCCellWorld = world.qc
        self.ur5 = self.line.stations["ur5"]
        self.controller: StationController | None = None
        if lifecycle:
            config = self.ur5.config
            self.controller = StationController(
                self.ur5, acting_ids=read_acting_trees(config, load_document(config.tree_path)),
                policy=read_alarm_policy(config))
        self.problems: list[str] = []
        self.ended: dict[str, str] = {}

    def side(self, key: str) -> ZoneSide:
        service = self.line.stations[key].context.services.plugins["zones"]
        assert isinstance(service, ZoneService)
        return service.side("pick")

    @property
    def state(self) -> PackMLState:
        assert self.controller is not None
        return self.controller.lifecycle.state

    def tick(self) -> None:
        line = self.line
        assert line.world is not None
        line.world.step(line.clock.now())
        for key, station in line.stations.items():
            if key == "ur5" and self.controller is not None:
                self.controller.tick()
            elif key in self.ended:
                station.step_world()
            elif station.tick() is not RUNNING:
                self.ended[key] = str(station.last_result)
        if len(self.problems) < 10:
            self.problems.extend(self.world.check())
            if self.world.zone_violations:
                self.problems.append(f"t={line.clock.now():.2f}: both robots in the zone")
        line.clock.advance()

    def until(self, predicate: Callable[[], bool], max_s: float) -> None:
        end = self.line.clock.now() + max_s
        while not predicate():
            assert self.line.clock.now() < end, f"not reached within {max_s} s (ended: {self.ended})"
            assert not self.ended, f"a station's tree ended: {self.ended}"
            self.tick()

    def parts(self) -> list[Any]:
        return [p for records in self.records.values() for p in records.parts()]

    def open_records(self) -> bool:
        return any(p.status == "in_progress" for p in self.parts())

    def close(self) -> None:
        self.line.close()
        for records in self.records.values():
            records.close()


@pytest.fixture
def qc_line(tmp_path: Path) -> Any:
    made: list[QCLine] = []

    def make(**kwargs: Any) -> QCLine:
        made.append(QCLine(tmp_path, **kwargs))
        return made[-1]

    yield make
    for line in made:
        line.close()


def test_the_line_runs_the_qc_station_and_its_records_agree_with_the_truth(qc_line: Any) -> None:
    # The AMR away 8 s per trip: accepted parts wait in the local storage and go to it from there.
    line = qc_line(parts=5, seed=2, blackboard={"amr": {"unload_ms": 8000}})
    orders = ({"good": True}, {"good": True}, {"defect": "hole_missing"}, {"good": True}, {"defect": "dimension"})
    for order in orders:
        line.qc.sim_next_part(**order)
    line.until(lambda: line.world.finished() and not line.open_records(), 300.0)
    summary = line.line.summary()
    assert summary["zone_violations"] == 0 and summary["parts_lost"] == 0 and summary["parts_duplicated"] == 0
    assert summary["where"] == {"delivered": 3, "reject_bin": 2}
    handoffs = summary["handoffs"]
    assert handoffs["unloaded"] == 5 and handoffs["to_amr"] == 3 and handoffs["delivered"] == 3
    assert handoffs["to_amr_from_storage"] >= 1 and summary["storage_peak"] >= 1
    assert summary["stations"]["ur5"]["zone_visits"] == {"pick": 5}
    inside = summary["zone_inside_ticks"]
    assert inside["ur5"] > 0 and inside["scara"] > 0              # both really went in, never together
    assert line.problems == []
    # The records, graded by the QC cell: nothing lost, nothing that disagrees with the truth.
    records = line.parts()
    assert line.world.score_records([r.to_json() for r in records]) == {"lost": 0, "disagreements": 0}
    by_part = {p.id: p for p in line.world.parts}
    for record in records:
        assert record.status == "done" and record.station == "qc_line"
    accepted = [r for r in records if r.verdict == "accept"]
    rejected = [r for r in records if r.verdict == "reject"]
    assert len(accepted) == 3 and len(rejected) == 2
    assert {r.destination for r in accepted} <= {"amr", *(f"storage:{k}" for k in range(12))}
    assert {r.destination for r in rejected} == {"reject_bin"}
    for part in by_part.values():
        assert part.body is not None and part.body.made is not None
        assert (part.where == "delivered") == part.body.made.good
    # Each with its true reasons (the grading above compares them with the truth): the hole first.
    first_rejected = min(rejected, key=lambda r: r.started_station)
    assert first_rejected.reasons == ["hole_missing"]
    assert line.ended == {}
    # The check that found nothing does find a line place that disagrees with the QC cell's.
    delivered = next(p for p in by_part.values() if p.where == "delivered")
    line.world._put(delivered, "storage")
    assert line.world.check() == [f"part {delivered.id}: the line says storage, the QC cell delivered"]


def test_the_qc_station_s_carries_keep_out_of_the_zone_and_its_visit_is_in_it() -> None:
    config = load_line_config(LINE)
    station = config.stations["ur5"]
    targets = StationTargets.from_tables(station.tables)
    from devices.ur.kinematics import URKinematics

    k = URKinematics()
    zone = config.sim.params.table("zone")
    box = [zone.get_floats(axis, length=2) for axis in ("x", "y", "z")]

    def inside(q: np.ndarray) -> bool:
        p = k.forward(q)
        return all(lo <= v <= hi for v, (lo, hi) in zip((p.x, p.y, p.z), box, strict=True))

    joints = {name: np.asarray(q, dtype=float) for name, q in targets.joints.items()}
    # Every joint move after the visit (from the backlight to a place and back to ready), sampled.
    moves = [("measure", "over_reject"), ("measure", "over_storage"), ("measure", "over_amr"),
             ("over_reject", "ready"), ("over_storage", "ready"), ("over_amr", "ready"),
             ("ready", "over_storage"), ("over_storage", "over_amr")]
    for a, b in moves:
        for t in np.linspace(0.0, 1.0, 81):
            assert not inside(joints[a] + t * (joints[b] - joints[a])), (a, b, t)
    for name in ("ready", "measure", "over_reject", "over_storage", "over_amr"):
        assert not inside(joints[name]), name
    # The visit's targets are in the zone: the photo pose and the middle of the picking zone.
    photo = targets.poses["photo"]
    assert inside(k.inverse(photo, joints["ready"]))
    # The line's zone is the box both stations' [zones] tables give (each in its own base frame).
    ur5_box = station.table("zones").table("pick").table("box")
    assert [ur5_box.get_floats(a, length=2) for a in ("x", "y", "z")] == box


def test_the_qc_station_held_inside_the_zone_gives_it_back_only_after_its_robot_has_left(qc_line: Any) -> None:
    line = qc_line(parts=3, seed=4, lifecycle=True)
    line.qc.sim_next_part(good=True)
    ur5_side, scara_side = line.side("ur5"), line.side("scara")
    ur5, scara = ur5_side.need_requester(), scara_side.need_requester()
    robot, cup = ur5_side.robot, line.qc.cup
    assert robot is not None and cup is not None
    line.controller.command("reset", "test")
    line.until(lambda: line.state is S.Idle, 5.0)
    line.controller.command("start", "test")
    # Inside the zone with the part, on the way out: the operator presses Hold.
    line.until(lambda: ur5.state is Z.INSIDE and cup.held_part is not None and robot.state().moving
               and ur5_side.robot_in_zone(), 60.0)
    part = cup.held_part
    line.controller.command("hold", "test")
    req = ur5_side.io.read("digital_out0")
    released_at = None
    while line.state is not S.Held:
        line.tick()
        was, req = req, ur5_side.io.read("digital_out0")
        if was and not req:
            released_at = line.line.clock.now()
            # REQ falls only with the robot out of the zone and at rest.
            assert not ur5_side.robot_in_zone() and not robot.state().moving
        if ur5_side.robot_in_zone():
            assert ur5.state in (Z.INSIDE, Z.LEAVING) and scara.state is not Z.INSIDE
        assert line.line.clock.now() < 60.0
    # Held: out of the zone, at rest, the part still in the gripper; the zone given back.
    assert not ur5_side.robot_in_zone() and not robot.state().moving and cup.held_part == part
    line.until(lambda: ur5.state is Z.FREE, 5.0)
    assert released_at is not None
    # While the QC station is held the SCARA goes on: it unloads its next part inside the zone.
    line.until(lambda: scara.state is Z.INSIDE, 30.0)
    line.until(lambda: scara.state is Z.FREE, 30.0)
    # Unhold: the tree starts again from the part in the gripper and finishes it.
    line.controller.command("unhold", "test")
    line.until(lambda: any(r.status == "done" for r in line.parts()), 60.0)
    (record,) = [r for r in line.parts() if r.status == "done"]
    assert record.verdict == "accept"
    place = line.qc.sim_part(part).place
    assert place in ("amr", "delivered") or place.startswith("storage:")
    assert line.world.zone_violations == 0 and line.problems == []
    assert line.world.score_records([r.to_json() for r in line.parts()])["disagreements"] == 0


def test_the_same_seed_gives_the_same_qc_line_and_another_seed_another(tmp_path: Path) -> None:
    def run(seed: int, where: Path) -> tuple[dict[str, Any], list[tuple[Any, ...]]]:
        where.mkdir()
        line = QCLine(where, parts=3, seed=seed)
        try:
            line.until(lambda: line.world.finished() and not line.open_records(), 200.0)
            records = [(r.verdict, r.destination, r.reasons, r.located["x_mm"], r.finished_station)
                       for r in sorted(line.parts(), key=lambda r: r.started_station)]
            return line.line.summary(), records
        finally:
            line.close()

    first = run(6, tmp_path / "a")
    assert first == run(6, tmp_path / "b")
    assert first[1] != run(7, tmp_path / "c")[1]


@pytest.mark.parametrize("old, new, where, message", [
    ('defect_rate = 0.25 ', 'defect_rat = 0.25 ', "line.toml", r"sim\.qc\.defect_rat: unknown key"),
    ('station = "ur5"', 'station = "ur6"', "qc_line.toml",
     r"devices\.flange_camera: .*cameras for its QC station only \(\[sim\.qc\] station = 'ur6', not 'ur5'\)"),
    ('[sim.qc]\n', None, "line.toml", r"sim\.sensors\.pallet_full: a pallet sensor needs a QC station"),
], ids=["unknown-key", "no-such-station", "no-qc-table"])
def test_a_bad_qc_table_in_the_line_names_the_file_line_and_key(tmp_path: Path, old: str, new: str | None,
                                                                where: str, message: str) -> None:
    from cell.errors import ConfigError

    text = LINE.read_text(encoding="utf-8")
    assert old in text
    # None: the line without its QC table at all (everything from [sim.qc] on).
    changed = text.replace(old, new) if new is not None else text[:text.index(old)]
    path = tmp_path / "line.toml"
    path.write_text(changed, encoding="utf-8")
    line = Line(load_line_config(path), options=LineOptions(sim=True))
    with pytest.raises(ConfigError, match=message) as err:
        line.build()
    line.close()
    assert err.value.path is not None and Path(err.value.path).name == where and err.value.line is not None

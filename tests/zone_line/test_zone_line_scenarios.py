"""Scenarios on the line: a neighbour slow to clear, a grant withdrawn inside, a peer that never answers,
a station stopped inside, an AMR that is not there.

The real line (trees/line.toml: the QC station with its simulated UR5, SCARA and AMR) where its own trees
show the behaviour; the test line of `stations/` (with Stopping trees) where an operator's stop is part of
the story. The QC station's bits there: GNT from the SCARA on digital_in5, its CLR on digital_in6.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from zone_line_kit import LineHarness

from cell.station.config import shipped_trees_dir
from cell.station.line import Line, LineOptions
from cell.tree.status import RUNNING, status_name
from skills.zone.protocol import ZoneRequester, ZoneState
from skills.zone.service import ZoneService, ZoneSide
from worlds.line.world import ZoneLineWorld

S = ZoneState


class RealLine:
    """trees/line.toml on its simulated world, ticked by the test."""

    def __init__(self, *, parts: int = 0, blackboard: dict[str, dict[str, Any]] | None = None) -> None:
        overrides = {"parts": parts} if parts else {}
        self.line = Line.open(shipped_trees_dir() / "line.toml", options=LineOptions(
            sim=True, sim_overrides=overrides, blackboard=blackboard or {}))
        self.line.connect()
        world = self.line.world
        assert isinstance(world, ZoneLineWorld)
        self.world = world
        self.results: dict[str, str] = {}

    def side(self, key: str) -> ZoneSide:
        service = self.line.stations[key].context.services.plugins["zones"]
        assert isinstance(service, ZoneService)
        return service.side("pick")

    def requester(self, key: str) -> ZoneRequester:
        return self.side(key).need_requester()

    def tick(self) -> None:
        """One line tick; a station whose tree ended stays stopped (its zone service still answers)."""
        line = self.line
        self.world.step(line.clock.now())
        for key, station in line.stations.items():
            if key in self.results:
                station.step_world()
            else:
                result = station.tick()
                if result is not RUNNING:
                    self.results[key] = status_name(result)
        line.clock.advance()

    def until(self, predicate: Callable[[], bool], max_s: float) -> None:
        """Tick until `predicate()`, or fail after `max_s` of line time."""
        end = self.line.clock.now() + max_s
        while not predicate():
            assert self.line.clock.now() < end, f"not reached within {max_s} s"
            self.tick()

    def ended(self, key: str) -> bool:
        return key in self.results

    def close(self) -> None:
        self.line.close()


@pytest.fixture
def real_line() -> Any:
    lines: list[RealLine] = []

    def make(**kwargs: Any) -> RealLine:
        lines.append(RealLine(**kwargs))
        return lines[-1]

    yield make
    for line in lines:
        line.close()


def test_neighbour_slow_to_clear_the_ur5_waits_then_faults(real_line: Any) -> None:
    # The SCARA unloads the first part and stays in the zone for a minute: the UR5 asks for the zone,
    # waits for the grant it cannot get, and faults with the reason after its 30 s grant timeout.
    line = real_line(blackboard={"scara": {"dwell_ms": 60000}})
    ur5 = line.requester("ur5")
    line.until(lambda: line.ended("ur5"), 80.0)
    assert line.results["ur5"] == "FAILURE"
    assert ur5.state is S.FAULT and ur5.fault_reason == "no grant from scara within 30 s"
    history = ur5.history()
    requested = next(c.time for c in history if c.new == "REQUESTED")
    faulted = next(c.time for c in history if c.new == "FAULT")
    assert faulted - requested >= 30.0 - 1e-6                            # it waited the whole timeout
    alarms = [str(a) for a in line.line.stations["ur5"].alarms.active()]
    assert "[stop] zone pick: no grant from scara within 30 s (zone_timeout)" in alarms
    assert line.world.arms_by_station["ur5"].inside_ticks == 0 and line.world.zone_violations == 0
    summary = line.line.summary()
    assert summary["zone_timeouts"] == 1 and summary["stations"]["ur5"]["zone_timeouts"] == 1


def test_neighbour_granting_without_clearing_faults_after_the_clear_timeout(real_line: Any) -> None:
    # The SCARA's CLR bit never reaches the UR5 (a cut wire reads 0): the grant alone is not enough.
    line = real_line()
    line.world.sides["ur5"].sim_stick("digital_in6", False)
    ur5 = line.requester("ur5")
    line.until(lambda: ur5.state is S.FAULT, 60.0)
    assert ur5.fault_reason == "scara did not clear the zone within 10 s of granting"
    assert line.world.arms_by_station["ur5"].inside_ticks == 0 and line.world.zone_violations == 0


def test_grant_withdrawn_inside_stops_the_robot_and_faults(real_line: Any) -> None:
    line = real_line()
    ur5, side = line.requester("ur5"), line.side("ur5")
    robot = side.robot
    assert robot is not None
    line.until(lambda: ur5.state is S.INSIDE and side.robot_in_zone() and robot.state().moving, 40.0)
    line.world.sides["ur5"].sim_drop("digital_in5")                   # the grant wire is cut
    line.until(lambda: ur5.state is S.FAULT, 1.0)
    assert ur5.fault_reason == "grant from scara lost while inside the zone"
    assert line.results["ur5"] == "FAILURE"                             # InZone failed at that tick
    alarms = [a.reason for a in line.line.stations["ur5"].alarms.active() if a.code == "zone_fault"]
    assert alarms == ["grant from scara lost while inside the zone; robot stopped"]
    line.until(lambda: not robot.state().moving, 2.0)                  # braked to a stop where it was
    assert side.robot_in_zone()
    # The zone stays the UR5's (REQ up, CLR down) while its robot is in it: the SCARA stays out.
    assert side.io.read("digital_out0") and not side.io.read("digital_out3")
    scara = line.requester("scara")
    for _ in range(250):
        line.tick()
        assert scara.state is not S.INSIDE
    assert line.world.zone_violations == 0


def test_peer_that_never_answers() -> None:
    # The SCARA unloads a part and leaves the zone, then its controller goes off: the UR5 (held back
    # until then) asks for the zone and never hears back.
    line = LineHarness(seed=5)
    line.stop("ur5", restart_after=None)
    scara = line.requester("scara")
    line.run_until(lambda: scara.state is S.LEAVING and line.world.summary()["where"].get("slot"), 200)
    line.run_until(lambda: scara.state is S.FREE, 20)
    line.power_off("scara")
    line.resume("ur5")
    ur5 = line.requester("ur5")
    line.run_until(lambda: ur5.state is S.REQUESTED, 100)
    line.run_until(lambda: ur5.state is S.FAULT, 100)
    assert ur5.fault_reason == "no grant from scara within 3 s"
    assert line.runs["ur5"].ended[-1] == "FAILURE" and line.violations == []
    assert line.world.arms_by_station["ur5"].inside_ticks == 0


def test_station_stopped_inside_releases_after_the_robot_has_left() -> None:
    # The UR5 is stopped (its tree halted) inside the zone while the SCARA waits for the zone: the UR5
    # keeps it until its Stopping tree has brought the robot out; only then does the SCARA go in.
    line = LineHarness(seed=1)
    ur5_side = line.side("ur5")
    ur5, scara = line.requester("ur5"), line.requester("scara")
    line.run_until(lambda: ur5.state is S.INSIDE and ur5_side.robot_in_zone(), 300)
    line.stop("ur5", restart_after=None)
    released = None
    for _ in range(200):
        line.step()
        in_zone = ur5_side.robot_in_zone()
        if released is None and not line.side("ur5").io.read("digital_out0"):
            released = line.tick
            assert not in_zone and not ur5_side.robot.state().moving     # type: ignore[union-attr]
        if in_zone:
            assert ur5.state in (S.INSIDE, S.LEAVING) and scara.state is not S.INSIDE
    assert released is not None and ur5.state is S.FREE
    line.resume("ur5")
    line.run_until(lambda: scara.state is S.INSIDE, 300)              # work goes on: the SCARA's next visit
    assert line.violations == [] and line.intrusions() == 0


@pytest.mark.parametrize("policy", ["hold", "wait"])
def test_amr_not_ready(real_line: Any, policy: str) -> None:
    # The AMR stays away 20 s per trip. "hold": accepted parts go to the local storage (the pallet) and the
    # UR5 keeps taking parts from the SCARA; "wait": the UR5 waits with the part in its gripper.
    line = real_line(parts=3, blackboard={"amr": {"unload_ms": 20000}, "ur5": {"amr_policy": policy}})
    waited_holding = 0
    qc = line.world.qc
    assert qc is not None and qc.cup is not None
    gripper = qc.cup
    amr_io = line.world.sides["ur5"]

    def done() -> bool:
        nonlocal waited_holding
        tree = line.line.stations["ur5"].tree
        assert tree is not None
        active = [n.name for n in tree.active_path()]
        if gripper.held_part is not None and not amr_io.read("digital_in2") and "wait for the AMR" in active:
            waited_holding += 1
        return line.line.finished()

    line.until(done, 240.0)
    summary = line.line.summary()
    assert summary["parts_delivered"] + summary["parts_rejected"] == 3
    assert summary["parts_delivered"] >= 1 and summary["parts_lost"] == 0 and summary["zone_violations"] == 0
    if policy == "hold":
        assert summary["storage_peak"] >= 1 and waited_holding == 0
    else:
        assert summary["storage_peak"] == 0 and waited_holding > 0

"""The PackTags a tick produces (cell.plant.packtags), with the controller in this process on the
simulated clock: exact times per state, counts from the part records, blocked and starved, the
first-out stop reason, the unit mode's slot."""

from __future__ import annotations

from pathlib import Path

from cell.clock import SimClock
from cell.daemon.acting_trees import read_acting_trees
from cell.daemon.alarm_policy import read_alarm_policy
from cell.daemon.controller import StationController
from cell.lifecycle import PackMLState, UnitMode
from cell.plant.packtags import PackTagsTracker
from cell.records import PartRecords
from cell.station.config import load_station_config
from cell.station.runtime import Station, StationOptions
from cell.tree.document import load_document
from cell.tree.ports import STR, InputPort
from cell.tree.registry import NodeRegistry
from cell.tree.skill import Skill
from cell.tree.status import RUNNING, Status

S = PackMLState
TOML = """
[station]
tick_hz = 50

[devices]
robot = { kind = "ur_rtde", host = "192.168.1.10" }
io = "robot"

[sim]
world = "basic_cell"
part_every_s = 1000.0
"""
# digital_in6 false: the station waits for a part (starved); true: the storage is full (blocked, info only).
TREE = """<root BTCPP_format="4" main_tree_to_execute="Main"><BehaviorTree ID="Main"><Sequence>
  <WaitForDigitalInput name="wait for a part" signal="digital_in6"/>
  <PlantTestStorageFull/>
</Sequence></BehaviorTree></root>"""


class PlantTestStorageFull(Skill):
    """Raises an info alarm with the code it is given, then keeps RUNNING (a storage that is full)."""

    PORTS = (InputPort("code", STR, "storage_full"),)

    def update(self) -> Status:
        self.raise_alarm(self.path, "the storage is full", code=self.get_input("code"), alarm_class="info")
        return RUNNING


class Cell:
    def __init__(self, tmp_path: Path) -> None:
        (tmp_path / "unit.xml").write_text(TREE)
        (tmp_path / "unit.toml").write_text(TOML)
        config = load_station_config(tmp_path / "unit.toml")
        registry = NodeRegistry.default()
        registry.register(PlantTestStorageFull, origin="tests")
        self.clock = SimClock(0.02)
        self.records = PartRecords(tmp_path / "unit.sqlite", "unit", clock=self.clock, sim=True)
        self.station = Station(config, registry, StationOptions(sim=True, clock=self.clock,
                                                                records=self.records))
        self.station.build()
        acting = read_acting_trees(config, load_document(config.tree_path))
        self.controller = StationController(self.station, acting_ids=acting, policy=read_alarm_policy(config),
                                            sim_hooks=True)
        self.station.connect()
        self.tags = PackTagsTracker(self.controller, self.records, blocked_alarms=("storage_full",),
                                    starved_node="wait for a part", design_speed=42.0)

    def tick(self, n: int = 1) -> None:
        # As the daemon does: the tags are taken after every tick (a mode change is seen at the next one).
        for _ in range(n):
            self.controller.tick()
            self.tags.tags()
            self.station.advance()

    def run_to(self, state: PackMLState) -> None:
        for _ in range(500):
            if self.controller.lifecycle.state is state:
                return
            self.tick()
        raise AssertionError(f"not {state.name}: {self.controller.lifecycle.state.name}")

    def produce(self) -> None:
        self.controller.command("reset", "test")
        self.run_to(S.Idle)
        self.controller.command("start", "test")
        self.run_to(S.Execute)


def test_times_per_state_come_from_the_station_clock(tmp_path: Path) -> None:
    cell = Cell(tmp_path)
    started = cell.clock.now()
    cell.produce()
    entered = cell.clock.now()
    cell.tick(150)
    in_execute = cell.clock.now() - entered
    tags = cell.tags.tags()
    assert tags.state == 6 and tags.state_name == "Execute" and tags.mode == 1
    assert tags.state_current_s[1][6] == int(in_execute)
    assert sum(map(sum, tags.state_current_s)) == int(in_execute)          # one cell only: the current one
    assert tags.state_cumulative_s[1][6] == int(in_execute)
    assert tags.acc_time_s == int(cell.clock.now() - started)
    cell.controller.command("stop", "test")
    cell.run_to(S.Stopped)
    cell.tick(100)
    after = cell.tags.tags()
    assert after.state_cumulative_s[1][6] == int(in_execute)               # kept after leaving Execute
    assert after.state_current_s[1][6] == 0 and after.state_current_s[1][2] >= 1
    cell.controller.set_mode("Maintenance", "test")
    cell.tick(60)
    maintenance = cell.tags.tags()
    assert maintenance.mode == 2 and maintenance.mode_current_s[2] >= 1 and maintenance.mode_current_s[1] == 0
    assert maintenance.state_current_s[2][2] >= 1                          # Stopped, in Maintenance
    assert maintenance.mode_cumulative_s[1] >= int(in_execute)


def test_counts_come_from_the_part_records_and_acc_count_spans_runs(tmp_path: Path) -> None:
    earlier = PartRecords(tmp_path / "unit.sqlite", "unit", sim=True)
    part = earlier.begin()
    earlier.finish(part, verdict="reject", reasons=["scratch"], destination="reject_bin")
    earlier.close()
    cell = Cell(tmp_path)
    for verdict in ("accept", "accept", "reject"):
        part = cell.records.begin()
        cell.records.finish(part, verdict=verdict, reasons=[], destination="place")
    tags = cell.tags.tags()
    assert (tags.processed, tags.defective) == (3, 1)
    assert (tags.processed_acc, tags.defective_acc) == (4, 2)
    assert tags.mach_speed == 42.0 and tags.design_speed == 42.0


def test_starved_while_waiting_for_a_part_blocked_while_the_storage_is_full(tmp_path: Path) -> None:
    cell = Cell(tmp_path)
    assert cell.tags.tags().starved is False                               # not in Execute
    cell.produce()
    cell.tick(3)
    tags = cell.tags.tags()
    assert tags.starved is True and tags.blocked is False
    cell.controller.sim_hook("robot", "set_input", ["digital_in6", True], "test")
    cell.tick(3)
    tags = cell.tags.tags()
    assert tags.starved is False and tags.blocked is True
    assert tags.stop_reason is None                                        # an info alarm moves nothing


def test_stop_reason_is_the_first_moving_alarm_until_execute_again(tmp_path: Path) -> None:
    cell = Cell(tmp_path)
    cell.produce()
    cell.controller.sim_hook("robot", "emergency_stop", [], "test")
    cell.run_to(S.Aborted)
    first = min(cell.station.alarms.active(), key=lambda a: a.id)
    reason = cell.tags.tags().stop_reason
    assert reason is not None and reason.id == first.id and reason.trigger is True and reason.category == 3
    cell.controller.sim_hook("robot", "clear_faults", [], "test")
    for _ in range(200):
        if not cell.controller.causes():
            break
        cell.tick()
    cell.controller.command("clear", "test")
    cell.run_to(S.Stopped)
    cell.produce()
    again = cell.tags.tags().stop_reason
    assert again is not None and again.id == first.id and again.trigger is False
    assert cell.controller.lifecycle.mode is UnitMode.Production

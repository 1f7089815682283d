"""Places of the basic simulated cell written in a station file: every mistake is one error at its line."""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import pytest

from algo.geometry import Pose
from cell.clock import SimClock
from devices.factory import BuildContext, WorldContext
from devices.params import ConfigError, Params, TomlSource
from worlds.basic.world import BasicCellWorld

PRESS = """
[sim.places.feeder]
role = "source"
at = [400.0, -200.0, 100.0]

[sim.places.press]
role = "machine"
at = [550.0, 0.0, 150.0]
start = "digital_out0"
done = "digital_in1"
cycle_s = 2.0

[sim.places.conveyor]
role = "exit"
at = [400.0, 300.0, 100.0]
"""


def world(text: str) -> BasicCellWorld:
    source = TomlSource.from_text(textwrap.dedent(text), "station.toml")
    params = source.params().table("sim")
    return BasicCellWorld(WorldContext(params=params, clock=SimClock(0.02), seed=3, station_dir=source.path.parent))


def error_of(text: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        world(text)
    return info.value


def line(text: str, needle: str) -> int:
    return next(n for n, row in enumerate(textwrap.dedent(text).splitlines(), start=1) if needle in row)


def test_press_feed_places_read() -> None:
    w = world(PRESS)
    assert [(p.name, p.role) for p in w.places.values()] == [("feeder", "source"), ("press", "machine"),
                                                              ("conveyor", "exit")]
    assert w.summary() == {"parts_in": 0, "where": {}, "delivered": 0, "processed": 0,
                           "machines": {"press": {"cycles": 0, "empty_cycles": 0, "missed": 0}}}


def test_without_places_the_default_source_is_at_pick() -> None:
    w = world("[sim]\npick = [300.0, 0.0, 80.0]\npart_every_s = 2.0\n")
    assert list(w.places) == ["source"]
    assert (w.pick.x, w.pick.z, w.sources[0].every_s, w.sources[0].signal) == (300.0, 80.0, 2.0, "digital_in0")


@pytest.mark.parametrize(("change", "needle", "message"), [
    (('role = "exit"', 'role = "belt"'), 'role = "belt"', "expected one of 'source'"),
    (('start = "digital_out0"', 'start = "digital_out9"'), "digital_out9", "unknown signal 'digital_out9'"),
    (('done = "digital_in1"', 'done = "digital_out1"'), "digital_out1", "not an input of the robot"),
    (('done = "digital_in1"', 'done = "digital_in0"'), 'done = "digital_in0"', "already driven by place feeder"),
    (("cycle_s = 2.0", "cycle_s = 0"), "cycle_s", "positive"),
    (("[sim.places.conveyor]", "[sim.places.dropped]"), "[sim.places.dropped]", "not one of"),
    (('at = [400.0, 300.0, 100.0]', 'at = [400.0, 300.0]'), "[400.0, 300.0]", "expected 3 numbers"),
])
def test_mistakes_are_reported_at_their_line(change: tuple[str, str], needle: str, message: str) -> None:
    text = PRESS.replace(*change)
    error = error_of(text)
    assert message in str(error)
    assert error.line == line(text, needle)


def test_pick_beside_a_source_place_is_refused() -> None:
    text = "[sim]\npick = [1.0, 2.0, 3.0]\n" + PRESS
    error = error_of(text)
    assert "parts appear at the source place feeder" in str(error) and error.line == 2


def test_an_input_rule_on_a_driven_input_is_refused() -> None:
    text = PRESS + '\n[sim.inputs.digital_in1]\nfollows = "digital_out2"\n'
    error = error_of(text)
    assert "already driven by place press" in str(error)
    assert error.line == line(text, "[sim.inputs.digital_in1]")


def test_an_unknown_key_in_a_place_is_refused() -> None:
    text = PRESS.replace("cycle_s = 2.0", "cycle_s = 2.0\ncycle_time = 2.0")
    error = error_of(text)
    assert "unknown key" in str(error) and error.line == line(text, "cycle_time")


def test_input_rules_read() -> None:
    w = world(PRESS + '\n[sim.inputs.digital_in2]\nfollows = "digital_out1 and press.loaded"\ndelay_s = 0.5\n'
                      '\n[sim.inputs.digital_in3]\nevery_s = 10.0\npulse_s = 0.5\n')
    assert sorted(w.inputs) == ["digital_in2", "digital_in3"]
    assert w.inputs["digital_in2"].condition is not None
    assert w.inputs["digital_in2"].condition.names == ["digital_out1", "press.loaded"]


def test_the_documented_input_rules_read() -> None:
    # docs/stations.md's examples, as written there.
    doc = (Path(__file__).resolve().parents[2] / "docs" / "stations.md").read_text(encoding="utf-8")
    blocks = [b.split("```", 1)[0] for b in doc.split("```toml\n")[1:]]
    inputs = next(b for b in blocks if "[sim.inputs.digital_in2]" in b)
    places = next(b for b in blocks if "[sim.places.press]" in b)
    w = world(places.replace('world = "basic_cell"\nseed = 1\n', "") + "\n" + inputs)
    assert sorted(w.inputs) == ["digital_in2", "digital_in3", "digital_in4"]
    assert w.inputs["digital_in3"].pulse_s == 0.2 and w.inputs["digital_in4"].fault_rate == 0.1


def test_place_states_are_of_places_that_hold_parts() -> None:
    error = error_of(PRESS + '\n[sim.inputs.digital_in2]\nfollows = "conveyor.loaded"\n')
    assert "unknown signal 'conveyor.loaded'" in str(error)
    w = world(PRESS + '\n[sim.inputs.digital_in2]\nfollows = "feeder.loaded"\n')
    assert w._read("feeder.loaded") is False and w._read("press.empty") is True


FIXTURE = PRESS.replace('[sim.places.conveyor]', '[sim.places.nest]\nrole = "fixture"\nat = [500.0, 100.0, 100.0]\n\n'
                        '[sim.places.conveyor]')


def pose(x: float, y: float, z: float) -> Pose:
    return Pose(x, y, z, 0.0, 0.0, 0.0)


def test_parts_go_from_source_to_fixture_and_out_of_the_cell() -> None:
    # Through the callbacks the simulated vacuum cup calls when its vacuum seals or releases.
    w = world(FIXTURE.replace('role = "source"', 'role = "source"\nevery_s = 1.0') + "\n[sim]\nparts = 2\n")
    w.step(0.0)
    assert [(p.id, p.where) for p in w.parts] == [("P0001", "source")]
    assert w._pick_part(pose(0.0, 0.0, 100.0)) is None                      # nothing under the cup there
    assert w._pick_part(pose(400.0, -200.0, 102.0)) == "P0001"              # within catch_mm of the source
    w._release_part("P0001", pose(500.0, 100.0, 101.0))
    assert w.summary()["where"] == {"nest": 1}
    assert not w.finished()                                                 # a part still sits in the nest
    w.step(0.5)
    assert len(w.parts) == 1                                                # the source waits every_s after a take
    w.step(1.0)
    assert [p.where for p in w.parts] == ["nest", "source"]
    assert w._pick_part(pose(400.0, -200.0, 100.0)) == "P0002"
    w._release_part("P0002", pose(500.0, 100.0, 100.0))                      # the nest is taken: it falls
    assert w.summary()["where"] == {"nest": 1, "dropped": 1}
    assert w._pick_part(pose(500.0, 100.0, 101.0)) == "P0001"               # picked again from the nest
    w._release_part("P0001", pose(403.0, 300.0, 100.0))                     # on the conveyor: delivered
    summary = w.summary()
    assert summary["where"] == {"delivered": 1, "dropped": 1} and summary["delivered"] == 1
    assert w._pick_part(pose(403.0, 300.0, 100.0)) is None                   # a delivered part has left
    w.step(5.0)
    assert len(w.parts) == 2 and w.finished()                               # both made, none left in hand


def with_robot(w: BasicCellWorld) -> Any:
    robot = w.device(BuildContext(role="robot", kind="ur_rtde", params=Params({}), clock=w.clock,
                                  station_dir=Path(".")))
    robot.connect(1.0)
    return robot


def press_cycles(fault_rate: float, seed: int, cycles: int = 40) -> tuple[int, int, list[bool]]:
    text = PRESS.replace("cycle_s = 2.0", f"cycle_s = 2.0\nfault_rate = {fault_rate}")
    source = TomlSource.from_text(textwrap.dedent(text), "station.toml")
    clock = SimClock(0.02)
    w = BasicCellWorld(WorldContext(params=source.params().table("sim"), clock=clock, seed=seed,
                                    station_dir=Path(".")))
    robot = with_robot(w)
    answered = []
    for cycle in range(cycles):
        start = cycle * 4.0
        robot.write("digital_out0", True)
        seen = False
        for tick in range(round(3.0 / 0.02)):
            w.step(start + tick * 0.02)
            seen = seen or robot.read("digital_in1")
        answered.append(seen)
        robot.write("digital_out0", False)
        w.step(start + 3.5)
        assert robot.read("digital_in1") is False                  # done drops with start
    press = w.summary()["machines"]["press"]
    return press["cycles"], press["missed"], answered


def test_a_machine_answers_cycle_s_after_start_and_marks_its_part_processed() -> None:
    w = world(PRESS)
    robot = with_robot(w)
    w.step(0.0)
    assert robot.read("digital_in0") is True                       # a part waits at the feeder
    part = w._pick_part(pose(400.0, -200.0, 100.0))
    w._release_part(str(part), pose(550.0, 0.0, 150.0))
    robot.write("digital_out0", True)
    w.step(0.02)
    w.step(2.0)
    assert robot.read("digital_in1") is False                      # 2 s after 0.02 s, not yet
    w.step(2.02)
    assert robot.read("digital_in1") is True
    assert w.summary()["processed"] == 1
    assert w.summary()["machines"]["press"] == {"cycles": 1, "empty_cycles": 0, "missed": 0}


def test_a_machines_fault_rate_comes_from_the_seed() -> None:
    cycles, missed, answered = press_cycles(0.25, seed=5)
    assert cycles + missed == 40 and 4 <= missed <= 20              # about a quarter of 40 cycles
    assert cycles == sum(answered)                                 # a missed cycle never answers
    assert press_cycles(0.25, seed=5) == (cycles, missed, answered)
    assert press_cycles(0.0, seed=5)[:2] == (40, 0)

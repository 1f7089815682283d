"""One device under two roles is one device: on trees/line.toml the UR5 station's ``io = "robot"`` names
the robot's controller I/O, and the zone service puts the robot behind its guard. A protective stop is
then one fault of one device: polled once, one alarm, one cause in a refused Reset."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from cell.daemon.alarm_policy import read_alarm_policy
from cell.daemon.controller import StationController
from cell.station.config import shipped_trees_dir
from cell.station.line import Line, LineOptions
from cell.station.runtime import Station


@pytest.fixture
def line() -> Iterator[Line]:
    built = Line.open(shipped_trees_dir() / "line.toml", options=LineOptions(sim=True))
    built.connect()
    try:
        yield built
    finally:
        built.close()


def test_the_ur5_is_one_device_under_its_robot_and_io_roles(line: Line) -> None:
    devices = line.stations["ur5"].devices
    assert line.stations["ur5"].config.devices["io"].alias_of == "robot"
    assert devices["io"] is devices["robot"]


def _controller(station: Station) -> StationController:
    return StationController(station, acting_ids={}, policy=read_alarm_policy(station.config))


def test_a_protective_stop_is_one_alarm_and_one_cause(line: Line) -> None:
    station = line.stations["ur5"]
    controller = _controller(station)
    assert "io" not in controller.health.roles and "robot" in controller.health.roles
    station.devices["robot"].sim_protective_stop()
    deadline = 200   # ticks, bounded: the simulated fault stands from the next poll
    while not station.alarms.active() and deadline:
        controller.tick()
        line.clock.advance()
        deadline -= 1
    for _ in range(5):   # a few more polls: nothing new while the same fault stands
        controller.tick()
        line.clock.advance()
    seen = [(a.source, a.code, a.caused_by) for a in station.alarms.active()]
    roots = [a for a in station.alarms.active() if a.caused_by is None]
    assert [(a.source, a.code) for a in roots] == [("robot", "protective_stop")], seen
    # The gripper on the robot's tool I/O fails with it: a consequence of that one alarm, not a second cause.
    assert {(a.source, a.caused_by) for a in station.alarms.active() if a.caused_by is not None} \
        <= {("gripper", roots[0].id)}, seen
    causes = controller.causes()   # what a refused Reset lists (the HMI's causes)
    assert len(causes) == 1 and "(protective_stop)" in causes[0], causes

"""RaiseAlarm and a wait's timeout_alarm: the station's own alarms, with blackboard values in the message."""

from __future__ import annotations

from pathlib import Path

import pytest

from cell.alarms import AlarmLog
from cell.clock import SimClock
from cell.errors import SourceErrors
from cell.services import Services
from cell.tree.loader import load_tree
from cell.tree.node import TreeContext
from cell.tree.registry import NodeRegistry
from cell.tree.status import FAILURE, RUNNING, SUCCESS
from cell.tree.tree import Tree


def tree(tmp_path: Path, body: str) -> tuple[Tree, AlarmLog, SimClock]:
    path = tmp_path / "t.xml"
    path.write_text(f'<root BTCPP_format="4" main_tree_to_execute="Main"><BehaviorTree ID="Main">{body}'
                    '</BehaviorTree></root>', encoding="utf-8")
    clock = SimClock(0.01)
    alarms = AlarmLog(clock.now)
    built = load_tree(path, NodeRegistry.default(), TreeContext(clock=clock, services=Services(alarms=alarms)))
    return built, alarms, clock


def test_raise_alarm_fills_in_blackboard_values_and_fails(tmp_path: Path) -> None:
    t, alarms, _ = tree(tmp_path, '<Sequence><Script code="press := 2; part := \'P0007\'"/>'
                                  '<RaiseAlarm name="jammed" code="press_jam" class="hold" '
                                  'message="press {press} holds {part}; {missing} unknown"/></Sequence>')
    assert t.tick() is FAILURE
    (alarm,) = alarms.active()
    assert (alarm.code, alarm.alarm_class, alarm.source) == ("press_jam", "hold", "jammed")
    assert alarm.reason == "press 2 holds P0007; {missing?} unknown"


def test_raise_alarm_with_result_success_lets_the_tree_go_on(tmp_path: Path) -> None:
    t, alarms, _ = tree(tmp_path, '<Sequence><RaiseAlarm code="door_open" class="info" result="SUCCESS"/>'
                                  '<AlwaysSuccess/></Sequence>')
    assert t.tick() is SUCCESS
    assert [(a.code, a.alarm_class, a.reason) for a in alarms.active()] == [("door_open", "info", "alarm door_open")]


@pytest.mark.parametrize(("attrs", "message"), [
    ('code="Press-Jam"', "an alarm code is a lower-case word"),
    ('code="press_jam" class="panic"', "expected one of abort, hold, stop, info"),
    ('code="press_jam" result="MAYBE"', "expected one of FAILURE, SUCCESS"),
])
def test_raise_alarm_mistakes_are_load_errors(tmp_path: Path, attrs: str, message: str) -> None:
    with pytest.raises(SourceErrors, match=message) as info:
        tree(tmp_path, f"<RaiseAlarm {attrs}/>")
    assert "t.xml:1" in str(info.value)


def test_wait_timeout_raises_the_named_alarm(tmp_path: Path) -> None:
    from devices.ur.sim import SimUR5

    path = tmp_path / "t.xml"
    path.write_text('<root BTCPP_format="4" main_tree_to_execute="Main"><BehaviorTree ID="Main">'
                    '<WaitForDigitalInput name="wait for press done" signal="digital_in1" timeout_ms="300" '
                    'timeout_alarm="press_timeout" timeout_class="hold"/></BehaviorTree></root>', encoding="utf-8")
    clock = SimClock(0.01)
    alarms = AlarmLog(clock.now)
    robot = SimUR5(clock)
    robot.connect(1.0)
    built = load_tree(path, NodeRegistry.default(),
                      TreeContext(clock=clock, devices={"io": robot}, services=Services(alarms=alarms)),
                      device_roles={"io": type(robot)})
    results = []
    for _ in range(100):
        results.append(built.tick())
        if results[-1] is not RUNNING:
            break
        clock.advance()
    assert results[-1] is FAILURE
    assert 0.3 <= clock.now() <= 0.32
    (alarm,) = alarms.active()
    assert (alarm.code, alarm.alarm_class, alarm.source) == ("press_timeout", "hold", "wait for press done")
    assert alarm.reason == "digital_in1 did not turn true within 300 ms"


def test_wait_without_timeout_alarm_raises_none(tmp_path: Path) -> None:
    from devices.ur.sim import SimUR5

    path = tmp_path / "t.xml"
    path.write_text('<root BTCPP_format="4" main_tree_to_execute="Main"><BehaviorTree ID="Main">'
                    '<WaitForDigitalInput signal="digital_in1" timeout_ms="50"/></BehaviorTree></root>',
                    encoding="utf-8")
    clock = SimClock(0.01)
    alarms = AlarmLog(clock.now)
    robot = SimUR5(clock)
    robot.connect(1.0)
    built = load_tree(path, NodeRegistry.default(),
                      TreeContext(clock=clock, devices={"io": robot}, services=Services(alarms=alarms)),
                      device_roles={"io": type(robot)})
    for _ in range(20):
        if built.tick() is not RUNNING:
            break
        clock.advance()
    assert alarms.all() == []


def test_an_alarms_entry_for_the_trees_own_code_is_no_misspelling(tmp_path: Path) -> None:
    from press_kit import edit, new_press_feed

    from cell.daemon.alarm_policy import read_alarm_policy
    from cell.station.config import load_station_config

    station = new_press_feed(tmp_path)
    edit(station, 'press_timeout = "hold"', 'press_timeout = "hold"\npress_timout = "hold"')
    policy = read_alarm_policy(load_station_config(station))
    assert policy.codes["press_timeout"] == "hold"
    assert len(policy.warnings) == 1 and "press_timout" in policy.warnings[0]


def test_timeout_alarm_mistakes_are_load_errors(tmp_path: Path) -> None:
    with pytest.raises(SourceErrors, match="an alarm code is a lower-case word") as info:
        tree(tmp_path, '<WaitForDigitalInput signal="digital_in1" timeout_ms="50" timeout_alarm="Press timeout"/>')
    assert "t.xml:1" in str(info.value)
    with pytest.raises(SourceErrors, match="expected one of abort, hold, stop, info"):
        tree(tmp_path, '<WaitForDigitalInput signal="digital_in1" timeout_class="later"/>')

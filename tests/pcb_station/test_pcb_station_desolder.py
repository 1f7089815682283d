"""Desolder on the simulated cell: the part comes off only with enough heat, and the hot-air gun is
off after every way out of the skill (success, failure, halt by a reactive parent, by a Timeout, by
a Stop/Abort of the tree, a device fault, an exception)."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from pcb_station_kit import PcbStation, tree_xml

from cell.tree.status import FAILURE, IDLE, RUNNING, SUCCESS

ONE_PART = "ref,x_mm,y_mm,size_x_mm,size_y_mm,rotation_deg,package,remove\nR1,30,30,2.0,1.25,0,0805,yes\n"
DESOLDER = ('<Desolder name="desolder" target="{target}" surface_z="20" height_mm="0.6" profile="{profile}" '
            'lifted="{lifted}"/>')
LONG = "8:4, 1.5:8"       # enough for an 0805 (about 7 s of reflow, docs/pcb-station.md)


def station(make_station: Callable[..., PcbStation], body: str, profile: str = LONG) -> PcbStation:
    pcb = make_station(xml=tree_xml(body), board=ONE_PART, blackboard={"profile": profile, "go": True,
                                                                               "target": [0.0, 0.0]})
    pcb.blackboard.set("target", list(pcb.world.sim_component_xy("R1")))
    return pcb


def until_dwelling(pcb: PcbStation) -> None:
    """Tick until the gun blows on the part (its joints warming), and a little longer."""
    pcb.run(until=lambda p: p.world.hot_air_on and p.world.components["R1"].joints.temperature_c > 40.0,
            max_s=60.0)
    assert pcb.world.hot_air_on and pcb.node("desolder").status is RUNNING


def test_success_lifts_the_part_and_the_gun_is_off(make_station: Callable[..., PcbStation]) -> None:
    pcb = station(make_station, DESOLDER)
    seen_on = False
    while True:
        result = pcb.tick()
        seen_on = seen_on or pcb.world.hot_air_on
        if result is not RUNNING:
            break
    assert result is SUCCESS and seen_on
    assert not pcb.world.hot_air_on
    assert pcb.world.carried() == "R1" and pcb.world.components["R1"].state == "lifted"
    assert pcb.blackboard.get("lifted") is True
    # Molten when it came off, and never left above the damage temperature.
    joints = pcb.world.components["R1"].joints
    assert joints.peak_c >= 217.0 and joints.overheat_s == 0.0


def test_not_enough_heat_fails_with_the_reason_and_the_gun_is_off(make_station: Callable[..., PcbStation]) -> None:
    pcb = station(make_station, DESOLDER, profile="8:1, 1.5:2")
    result = pcb.run(max_s=60.0)
    node = pcb.node("desolder")
    assert result is FAILURE and node.failure_reason.startswith("not_released:")
    assert not pcb.world.hot_air_on
    assert pcb.world.components["R1"].state == "on_board" and pcb.world.carried() is None
    assert pcb.world.components["R1"].joints.peak_c < 217.0
    assert pcb.blackboard.get("failure")["code"] == "not_released"


def test_failure_with_the_gun_on(make_station: Callable[..., PcbStation]) -> None:
    """The nozzle comes down 3 mm beside the part: the vacuum does not seal, with the hot air blowing."""
    pcb = station(make_station, DESOLDER)
    x, y = pcb.world.sim_component_xy("R1")
    pcb.blackboard.set("target", [x + 3.0, y])
    seen_on = False
    while True:
        result = pcb.tick()
        seen_on = seen_on or pcb.world.hot_air_on
        if result is not RUNNING:
            break
    assert result is FAILURE and seen_on and pcb.node("desolder").failure_reason.startswith("no_seal:")
    assert not pcb.world.hot_air_on and not pcb.world.vacuum_on
    assert pcb.world.components["R1"].state == "on_board"


def test_halt_by_a_reactive_parent(make_station: Callable[..., PcbStation]) -> None:
    pcb = station(make_station, f'<ReactiveSequence><ScriptCondition code="go"/>{DESOLDER}</ReactiveSequence>')
    until_dwelling(pcb)
    pcb.blackboard.set("go", False)
    assert pcb.tick() is FAILURE
    assert pcb.node("desolder").status is IDLE and not pcb.world.hot_air_on


def test_halt_by_timeout(make_station: Callable[..., PcbStation]) -> None:
    pcb = station(make_station, f'<Timeout msec="9000">{DESOLDER}</Timeout>')
    until_dwelling(pcb)
    result = pcb.run(max_s=10.0)
    assert result is FAILURE and pcb.node("desolder").status is IDLE
    assert not pcb.world.hot_air_on and pcb.world.components["R1"].state == "on_board"


@pytest.mark.parametrize("how", ["halt", "close"])
def test_halt_by_stop_or_abort_of_the_tree(make_station: Callable[..., PcbStation], how: str) -> None:
    """Stop and Abort halt the whole tree (the daemon's acting states); closing the station does too."""
    pcb = station(make_station, f'<Sequence>{DESOLDER}</Sequence>')
    until_dwelling(pcb)
    if how == "halt":
        assert pcb.station.tree is not None
        pcb.station.tree.halt()
    else:
        pcb.station.close()
    assert not pcb.world.hot_air_on and pcb.node("desolder").status is IDLE


def test_device_fault_during_the_dwell(make_station: Callable[..., PcbStation]) -> None:
    pcb = station(make_station, DESOLDER)
    until_dwelling(pcb)
    assert pcb.world.robot is not None
    pcb.world.robot.sim_servo_fault(1)        # the elbow's ClearPath faults: the next move is refused
    result = pcb.run(max_s=30.0)
    node = pcb.node("desolder")
    assert result is FAILURE and "servo fault" in node.failure_reason
    assert not pcb.world.hot_air_on
    assert any(a.code == "servo_fault" for a in pcb.station.alarms.active())


def test_exception_in_a_device_call(make_station: Callable[..., PcbStation]) -> None:
    """A device that raises (a driver bug) is turned into an alarm by the station; the gun is off."""
    pcb = station(make_station, DESOLDER)
    vacuum = pcb.station.devices["vacuum"]

    def broken(on: bool) -> None:
        raise RuntimeError("vacuum driver crashed")

    vacuum.set_vacuum = broken  # type: ignore[method-assign]
    seen_on = False
    while True:
        result = pcb.tick()
        seen_on = seen_on or pcb.world.hot_air_on
        if result is not RUNNING:
            break
    assert result is FAILURE and seen_on
    assert not pcb.world.hot_air_on
    assert any(a.code == "exception" and "vacuum driver crashed" in a.reason for a in pcb.station.alarms.active())


def test_a_gun_that_cannot_be_switched_off_is_an_alarm(make_station: Callable[..., PcbStation]) -> None:
    pcb = station(make_station, f'<Timeout msec="9000">{DESOLDER}</Timeout>')
    until_dwelling(pcb)
    pcb.station.devices["tool_io"].close()     # the link to the tool I/O is gone
    pcb.run(max_s=10.0)
    assert pcb.world.hot_air_on                # nothing could switch it off ...
    assert any(a.code == "hot_air_on" for a in pcb.station.alarms.active())   # ... and the operator is told

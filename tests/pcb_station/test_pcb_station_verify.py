"""The camera's check after desoldering: a component that did not release (not enough heat) is seen
still on the board; one that came off is seen gone."""

from __future__ import annotations

from collections.abc import Callable

from pcb_station_kit import PcbStation, tree_xml

from cell.tree.status import FAILURE, SUCCESS

QFP = ("ref,x_mm,y_mm,size_x_mm,size_y_mm,rotation_deg,package,remove\n"
       "U1,30,38,7.0,7.0,0,TQFP-32,yes\nLED1,90,62,2.0,1.25,0,LED0805,no\n")


def body(profile: str) -> str:
    return f"""<Sequence>
      <NextComponent name="next"/>
      <MoveAbove name="above" target="{{target}}" point="camera" height_mm="280" surface_z="{{nominal_z}}"/>
      <IBVSAlign name="align" target="{{target}}" size="{{size}}" surface_z="{{nominal_z}}" position="{{position}}"/>
      <LaserDepth name="depth" nominal_z="{{nominal_z}}" surface_z="{{surface_z}}"/>
      <ForceSuccess>
        <Desolder name="desolder" target="{{position}}" surface_z="{{surface_z}}" height_mm="{{height_mm}}"
                  profile="{profile}"/>
      </ForceSuccess>
      <MoveTo name="scrap" pose="scrap"/>
      <SetVacuum name="drop" gripper="vacuum" on="false"/>
      <MoveAbove name="look" target="{{position}}" point="camera" height_mm="280" surface_z="{{surface_z}}"/>
      <VerifyRemoved name="verify" target="{{position}}" size="{{size}}" surface_z="{{surface_z}}"
                     on_board="{{on_board}}"/>
    </Sequence>"""


def test_a_part_that_did_not_release_is_seen_still_there(make_station: Callable[..., PcbStation]) -> None:
    # The QFP's joints need about 27 s of reflow at this stand-off; 5 s leaves them far from molten.
    pcb = make_station(xml=tree_xml(body("8:2, 1.5:5")), board=QFP)
    result = pcb.run(max_s=120.0)
    assert pcb.node("desolder").failure_reason.startswith("not_released:")
    assert result is FAILURE
    assert pcb.node("verify").failure_reason.startswith("still_there:")
    assert pcb.blackboard.get("on_board") is True
    assert pcb.world.components["U1"].state == "on_board"
    assert not pcb.world.hot_air_on


def test_a_part_that_came_off_is_seen_gone(make_station: Callable[..., PcbStation]) -> None:
    pcb = make_station(xml=tree_xml(body("8:4, 1.5:27")), board=QFP)
    assert pcb.run(max_s=120.0) is SUCCESS
    assert pcb.blackboard.get("on_board") is False
    assert pcb.world.components["U1"].state == "dropped"        # taken off, let go over the scrap bin
    assert pcb.world.components["LED1"].state == "on_board"

"""Every way visual servoing and the laser depth can fail reaches the tree as FAILURE with its reason,
and in the station's tree it becomes the component's part record (the station goes on)."""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import pytest
from pcb_station_kit import SMALL_BOARD, PcbStation, tree_xml

from cell.tree.status import FAILURE, RUNNING, SUCCESS
from worlds.pcb.world import PcbWorld

# A SOIC well away from the board's holes and fiducials (dark blobs the body finder would take), and
# an LED the job leaves alone.
SOIC = ("ref,x_mm,y_mm,size_x_mm,size_y_mm,rotation_deg,package,remove\n"
        "U2,25,35,4.9,3.9,0,SOIC-8,yes\nLED1,90,60,2.0,1.25,0,LED0805,no\n")
ABOVE = ('<NextComponent name="next"/>'
         '<MoveAbove name="above" target="{target}" point="camera" height_mm="280" surface_z="{nominal_z}"/>')
ALIGN = ('<IBVSAlign name="align" target="{target}" size="{size}" surface_z="{nominal_z}" search_mm="{search_mm}" '
         'max_iterations="{max_iterations}" tracker="template" x="{x}" y="{y}"/>')
DEPTH = '<LaserDepth name="depth" nominal_z="{check_z}" surface_z="{surface_z}" depth_mm="{depth_mm}"/>'
DEFAULTS = {"search_mm": 10.0, "max_iterations": 40, "check_z": 20.0}


def servo_station(make_station: Callable[..., PcbStation], *, replace: dict[str, str] | None = None,
                  **values: object) -> PcbStation:
    return make_station(xml=tree_xml(f"<Sequence>{ABOVE}{ALIGN}</Sequence>"), board=SOIC, replace=replace,
                        blackboard={**DEFAULTS, **values})


def failed_with(pcb: PcbStation, node: str, code: str, result: object) -> str:
    reason = pcb.node(node).failure_reason
    assert result is FAILURE, f"{node} did not fail ({result})"
    assert reason.startswith(f"{code}:"), reason
    assert pcb.blackboard.get("failure")["code"] == code
    return reason


# -- visual servoing ------------------------------------------------------------------------------

def test_alignment_succeeds_on_the_same_setup(make_station: Callable[..., PcbStation]) -> None:
    """The control case of the failures below: nothing injected, the servo converges."""
    pcb = servo_station(make_station, x=0.0, y=0.0)
    assert pcb.run(max_s=60.0) is SUCCESS
    tx, ty = pcb.world.sim_component_xy("U2")
    assert abs(pcb.blackboard.get("x") - tx) < 0.2 and abs(pcb.blackboard.get("y") - ty) < 0.2


def test_component_not_there(make_station: Callable[..., PcbStation]) -> None:
    pcb = servo_station(make_station)
    pcb.world.texture.remove_component("U2")           # someone took it off already
    reason = failed_with(pcb, "align", "not_found", pcb.run(max_s=60.0))
    assert "no component body" in reason


def test_lost_track(make_station: Callable[..., PcbStation]) -> None:
    pcb = servo_station(make_station)
    # Once the tracker has locked on, the light goes out: the frames show only sensor noise.
    pcb.run(until=lambda p: p.node("align").status is RUNNING, max_s=60.0)
    pcb.world.set_exposure(0.02)
    reason = failed_with(pcb, "align", "lost_track", pcb.run(max_s=60.0))
    assert "lost the target" in reason


def test_diverges_with_the_camera_mounted_the_other_way(make_station: Callable[..., PcbStation]) -> None:
    """The station believes the camera turned half a turn from how it is: every step goes the wrong way."""
    pcb = servo_station(make_station, replace={"camera_mount_yaw_deg = 0.0": "camera_mount_yaw_deg = 180.0"},
                        search_mm=25.0)
    reason = failed_with(pcb, "align", "diverged", pcb.run(max_s=60.0))
    assert "grew" in reason


def test_too_many_iterations(make_station: Callable[..., PcbStation]) -> None:
    pcb = servo_station(make_station, max_iterations=2)
    reason = failed_with(pcb, "align", "max_iterations", pcb.run(max_s=60.0))
    assert "after 2 iterations" in reason


# -- laser depth ----------------------------------------------------------------------------------

def depth_station(make_station: Callable[..., PcbStation], **values: object) -> PcbStation:
    return make_station(xml=tree_xml(f"<Sequence>{ABOVE}{DEPTH}</Sequence>"), board=SOIC,
                        blackboard={**DEFAULTS, **values})


def shifted(world: PcbWorld, which: int, across_mm: float) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    rays = list(world.laser_rays)
    exit_point, direction = rays[which]
    rays[which] = (exit_point + np.array([0.0, across_mm, 0.0]), direction)
    return tuple(rays)


def test_depth_succeeds_on_the_same_setup(make_station: Callable[..., PcbStation]) -> None:
    pcb = depth_station(make_station)
    assert pcb.run(max_s=60.0) is SUCCESS
    assert abs(pcb.blackboard.get("surface_z") - pcb.world.config.board_z_mm) < 0.2
    assert not pcb.world.lasers_on


@pytest.mark.parametrize(("fault", "code", "words"), [
    ("dead", "no_spot", "no laser spot"),
    ("one dead", "one_spot", "only one laser spot"),
    ("knocked", "implausible", "not where the lasers can put them"),
])
def test_laser_faults(make_station: Callable[..., PcbStation], fault: str, code: str, words: str) -> None:
    pcb = depth_station(make_station)
    world = pcb.world
    if fault == "dead":
        world.laser_rays = ()                           # both diodes dead
    elif fault == "one dead":
        world.laser_rays = world.laser_rays[:1]
    else:
        world.laser_rays = shifted(world, 1, 15.0)     # a diode knocked 15 mm out of its mount
    reason = failed_with(pcb, "depth", code, pcb.run(max_s=60.0))
    assert words in reason
    assert not world.lasers_on                         # switched off on the way out


def test_board_far_from_where_it_should_be(make_station: Callable[..., PcbStation]) -> None:
    pcb = depth_station(make_station, check_z=45.0)    # the station expects the board 25 mm higher
    reason = failed_with(pcb, "depth", "implausible", pcb.run(max_s=60.0))
    assert "from where it should be" in reason


# -- in the station's tree ------------------------------------------------------------------------

def test_failures_become_part_records_and_the_station_goes_on(make_station: Callable[..., PcbStation]) -> None:
    pcb = make_station(board=SMALL_BOARD)
    pcb.world.laser_rays = ()
    result = pcb.run(max_s=200.0)
    assert result is SUCCESS                            # every component visited, then parked
    parts = pcb.records.parts(run_id=pcb.records.run_id)
    assert [p.data["ref"] for p in parts] == ["R1", "U2"]
    for part in parts:
        assert part.status == "done" and part.verdict == "failed" and part.reasons == ["no_spot"]
        assert part.destination == f"board:{part.data['ref']}"
        assert part.data["failure"]["step"] == "laser depth"
        assert part.located is not None and abs(part.located["x_mm"] - pcb.world.sim_component_xy(
            part.data["ref"])[0]) < 0.2              # the alignment before it was kept
        steps = [s["step"] for s in pcb.records.steps(part.id)]
        assert steps == ["started", "aligned", "done"]
    assert all(c.state == "on_board" for c in pcb.world.components.values())
    assert not pcb.world.hot_air_on and not pcb.world.lasers_on
    json.dumps([p.to_json() for p in parts])            # records are plain JSON


def test_a_halt_in_the_middle_of_a_move_stops_the_arm(make_station: Callable[..., PcbStation]) -> None:
    """Halted 0.4 s into a move of more than a second, the arm brakes where it is: it does not go on."""
    pcb = make_station(xml=tree_xml(f'<Sequence><NextComponent name="next"/><Timeout msec="400">'
                                    f'{ABOVE.split("/>", 1)[1]}</Timeout></Sequence>'), board=SOIC)
    start = pcb.world.tool_pose()
    assert pcb.run(max_s=10.0) is FAILURE
    halted = pcb.world.tool_pose()
    assert halted.distance_to(start) > 20.0             # it was well on its way ...
    for _ in range(100):                                # ... and two seconds later it has braked, not gone on
        pcb.station.step_world()                        # (the world alone: ticked again, the tree would
        pcb.station.advance()                           # take the component it left open up again)
    assert pcb.world.tool_pose().distance_to(halted) < 15.0
    assert pcb.world.robot is not None and not pcb.world.robot.state().moving

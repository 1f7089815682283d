"""Faults on the simulated QC cell: a dropped part, a protective stop mid-move, a full storage, a part the
camera cannot find, a camera that gives no frame; and resuming a cycle with a part already held."""

from __future__ import annotations

from pathlib import Path

from qc_kit import Cell, all_done, mid_move, open_cell

from cell.tree.status import FAILURE, RUNNING
from worlds.qc.places import DROPPED, GRIPPER, REJECT_BIN


def coast(cell: Cell, seconds: float) -> None:
    """Let the world run on (the robot brakes to a stop) without ticking the tree again."""
    for _ in range(int(seconds * cell.station.config.tick_hz)):
        cell.station.advance()
        cell.station.step_world()


def codes(cell: Cell) -> list[str]:
    return [a.code for a in cell.alarms()]


def test_a_part_dropped_while_carried_stops_the_robot_and_is_reported(tmp_path: Path) -> None:
    cell = open_cell(tmp_path, parts=2)
    cell.world.sim_next_part("bracket", good=True)
    cell.run(lambda c: mid_move(c, "over the backlight"), max_sim_s=60)
    robot = cell.world.robot
    assert robot is not None
    at_drop = robot.tcp_pose()
    part_id = cell.blackboard("part_id")
    dropped = cell.world.sim_drop()
    assert cell.run(lambda c: False, max_sim_s=5) is FAILURE
    assert "part_dropped" in codes(cell)
    alarm = next(a for a in cell.alarms() if a.code == "part_dropped")
    assert alarm.alarm_class == "abort" and "carry to the measuring section" in alarm.reason
    coast(cell, 2.0)
    assert not robot.state().moving
    # Stopped within a short braking distance of where the part was lost, far from the backlight.
    assert robot.tcp_pose().distance_to(at_drop) < 60.0 and robot.tcp_pose().distance_to(
        cell.world.robot.kinematics.forward(cell.station.config.table("joints").get_floats("measure"))) > 50.0
    part = cell.world.sim_part(dropped or "")
    assert part.place == DROPPED and part.lying is not None
    x, y = part.lying.centroid_mm()
    assert abs(x - at_drop.x) < 1.0 and abs(y - at_drop.y) < 1.0
    # The record keeps the last known place; the run ends with it interrupted, not finished.
    record = next(p for p in cell.parts() if p.id == part_id)
    assert (record.status, record.last_step, record.location) == ("in_progress", "dropped", DROPPED)
    interrupted = cell.finish()
    assert [(p.id, p.location) for p in interrupted] == [(part_id, DROPPED)]
    assert cell.world.audit(cell.parts())["lost"] == 0
    assert cell.problems == []


def test_a_protective_stop_mid_move_keeps_the_part_held_and_the_cycle_resumes(tmp_path: Path) -> None:
    cell = open_cell(tmp_path, parts=1)
    cell.world.sim_next_part("plate", good=True)
    cell.run(lambda c: mid_move(c, "over the backlight"), max_sim_s=60)
    part_id = cell.blackboard("part_id")
    cell.world.sim_protective_stop("the operator walked into the cell")
    assert cell.run(lambda c: False, max_sim_s=5) is FAILURE
    assert "protective_stop" in codes(cell) and "part_dropped" not in codes(cell)
    coast(cell, 2.0)
    robot = cell.world.robot
    assert robot is not None and not robot.state().moving and robot.state().protective_stop
    # The vacuum stays on and the part stays in the gripper.
    assert robot.read("tool_out0") and robot.read("tool_in0")
    assert [p.place for p in cell.world.places.made()] == [GRIPPER]
    assert cell.step_of(part_id) == "picked"
    # The operator clears the stop; the tree starts again from the top, finds the part held and goes on.
    robot.sim_unlock_protective_stop()
    cell.station.alarms.clear()
    assert cell.run(all_done, max_sim_s=60) is RUNNING
    (record,) = cell.done()
    assert record.id == part_id and record.verdict == "accept" and record.destination == "storage:0"
    assert cell.problems == []
    cell.finish()


def test_a_full_storage_holds_the_station_with_the_part_in_the_gripper(tmp_path: Path) -> None:
    cell = open_cell(tmp_path, parts=1)
    cell.world.sim_storage_full()          # a pallet left full, and no operator to swap it
    cell.world.sim_next_part("disc", good=True)
    assert cell.run(lambda c: False, max_sim_s=120) is FAILURE
    (alarm,) = cell.alarms()
    assert (alarm.code, alarm.alarm_class) == ("storage_full", "hold")
    assert "digital_in1" in alarm.reason and "stays in the gripper" in alarm.reason
    robot = cell.world.robot
    assert robot is not None and robot.read("tool_out0") and robot.read("tool_in0") and not robot.state().moving
    assert [p.place for p in cell.world.places.made()] == [GRIPPER]
    record = cell.parts()[0]
    assert (record.status, record.last_step) == ("in_progress", "measured")
    # The operator swaps the pallet; the held part, resumed, goes to the first slot of the new one.
    cell.world.sim_operator_back()
    coast(cell, 6.0)
    cell.station.alarms.clear()
    cell.run(all_done, max_sim_s=60)
    (record,) = cell.done()
    assert record.destination == "storage:0" and cell.world.pallets_swapped == 1
    assert cell.problems == []
    cell.finish()


def test_a_part_the_camera_cannot_see_fails_the_locate_with_the_reason(tmp_path: Path) -> None:
    cell = open_cell(tmp_path, parts=1)
    cell.world.sim_next_part("bracket", good=True, x_mm=430.0, y_mm=-620.0)   # off the camera's view
    assert cell.run(lambda c: False, max_sim_s=60) is FAILURE
    (alarm,) = cell.alarms()
    assert alarm.code == "vision" and alarm.alarm_class == "hold"
    assert "no part in the flange camera's view (3 photos)" in alarm.reason
    assert cell.world.cameras["flange_camera"].grabs == 3
    # Nothing was picked and no record begun: the part still waits in the feeder.
    assert [p.place for p in cell.world.places.made()] == ["feeder"] and cell.parts() == []
    cell.finish()


def test_a_camera_without_frames_is_retried_then_reported(tmp_path: Path) -> None:
    cell = open_cell(tmp_path, parts=2)
    cell.world.sim_no_frame("flange_camera", 2)       # two grabs come back empty, the third works
    cell.run(lambda c: len(c.done()) == 1, max_sim_s=60)
    assert cell.alarms() == [] and cell.world.cameras["flange_camera"].grabs == 3
    cell.world.sim_no_frame("fixed_camera", 3)        # three in a row: no measurement at all
    assert cell.run(lambda c: False, max_sim_s=60) is FAILURE
    (alarm,) = cell.alarms()
    assert alarm.code == "vision" and "fixed_camera: no frame within 1 s (3 attempts)" in alarm.reason
    assert [p.place for p in cell.world.places.made()][-1] == GRIPPER
    cell.finish()


def test_a_part_found_in_the_gripper_without_a_record_gets_one(tmp_path: Path) -> None:
    cell = open_cell(tmp_path, parts=1)
    cell.world.sim_next_part("bracket", "hole_extra")
    cell.run(lambda c: mid_move(c, "over the backlight"), max_sim_s=60)
    old = cell.blackboard("part_id")
    # As after a restart: the tree starts from the top with a part held and nothing on the blackboard.
    cell.station.tree.halt()  # type: ignore[union-attr]
    coast(cell, 1.0)                     # the halted move brakes to a stop
    cell.station.tree.blackboard.unset("part_id")  # type: ignore[union-attr]
    cell.run(lambda c: len(c.done()) == 1, max_sim_s=60)
    (record,) = cell.done()
    assert record.id != old and record.destination == REJECT_BIN and record.reasons == ["hole_extra"]
    assert cell.records.steps(record.id)[0]["step"] == "found_in_gripper"
    assert [p.id for p in cell.finish()] == [old]

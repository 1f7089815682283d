"""The QC station's normal cycle on its simulated cell: wait, locate, pick, carry, measure, route,
place, record, home; the world's truth agrees with the records; the same seed gives the same run."""

from __future__ import annotations

from pathlib import Path

import pytest
from qc_kit import all_done, open_cell

from cell.tree.status import RUNNING
from worlds.qc.places import REJECT_BIN, STORAGE_PREFIX


def test_good_parts_of_every_type_go_to_storage_in_slot_order(tmp_path: Path) -> None:
    cell = open_cell(tmp_path, parts=4)
    for name in ("bracket", "plate", "disc", "l_part"):
        cell.world.sim_next_part(name, good=True)
    events: list[tuple[str, dict]] = []
    cell.station.telemetry.subscribe(lambda topic, payload: events.append((topic, payload)))
    assert cell.run(all_done, max_sim_s=120) is RUNNING
    done = cell.done()
    assert [p.part_type for p in done] == ["bracket", "plate", "disc", "l_part"]
    assert [p.verdict for p in done] == ["accept"] * 4
    assert [p.destination for p in done] == ["storage:0", "storage:1", "storage:2", "storage:3"]
    assert cell.blackboard("slots_used") == 4
    # The world agrees: each part lies in the slot its record names, and is truly good.
    slots = cell.world.places.slots
    for k, record in enumerate(done):
        assert len(slots[k]) == 1 and slots[k][0].made is not None and slots[k][0].made.good
        assert record.located["part"] == record.part_type and 0.9 < record.located["score"] <= 1.0
        assert abs(record.measurement["width_mm"] - slots[k][0].geometry.extents()[0]) < 0.1
        steps = [s["step"] for s in cell.records.steps(record.id)]
        assert steps == ["seen", "located", "picked", "measured", "routed", "done"]
    assert cell.problems == []
    assert cell.alarms() == []
    assert cell.world.audit(cell.parts()) == {"lost": 0, "disagreements": []}
    # Telemetry for the recorder and the operator page: frames with overlays, measurements, part moves.
    frames = [p for t, p in events if t == "frame"]
    assert {p["camera"] for p in frames} == {"flange_camera", "fixed_camera"} and len(frames) == 8
    assert all(any(o.kind == "contour" for o in p["overlays"]) for p in frames)
    measured = [p for t, p in events if t == "measurement"]
    assert [m["verdict"] for m in measured] == ["accept"] * 4 and all(m["part_id"] for m in measured)
    assert [p["location"] for t, p in events if t == "part" and p["step"] == "done"] == \
        ["storage:0", "storage:1", "storage:2", "storage:3"]
    # The last part was let go: the vacuum is off and the robot is on its way back to ready.
    robot = cell.world.robot
    assert robot is not None and not robot.read("tool_out0") and cell.world.places.gripper == []
    cell.finish()


def test_a_held_part_follows_the_tool_and_lands_where_it_is_put(tmp_path: Path) -> None:
    cell = open_cell(tmp_path, parts=1)
    cell.world.sim_next_part("bracket", good=True, x_mm=440.0, y_mm=-300.0, angle_deg=30.0)
    cell.run(lambda c: c.world.cup is not None and c.world.cup.held_part is not None and
             c.world.robot is not None and c.world.robot.tcp_pose().z > 50.0, max_sim_s=60)
    part = cell.world.places.gripper[0]
    tool = cell.world.robot.tcp_pose()  # type: ignore[union-attr]
    placed = cell.world.held_placement(part)
    assert placed is not None
    # The cup holds the part at its grip point (the centroid for a bracket), within a millimetre.
    cx, cy = placed.centroid_mm()
    assert abs(cx - tool.x) < 1.0 and abs(cy - tool.y) < 1.0
    cell.run(all_done, max_sim_s=60)
    slot = cell.world.places.slots[0][0]
    assert slot is part and slot.lying is not None
    sx, sy = slot.lying.centroid_mm()
    assert abs(sx - 400.0) < 1.0 and abs(sy - 150.0) < 1.0
    cell.finish()


def _run_summary(tmp_path: Path, seed: int) -> tuple:
    cell = open_cell(tmp_path / f"run{len(list(tmp_path.iterdir()))}", seed=seed, parts=5, defect_rate=0.5)
    cell.run(all_done, max_sim_s=200)
    records = [(p.part_type, p.verdict, tuple(p.reasons or ()), p.destination, p.finished_station)
               for p in cell.done()]
    out = (records, cell.world.where(), cell.station.tick_count)
    cell.finish()
    return out


def test_the_same_seed_gives_the_same_run_and_another_seed_another(tmp_path: Path) -> None:
    first = _run_summary(tmp_path, seed=11)
    again = _run_summary(tmp_path, seed=11)
    other = _run_summary(tmp_path, seed=12)
    assert first == again
    assert first[0] != other[0]
    assert len(first[0]) == 5 and all(r[1] in ("accept", "reject") for r in first[0])
    assert all(place == REJECT_BIN or place.startswith(STORAGE_PREFIX) for place in first[1].values())


@pytest.mark.parametrize("seed", [21])
def test_the_audit_notices_records_that_disagree_with_the_truth(tmp_path: Path, seed: int) -> None:
    cell = open_cell(tmp_path, seed=seed, parts=2)
    cell.world.sim_next_part("plate", good=True)
    cell.world.sim_next_part("bracket", "hole_missing")
    cell.run(all_done, max_sim_s=100)
    records = [p.to_json() for p in cell.parts()]
    assert cell.world.score_records(records) == {"lost": 0, "disagreements": 0}
    wrong = [dict(r) for r in records]
    wrong[0]["verdict"] = "reject"                      # a good part said to be rejected
    wrong[1]["reasons"] = ["width_out_of_tolerance"]    # the wrong reason
    wrong[1]["part_type"] = "disc"                      # the wrong type
    found = cell.world.audit(wrong)["disagreements"]
    assert len(found) == 4, found
    assert any("verdict reject" in d and "within every tolerance" in d for d in found)
    assert any("a rejected part was put in storage:0" in d for d in found)
    assert any("reasons" in d and "hole_missing" in d for d in found)
    assert any("recorded as disc" in d for d in found)
    # A record pointing at a place no part went to, and a part with no record, are both noticed.
    moved = [dict(records[0], destination="storage:7"), records[1]]
    found = cell.world.audit(moved)["disagreements"]
    assert any("storage:7, but no part arrived" in d for d in found)
    assert any("with no finished record" in d for d in found)
    cell.finish()


def test_a_full_pallet_is_swapped_by_the_operator_and_filling_starts_again(tmp_path: Path) -> None:
    cell = open_cell(tmp_path, seed=3, parts=13, defect_rate=0.0)
    cell.run(all_done, max_sim_s=400)
    done = cell.done()
    assert [p.destination for p in done] == [f"storage:{k}" for k in range(12)] + ["storage:0"]
    assert cell.world.pallets_swapped == 1 and cell.blackboard("slots_used") == 1
    assert len(cell.world.places.shipped) == 12 and len(cell.world.places.slots[0]) == 1
    assert cell.alarms() == [] and cell.problems == []
    assert cell.world.audit(cell.parts()) == {"lost": 0, "disagreements": []}
    cell.finish()

"""The shipped tree after a halt (the daemon's Hold, Stop or Suspend halts the main tree; Unhold, Start
or Unsuspend tick it again from its root): with the board still on the fixture and its job part
done, the station carries on with it, from what each component's part record and the nozzle's
vacuum switch say, never heating or lifting anything twice by mistake."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from pcb_station_kit import PcbStation

from cell.records import PartRecord
from cell.tree.status import RUNNING, SUCCESS
from skills.pcb.resume import AFRESH, AFTER_DROP, AFTER_LIFT, resumption

# Two short jobs (about 8 s of hot air each) and a part that stays on the board.
BOARD = ("ref,x_mm,y_mm,size_x_mm,size_y_mm,rotation_deg,package,remove\n"
         "Q1,48,22,2.9,1.3,0,SOT-23,yes\n"
         "R2,22,20,2,1.25,90,0805,no\n"
         "R3,46,56,1.6,0.8,0,0603,yes\n")
TICK_S = 0.02      # [station] tick_hz = 50


def hold(pcb: PcbStation, seconds: float) -> None:
    """What Hold does to the main tree: halted at once; then the world goes on while nothing ticks."""
    assert pcb.station.tree is not None
    pcb.station.tree.halt()
    for _ in range(round(seconds / TICK_S)):
        pcb.station.step_world()
        pcb.station.advance()
        assert not pcb.world.hot_air_on, "the hot air blows while the station is held"


def records(pcb: PcbStation) -> list[PartRecord]:
    return pcb.records.parts()


def fates(pcb: PcbStation) -> list[tuple[str, str, str | None]]:
    return [(p.data["ref"], p.status, p.verdict) for p in records(pcb)]


def steps(pcb: PcbStation, part: PartRecord) -> list[str]:
    return [s["step"] for s in pcb.records.steps(part.id)]


def desoldering(pcb: PcbStation) -> bool:
    return pcb.node("desolder and lift").status is RUNNING


def finish(pcb: PcbStation) -> None:
    assert pcb.run(max_s=120.0) is SUCCESS
    assert not pcb.world.hot_air_on and not pcb.world.vacuum_on
    score = pcb.world.score_records([p.to_json() for p in records(pcb)])
    assert score["components_removed"] == 2 and score["verdict_mismatches"] == []
    assert score["removed_outside_job"] == []
    for ref in ("Q1", "R3"):
        assert score["components"][ref]["overheat_s"] == 0.0, ref


def test_a_hold_mid_desoldering_redoes_the_component_under_a_new_record(
        make_station: Callable[..., PcbStation]) -> None:
    pcb = make_station(board=BOARD)
    pcb.run(until=lambda p: desoldering(p) and p.world.components["Q1"].joints.temperature_c > 150.0, max_s=60.0)
    assert pcb.world.hot_air_on
    hold(pcb, 2.0)
    cooled = pcb.world.components["Q1"].joints.temperature_c
    # Unhold: the same board is on the fixture, so the tree does not wait for it to be emptied.
    pcb.tick()
    assert pcb.node("wait until the fixture is empty").status is not RUNNING
    finish(pcb)
    assert fates(pcb) == [("Q1", "interrupted", None), ("Q1", "done", "removed"), ("R3", "done", "removed")]
    cut_short, redo, _ = records(pcb)
    assert steps(pcb, cut_short) == ["started", "aligned", "measured", "interrupted"]
    assert cut_short.location == "board:Q1"
    # The redo says what it redoes, and starts from the alignment (the part may have moved while molten).
    first = pcb.records.steps(redo.id)[0]
    assert first["data"]["retry_of"] == cut_short.id
    assert steps(pcb, redo) == ["started", "aligned", "measured", "lifted", "dropped", "done"]
    assert redo.located is not None and redo.measurement is not None
    # Its joints had cooled below the melting point: the redo heated them again from the preheat.
    assert cooled < 217.0 <= pcb.world.components["Q1"].joints.peak_c


@pytest.mark.parametrize("when", ["lifting", "to the scrap bin", "verifying"])
def test_a_hold_after_the_part_came_off_goes_on_with_the_same_record(
        make_station: Callable[..., PcbStation], when: str) -> None:
    pcb = make_station(board=BOARD)
    until = {
        # Lifting: the part has left its pads on the nozzle, the lift not finished, the record not written yet.
        "lifting": lambda p: desoldering(p) and p.world.carried() == "Q1",
        "to the scrap bin": lambda p: p.node("over the scrap bin").status is RUNNING,
        "verifying": lambda p: p.node("camera above its place").status is RUNNING,
    }[when]
    pcb.run(until=until, max_s=60.0)
    on_nozzle = pcb.world.carried() == "Q1"
    hold(pcb, 3.0)
    assert (pcb.world.carried() == "Q1") == on_nozzle, "the vacuum let go of the part during the hold"
    finish(pcb)
    assert fates(pcb) == [("Q1", "done", "removed"), ("R3", "done", "removed")]
    q1 = records(pcb)[0]
    assert steps(pcb, q1) == ["started", "aligned", "measured", "lifted", "dropped", "done"]
    assert pcb.world.components["Q1"].joints.peak_c < 300.0


def test_a_part_lost_from_the_nozzle_during_the_hold_is_recorded_as_lost(
        make_station: Callable[..., PcbStation]) -> None:
    pcb = make_station(board=BOARD)
    pcb.run(until=lambda p: p.node("over the scrap bin").status is RUNNING, max_s=60.0)
    assert pcb.station.tree is not None
    pcb.station.tree.halt()
    pcb.world.set_vacuum(False)              # the air supply failed while held: the part fell
    hold(pcb, 1.0)
    assert pcb.run(max_s=120.0) is SUCCESS
    assert fates(pcb) == [("Q1", "done", "failed"), ("R3", "done", "removed")]
    lost = records(pcb)[0]
    assert lost.reasons == ["lost"] and lost.destination == "unknown"
    assert "not on the nozzle" in lost.data["failure"]["reason"]


def test_a_halt_before_the_lift_lets_go_of_the_part_still_on_its_pads(
        make_station: Callable[..., PcbStation]) -> None:
    """The nozzle has sealed on the part and the lift has not moved it yet: the vacuum is released, so the
    redo's first move cannot drag a part whose joints are freezing again."""
    pcb = make_station(board=BOARD)
    desolder = pcb.node("desolder and lift")
    pcb.run(until=lambda p: desoldering(p) and p.world.part_detected() and p.world.carried() is None, max_s=60.0)
    assert desolder.stage in ("vacuum on", "hot air off", "lift"), desolder.stage
    hold(pcb, 2.0)
    assert not pcb.world.vacuum_on and pcb.world.components["Q1"].state == "on_board"
    finish(pcb)
    assert fates(pcb) == [("Q1", "interrupted", None), ("Q1", "done", "removed"), ("R3", "done", "removed")]


def test_a_finished_board_is_not_worked_again(make_station: Callable[..., PcbStation]) -> None:
    pcb = make_station(board=BOARD)
    finish(pcb)
    # The daemon's Reset and Start after Complete run the tree again: it waits for the next board.
    for _ in range(5):
        pcb.tick()
    assert pcb.node("wait until the fixture is empty").status is RUNNING
    assert len(records(pcb)) == 2


def test_a_hold_while_parking_at_the_end_completes_the_job(make_station: Callable[..., PcbStation]) -> None:
    pcb = make_station(board=BOARD)
    pcb.run(until=lambda p: p.node("park again").status is RUNNING, max_s=120.0)
    hold(pcb, 1.0)
    finish(pcb)
    assert fates(pcb) == [("Q1", "done", "removed"), ("R3", "done", "removed")]


@pytest.mark.parametrize(("last_step", "on_nozzle", "after", "lifted_in_halt"), [
    ("started", False, AFRESH, False),
    ("aligned", False, AFRESH, False),
    ("measured", False, AFRESH, False),        # halted while heating, or sealed and let go of
    ("measured", True, AFTER_LIFT, True),      # halted in the lift, the part off its pads
    ("lifted", True, AFTER_LIFT, False),
    ("lifted", False, AFTER_LIFT, False),      # PartOnNozzle then says it is lost
    ("dropped", False, AFTER_DROP, False),
    ("started", True, AFRESH, False),          # nothing before the measurement can hold a part
])
def test_where_a_halted_component_goes_on(last_step: str, on_nozzle: bool, after: str, lifted_in_halt: bool) -> None:
    how = resumption(last_step, on_nozzle)
    assert (how.after, how.lifted_in_halt, how.redo) == (after, lifted_in_halt, after == AFRESH)

"""The PackML lifecycle against a transition table written out here from the standard.

`STANDARD` is copied by hand from OPC 30050 v1.01 (the PackML nodeset's transition types, with the
ISA-TR88.00.02 nesting: Abort from everything inside Cleared, Stop from everything inside Running),
not generated from `cell.lifecycle`, so a wrong entry in the implementation shows up as a mismatch.
"""

from __future__ import annotations

import contextlib
from collections import deque

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cell.clock import SimClock
from cell.lifecycle import (
    SC,
    Command,
    CommandRefused,
    PackMLState,
    StateChange,
    StationLifecycle,
    UnitMode,
)

# state -> {event: next state}; events are the command names plus "SC".
STANDARD: dict[str, dict[str, str]] = {
    "Stopped": {"Reset": "Resetting", "Abort": "Aborting"},
    "Resetting": {"SC": "Idle", "Stop": "Stopping", "Abort": "Aborting"},
    "Idle": {"Start": "Starting", "Stop": "Stopping", "Abort": "Aborting"},
    "Starting": {"SC": "Execute", "Hold": "Holding", "Stop": "Stopping", "Abort": "Aborting"},
    "Execute": {"SC": "Completing", "Hold": "Holding", "Suspend": "Suspending", "Stop": "Stopping",
                "Abort": "Aborting"},
    "Completing": {"SC": "Complete", "Stop": "Stopping", "Abort": "Aborting"},
    "Complete": {"Reset": "Resetting", "Stop": "Stopping", "Abort": "Aborting"},
    "Holding": {"SC": "Held", "Stop": "Stopping", "Abort": "Aborting"},
    "Held": {"Unhold": "Unholding", "Stop": "Stopping", "Abort": "Aborting"},
    "Unholding": {"SC": "Execute", "Hold": "Holding", "Stop": "Stopping", "Abort": "Aborting"},
    "Suspending": {"SC": "Suspended", "Hold": "Holding", "Stop": "Stopping", "Abort": "Aborting"},
    "Suspended": {"Unsuspend": "Unsuspending", "Hold": "Holding", "Stop": "Stopping", "Abort": "Aborting"},
    "Unsuspending": {"SC": "Execute", "Hold": "Holding", "Stop": "Stopping", "Abort": "Aborting"},
    "Stopping": {"SC": "Stopped", "Abort": "Aborting"},
    "Aborting": {"SC": "Aborted"},
    "Aborted": {"Clear": "Clearing"},
    "Clearing": {"SC": "Stopped", "Abort": "Aborting"},
}

# PackTags StateCurrent numbers (OPC 30050 StateNumber), written out from the standard.
PACKTAGS = {"Clearing": 1, "Stopped": 2, "Starting": 3, "Idle": 4, "Suspended": 5, "Execute": 6,
            "Stopping": 7, "Aborting": 8, "Aborted": 9, "Holding": 10, "Held": 11, "Unholding": 12,
            "Suspending": 13, "Unsuspending": 14, "Resetting": 15, "Completing": 16, "Complete": 17}

COMMAND_ORDER = ["Reset", "Start", "Stop", "Hold", "Unhold", "Suspend", "Unsuspend", "Abort", "Clear"]
EVENTS = [*COMMAND_ORDER, "SC"]
ACTING = {"Starting", "Stopping", "Aborting", "Holding", "Unholding", "Suspending", "Unsuspending",
          "Resetting", "Clearing", "Completing"}


def _paths() -> dict[str, list[str]]:
    """Shortest event sequence from Stopped to every state, found in the standard's table."""
    paths = {"Stopped": []}
    queue = deque(["Stopped"])
    while queue:
        state = queue.popleft()
        for event, nxt in STANDARD[state].items():
            if nxt not in paths:
                paths[nxt] = [*paths[state], event]
                queue.append(nxt)
    return paths


PATHS = _paths()


def _fire(life: StationLifecycle, event: str) -> StateChange:
    return life.state_complete() if event == SC else life.command(event)


def _lifecycle_in(state: str) -> tuple[StationLifecycle, SimClock]:
    clock = SimClock(step_s=0.5)
    life = StationLifecycle(clock)
    for event in PATHS[state]:
        _fire(life, event)
    assert life.state.name == state
    return life, clock


def test_standard_table_covers_every_state() -> None:
    assert set(STANDARD) == {s.name for s in PackMLState} == set(PATHS)
    assert {s.name: s.value for s in PackMLState} == PACKTAGS


@pytest.mark.parametrize(("state", "event"), [(s, e) for s in STANDARD for e in STANDARD[s]])
def test_allowed_event_leads_where_the_standard_says(state: str, event: str) -> None:
    life, clock = _lifecycle_in(state)
    seen: list[StateChange] = []
    life.subscribe(seen.append)
    clock.advance()
    change = _fire(life, event)
    assert life.state.name == STANDARD[state][event]
    assert life.state_number == PACKTAGS[STANDARD[state][event]]
    assert seen == [change]
    assert (change.old.name, change.new.name, change.command, change.time) == (
        state, STANDARD[state][event], event, clock.now())
    assert life.history()[-1] == change


@pytest.mark.parametrize(("state", "event"),
                         [(s, e) for s in STANDARD for e in EVENTS if e not in STANDARD[s]])
def test_refused_event_names_the_allowed_commands(state: str, event: str) -> None:
    life, _ = _lifecycle_in(state)
    seen: list[StateChange] = []
    life.subscribe(seen.append)
    history = life.history()
    allowed = [c for c in COMMAND_ORDER if c in STANDARD[state]]
    with pytest.raises(CommandRefused) as info:
        _fire(life, event)
    refusal = info.value
    assert life.state.name == state and seen == [] and life.history() == history
    assert refusal.command == event and refusal.state is not None and refusal.state.name == state
    assert list(refusal.allowed) == allowed
    if allowed:
        expected = f"{event} is not allowed in {state}: allowed are {', '.join(allowed)}"
    else:
        expected = f"{event} is not allowed in {state}: no command is allowed until {state} completes"
    if event == SC:
        expected += f" ({state} has no work to complete)"
    assert refusal.reason == str(refusal) == expected


def test_the_example_reason_of_the_brief() -> None:
    life, _ = _lifecycle_in("Idle")
    with pytest.raises(CommandRefused) as info:
        life.command(Command.Hold)
    assert str(info.value) == "Hold is not allowed in Idle: allowed are Start, Stop, Abort"


def test_generated_table_equals_the_standard() -> None:
    generated: dict[str, dict[str, str]] = {}
    for state in STANDARD:
        generated[state] = {}
        for event in EVENTS:
            life, _ = _lifecycle_in(state)
            with contextlib.suppress(CommandRefused):
                generated[state][event] = _fire(life, event).new.name
        life, _ = _lifecycle_in(state)
        assert [c.name for c in life.allowed_commands()] == [c for c in COMMAND_ORDER if c in STANDARD[state]]
    assert generated == STANDARD


def test_sc_only_from_acting_states_and_execute() -> None:
    assert {s for s in STANDARD if "SC" in STANDARD[s]} == ACTING | {"Execute"}
    for state in STANDARD:
        life, _ = _lifecycle_in(state)
        assert life.acting == (state in ACTING | {"Execute"})


def test_stop_and_abort_sources_follow_the_standard() -> None:
    no_stop = {"Stopped", "Stopping", "Aborting", "Aborted", "Clearing"}
    assert {s for s in STANDARD if "Stop" not in STANDARD[s]} == no_stop
    assert {s for s in STANDARD if "Abort" not in STANDARD[s]} == {"Aborting", "Aborted"}


def test_listeners_are_called_in_order_with_the_clock_time() -> None:
    clock = SimClock(step_s=0.25)
    life = StationLifecycle(clock)
    calls: list[tuple[str, StateChange]] = []
    life.subscribe(lambda c: calls.append(("daemon", c)))
    unsubscribe = life.subscribe(lambda c: calls.append(("recorder", c)))
    clock.advance(4)
    life.command("reset", cause="operator")
    clock.advance()
    life.state_complete()
    assert [(who, c.old.name, c.new.name, c.command, c.time, c.cause) for who, c in calls] == [
        ("daemon", "Stopped", "Resetting", "Reset", 1.0, "operator"),
        ("recorder", "Stopped", "Resetting", "Reset", 1.0, "operator"),
        ("daemon", "Resetting", "Idle", "SC", 1.25, ""),
        ("recorder", "Resetting", "Idle", "SC", 1.25, ""),
    ]
    assert life.entered_at == 1.25
    unsubscribe()
    life.command(Command.Start)
    assert [who for who, _ in calls[4:]] == ["daemon"]


def test_a_failing_listener_does_not_starve_the_others() -> None:
    life = StationLifecycle(SimClock())
    later: list[StateChange] = []

    def broken(_: StateChange) -> None:
        raise ValueError("recorder disk full")

    life.subscribe(broken)
    life.subscribe(later.append)
    with pytest.raises(ValueError, match="disk full"):
        life.command("reset")
    assert life.state is PackMLState.Resetting and len(later) == 1


def test_a_listener_cannot_command_from_inside_the_notification() -> None:
    life = StationLifecycle(SimClock())
    life.subscribe(lambda c: life.state_complete() if c.new is PackMLState.Resetting else None)
    with pytest.raises(RuntimeError, match="inside a lifecycle listener"):
        life.command("reset")
    assert life.state is PackMLState.Resetting
    life.state_complete()
    assert life.state is PackMLState.Idle


def test_unknown_command_is_refused_with_the_list() -> None:
    life = StationLifecycle(SimClock())
    with pytest.raises(CommandRefused, match="unknown command 'go': commands are Reset, Start, Stop"):
        life.command("go")
    assert Command.parse(" START ") is Command.Start


def test_status_and_bounded_history() -> None:
    clock = SimClock()
    life = StationLifecycle(clock, history_size=3)
    for event in PATHS["Held"]:
        clock.advance()
        _fire(life, event)
    status = life.status()
    assert status["state"] == "Held" and status["state_number"] == 11
    assert status["allowed"] == ["Stop", "Unhold", "Abort"]
    assert status["acting"] is False and status["mode"] == "Production" and status["mode_number"] == 1
    assert len(life.history()) == 3 == len(status["history"])
    assert [c.new.name for c in life.history()][-1] == "Held"
    assert status["history"][-1]["time"] == clock.now()
    with pytest.raises(ValueError):
        StationLifecycle(clock, history_size=0)


def test_mode_changes_only_where_nothing_runs() -> None:
    for state in STANDARD:
        life, _ = _lifecycle_in(state)
        if state in {"Stopped", "Idle", "Aborted"}:
            life.set_mode(UnitMode.Maintenance)
            assert life.mode is UnitMode.Maintenance
        else:
            with pytest.raises(CommandRefused, match=f"mode cannot change in {state}"):
                life.set_mode(UnitMode.Manual)
            assert life.mode is UnitMode.Production
            life.set_mode(UnitMode.Production)  # no change is never refused


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(EVENTS), max_size=60))
def test_random_sequences_follow_the_standard(events: list[str]) -> None:
    life = StationLifecycle(SimClock())
    expected = "Stopped"
    for event in events:
        if event in STANDARD[expected]:
            assert _fire(life, event).new.name == STANDARD[expected][event]
            expected = STANDARD[expected][event]
        else:
            with pytest.raises(CommandRefused):
                _fire(life, event)
        assert isinstance(life.state, PackMLState) and life.state.name == expected


def test_every_state_is_reachable_through_the_real_machine() -> None:
    # Breadth-first over the implementation itself (replaying paths), not over the table.
    reached = {"Stopped": []}
    queue = deque(["Stopped"])
    while queue:
        state = queue.popleft()
        for event in EVENTS:
            life = StationLifecycle(SimClock())
            for step in reached[state]:
                _fire(life, step)
            try:
                nxt = _fire(life, event).new.name
            except CommandRefused:
                continue
            if nxt not in reached:
                reached[nxt] = [*reached[state], event]
                queue.append(nxt)
    assert set(reached) == {s.name for s in PackMLState}

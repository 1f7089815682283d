"""Decorators and timed nodes, on the simulated clock."""

from __future__ import annotations

from pathlib import Path

import pytest
from treekit import Work, load, run, wrap


@pytest.mark.parametrize("decorator,child,expected", [
    ("Inverter", "SUCCESS", "FAILURE"), ("Inverter", "FAILURE", "SUCCESS"),
    ("ForceSuccess", "FAILURE", "SUCCESS"), ("ForceFailure", "SUCCESS", "FAILURE"),
])
def test_result_mapping(tmp_path: Path, decorator: str, child: str, expected: str) -> None:
    tree, clock = load(tmp_path, wrap(f'<{decorator}><Work ticks="1" result="{child}"/></{decorator}>'))
    assert run(tree, clock) == ["RUNNING", expected]


def test_retry_until_successful_one_attempt_per_tick(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<RetryUntilSuccessful num_attempts="3"><Work result="FAILURE"/>'
                                      '</RetryUntilSuccessful>'))
    assert run(tree, clock) == ["RUNNING", "RUNNING", "FAILURE"]
    assert len(Work.trace.of("start")) == 3


def test_retry_forever_does_not_spin_inside_a_tick(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<RetryUntilSuccessful num_attempts="-1"><Work result="FAILURE"/>'
                                      '</RetryUntilSuccessful>'))
    assert run(tree, clock, max_ticks=50) == ["RUNNING"] * 50


def test_repeat(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Repeat num_cycles="3"><Work/></Repeat>'))
    assert run(tree, clock) == ["RUNNING", "RUNNING", "SUCCESS"]
    tree, clock = load(tmp_path, wrap('<Repeat num_cycles="3"><Work result="FAILURE"/></Repeat>'))
    assert run(tree, clock) == ["FAILURE"]


def test_timeout_halts_child_before_reporting_failure(tmp_path: Path) -> None:
    xml = wrap('<Sequence><Fallback><Timeout msec="50"><Work name="slow" ticks="100"/></Timeout>'
               '<Work name="next"/></Fallback></Sequence>')
    tree, clock = load(tmp_path, xml)
    results = run(tree, clock)
    assert results[-1] == "SUCCESS"
    assert len(results) == 6          # ticks at 0, 10, ..., 50 ms: the deadline is seen at 50 ms
    assert Work.trace.events == [("start", "slow"), ("halt", "slow"), ("start", "next"), ("done", "next")]


def test_timeout_passes_a_fast_child(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Timeout msec="100"><Work ticks="3"/></Timeout>'))
    assert run(tree, clock)[-1] == "SUCCESS"


def test_delay_and_sleep_count_simulated_time(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Delay delay_msec="100"><Work/></Delay>'))
    results = run(tree, clock)
    assert results[-1] == "SUCCESS" and len(results) == 11 and clock.now() == pytest.approx(0.1)
    tree, clock = load(tmp_path, wrap('<Sleep msec="250"/>'), tick_ms=50)
    results = run(tree, clock)
    assert results[-1] == "SUCCESS" and len(results) == 6


def test_run_once(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Sequence><RunOnce><Work name="once"/></RunOnce><Work name="each"/></Sequence>'))
    for _ in range(3):
        assert run(tree, clock) == ["SUCCESS"]
    assert Work.trace.of("start") == ["once", "each", "each", "each"]
    tree, clock = load(tmp_path, wrap('<RunOnce then_skip="false"><Work result="FAILURE"/></RunOnce>'))
    assert run(tree, clock) == ["FAILURE"] and run(tree, clock) == ["FAILURE"]
    assert len(Work.trace.of("start")) == 1


def test_keep_running_until_failure(tmp_path: Path) -> None:
    tree, _clock = load(tmp_path, wrap('<KeepRunningUntilFailure><Flag value="{go}"/></KeepRunningUntilFailure>'),
                       initial={"go": True})
    assert [tree.tick().name for _ in range(3)] == ["RUNNING"] * 3
    tree.blackboard.set("go", False)
    assert tree.tick().name == "FAILURE"


def test_precondition(tmp_path: Path) -> None:
    xml = wrap('<Precondition if="n &gt; 2" else="SUCCESS"><Work name="w" ticks="2"/></Precondition>')
    tree, clock = load(tmp_path, xml, initial={"n": 1})
    assert run(tree, clock) == ["SUCCESS"] and Work.trace.events == []
    tree, clock = load(tmp_path, xml, initial={"n": 3})
    assert tree.tick().name == "RUNNING"
    tree.blackboard.set("n", 0)   # checked only until the child starts
    assert run(tree, clock) == ["RUNNING", "SUCCESS"]


def test_halting_a_decorated_action_terminates_it_once(tmp_path: Path) -> None:
    xml = wrap('<ReactiveSequence><Flag value="{go}"/><Inverter><Repeat num_cycles="5"><Work name="w" ticks="9"/>'
               '</Repeat></Inverter></ReactiveSequence>')
    tree, _clock = load(tmp_path, xml, initial={"go": True})
    tree.tick()
    tree.blackboard.set("go", False)
    tree.tick()
    tree.tick()
    assert Work.trace.events == [("start", "w"), ("halt", "w")]

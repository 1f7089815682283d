"""Simulated inputs that answer (`worlds.common.io_rules`): following a condition with on/off delays, pulses,
periodic signals, and a fault rate drawn from the seed."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from worlds.common.io_rules import InputRule, parse_signal_condition

STEP = 0.02
KNOWN = {"digital_out0", "digital_out1", "press.loaded"}


def run(rule: InputRule, drive: dict[float, dict[str, bool]], until: float) -> list[tuple[float, bool]]:
    """Step `rule` every tick until `until`; `drive` sets signals from a time on. The input's changes."""
    signals = dict.fromkeys(KNOWN, False)
    changes: list[tuple[float, bool]] = []
    value = False
    for tick in range(round(until / STEP) + 1):
        now = tick * STEP
        for at, values in drive.items():
            if abs(at - now) < 1e-9:
                signals.update(values)
        new = rule.step(now, signals.__getitem__)
        if new != value:
            changes.append((round(now, 3), new))
            value = new
    return changes


def test_follows_with_on_and_off_delay() -> None:
    rule = InputRule("digital_in1", parse_signal_condition("digital_out0", KNOWN), delay_s=2.0, off_delay_s=0.5)
    changes = run(rule, {1.0: {"digital_out0": True}, 5.0: {"digital_out0": False}}, 8.0)
    assert changes == [(3.0, True), (5.5, False)]
    assert rule.answers == 1


def test_condition_dropping_before_the_delay_cancels_the_answer() -> None:
    rule = InputRule("digital_in1", parse_signal_condition("digital_out0", KNOWN), delay_s=2.0)
    assert run(rule, {1.0: {"digital_out0": True}, 2.0: {"digital_out0": False}}, 6.0) == []


def test_condition_with_and_and_not() -> None:
    condition = parse_signal_condition("digital_out0 and not press.loaded", KNOWN)
    rule = InputRule("digital_in2", condition)
    changes = run(rule, {0.4: {"press.loaded": True}, 1.0: {"digital_out0": True}, 2.0: {"press.loaded": False}},
                  3.0)
    assert changes == [(2.0, True)]


def test_pulse_on_each_rise() -> None:
    rule = InputRule("digital_in3", parse_signal_condition("digital_out1", KNOWN), delay_s=0.5, pulse_s=0.2)
    drive = {1.0: {"digital_out1": True}, 3.0: {"digital_out1": False}, 4.0: {"digital_out1": True}}
    assert run(rule, drive, 6.0) == [(1.5, True), (1.7, False), (4.5, True), (4.7, False)]


def test_periodic_pulses() -> None:
    rule = InputRule("digital_in4", every_s=2.0, pulse_s=0.2, delay_s=1.0)
    assert run(rule, {}, 5.5) == [(1.0, True), (1.2, False), (3.0, True), (3.2, False), (5.0, True), (5.2, False)]


def rises(seed: int, fault_rate: float) -> tuple[int, int, list[tuple[float, bool]]]:
    rule = InputRule("digital_in1", parse_signal_condition("digital_out0", KNOWN), delay_s=0.1,
                     fault_rate=fault_rate, seed=seed)
    drive = {}
    for k in range(200):
        drive[k * 1.0] = {"digital_out0": True}
        drive[k * 1.0 + 0.5] = {"digital_out0": False}
    changes = run(rule, drive, 200.0)
    return rule.answers, rule.missed, changes


def test_fault_rate_is_drawn_from_the_seed() -> None:
    answers, missed, changes = rises(7, 0.25)
    assert answers + missed == 200
    assert 25 <= missed <= 75                             # about a quarter, far from none and from all
    assert rises(7, 0.25) == (answers, missed, changes)   # same seed, same run
    assert rises(8, 0.25)[2] != changes                   # another seed, other cycles missed
    assert rises(7, 0.0)[:2] == (200, 0)
    assert rises(7, 1.0)[:2] == (0, 200)


def test_blocked_rule_never_answers() -> None:
    rule = InputRule("digital_in1", parse_signal_condition("digital_out0", KNOWN), delay_s=0.1)
    rule.blocked = True
    assert run(rule, {1.0: {"digital_out0": True}}, 3.0) == []
    assert rule.missed == 1


@pytest.mark.parametrize(("text", "message"), [
    ("digital_out9", "unknown signal 'digital_out9'"),
    ("digital_out0 or digital_out1", "cannot read"),
    ("", "expected a condition"),
    ("not not digital_out0", "cannot read"),
])
def test_conditions_that_do_not_read(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_signal_condition(text, KNOWN)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({}, "either follows"),
    ({"every_s": 2.0}, "needs pulse_s"),
    ({"every_s": 2.0, "pulse_s": 3.0}, "shorter than every_s"),
    ({"every_s": 2.0, "pulse_s": 0.5, "fault_rate": 1.5}, "share from 0 to 1"),
])
def test_rules_that_cannot_work(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        InputRule("digital_in1", **kwargs)  # type: ignore[arg-type]


@settings(max_examples=100, deadline=None)
@given(levels=st.lists(st.booleans(), min_size=1, max_size=300), delay_ticks=st.integers(0, 40))
def test_a_following_input_is_on_once_the_condition_held_for_the_delay(levels: list[bool], delay_ticks: int) -> None:
    # On-delay relay (IEC 61131-3 TON with an instant off): the input is on at tick k exactly when the
    # condition has held at every tick from k - delay_ticks to k.
    rule = InputRule("digital_in1", parse_signal_condition("digital_out0", KNOWN), delay_s=delay_ticks * STEP)
    for k, level in enumerate(levels):
        value = rule.step(k * STEP, {"digital_out0": level, "digital_out1": False, "press.loaded": False}.__getitem__)
        held = k >= delay_ticks and all(levels[k - delay_ticks:k + 1])
        assert value == held, (k, levels[max(0, k - delay_ticks):k + 1])

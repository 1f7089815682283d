"""The small languages of scenario files: times, conditions and signal names."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cell.scenario.conditions import ConditionError, compare, parse_condition
from cell.scenario.signals import split_device, summary_value
from cell.scenario.times import TimeError, parse_time


@pytest.mark.parametrize(("text", "seconds"), [(2, 2.0), (2.5, 2.5), ("2.5 s", 2.5), ("250 ms", 0.25), ("1 min", 60.0),
                                               (".5s", 0.5), ("3", 3.0), (" 10 ms ", 0.01)])
def test_times_in_their_forms(text: object, seconds: float) -> None:
    assert parse_time(text) == pytest.approx(seconds)


@pytest.mark.parametrize("text", ["2 sec", "soon", "-1", -0.5, "1e3 s", True, "", "inf", float("nan"), [1]])
def test_what_is_not_a_time(text: object) -> None:
    with pytest.raises(TimeError):
        parse_time(text)


@given(st.floats(min_value=0.0, max_value=1e6, allow_nan=False), st.sampled_from([("ms", 1e-3), ("s", 1.0),
                                                                                  ("min", 60.0)]))
def test_any_written_time_reads_back(value: float, unit: tuple[str, float]) -> None:
    text = f"{value:.6f} {unit[0]}"
    assert parse_time(text) == pytest.approx(float(f"{value:.6f}") * unit[1])


SIGNALS = {"robot.moving": True, "gripper.part_detected": False, "state": "Idle", "records.done": 2,
           "active": "cycle/over the backlight", "world.where.storage": 3}


@pytest.mark.parametrize(("text", "holds"), [
    ("robot.moving", True),
    ("not gripper.part_detected", True),
    ("robot.moving and gripper.part_detected", False),
    ("state == Idle", True),
    ("state == 'Idle' and records.done >= 2", True),
    ("records.done > 2", False),
    ("records.done != 3", True),
    ("active contains 'backlight'", True),
    ("world.where.storage <= 2.5", False),
    ("robot.moving == true", True),
])
def test_conditions_read_signals_and_compare(text: str, holds: bool) -> None:
    assert parse_condition(text).holds(SIGNALS.__getitem__) is holds


@pytest.mark.parametrize("text", ["", "robot.moving or gripper.part_detected", "state = Idle", "records.done >= many",
                                  "and robot.moving", "(robot.moving)", "robot.moving and"])
def test_what_is_not_a_condition(text: str) -> None:
    with pytest.raises(ConditionError):
        parse_condition(text)


def test_a_comparison_of_text_and_number_is_an_error_not_false() -> None:
    with pytest.raises(ConditionError, match="state is 'Idle'"):
        compare("state", "Idle", ">=", 3)
    with pytest.raises(ConditionError, match="compare it with a value"):
        parse_condition("state").holds(SIGNALS.__getitem__)


names = st.from_regex(r"[a-z][a-z0-9_]{0,8}(\.[a-z][a-z0-9_]{0,8}){0,2}", fullmatch=True)
values = st.one_of(st.booleans(), st.integers(-1000, 1000), st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,8}", fullmatch=True))


@given(st.lists(st.tuples(names, st.sampled_from(["==", "!="]), values), min_size=1, max_size=4))
def test_a_condition_prints_as_it_reads(clauses: list[tuple[str, str, object]]) -> None:
    def written(value: object) -> str:
        return str(value).lower() if isinstance(value, bool) else (f"'{value}'" if isinstance(value, str) else str(value))

    text = " and ".join(f"{n} {op} {written(v)}" for n, op, v in clauses if n not in ("and", "not"))
    if not text:
        return
    condition = parse_condition(text)
    assert str(parse_condition(" and ".join(str(c) for c in condition.clauses))) == " and ".join(
        str(c) for c in condition.clauses)
    assert [c.signal for c in condition.clauses] == [n for n, _, _ in clauses if n not in ("and", "not")]


def test_device_names_may_hold_dots() -> None:
    devices = {"robot": 1, "ur5.robot": 2, "ur5.io": 3}
    assert split_device("robot.digital_in0", devices) == ("robot", "digital_in0")
    assert split_device("ur5.robot.moving", devices) == ("ur5.robot", "moving")
    assert split_device("scara.io.in0", devices) is None
    assert split_device("robot.", devices) is None


def test_summary_keys_count_what_exists() -> None:
    summary = {"where": {"placed": 2}, "parts_in": 3, "per": [{"x": 1}]}
    assert summary_value(summary, "where.placed") == 2
    assert summary_value(summary, "where.dropped") == 0       # nothing dropped yet
    assert summary_value(summary, "per.0.x") == 1
    with pytest.raises(KeyError):
        summary_value(summary, "lost")                        # not a count this world keeps

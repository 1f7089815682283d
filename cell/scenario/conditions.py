"""Conditions in scenario files: when an event fires, when a run ends.

A condition is one or more clauses joined by ``and``; a clause is a signal name, optionally negated
with ``not``, or a signal compared with a value::

    robot.moving
    not gripper.part_detected
    state == Idle
    robot.moving and gripper.part_detected
    records.done >= 2
    active contains 'lift'

Operators: ``== != < <= > >=`` and ``contains`` (text). Values: ``true``/``false``, numbers, text in
quotes, or a bare word (``Idle``), which is text. Signals are the names `cell.scenario.signals`
reads (``state``, ``time``, ``DEVICE.SIGNAL``, ``world.KEY``, ...). This is a comparison language, not
a programming language: nothing is evaluated beyond reading signals and comparing.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

OPERATORS = ("==", "!=", "<=", ">=", "<", ">", "contains")
_SIGNAL = r"[A-Za-z_][A-Za-z0-9_.\-]*"
_VALUE = r"'[^']*'|\"[^\"]*\"|[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?|[A-Za-z_][A-Za-z0-9_.\-]*"
_CLAUSE = re.compile(rf"^\s*(not\s+)?({_SIGNAL})\s*(?:(==|!=|<=|>=|<|>|\bcontains\b)\s*({_VALUE}))?\s*$")


class ConditionError(ValueError):
    """A condition that does not parse, or a comparison that cannot be made."""


@dataclass(frozen=True)
class Clause:
    signal: str
    op: str | None = None          # None: the signal itself is true (or false, negated)
    value: Any = None
    negated: bool = False

    def __str__(self) -> str:
        if self.op is None:
            return f"{'not ' if self.negated else ''}{self.signal}"
        value = f"'{self.value}'" if isinstance(self.value, str) else str(self.value).lower() \
            if isinstance(self.value, bool) else f"{self.value:g}"
        return f"{'not ' if self.negated else ''}{self.signal} {self.op} {value}"

    def holds(self, read: Callable[[str], Any]) -> bool:
        actual = read(self.signal)
        result = _truthy(self.signal, actual) if self.op is None else compare(self.signal, actual, self.op,
                                                                              self.value)
        return not result if self.negated else result


@dataclass(frozen=True)
class Condition:
    clauses: tuple[Clause, ...]
    text: str

    @property
    def signals(self) -> list[str]:
        return [clause.signal for clause in self.clauses]

    def holds(self, read: Callable[[str], Any]) -> bool:
        return all(clause.holds(read) for clause in self.clauses)

    def __str__(self) -> str:
        return self.text


def parse_condition(text: str) -> Condition:
    """A `Condition` from its text; `ConditionError` saying what is wrong."""
    if not isinstance(text, str) or not text.strip():
        raise ConditionError("expected a condition such as \"robot.moving\" or \"state == Idle\"")
    clauses = []
    for part in re.split(r"\s+and\s+", text.strip()):
        match = _CLAUSE.match(part)
        if match is None:
            raise ConditionError(f"cannot read {part.strip()!r} in condition {text!r}: write SIGNAL, not SIGNAL, "
                                 f"or SIGNAL OP VALUE with OP one of {', '.join(OPERATORS)}, joined by 'and'")
        negated, signal, op, raw = match.groups()
        if signal in ("and", "not"):
            raise ConditionError(f"condition {text!r}: '{signal}' where a signal name was expected")
        value = _value(raw) if op is not None else None
        if op is not None and op not in ("==", "!=", "contains") and not _is_number(value):
            raise ConditionError(f"condition {text!r}: '{op}' compares numbers, got {raw}")
        clauses.append(Clause(signal, op, value, bool(negated)))
    return Condition(tuple(clauses), " ".join(text.split()))


def compare(signal: str, actual: Any, op: str, expected: Any) -> bool:
    """`actual OP expected` with the scenario language's rules (numbers as numbers, text as text)."""
    if op == "contains":
        return str(expected) in ("" if actual is None else str(actual))
    if op in ("==", "!="):
        equal = _equal(actual, expected)
        return equal if op == "==" else not equal
    if not _is_number(actual):
        raise ConditionError(f"{signal} is {actual!r}, which '{op}' cannot compare with {expected!r}")
    a, b = float(actual), float(expected)
    return {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[op]


def _equal(actual: Any, expected: Any) -> bool:
    if isinstance(expected, bool):
        return isinstance(actual, bool | int | float) and bool(actual) == expected
    if _is_number(expected) and _is_number(actual):
        return math.isclose(float(actual), float(expected), rel_tol=0.0, abs_tol=1e-9)
    return actual is not None and str(actual) == str(expected)


def _truthy(signal: str, actual: Any) -> bool:
    if isinstance(actual, bool | int | float) or actual is None:
        return bool(actual)
    raise ConditionError(f"{signal} is {actual!r}: compare it with a value (e.g. {signal} == {actual!r})")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _value(raw: str) -> Any:
    if raw[0] in "'\"":
        return raw[1:-1]
    if raw == "true":
        return True
    if raw == "false":
        return False
    try:
        number = float(raw)
    except ValueError:
        return raw
    return int(number) if number.is_integer() and re.fullmatch(r"[-+]?\d+", raw) else number

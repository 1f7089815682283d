"""BehaviorTree.CPP's control nodes, with its semantics (BT.CPP 4.10 ``src/controls/``).

BT.CPP's "wake-up" early returns are kept where BT.CPP has them (SequenceWithMemory, Repeat,
RetryUntilSuccessful return RUNNING after an instantaneous child finishes and more remains), so a
`Repeat num_cycles="-1"` over an instant child cannot spin inside one tick. The tree is ticked exactly
once per station tick (BT.CPP ``tickExactlyOnce``): we do not re-tick at once on a wake-up.
Difference on purpose, documented in docs/tree-format.md: reactive nodes halt a running branch
*before* an asynchronous sibling starts (see `cell.tree.node`).
"""

from __future__ import annotations

import math
import re
from typing import ClassVar

from cell.tree.node import ControlNode, NodeError
from cell.tree.ports import BOOL, INT, STR, InputPort, Port
from cell.tree.status import FAILURE, IDLE, RUNNING, SKIPPED, SUCCESS, Status, TickResult


def _start(node: ControlNode) -> None:
    if node.status is not RUNNING:
        node._set_status(RUNNING)


def _idle_child(node: ControlNode) -> NodeError:
    return NodeError(node, "a child returned IDLE")


class _Ordered(ControlNode):
    """Sequence and Fallback: tick children in order; the first child that returns `STOP_ON` ends the node
    with that status, a child that returns the other status moves on, all done gives `OTHERWISE`.

    With `YIELDS` (SequenceWithMemory; AsyncSequence, AsyncFallback: BT.CPP 4.10
    ``async_sequence.cpp``, ``async_fallback.cpp``) the node gives the tick back after a child that
    started and finished in the same tick, when children remain: the next one runs on the next tick
    (BT.CPP's wake-up return). With `MEMORY` (SequenceWithMemory) a stop or a halt keeps the place:
    the next start resumes at the child that had not finished."""

    STOP_ON: ClassVar[Status]
    OTHERWISE: ClassVar[Status]
    YIELDS: ClassVar[bool] = False
    MEMORY: ClassVar[bool] = False

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.current = 0
        self.skipped = 0

    def tick_status(self) -> TickResult:
        children = self.children
        count = len(children)
        stop_on = self.STOP_ON
        if self.status is IDLE:
            self.skipped = 0
        _start(self)
        limit = count
        if self.YIELDS:
            # The wake-up: the node goes on past no child that started and finished in this tick. Only
            # the first child of a tick can be one already running (resumed); every later one starts
            # now. So this tick may reach the first child, one more if that one was resumed, and one
            # more for each child that starts and is skipped; the children after it wait a tick.
            first = self.current
            resumed = first < count and children[first].status is not IDLE
            limit = min(count, first + 1 + resumed)
        while self.current < limit:
            result = children[self.current].execute_tick()  # type: ignore[attr-defined]
            if result is RUNNING:
                return RUNNING
            if result is stop_on:
                if self.MEMORY:
                    self.halt_children(self.current)
                else:
                    self.reset_children()
                    self.current = 0
                return stop_on
            if result is SKIPPED:
                self.skipped += 1
                if limit < count and not (resumed and self.current == first):   # (only when YIELDS)
                    limit += 1
            elif result is IDLE:
                raise _idle_child(self)
            self.current += 1
        if self.current < count:
            return RUNNING   # the wake-up: the next child runs on the next tick
        all_skipped = self.skipped == count
        self.reset_children()
        self.current = 0
        self.skipped = 0
        return SKIPPED if all_skipped else self.OTHERWISE

    def halt(self) -> None:
        if not self.MEMORY:
            self.current = 0
            self.skipped = 0
        super().halt()


class Sequence(_Ordered):
    """Tick children in order; FAILURE at the first that fails, SUCCESS when all succeed. A RUNNING child
    is resumed on the next tick without re-ticking the ones before it."""

    STOP_ON = FAILURE
    OTHERWISE = SUCCESS


class SequenceWithMemory(_Ordered):
    """A Sequence that, after a failure or a halt, resumes at the child that had not finished instead of
    starting over."""

    STOP_ON = FAILURE
    OTHERWISE = SUCCESS
    YIELDS = True
    MEMORY = True


class Fallback(_Ordered):
    """Tick children in order until one succeeds; FAILURE when all fail."""

    STOP_ON = SUCCESS
    OTHERWISE = FAILURE


class _Reactive(ControlNode):
    """ReactiveSequence and ReactiveFallback: every child from the first on each tick; a RUNNING child halts
    the others; the first child that returns `STOP_ON` ends the node with it, all done gives `OTHERWISE`."""

    REACTIVE = True
    STOP_ON: ClassVar[Status]
    OTHERWISE: ClassVar[Status]

    def tick_status(self) -> TickResult:
        all_skipped = True
        if self.status is IDLE:
            self.running_child = -1
        _start(self)
        children = self.children
        stop_on = self.STOP_ON
        for index, child in enumerate(children):
            result = child.execute_tick()  # type: ignore[attr-defined]
            all_skipped = all_skipped and result is SKIPPED
            if result is RUNNING:
                for i in range(len(children)):
                    if i != index:
                        self.halt_child(i)
                self.running_child = index
                return RUNNING
            if result is stop_on:
                self.reset_children()
                self.running_child = -1
                return stop_on
            if result is SKIPPED:
                self.halt_child(index)
            elif result is IDLE:
                raise _idle_child(self)
        self.reset_children()
        self.running_child = -1
        return SKIPPED if all_skipped else self.OTHERWISE

    def halt(self) -> None:
        self.running_child = -1
        super().halt()


class ReactiveSequence(_Reactive):
    """Re-tick every child from the first on each tick; a child that returns RUNNING halts the others.
    Use it to keep checking conditions while an action runs."""

    STOP_ON = FAILURE
    OTHERWISE = SUCCESS


class ReactiveFallback(_Reactive):
    """Re-tick every child from the first on each tick until one succeeds; a child that returns RUNNING
    halts the others."""

    STOP_ON = SUCCESS
    OTHERWISE = FAILURE


def _threshold(value: int, count: int) -> int:
    """BT.CPP: a negative threshold counts from the number of children (-1 = all)."""
    return max(count + value + 1, 0) if value < 0 else value


class Parallel(ControlNode):
    """Tick all children each tick; SUCCESS once `success_count` succeed, FAILURE once `failure_count` fail
    (negative counts: -1 means all children). Finished children are not ticked again."""

    PORTS = (
        InputPort("success_count", INT, -1, "children that must succeed (-1: all)"),
        InputPort("failure_count", INT, 1, "children that must fail for FAILURE (-1: all)"),
    )

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.completed: set[int] = set()
        self.successes = 0
        self.failures = 0

    def tick_status(self) -> TickResult:
        success_threshold = self.get_input("success_count")
        failure_threshold = self.get_input("failure_count")
        children = self.children
        count = len(children)
        required_success = _threshold(success_threshold, count)
        required_failure = _threshold(failure_threshold, count)
        if count < required_success:
            raise NodeError(self, "fewer children than success_count: it can never succeed")
        if count < required_failure:
            raise NodeError(self, "fewer children than failure_count: it can never fail")
        _start(self)
        skipped = 0
        for i, child in enumerate(children):
            if i not in self.completed:
                result = child.execute_tick()  # type: ignore[attr-defined]
                if result is SKIPPED:
                    skipped += 1
                elif result is SUCCESS:
                    self.completed.add(i)
                    self.successes += 1
                elif result is FAILURE:
                    self.completed.add(i)
                    self.failures += 1
                elif result is not RUNNING:
                    raise _idle_child(self)
            if self.successes >= required_success or (
                    success_threshold < 0 and self.successes + skipped >= required_success):
                self._clear()
                self.reset_children()
                return SUCCESS
            if count - self.failures < required_success or self.failures == required_failure:
                self._clear()
                self.reset_children()
                return FAILURE
        return SKIPPED if skipped == count else RUNNING

    def _clear(self) -> None:
        self.completed.clear()
        self.successes = 0
        self.failures = 0

    def halt(self) -> None:
        self._clear()
        super().halt()


class ParallelAll(ControlNode):
    """Tick all children until every one has finished; FAILURE if at least `max_failures` failed."""

    PORTS = (InputPort("max_failures", INT, 1, "FAILURE when at least this many children fail (-1: all)"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.completed: set[int] = set()
        self.failures = 0

    def tick_status(self) -> TickResult:
        children = self.children
        count = len(children)
        threshold = _threshold(self.get_input("max_failures"), count)
        if count < threshold:
            raise NodeError(self, "fewer children than max_failures: it can never fail")
        _start(self)
        skipped = 0
        for i, child in enumerate(children):
            if i in self.completed:
                continue
            result = child.execute_tick()  # type: ignore[attr-defined]
            if result is SUCCESS:
                self.completed.add(i)
            elif result is FAILURE:
                self.completed.add(i)
                self.failures += 1
            elif result is SKIPPED:
                skipped += 1
            elif result is not RUNNING:
                raise _idle_child(self)
        if skipped == count:
            return SKIPPED
        if skipped + len(self.completed) >= count:
            self.halt_children()
            self.completed.clear()
            status = FAILURE if self.failures >= threshold else SUCCESS
            self.failures = 0
            return status
        return RUNNING

    def halt(self) -> None:
        self.completed.clear()
        self.failures = 0
        super().halt()


class IfThenElse(ControlNode):
    """Children: condition, then-branch, optional else-branch. The condition is not re-checked while a
    branch runs (use WhileDoElse for that). With no else-branch a false condition gives FAILURE."""

    MIN_CHILDREN = 2
    MAX_CHILDREN = 3

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.branch = 0

    def tick_status(self) -> TickResult:
        children = self.children
        count = len(children)
        if count not in (2, 3):
            raise NodeError(self, "IfThenElse must have 2 or 3 children")
        _start(self)
        if self.branch == 0:
            condition = children[0].execute_tick()  # type: ignore[attr-defined]
            if condition is RUNNING:
                return RUNNING
            if condition is SUCCESS:
                self.branch = 1
            elif condition is FAILURE:
                if count == 3:
                    self.branch = 2
                else:
                    return FAILURE
            else:
                raise NodeError(self, f"the condition returned {condition.name}")
        result = children[self.branch].execute_tick()  # type: ignore[attr-defined]
        if result is RUNNING:
            return RUNNING
        self.reset_children()
        self.branch = 0
        return result

    def halt(self) -> None:
        self.branch = 0
        super().halt()


class WhileDoElse(ControlNode):
    """Children: condition, do-branch, optional else-branch. The condition is re-checked every tick and a
    change halts the running branch before the other one starts."""

    MIN_CHILDREN = 2
    MAX_CHILDREN = 3

    def tick_status(self) -> TickResult:
        children = self.children
        count = len(children)
        if count not in (2, 3):
            raise NodeError(self, "WhileDoElse must have 2 or 3 children")
        _start(self)
        condition = children[0].execute_tick()  # type: ignore[attr-defined]
        if condition is RUNNING:
            return RUNNING
        result: TickResult = IDLE
        if condition is SUCCESS:
            if count == 3:
                self.halt_child(2)
            result = children[1].execute_tick()  # type: ignore[attr-defined]
        elif condition is FAILURE:
            if count == 3:
                self.halt_child(1)
                result = children[2].execute_tick()  # type: ignore[attr-defined]
            else:
                result = FAILURE
        if result is RUNNING:
            return RUNNING
        self.reset_children()
        if result is IDLE:
            raise NodeError(self, f"the condition returned {condition.name}")
        return result


# BT.CPP ``CheckStringEquality`` compares with float's epsilon, absolute (switch_node.cpp).
_FLOAT_EPS = 1.1920928955078125e-07
_INT32 = (-(2**31), 2**31 - 1)
# What ``std::from_chars`` accepts as the whole text: no sign but '-', no blanks, no hex for doubles.
_FROM_CHARS_INT = re.compile(r"-?[0-9]+")
_FROM_CHARS_REAL = re.compile(r"-?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
                              r"|inf(?:inity)?|nan(?:\([0-9A-Za-z_]*\))?)", re.IGNORECASE)


def _as_int(text: str, enums: dict[str, int]) -> int | None:
    if text in enums:
        return enums[text]
    if _FROM_CHARS_INT.fullmatch(text):
        value = int(text)
        return value if _INT32[0] <= value <= _INT32[1] else None   # out of range: from_chars fails
    return None


def _as_real(text: str, enums: dict[str, int]) -> float | None:
    if text in enums:
        return float(enums[text])
    if _FROM_CHARS_REAL.fullmatch(text):
        value = float(text.split("(")[0])
        if math.isinf(value) and "inf" not in text.lower():
            return None   # 1e400: from_chars reports out of range
        return value
    return None


def _string_equal(a: str, b: str, enums: dict[str, int]) -> bool:
    """BT.CPP ``CheckStringEquality``: equal as text, as ints, or as reals within float's epsilon; each
    side an enum name or a number as ``std::from_chars`` reads the whole text (``"+3"``, ``" 3"``: no)."""
    if a == b:
        return True
    x, y = _as_int(a, enums), _as_int(b, enums)
    if x is not None and y is not None and x == y:
        return True
    u, v = _as_real(a, enums), _as_real(b, enums)
    return u is not None and v is not None and abs(u - v) <= _FLOAT_EPS


def _switch(cases: int) -> type[ControlNode]:
    # Every port is optional, as in BT.CPP: no variable takes the default child, a case with no value is skipped.
    ports: tuple[Port, ...] = (
        InputPort("variable", STR, None, "the value to switch on"),
        *(InputPort(f"case_{i}", STR, None, f"value selecting child {i}") for i in range(1, cases + 1)),
    )

    class Switch(ControlNode):
        __doc__ = (f"Tick the child whose case_N equals `variable` ({cases} cases, then a default child);"
                   " a change of case halts the running child first.")
        PORTS = ports
        MIN_CHILDREN = cases + 1
        MAX_CHILDREN = cases + 1

        def tick_status(self) -> TickResult:
            children = self.children
            if len(children) != cases + 1:
                raise NodeError(self, f"Switch{cases} needs {cases + 1} children (cases, then default)")
            match = cases
            variable = self._optional("variable")
            if variable is not None:
                for i in range(cases):
                    value = self._optional(f"case_{i + 1}")
                    if value is not None and _string_equal(variable, value, self.ctx.enums):
                        match = i
                        break
            if self.running_child != -1 and self.running_child != match:
                self.halt_child(self.running_child)
            result = children[match].execute_tick()  # type: ignore[attr-defined]
            if result is SKIPPED:
                self.running_child = -1
                return SKIPPED
            if result is RUNNING:
                self.running_child = match
            else:
                self.reset_children()
                self.running_child = -1
            return result

        def _optional(self, name: str) -> str | None:
            """The port's text, or None when it is not set or its entry holds no value (BT.CPP's failed getInput)."""
            binding = self.inputs.get(name)
            if binding is None or not binding.available():
                return None
            value = binding.read(self)
            return None if value is None else str(value)

        def halt(self) -> None:
            self.running_child = -1
            super().halt()

    Switch.__name__ = Switch.__qualname__ = f"Switch{cases}"
    return Switch


Switch2, Switch3, Switch4, Switch5, Switch6 = (_switch(n) for n in range(2, 7))


class TryCatch(ControlNode):
    """The first children run as a Sequence (the try-block); if one fails, the last child (the catch) runs
    and TryCatch returns FAILURE whatever the catch returns. `catch_on_halt` also runs the catch when the
    node is halted inside the try-block."""

    MIN_CHILDREN = 2
    PORTS = (InputPort("catch_on_halt", BOOL, False, "run the catch child when halted in the try-block"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.current = 0
        self.skipped = 0
        self.in_catch = False

    def tick_status(self) -> TickResult:
        children = self.children
        count = len(children)
        if count < 2:
            raise NodeError(self, "TryCatch needs at least 2 children")
        if self.status is IDLE:
            self.skipped = 0
            self.in_catch = False
        _start(self)
        while True:
            if self.in_catch:
                result = children[-1].execute_tick()  # type: ignore[attr-defined]
                if result is RUNNING:
                    return RUNNING
                self.reset_children()
                self.current = 0
                self.in_catch = False
                return FAILURE
            tries = count - 1
            entered_catch = False
            while self.current < tries:
                result = children[self.current].execute_tick()  # type: ignore[attr-defined]
                if result is RUNNING:
                    return RUNNING
                if result is FAILURE:
                    self.reset_children()
                    self.current = 0
                    self.in_catch = True
                    entered_catch = True
                    break
                if result is SUCCESS:
                    self.current += 1
                elif result is SKIPPED:
                    self.current += 1
                    self.skipped += 1
                else:
                    raise _idle_child(self)
            if entered_catch:
                continue
            all_skipped = self.skipped == tries
            self.reset_children()
            self.current = 0
            self.skipped = 0
            return SKIPPED if all_skipped else SUCCESS

    def has_halt_effects(self) -> bool:
        return bool(self.get_input("catch_on_halt")) or super().has_halt_effects()

    def halt_effects(self) -> None:
        # Halted after an all-skipped tick (BT.CPP: still RUNNING, not in the catch): the catch runs now.
        children = self.children
        if self.get_input("catch_on_halt") and len(children) >= 2:
            if children[-1].execute_tick() is RUNNING:  # type: ignore[attr-defined]
                self.halt_child(len(children) - 1)
            self.reset_children()
        super().halt_effects()

    def halt(self) -> None:
        children = self.children
        if (self.get_input("catch_on_halt") and not self.in_catch and self.status is not IDLE
                and len(children) >= 2):
            for i in range(len(children) - 1):
                self.halt_child(i)
            if children[-1].execute_tick() is RUNNING:  # type: ignore[attr-defined]
                self.halt_child(len(children) - 1)
        self.current = 0
        self.skipped = 0
        self.in_catch = False
        super().halt()


CONTROLS: tuple[type[ControlNode], ...] = (
    Sequence, SequenceWithMemory, ReactiveSequence, Fallback, ReactiveFallback, Parallel, ParallelAll,
    IfThenElse, WhileDoElse, Switch2, Switch3, Switch4, Switch5, Switch6, TryCatch,
)

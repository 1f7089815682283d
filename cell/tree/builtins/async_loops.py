"""BehaviorTree.CPP 4.10's newer built-ins: AsyncSequence/AsyncFallback, the Loop decorators and the
blackboard-update nodes (``src/controls``, ``decorators/loop_node.h``, ``updated_decorator.cpp``,
``updated_action.cpp``).

AsyncSequence and AsyncFallback are Sequence and Fallback (their one child loop, `controls._Ordered`)
that give the tick back after each child that finished in the tick it started (BT.CPP's wake-up
return): one instant child per tick, so a long chain of instant children stays interruptible.
LoopInt & co. pop one element of `queue` per iteration into `value` and tick the child with it.
SkipUnlessUpdated, WaitValueUpdate and WasEntryUpdated compare a blackboard entry's write count (BT.CPP's
entry ``sequence_id``) with the one they saw last.
"""

from __future__ import annotations

from collections import deque
from typing import Any, ClassVar

from cell.tree.builtins.controls import Fallback, Sequence
from cell.tree.builtins.decorators import STATUS
from cell.tree.node import Action, DecoratorNode, Node, NodeError
from cell.tree.ports import (
    BOOL,
    FLOAT,
    INT,
    STR,
    InOutPort,
    InputPort,
    OutputPort,
    PortType,
    is_blackboard_pointer,
    strip_pointer,
)
from cell.tree.status import FAILURE, IDLE, RUNNING, SKIPPED, SUCCESS, TickResult


class AsyncSequence(Sequence):
    """A Sequence that returns RUNNING after each child that succeeded in the tick it started, so the
    next child runs on the next tick: a chain of instant children can be halted between them."""

    YIELDS = True


class AsyncFallback(Fallback):
    """A Fallback that returns RUNNING after each child that failed in the tick it started, so the next
    child runs on the next tick."""

    YIELDS = True


def _element_parser(kind: PortType) -> Any:
    return kind.parse if kind is not STR else (lambda text: text)


class _Loop(DecoratorNode):
    """Pop the front of `queue` into `value` and tick the child, once per element; the child's FAILURE
    ends the loop with FAILURE, an empty queue with `if_empty`. A literal queue (``1;2;3``) is copied at
    each start; a queue on the blackboard is popped in place when it is a queue (``deque``), copied once
    per run when it is a list or text (BT.CPP: ``SharedQueue`` shared, ``std::vector`` or string copied)."""

    ELEMENT: ClassVar[PortType]

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.child_running = False
        self.current: deque[Any] | None = None

    def tick_status(self) -> TickResult:
        if self.status is IDLE:
            self.child_running = False
            self.current = None
            binding = self.inputs.get("queue")
            if binding is not None and binding.is_literal:
                self.current = deque(self._from_text(binding.literal))
        popped = False
        if not self.child_running:
            binding = self.inputs.get("queue")
            if binding is not None and not binding.is_literal and binding.available():
                held = binding.read(self)
                if isinstance(held, deque):
                    self.current = held
                elif self.current is None:
                    if isinstance(held, list | tuple):
                        self.current = deque(self._element(v) for v in held)
                    elif isinstance(held, str):
                        self.current = deque(self._from_text(held))
                    else:
                        raise NodeError(self, f"port 'queue': expected a list, a queue or 'a;b;c' text, got {held!r}")
            if self.current:
                self.set_output("value", self.current.popleft())
                popped = True
        if not popped and not self.child_running:
            status: TickResult = self.get_input("if_empty")
            return status
        _start_loop(self)
        result = self.child.execute_tick()
        self.child_running = result is RUNNING
        if result is SUCCESS or result is FAILURE:
            self.reset_child()
        return FAILURE if result is FAILURE else RUNNING

    def _from_text(self, text: Any) -> list[Any]:
        if not isinstance(text, str):
            return list(text)
        if text == "":
            return []
        parse = _element_parser(self.ELEMENT)
        try:
            return [parse(part) for part in text.split(";")]
        except ValueError as exc:
            raise NodeError(self, f"port 'queue': {exc}") from None

    def _element(self, value: Any) -> Any:
        try:
            return self.ELEMENT.parse(value) if isinstance(value, str) else self.ELEMENT.coerce(value)
        except (TypeError, ValueError) as exc:
            raise NodeError(self, f"port 'queue': element {value!r}: {exc}") from None

    def halt(self) -> None:
        self.child_running = False
        super().halt()


def _start_loop(node: DecoratorNode) -> None:
    if node.status is not RUNNING:
        node._set_status(RUNNING)


def _loop(name: str, element: PortType) -> type[_Loop]:
    queue_type = PortType("BT::AnyTypeAllowed", _check_queue_text(element), lambda v: v, strong=False)
    ports = (
        InOutPort("queue", queue_type, description="the elements to loop over: {key} or a literal 'a;b;c'"),
        InputPort("if_empty", STATUS, SUCCESS, "status once the queue has no element left: SUCCESS, FAILURE or "
                                               "SKIPPED"),
        OutputPort("value", element, description="the element of this iteration"),
    )
    cls = type(name, (_Loop,), {"ELEMENT": element, "PORTS": ports, "__module__": __name__,
                                "__doc__": f"Loop over a queue of {element.name}: " + (_Loop.__doc__ or "")})
    return cls


def _check_queue_text(element: PortType) -> Any:
    parse = _element_parser(element)

    def check(text: str) -> str:
        # A literal queue is checked at load (BT.CPP converts it when the node is built).
        if text:
            for part in text.split(";"):
                parse(part)
        return text

    return check


LoopInt = _loop("LoopInt", INT)
LoopDouble = _loop("LoopDouble", FLOAT)
LoopBool = _loop("LoopBool", BOOL)
LoopString = _loop("LoopString", STR)

ENTRY = PortType("BT::Any", lambda s: s, lambda v: v, strong=False)


def _entry_key(node: Node) -> str:
    raw = node.attributes.get("entry", "")
    return strip_pointer(raw) if is_blackboard_pointer(raw) else raw.strip()


class _EntryUpdated(DecoratorNode):
    """Tick the child when the blackboard entry `entry` was written since this node last looked (a running
    child is ticked to its end first); otherwise return `NOT_UPDATED`."""

    NOT_UPDATED: ClassVar[TickResult]
    PORTS = (InputPort("entry", ENTRY, description="the blackboard entry to watch"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.seen = 0
        self.child_running = False

    def tick_status(self) -> TickResult:
        if not self.child_running:
            assert self.scope is not None
            current = self.scope.sequence_id(_entry_key(self))
            if current is None:
                return self.NOT_UPDATED
            previous, self.seen = self.seen, current
            if previous == current:
                return self.NOT_UPDATED
        _start_loop(self)
        result = self.child.execute_tick()
        self.child_running = result is RUNNING
        if result is SUCCESS or result is FAILURE:
            self.reset_child()
        return result

    def halt(self) -> None:
        self.child_running = False
        super().halt()   # BT.CPP issue #1111: halting it halts its child too


class SkipUnlessUpdated(_EntryUpdated):
    """Tick the child only if the entry was written since the last check; SKIPPED otherwise."""

    NOT_UPDATED = SKIPPED


class WaitValueUpdate(_EntryUpdated):
    """RUNNING until the entry is written (again), then tick the child."""

    NOT_UPDATED = RUNNING


class WasEntryUpdated(Action):
    """SUCCESS if the entry was written since this node last checked, FAILURE otherwise."""

    PORTS = (InputPort("entry", ENTRY, description="the blackboard entry to watch"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.seen = 0

    def tick_status(self) -> TickResult:
        assert self.scope is not None
        current = self.scope.sequence_id(_entry_key(self))
        if current is None:
            return FAILURE
        previous, self.seen = self.seen, current
        return SUCCESS if previous != current else FAILURE


BUILTINS: tuple[type[Node], ...] = (AsyncSequence, AsyncFallback, LoopInt, LoopDouble, LoopBool, LoopString,
                                    SkipUnlessUpdated, WaitValueUpdate, WasEntryUpdated)

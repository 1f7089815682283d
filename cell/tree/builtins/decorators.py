"""BehaviorTree.CPP's decorators (BT.CPP 4.10 ``src/decorators/``), timed on the station clock.

Timeout, Delay and Sleep read only the tree's clock: on the simulated clock a 100 ms Delay at 10 ms per
tick lasts ten ticks on every run. Where BT.CPP fires a timer thread, the check happens at the next tick:
a Timeout halts its child (the child's ``terminate`` runs) before it reports FAILURE.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

from cell.tree.node import DecoratorNode, NodeError
from cell.tree.ports import BOOL, INT, InputPort, PortType
from cell.tree.status import FAILURE, IDLE, RUNNING, SKIPPED, SUCCESS, Status, TickResult, parse_status

if TYPE_CHECKING:
    from cell.tree.script import Script

# Float tolerance when comparing elapsed simulated time against a period (10 x 0.01 s is not exactly 0.1).
_EPS = 1e-9


def _start(node: DecoratorNode) -> None:
    if node.status is not RUNNING:
        node._set_status(RUNNING)


def _compile(text: str) -> Script:
    from cell.tree.script import ScriptError, compile_script

    try:
        return compile_script(text)
    except ScriptError as exc:
        raise ValueError(f"script error: {exc}") from None


def _script_text(script: Any) -> str:
    return str(getattr(script, "source", script))


SCRIPT = PortType("script", _compile, lambda v: v if hasattr(v, "run") else _compile(str(v)),
                  to_text=_script_text, model_type="std::string")
STATUS = PortType("BT::NodeStatus", parse_status, lambda v: v if isinstance(v, str) is False else parse_status(v),
                  to_text=lambda s: s.name if hasattr(s, "name") else str(s))
MSEC = PortType("unsigned int", lambda s: _non_negative(INT.parse(s)), lambda v: _non_negative(INT.coerce(v)))


def _non_negative(value: int) -> int:
    if value < 0:
        raise ValueError(f"expected a non-negative integer, got {value}")
    return value


class Inverter(DecoratorNode):
    """SUCCESS becomes FAILURE and FAILURE becomes SUCCESS; RUNNING and SKIPPED pass through."""

    def tick_status(self) -> TickResult:
        _start(self)
        result = self.child.execute_tick()
        if result is SUCCESS:
            self.reset_child()
            return FAILURE
        if result is FAILURE:
            self.reset_child()
            return SUCCESS
        if result is IDLE:
            raise NodeError(self, "the child returned IDLE")
        return result


class _Force(DecoratorNode):
    """ForceSuccess and ForceFailure: `FORCED` whenever the child finishes; RUNNING and SKIPPED pass through."""

    FORCED: ClassVar[Status]

    def tick_status(self) -> TickResult:
        _start(self)
        result = self.child.execute_tick()
        if result is SUCCESS or result is FAILURE:
            self.reset_child()
            return self.FORCED
        return result


class ForceSuccess(_Force):
    """SUCCESS whenever the child finishes, whatever it returned."""

    FORCED = SUCCESS


class ForceFailure(_Force):
    """FAILURE whenever the child finishes, whatever it returned."""

    FORCED = FAILURE


class KeepRunningUntilFailure(DecoratorNode):
    """Restart the child after each success (RUNNING) until it fails (FAILURE)."""

    def tick_status(self) -> TickResult:
        _start(self)
        result = self.child.execute_tick()
        if result is FAILURE:
            self.reset_child()
            return FAILURE
        if result is SUCCESS:
            self.reset_child()
            return RUNNING
        if result is RUNNING:
            return RUNNING
        return self.status


class RetryUntilSuccessful(DecoratorNode):
    """Tick the child again after a failure, up to `num_attempts` times (-1: forever)."""

    PORTS = (InputPort("num_attempts", INT, description="attempts before giving up (-1: forever)"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.tries = 0

    def tick_status(self) -> TickResult:
        attempts = self.get_input("num_attempts")
        looping = self.tries < attempts or attempts == -1
        _start(self)
        while looping:
            before = self.child.status
            result = self.child.execute_tick()
            if result is SUCCESS:
                self.tries = 0
                self.reset_child()
                return SUCCESS
            if result is FAILURE:
                self.tries += 1
                attempts = self.get_input("num_attempts")
                looping = self.tries < attempts or attempts == -1
                self.reset_child()
                if before is IDLE and looping:
                    return RUNNING  # BT.CPP's wake-up: one instantaneous attempt per tick
            elif result is RUNNING:
                return RUNNING
            elif result is SKIPPED:
                self.reset_child()
                return SKIPPED
            else:
                raise NodeError(self, "the child returned IDLE")
        self.tries = 0
        return FAILURE

    def halt(self) -> None:
        self.tries = 0
        super().halt()


class Repeat(DecoratorNode):
    """Tick the child again after each success, `num_cycles` times in all (-1: forever); FAILURE at once
    if the child fails."""

    PORTS = (InputPort("num_cycles", INT, description="successful runs to repeat (-1: forever)"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.count = 0

    def tick_status(self) -> TickResult:
        cycles = self.get_input("num_cycles")
        looping = self.count < cycles or cycles == -1
        _start(self)
        while looping:
            before = self.child.status
            result = self.child.execute_tick()
            if result is SUCCESS:
                self.count += 1
                looping = self.count < cycles or cycles == -1
                self.reset_child()
                if before is IDLE and looping:
                    return RUNNING  # BT.CPP's wake-up: one instantaneous cycle per tick
            elif result is FAILURE:
                self.count = 0
                self.reset_child()
                return FAILURE
            elif result is RUNNING:
                return RUNNING
            elif result is SKIPPED:
                self.reset_child()
                return SKIPPED
            else:
                raise NodeError(self, "the child returned IDLE")
        self.count = 0
        return SUCCESS

    def halt(self) -> None:
        self.count = 0
        super().halt()


class Timeout(DecoratorNode):
    """Halt the child and return FAILURE if it is still RUNNING `msec` after it started."""

    PORTS = (InputPort("msec", MSEC, description="time allowed to the child, in ms of the station clock"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.deadline: float | None = None

    def tick_status(self) -> TickResult:
        now = self.ctx.clock.now()
        if self.deadline is None:
            msec = self.get_input("msec")
            self.deadline = now + msec / 1000.0 if msec > 0 else float("inf")
            _start(self)
        elif now + _EPS >= self.deadline and self.child.status is RUNNING:
            self.reset_child()
            self.deadline = None
            return FAILURE
        result = self.child.execute_tick()
        if result is SUCCESS or result is FAILURE:
            self.deadline = None
            self.reset_child()
        return result

    def halt(self) -> None:
        self.deadline = None
        super().halt()


class Delay(DecoratorNode):
    """Wait `delay_msec` on the station clock, then tick the child."""

    PORTS = (InputPort("delay_msec", MSEC, description="wait before ticking the child, ms of the station clock"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.until: float | None = None

    def tick_status(self) -> TickResult:
        now = self.ctx.clock.now()
        if self.until is None:
            self.until = now + self.get_input("delay_msec") / 1000.0
            _start(self)
        if now + _EPS < self.until:
            return RUNNING
        result = self.child.execute_tick()
        if result is SUCCESS or result is FAILURE:
            self.until = None
            self.reset_child()
        return result

    def halt(self) -> None:
        self.until = None
        super().halt()


class RunOnce(DecoratorNode):
    """Tick the child until it finishes once; afterwards SKIPPED (`then_skip`) or the same result again."""

    PORTS = (InputPort("then_skip", BOOL, True, "after the first run: SKIPPED (true) or repeat its result"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.done: TickResult | None = None

    def tick_status(self) -> TickResult:
        skip = self.get_input("then_skip")
        if self.done is not None:
            return SKIPPED if skip else self.done
        _start(self)
        result = self.child.execute_tick()
        if result is SUCCESS or result is FAILURE:
            self.done = result
            self.reset_child()
        return result


class Precondition(DecoratorNode):
    """Tick the child only if the script `if` is true (checked until the child starts); otherwise return
    `else` (FAILURE by default)."""

    PORTS = (
        InputPort("if", SCRIPT, description="condition, in the script language"),
        InputPort("else", STATUS, FAILURE, "status returned when the condition is false"),
    )

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.child_running = False

    def tick_status(self) -> TickResult:
        otherwise = self.get_input("else")
        if not self.child_running:
            script = self.get_input("if")
            assert self.scope is not None
            self.child_running = bool(script.run_bool(self.scope))
            if not self.child_running:
                return otherwise
        result = self.child.execute_tick()
        if result is SUCCESS or result is FAILURE:
            self.reset_child()
            self.child_running = False
        return result

    def halt(self) -> None:
        self.child_running = False
        super().halt()


class SubTree(DecoratorNode):
    """An instance of another `<BehaviorTree>`, with its own blackboard scope and port remapping."""

    KIND = "SubTree"
    PORTS = (InputPort("_autoremap", BOOL, False, "map every key of the same name (not starting with _)"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.subtree_id = ""

    def tick_status(self) -> TickResult:
        if self.status is IDLE:
            self._set_status(RUNNING)
        result = self.child.execute_tick()
        if result is SUCCESS or result is FAILURE:
            self.reset_child()
        return result


DECORATORS: tuple[type[DecoratorNode], ...] = (
    Inverter, ForceSuccess, ForceFailure, KeepRunningUntilFailure, RetryUntilSuccessful, Repeat, Timeout,
    Delay, RunOnce, Precondition,
)

"""The station lifecycle: the PackML state model (ISA-TR88.00.02, OPC 30050) as a `transitions` machine.

The daemon drives it: an operator command (`command`) or an alarm moves the station between states,
and when the work of an *acting* state is done (its own tree, or nothing) the daemon raises the
state-complete event (`state_complete`, "SC" in the standard). This module holds no tree and no
device: it decides what is allowed, keeps the history and tells its listeners (daemon, recorder)
about every change.

The transitions are those of OPC 30050 v1.01 (the PackML nodeset's ``...To...`` transition types),
which keeps ISA-TR88.00.02's nesting:

- *Cleared* holds every state but Aborting and Aborted: Abort is allowed from all of them
  (ClearedToAborting); Aborted --Clear--> Clearing --SC--> Stopped.
- *Running* holds the production states (Resetting ... Complete): Stop is allowed from all of them
  (RunningToStopping), never from Stopped, Stopping or Clearing.
- Hold is allowed from Execute and also from Starting, Suspending, Suspended, Unsuspending and
  Unholding (StartingToHolding, SuspendingToHolding, ...: a hold overrides a suspension).
- Execute is the standard's dual state: it runs the production tree, and its SC
  (ExecuteToCompleting) says the run's work is done.

A command that the current state does not allow raises `CommandRefused` with the reason and the
commands that are allowed, e.g. ``Hold is not allowed in Idle: allowed are Start, Stop, Abort``; the
machine is built with ``ignore_invalid_triggers=False`` so `transitions` itself reports the refusal.

Unit mode (Production, Maintenance, Manual) is a plain attribute: TR88 leaves to the machine builder
where a mode change is allowed, and our rule is "only where nothing runs": Stopped, Idle, Aborted.
"""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from transitions import Machine, MachineError

from cell.errors import CellError
from devices.base import Clock


class PackMLState(enum.Enum):
    """PackML states; the value is the PackTags ``StateCurrent`` number (OPC 30050 ``StateNumber``)."""

    Clearing = 1
    Stopped = 2
    Starting = 3
    Idle = 4
    Suspended = 5
    Execute = 6
    Stopping = 7
    Aborting = 8
    Aborted = 9
    Holding = 10
    Held = 11
    Unholding = 12
    Suspending = 13
    Unsuspending = 14
    Resetting = 15
    Completing = 16
    Complete = 17


class Command(enum.Enum):
    """Operator commands, in the order the standard lists them (and buttons are shown)."""

    Reset = "reset"
    Start = "start"
    Stop = "stop"
    Hold = "hold"
    Unhold = "unhold"
    Suspend = "suspend"
    Unsuspend = "unsuspend"
    Abort = "abort"
    Clear = "clear"

    @classmethod
    def parse(cls, text: str | Command) -> Command:
        """The command named `text` in any case (``"start"``, ``"Start"``); `CommandRefused` otherwise."""
        if isinstance(text, Command):
            return text
        for command in cls:
            if command.value == text.strip().lower():
                return command
        known = ", ".join(c.name for c in cls)
        raise CommandRefused(str(text), None, (), f"unknown command {text!r}: commands are {known}")


class UnitMode(enum.Enum):
    """PackTags ``UnitMode`` numbers (OPC 30050 ProductionMaintenanceModeEnum)."""

    Production = 1
    Maintenance = 2
    Manual = 3


S = PackMLState
SC = "SC"  # the state-complete event's name in the standard

# States whose work ends with SC (TR88.00.02 "acting" states), plus Execute, the dual state.
ACTING_STATES: frozenset[PackMLState] = frozenset({
    S.Starting, S.Stopping, S.Aborting, S.Holding, S.Unholding, S.Suspending, S.Unsuspending,
    S.Resetting, S.Clearing, S.Completing,
})
SC_STATES: frozenset[PackMLState] = ACTING_STATES | {S.Execute}

# OPC 30050 sub-state machines (see the module docstring).
_RUNNING = (S.Resetting, S.Idle, S.Starting, S.Execute, S.Completing, S.Complete, S.Suspending,
            S.Suspended, S.Unsuspending, S.Holding, S.Held, S.Unholding)
_CLEARED = (*_RUNNING, S.Stopped, S.Stopping, S.Clearing)
_HOLDABLE = (S.Execute, S.Starting, S.Suspending, S.Suspended, S.Unsuspending, S.Unholding)
_MODE_CHANGE_STATES = frozenset({S.Stopped, S.Idle, S.Aborted})

_TRANSITIONS: list[dict[str, Any]] = [
    {"trigger": Command.Reset.name, "source": [S.Stopped, S.Complete], "dest": S.Resetting},
    {"trigger": Command.Start.name, "source": S.Idle, "dest": S.Starting},
    {"trigger": Command.Stop.name, "source": list(_RUNNING), "dest": S.Stopping},
    {"trigger": Command.Hold.name, "source": list(_HOLDABLE), "dest": S.Holding},
    {"trigger": Command.Unhold.name, "source": S.Held, "dest": S.Unholding},
    {"trigger": Command.Suspend.name, "source": S.Execute, "dest": S.Suspending},
    {"trigger": Command.Unsuspend.name, "source": S.Suspended, "dest": S.Unsuspending},
    {"trigger": Command.Abort.name, "source": list(_CLEARED), "dest": S.Aborting},
    {"trigger": Command.Clear.name, "source": S.Aborted, "dest": S.Clearing},
    {"trigger": SC, "source": S.Resetting, "dest": S.Idle},
    {"trigger": SC, "source": S.Starting, "dest": S.Execute},
    {"trigger": SC, "source": S.Execute, "dest": S.Completing},
    {"trigger": SC, "source": S.Completing, "dest": S.Complete},
    {"trigger": SC, "source": S.Holding, "dest": S.Held},
    {"trigger": SC, "source": S.Unholding, "dest": S.Execute},
    {"trigger": SC, "source": S.Suspending, "dest": S.Suspended},
    {"trigger": SC, "source": S.Unsuspending, "dest": S.Execute},
    {"trigger": SC, "source": S.Stopping, "dest": S.Stopped},
    {"trigger": SC, "source": S.Aborting, "dest": S.Aborted},
    {"trigger": SC, "source": S.Clearing, "dest": S.Stopped},
]


class CommandRefused(CellError):
    """A command the current state does not allow; `reason` is the sentence for the operator.

    The daemon answers it with HTTP 409 and the reason; `allowed` lists the commands allowed now.
    """

    def __init__(self, command: str, state: PackMLState | None, allowed: Iterable[str], reason: str) -> None:
        super().__init__(reason)
        self.command = command
        self.state = state
        self.allowed = tuple(allowed)
        self.reason = reason


@dataclass(frozen=True, slots=True)
class StateChange:
    """One transition: what listeners get and what the history keeps."""

    old: PackMLState
    new: PackMLState
    command: str        # a Command name ("Start") or "SC"
    time: float         # station clock
    cause: str = ""     # who or what asked: "operator", "alarm robot: protective stop", ...

    def as_dict(self) -> dict[str, Any]:
        return {"old": self.old.name, "new": self.new.name, "command": self.command, "time": self.time,
                "cause": self.cause}


Listener = Callable[[StateChange], None]


class _Model:
    """What `transitions` drives; kept apart so its generated methods stay off the public class."""

    state: PackMLState
    trigger: Callable[..., bool]


class StationLifecycle:
    """The PackML state of one station, with its listeners, allowed commands and a bounded history."""

    def __init__(self, clock: Clock, *, history_size: int = 200,
                 mode: UnitMode = UnitMode.Production) -> None:
        if history_size < 1:
            raise ValueError(f"history_size must be at least 1, got {history_size}")
        self._clock = clock
        self._model = _Model()
        self._machine = Machine(
            model=self._model, states=PackMLState, transitions=_TRANSITIONS,
            # Stopped: where OPC 30050 says the machine state model usually starts, and where the
            # daemon comes back up after a restart.
            initial=S.Stopped, auto_transitions=False, ignore_invalid_triggers=False, send_event=True,
            after_state_change=self._notify,
        )
        self._listeners: list[Listener] = []
        self._history: deque[StateChange] = deque(maxlen=history_size)
        self._mode = mode
        self._entered_at = clock.now()
        self._busy = False

    # --- what the status shows -------------------------------------------------------------------

    @property
    def state(self) -> PackMLState:
        return self._model.state

    @property
    def state_number(self) -> int:
        """The PackTags ``StateCurrent`` number."""
        return self._model.state.value

    @property
    def mode(self) -> UnitMode:
        return self._mode

    @property
    def entered_at(self) -> float:
        """Station time the current state was entered."""
        return self._entered_at

    @property
    def acting(self) -> bool:
        """True while the current state has work that ends with SC."""
        return self._model.state in SC_STATES

    def allowed_commands(self) -> tuple[Command, ...]:
        """Operator commands allowed now, in the standard's order (the operator page's buttons)."""
        triggers = set(self._machine.get_triggers(self._model.state))
        return tuple(c for c in Command if c.name in triggers)

    def history(self) -> tuple[StateChange, ...]:
        """The last transitions, oldest first (at most `history_size`)."""
        return tuple(self._history)

    def status(self) -> dict[str, Any]:
        """What ``GET /api/status`` shows about the lifecycle."""
        return {
            "state": self.state.name,
            "state_number": self.state_number,
            "mode": self._mode.name,
            "mode_number": self._mode.value,
            "acting": self.acting,
            "since": self._entered_at,
            "allowed": [c.name for c in self.allowed_commands()],
            "history": [change.as_dict() for change in self._history],
        }

    # --- what changes it -------------------------------------------------------------------------

    def subscribe(self, listener: Listener) -> Callable[[], None]:
        """Call `listener` after every state change, in subscription order; returns the unsubscribe."""
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener)

    def command(self, command: Command | str, *, cause: str = "") -> StateChange:
        """Apply an operator command; `CommandRefused` (state unchanged) when the state does not allow it."""
        cmd = Command.parse(command)
        return self._fire(cmd.name, cause)

    def state_complete(self, *, cause: str = "") -> StateChange:
        """The current acting state's work is done (SC); `CommandRefused` in a state that has none."""
        return self._fire(SC, cause)

    def set_mode(self, mode: UnitMode) -> None:
        """Change the unit mode; only in Stopped, Idle or Aborted (see the module docstring)."""
        if mode is self._mode:
            return
        if self._model.state not in _MODE_CHANGE_STATES:
            where = ", ".join(s.name for s in PackMLState if s in _MODE_CHANGE_STATES)
            raise CommandRefused(
                "SetMode", self._model.state, [c.name for c in self.allowed_commands()],
                f"mode cannot change in {self._model.state.name}: only in {where}")
        self._mode = mode

    def _fire(self, trigger: str, cause: str) -> StateChange:
        if self._busy:
            # A listener that commands would see later listeners get the changes out of order.
            raise RuntimeError(f"{trigger} issued from inside a lifecycle listener; issue it after the call")
        old = self._model.state
        try:
            self._model.trigger(trigger, cause=cause)
        except MachineError:
            raise self._refusal(trigger, old) from None
        return self._history[-1]

    def _refusal(self, trigger: str, state: PackMLState) -> CommandRefused:
        allowed = [c.name for c in self.allowed_commands()]
        if allowed:
            reason = f"{trigger} is not allowed in {state.name}: allowed are {', '.join(allowed)}"
        else:
            reason = (f"{trigger} is not allowed in {state.name}: no command is allowed until "
                      f"{state.name} completes")
        if trigger == SC:
            reason += f" ({state.name} has no work to complete)"

        return CommandRefused(trigger, state, allowed, reason)

    def _notify(self, event: Any) -> None:
        # `transitions` calls this after the state has changed; the change goes to the history first
        # so a listener that reads the history sees itself.
        now = self._clock.now()
        change = StateChange(old=PackMLState[event.transition.source], new=self._model.state,
                             command=event.event.name, time=now, cause=event.kwargs.get("cause", ""))
        self._entered_at = now
        self._history.append(change)
        self._busy = True
        errors: list[BaseException] = []
        try:
            for listener in list(self._listeners):
                try:
                    listener(change)
                except Exception as exc:  # one broken listener must not starve the others
                    errors.append(exc)
        finally:
            self._busy = False
        if errors:
            raise errors[0]

"""The collision-zone handshake between two stations, as `transitions` machines (no tree, no robot).

A zone two robots share (the UR5 picking from the SCARA's unloading section, seed 004 section 6) is
guarded on each side by two machines:

- `ZoneRequester` reserves the zone for our robot:
  FREE -> REQUESTED -> GRANTED -> INSIDE -> LEAVING -> FREE, and FAULT with a reason;
- `ZoneArbiter` grants the zone to the peer's requester while ours does not hold it.

`ZonePeer` pairs the two for one side, so two of our own stations can share a zone; a requester
alone talks to any arbiter that keeps the same wires (a PLC, a SCARA controller).

Signals (bit names configurable, read and written through `devices.interfaces.DigitalIO`)::

    our side                              peer side
    request_out    ----- REQ ------>      peer_request_in     "I want / hold the zone"
    grant_in       <---- GNT -------      peer_grant_out      "you may enter; I stay out"
    clear_out      ----- CLR ------>      peer_clear_in       "my robot is out of the zone"
    peer_request_in <--- REQ -------      request_out
    peer_grant_out  ---- GNT ------>      grant_in
    peer_clear_in   <--- CLR -------      clear_out

Signal timing (levels are sampled once per tick in `poll`; outputs are written when the state changes):

1. ``request()``: REQ rises; FREE -> REQUESTED. A grant counts only once it has been seen low since
   REQ rose ("armed"), so a grant left over from an earlier session is never taken for a new one.
2. Peer arbiter: REQ high for ``settle_s`` and its own robot neither holding nor about to -> GNT rises.
3. Requester: GNT high (armed), CLR from the peer high, and our own arbiter not granting the peer,
   all steady for ``settle_s`` -> GRANTED. `may_enter()` re-reads GNT and the peer's CLR at this tick.
4. ``entered()`` (just before the move into the zone): CLR falls; GRANTED -> INSIDE.
5. ``leaving()``: INSIDE -> LEAVING, the robot is on its way out; REQ and not-CLR are kept.
6. ``left()`` (robot out): CLR rises, REQ falls; the peer arbiter sees REQ fall -> GNT falls.
7. Requester: GNT low -> FREE (the handshake is back at zero: four-phase, like a PLC's).

Why it is safe: an arbiter grants only while its own requester does not hold the zone, and a
requester goes to GRANTED only while its own arbiter is not granting the peer. A grant is kept until
the peer's REQ falls, and REQ stays high for as long as the robot may be in the zone. So a grant our
requester uses is still standing at the peer, and keeps the peer's requester out, for the whole visit.
A request withdrawn before its grant arrived can leave a grant on the wire that comes in after the
next request; it lasts at most one round trip (our REQ to the peer, its GNT back), so a grant must
stand for ``settle_s``, set longer than the slowest round trip, before it counts. The peer's CLR and
that wait are also the second line against a faulty bit.

Ties: when both sides request at once, the side built with ``wins_ties=True`` keeps its request and
its arbiter grants nothing; the other side's arbiter grants it (it yields), as fixed-priority wired
arbitration does; a side that already holds a standing grant does not yield. Should its own grant
turn up after it has yielded anyway (``settle_s`` shorter than the round trip, a faulty bit), both
arbiters grant and both requesters wait: the yielding side then backs off, REQ falling until its GNT
falls and rising again, so the side with priority goes first.
Exactly one side of a zone must win ties (two winners wait for each other until the grant timeout;
two yielders back off in step until it); this cannot be checked from one side, so the line config does.

Timeouts (station clock, `ZoneTiming`), each fault carrying its reason:
- ``grant_timeout_s`` from ``request()`` to GRANTED ("no grant from scara within 20 s", ...);
- ``clear_timeout_s`` from the grant to the peer's CLR ("scara did not clear the zone within 10 s of
  granting");
- ``release_timeout_s`` from REQ falling to GNT falling ("scara kept the grant 5 s after release").
Faults without a wait: grant lost while inside or before entering, the peer's CLR falling while we
hold the zone, an I/O fault or a failed write.

`release()` is safe from any state (a tree halted by Stop or Abort calls it): with the robot out,
REQ falls and CLR rises; with the robot still in the zone, holding the zone *is* the safe value, so
REQ stays high and CLR low until ``left()``. In FAULT the same rule holds. ``reset()`` from FAULT
(robot out) goes through LEAVING so the grant is seen low before the next request.
"""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from transitions import EventData, Machine, MachineError

from cell.errors import CellError
from devices.base import Clock, OpStatus
from devices.interfaces import DigitalIO

_TIME_EPS = 1e-9


class ZoneState(enum.Enum):
    FREE = "free"
    REQUESTED = "requested"
    GRANTED = "granted"
    INSIDE = "inside"
    LEAVING = "leaving"
    FAULT = "fault"


class ArbiterState(enum.Enum):
    IDLE = "idle"
    GRANTING = "granting"


@dataclass(frozen=True, slots=True)
class ZoneSignals:
    """The bit names one side uses for one zone.

    A requester needs `request_out` and `grant_in`; `clear_out` and `peer_clear_in` may be left out
    for a peer that has no clear wire (weaker: the peer's grant is then the only check). An arbiter
    needs `peer_request_in` and `peer_grant_out`.
    """

    request_out: str
    grant_in: str
    clear_out: str | None = None
    peer_clear_in: str | None = None
    peer_request_in: str | None = None
    peer_grant_out: str | None = None


@dataclass(frozen=True, slots=True)
class ZoneTiming:
    """Bounds of every wait, in seconds on the station clock (see the module docstring)."""

    grant_timeout_s: float = 20.0
    clear_timeout_s: float = 10.0
    release_timeout_s: float = 5.0
    # A grant must stand this long before it counts: longer than the slowest round trip (our REQ
    # to the peer plus its GNT back: I/O scans, relays, a WiFi I/O module's cycle) plus a tick.
    settle_s: float = 0.3

    def __post_init__(self) -> None:
        for name in ("grant_timeout_s", "clear_timeout_s", "release_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not self.settle_s >= 0:
            raise ValueError(f"settle_s must not be negative, got {self.settle_s!r}")


@dataclass(frozen=True, slots=True)
class ZoneTransition:
    """One transition of a zone machine, for listeners and the recorder."""

    zone: str
    side: str          # "requester" or "arbiter"
    old: str
    new: str
    trigger: str       # "request", "entered", ..., or "poll" for a change the signals caused
    time: float
    reason: str = ""   # why: the fault's reason, or what the signals did

    def as_dict(self) -> dict[str, Any]:
        return {"zone": self.zone, "side": self.side, "old": self.old, "new": self.new,
                "trigger": self.trigger, "time": self.time, "reason": self.reason}


ZoneListener = Callable[[ZoneTransition], None]


class ZoneConfigError(CellError):
    """The zone's signals do not match the I/O they are given."""


class ZoneCallRefused(CellError):
    """A call the zone's state does not allow (`entered()` without a grant, `request()` in FAULT...)."""


class _Model:
    state: Any
    trigger: Callable[..., bool]


def _check_signal(zone: str, io: DigitalIO, role: str, signal: str | None, direction: str) -> None:
    if signal is None:
        return
    known = io.signals()
    if signal not in known:
        raise ZoneConfigError(f"zone {zone!r}: {role} {signal!r} is not a signal of {io.name!r} "
                              f"(it has {', '.join(sorted(known))})")
    if known[signal] != direction:
        raise ZoneConfigError(f"zone {zone!r}: {role} {signal!r} is an {known[signal]}put of {io.name!r}; "
                              f"{role} needs an {direction}put")


class _ZoneMachine:
    """What both sides share: the `transitions` machine, outputs written on change, history."""

    side = ""

    def __init__(self, zone: str, io: DigitalIO, clock: Clock, peer: str, history_size: int) -> None:
        self.zone = zone
        self.peer = peer
        self._io = io
        self._clock = clock
        self._model = _Model()
        self._listeners: list[ZoneListener] = []
        self._history: deque[ZoneTransition] = deque(maxlen=history_size)
        self._written: dict[str, bool] = {}
        self._pending: list[tuple[str, OpStatus[None]]] = []
        self._write_error = ""
        self._now = clock.now()

    def _build(self, states: type[enum.Enum], initial: enum.Enum, transitions: list[dict[str, Any]]) -> None:
        self._machine = Machine(model=self._model, states=states, transitions=transitions, initial=initial,
                                auto_transitions=False, ignore_invalid_triggers=False, send_event=True,
                                after_state_change=self._after)
        # States the signals can move on; in the others `poll` only samples (no invalid trigger).
        self._polled = frozenset(s for s in states if "poll" in self._machine.get_triggers(s))

    def subscribe(self, listener: ZoneListener) -> Callable[[], None]:
        """Call `listener` after every transition; returns the unsubscribe."""
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener)

    def history(self) -> tuple[ZoneTransition, ...]:
        return tuple(self._history)

    def _fire(self, trigger: str, **kwargs: Any) -> bool:
        old = self._model.state
        try:
            return self._model.trigger(trigger, old=old, **kwargs)
        except MachineError:
            raise ZoneCallRefused(self._refusal(trigger, old)) from None

    def _refusal(self, trigger: str, state: Any) -> str:
        return f"zone {self.zone!r}: {trigger}() is not allowed in {state.name}"

    def _after(self, event: EventData) -> None:
        self._drive()
        old, new = event.kwargs["old"], self._model.state
        change = ZoneTransition(self.zone, self.side, old.name, new.name, event.event.name, self._now,
                                event.kwargs.get("reason", ""))
        self._history.append(change)
        for listener in list(self._listeners):
            listener(change)

    def _outputs(self) -> dict[str, bool]:
        raise NotImplementedError

    def _drive(self) -> None:
        """Write the outputs the state calls for; only changed ones, so a tick costs no I/O at rest."""
        for signal, value in self._outputs().items():
            if self._written.get(signal) is not value:
                self._written[signal] = value
                self._pending.append((signal, self._io.write(signal, value)))

    def _service_outputs(self) -> None:
        """Collect finished writes; a failed one is remembered and written again now."""
        if self._pending:
            self._write_error = self._check_writes()
        if self._write_error or not self._written:
            self._drive()

    def _check_writes(self) -> str:
        """The first failed write's reason ('' if none); a failed output is forgotten so it is rewritten."""
        still: list[tuple[str, OpStatus[None]]] = []
        reason = ""
        for signal, status in self._pending:
            if not status.done:
                still.append((signal, status))
            elif status.error is not None:
                self._written.pop(signal, None)
                reason = reason or f"cannot write {signal} on {self._io.name}: {status.error.reason}"
        self._pending = still
        return reason

    def _waited(self, since: float, limit_s: float) -> bool:
        # A tolerance so that 0.7 - 0.4 counts as the 0.3 s it is on a 0.1 s tick.
        return self._now - since >= limit_s - _TIME_EPS

    def _read(self, signal: str | None, default: bool) -> bool:
        return default if signal is None else bool(self._io.read(signal))


class ZoneRequester(_ZoneMachine):
    """Our robot's reservation of one zone; `poll(now)` once per tick, the calls from the skills."""

    side = "requester"

    def __init__(self, zone: str, io: DigitalIO, signals: ZoneSignals, clock: Clock,
                 timing: ZoneTiming | None = None, *, peer: str = "peer", wins_ties: bool = True,
                 interlock: Callable[[], bool] | None = None, history_size: int = 200) -> None:
        super().__init__(zone, io, clock, peer, history_size)
        _check_signal(zone, io, "request_out", signals.request_out, "out")
        _check_signal(zone, io, "grant_in", signals.grant_in, "in")
        _check_signal(zone, io, "clear_out", signals.clear_out, "out")
        _check_signal(zone, io, "peer_clear_in", signals.peer_clear_in, "in")
        self.signals = signals
        self.timing = timing or ZoneTiming()
        self.wins_ties = wins_ties
        # True while our own arbiter grants the zone to the peer (`ZonePeer` wires it).
        self._interlock = interlock or (lambda: False)
        self._robot_clear = True
        self._backing_off = False
        self._armed = False
        self._reason = ""
        self._requested_at = 0.0
        self._released_at = 0.0
        self._granted_since: float | None = None
        self._available_since: float | None = None
        self._conflict_since: float | None = None
        self._grant = self._peer_clear = False
        S = ZoneState
        holding = [S.GRANTED, S.INSIDE, S.LEAVING]
        self._build(ZoneState, S.FREE, [
            {"trigger": "request", "source": S.FREE, "dest": S.REQUESTED, "before": self._on_request},
            {"trigger": "entered", "source": S.GRANTED, "dest": S.INSIDE, "conditions": self._may_enter_now,
             "before": self._on_entered},
            {"trigger": "leaving", "source": S.INSIDE, "dest": S.LEAVING},
            {"trigger": "left", "source": [S.INSIDE, S.LEAVING], "dest": S.LEAVING, "before": self._on_left},
            {"trigger": "left", "source": S.FAULT, "dest": None, "before": self._on_left},
            {"trigger": "release", "source": [S.FREE, S.FAULT], "dest": None},
            {"trigger": "release", "source": [S.REQUESTED, S.GRANTED], "dest": S.LEAVING,
             "before": self._on_release},
            {"trigger": "release", "source": [S.INSIDE, S.LEAVING], "dest": S.LEAVING},
            {"trigger": "reset", "source": S.FAULT, "dest": S.LEAVING, "conditions": self._robot_out,
             "before": self._on_release},
            # poll: the first transition whose conditions hold wins, in this order.
            {"trigger": "poll", "source": S.REQUESTED, "dest": S.FAULT, "conditions": self._request_failed,
             "before": self._on_fault},
            {"trigger": "poll", "source": S.REQUESTED, "dest": S.GRANTED, "conditions": self._grant_settled},
            {"trigger": "poll", "source": S.REQUESTED, "dest": None, "conditions": self._should_back_off,
             "before": self._on_back_off},
            {"trigger": "poll", "source": S.REQUESTED, "dest": None, "conditions": self._backed_off,
             "before": self._on_request_again},
            {"trigger": "poll", "source": holding, "dest": S.FAULT, "conditions": self._hold_broken,
             "before": self._on_fault},
            {"trigger": "poll", "source": S.LEAVING, "dest": S.FREE, "conditions": self._released},
            {"trigger": "poll", "source": S.LEAVING, "dest": S.FAULT, "conditions": self._release_timed_out,
             "before": self._on_fault},
        ])

    # --- what skills and the arbiter read ---------------------------------------------------------

    @property
    def state(self) -> ZoneState:
        return self._model.state

    @property
    def fault_reason(self) -> str:
        """Why the machine is in FAULT ('' otherwise)."""
        return self._reason if self.state is ZoneState.FAULT else ""

    @property
    def robot_clear(self) -> bool:
        """False from `entered()` until `left()`: the robot may be in the zone."""
        return self._robot_clear

    @property
    def holding(self) -> bool:
        """The zone is ours: granted, or our robot may be in it."""
        return self.state in (ZoneState.GRANTED, ZoneState.INSIDE) or not self._robot_clear

    @property
    def requesting(self) -> bool:
        """Waiting for a grant (REQUESTED), REQ high or backing off."""
        return self.state is ZoneState.REQUESTED

    @property
    def has_grant(self) -> bool:
        """An armed grant stood at the last poll (the arbiter's tie rule reads it)."""
        return self._armed and self._grant

    def may_enter(self) -> bool:
        """True only in GRANTED or INSIDE while the grant (and the peer's CLR) is high at this tick."""
        if self.state not in (ZoneState.GRANTED, ZoneState.INSIDE):
            return False
        return self._may_enter_now()

    def status(self) -> dict[str, Any]:
        """What the recorder shows per tick: the state, its reason and every signal."""
        signals = {name: self._io.read(sig) for name, sig in (
            ("request_out", self.signals.request_out), ("grant_in", self.signals.grant_in),
            ("clear_out", self.signals.clear_out), ("peer_clear_in", self.signals.peer_clear_in))
            if sig is not None}
        return {"zone": self.zone, "side": self.side, "state": self.state.name, "reason": self.fault_reason,
                "robot_clear": self._robot_clear, "backing_off": self._backing_off, "signals": signals}

    # --- calls ------------------------------------------------------------------------------------

    def poll(self, now: float) -> None:
        """Sample the inputs and take the transition they call for; never blocks."""
        self._now = now
        self._sample(now)
        self._service_outputs()  # the first poll puts the outputs at their safe values
        if self.state in self._polled:
            self._model.trigger("poll", old=self.state)

    def request(self) -> None:
        """Ask for the zone (FREE only)."""
        self._call("request")

    def entered(self) -> None:
        """The robot is about to move into the zone; refused unless `may_enter()`."""
        if self.state is ZoneState.GRANTED and not self._may_enter_now():
            raise ZoneCallRefused(f"zone {self.zone!r}: entered() refused: the grant from {self.peer} "
                                  f"is not standing at this tick")
        self._call("entered")

    def leaving(self) -> None:
        """The robot has started to move out of the zone."""
        self._call("leaving")

    def left(self) -> None:
        """The robot is out of the zone: CLR rises, REQ falls."""
        self._call("left")

    def release(self) -> None:
        """Give the zone back, from any state; safe to call twice (see the module docstring)."""
        self._call("release")

    def reset(self) -> None:
        """Leave FAULT once the robot is out; back to FREE when the peer's grant has fallen."""
        if self.state is ZoneState.FAULT and not self._robot_clear:
            raise ZoneCallRefused(f"zone {self.zone!r}: reset() refused: the robot may still be in the "
                                  f"zone; move it out and call left() first")
        self._call("reset")

    def _call(self, trigger: str) -> None:
        self._now = self._clock.now()
        self._fire(trigger)

    def _refusal(self, trigger: str, state: Any) -> str:
        text = super()._refusal(trigger, state)
        return f"{text} ({self._reason})" if state is ZoneState.FAULT and self._reason else text

    # --- signal conditioning ----------------------------------------------------------------------

    def _sample(self, now: float) -> None:
        self._grant = self._read(self.signals.grant_in, False)
        self._peer_clear = self._read(self.signals.peer_clear_in, True)
        if self.state is not ZoneState.REQUESTED:
            self._available_since = None
            return
        if not self._grant and not self._backing_off:
            self._armed = True
        if self._armed and self._grant:
            if self._granted_since is None:
                self._granted_since = now
        else:
            self._granted_since = None
        available = (self._armed and self._grant and self._peer_clear and not self._backing_off
                     and not self._interlock())
        if not available:
            self._available_since = None
        elif self._available_since is None:
            self._available_since = now

    def _outputs(self) -> dict[str, bool]:
        state = self.state
        claims = (state in (ZoneState.GRANTED, ZoneState.INSIDE)
                  or (state is ZoneState.REQUESTED and not self._backing_off)
                  or not self._robot_clear)
        out = {self.signals.request_out: claims}
        if self.signals.clear_out is not None:
            out[self.signals.clear_out] = self._robot_clear
        return out

    # --- conditions (each may leave the fault's reason in the event) ------------------------------

    def _may_enter_now(self, event: EventData | None = None) -> bool:
        return (self._read(self.signals.grant_in, False) and self._read(self.signals.peer_clear_in, True)
                and not self._interlock())

    def _robot_out(self, event: EventData) -> bool:
        return self._robot_clear

    def _request_failed(self, event: EventData) -> bool:
        return self._because(event, self._io_failure() or self._clear_timeout() or self._grant_timeout())

    def _hold_broken(self, event: EventData) -> bool:
        return self._because(event, self._io_failure() or self._grant_lost() or self._peer_entered())

    def _grant_settled(self, event: EventData) -> bool:
        return self._available_since is not None and self._waited(self._available_since, self.timing.settle_s)

    def _should_back_off(self, event: EventData) -> bool:
        # A yielding side whose grant came after it yielded: both arbiters grant, both requesters
        # wait on their own arbiter. The side without priority lets go of REQ to break it.
        # It waits `settle_s` first: a peer that has just let go looks the same until its REQ arrives.
        conflict = not self.wins_ties and not self._backing_off and self._armed and self._grant
        if not (conflict and self._interlock()):
            self._conflict_since = None
            return False
        if self._conflict_since is None:
            self._conflict_since = self._now
        if not self._waited(self._conflict_since, self.timing.settle_s):
            return False
        return self._because(event, f"back off: {self.peer} has priority")

    def _backed_off(self, event: EventData) -> bool:
        return self._backing_off and not self._grant and self._because(event, "grant fell: request again")

    # --- the reasons ('' when all is well) --------------------------------------------------------

    def _io_failure(self) -> str:
        fault = self._io.fault()
        return f"I/O {self._io.name}: {fault.reason}" if fault is not None else self._write_error

    def _grant_timeout(self) -> str:
        if not self._waited(self._requested_at, self.timing.grant_timeout_s):
            return ""
        t = f"{self.timing.grant_timeout_s:g} s"
        if self._backing_off:
            return f"grant from {self.peer} did not fall within {t} after backing off"
        if self._grant and self._armed and self._interlock():
            return f"zone still granted to {self.peer} after {t}"
        if not self._grant:
            return f"no grant from {self.peer} within {t}"
        if not self._armed:
            return f"grant from {self.peer} was already high at the request and did not fall within {t}"
        if not self._peer_clear:
            return f"{self.peer} did not clear the zone within {t}"
        return f"grant from {self.peer} not steady for {self.timing.settle_s:g} s within {t}"

    def _clear_timeout(self) -> str:
        waited = self._granted_since is not None and not self._peer_clear and self._waited(
            self._granted_since, self.timing.clear_timeout_s)
        return (f"{self.peer} did not clear the zone within {self.timing.clear_timeout_s:g} s of granting"
                if waited else "")

    def _grant_lost(self) -> str:
        if self._grant or (self.state is ZoneState.LEAVING and self._robot_clear):
            return ""
        where = "before entering" if self.state is ZoneState.GRANTED else "while inside the zone"
        return f"grant from {self.peer} lost {where}"

    def _peer_entered(self) -> str:
        if self._peer_clear or (self.state is ZoneState.LEAVING and self._robot_clear):
            return ""
        return f"{self.peer} robot entered the zone while we hold it"

    def _released(self, event: EventData) -> bool:
        return self._robot_clear and not self._grant

    def _release_timed_out(self, event: EventData) -> bool:
        late = self._robot_clear and self._waited(self._released_at, self.timing.release_timeout_s)
        return late and self._because(
            event, f"{self.peer} kept the grant {self.timing.release_timeout_s:g} s after release")

    @staticmethod
    def _because(event: EventData, reason: str) -> bool:
        if reason:
            event.kwargs["reason"] = reason
        return bool(reason)

    # --- effects ----------------------------------------------------------------------------------

    def _on_request(self, event: EventData) -> None:
        self._requested_at = self._now
        self._backing_off = False
        self._granted_since = self._available_since = self._conflict_since = None
        self._grant = self._read(self.signals.grant_in, False)
        self._armed = not self._grant

    def _on_back_off(self, event: EventData) -> None:
        self._backing_off = True
        self._armed = False
        self._available_since = self._granted_since = self._conflict_since = None

    def _on_request_again(self, event: EventData) -> None:
        self._backing_off = False
        self._armed = True

    def _on_entered(self, event: EventData) -> None:
        self._robot_clear = False

    def _on_left(self, event: EventData) -> None:
        self._robot_clear = True
        self._released_at = self._now

    def _on_release(self, event: EventData) -> None:
        self._released_at = self._now
        self._backing_off = False

    def _on_fault(self, event: EventData) -> None:
        self._reason = event.kwargs["reason"]
        self._backing_off = False


class ZoneArbiter(_ZoneMachine):
    """Grants the zone to the peer's requester while our own requester (if any) does not hold it."""

    side = "arbiter"

    def __init__(self, zone: str, io: DigitalIO, signals: ZoneSignals, clock: Clock,
                 timing: ZoneTiming | None = None, *, peer: str = "peer",
                 local: ZoneRequester | None = None, wins_ties: bool = True, history_size: int = 200) -> None:
        super().__init__(zone, io, clock, peer, history_size)
        if signals.peer_request_in is None or signals.peer_grant_out is None:
            raise ZoneConfigError(f"zone {zone!r}: an arbiter needs peer_request_in and peer_grant_out")
        _check_signal(zone, io, "peer_request_in", signals.peer_request_in, "in")
        _check_signal(zone, io, "peer_grant_out", signals.peer_grant_out, "out")
        self._request_in: str = signals.peer_request_in
        self._grant_out: str = signals.peer_grant_out
        self.timing = timing or ZoneTiming()
        self.local = local
        self.wins_ties = wins_ties
        self._peer_request = False
        self._request_since: float | None = None
        A = ArbiterState
        self._build(ArbiterState, A.IDLE, [
            {"trigger": "poll", "source": A.IDLE, "dest": A.GRANTING, "conditions": self._may_grant},
            {"trigger": "poll", "source": A.GRANTING, "dest": A.IDLE, "conditions": self._request_gone},
        ])

    @property
    def state(self) -> ArbiterState:
        return self._model.state

    @property
    def granting(self) -> bool:
        return self.state is ArbiterState.GRANTING

    def status(self) -> dict[str, Any]:
        return {"zone": self.zone, "side": self.side, "state": self.state.name, "write_error": self._write_error,
                "signals": {"peer_request_in": self._io.read(self._request_in),
                            "peer_grant_out": self._io.read(self._grant_out)}}

    def poll(self, now: float) -> None:
        """Sample the peer's request and grant or withdraw; never blocks."""
        self._now = now
        self._service_outputs()
        self._peer_request = self._read(self._request_in, False) and self._io.fault() is None
        if not self._peer_request:
            self._request_since = None
        elif self._request_since is None:
            self._request_since = now
        # Most ticks nothing can move (no request while IDLE, request standing while GRANTING): skip
        # the machine then; the transitions' own conditions decide the rest.
        if self.granting != self._peer_request:
            self._model.trigger("poll", old=self.state)

    def _outputs(self) -> dict[str, bool]:
        return {self._grant_out: self.granting}

    def _may_grant(self, event: EventData) -> bool:
        if self._request_since is None or not self._waited(self._request_since, self.timing.settle_s):
            return False
        local = self.local
        if local is not None:
            if local.holding:
                return False
            # Tie rule: the side with priority never yields; the other yields unless it already has
            # a standing grant of its own (then the peer is waiting on its own arbiter, not on us).
            if local.requesting and (self.wins_ties or local.has_grant):
                return False
        event.kwargs["reason"] = f"{self.peer} requested"
        return True

    def _request_gone(self, event: EventData) -> bool:
        if self._peer_request:
            return False
        event.kwargs["reason"] = f"{self.peer} released" if self._io.fault() is None else "I/O fault"
        return True


class ZonePeer:
    """One side of a zone shared by two of our stations: its requester and its arbiter, polled together."""

    def __init__(self, zone: str, io: DigitalIO, signals: ZoneSignals, clock: Clock,
                 timing: ZoneTiming | None = None, *, wins_ties: bool, peer: str = "peer",
                 history_size: int = 200) -> None:
        timing = timing or ZoneTiming()
        self.requester = ZoneRequester(zone, io, signals, clock, timing, peer=peer, wins_ties=wins_ties,
                                       interlock=lambda: self.arbiter.granting, history_size=history_size)
        self.arbiter = ZoneArbiter(zone, io, signals, clock, timing, peer=peer, local=self.requester,
                                   wins_ties=wins_ties, history_size=history_size)

    def poll(self, now: float) -> None:
        """Arbiter first, so the requester sees this tick's grant decision."""
        self.arbiter.poll(now)
        self.requester.poll(now)

    def subscribe(self, listener: ZoneListener) -> Callable[[], None]:
        off_requester = self.requester.subscribe(listener)
        off_arbiter = self.arbiter.subscribe(listener)

        def unsubscribe() -> None:
            off_requester()
            off_arbiter()

        return unsubscribe

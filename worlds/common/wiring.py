"""Simulated wiring between stations' digital I/O: cables with delays, and the faults real cables have.

Each station side gets a `WiredIO`, a `DigitalIO` with the signal names of its controller
(``digital_out0`` ...). `Wiring.connect` runs a wire from one side's output to another side's input
with its own delay (a relay, an I/O module's scan, a WiFi I/O module's cycle). Nothing moves between
calls to `Wiring.step(now)`: a write is stamped with the clock time, and the first step at or after
``write time + delay`` delivers it, so a run is fixed by the clock, the delays and the seed.

Fault hooks act where a wire arrives (on an input), for a time or until `sim_restore`:

- `sim_drop`: the bit is lost and reads false (cut wire, I/O module offline);
- `sim_stick`: the bit is frozen at a value (welded relay, frozen module);
- `sim_bounce`: the bit chatters, reading a random value at every step;
- `sim_link_lost`: the whole side's link is down: `fault()` reports it and writes fail.

Wires keep their order (FIFO), as a cable does: jitter never lets a later change overtake an earlier
one. Randomness (jitter, chatter) comes from the `numpy.random.Generator` passed in.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from devices.base import Clock, DeviceFault, OpStatus
from devices.interfaces import Direction

# A step delivers changes due "now"; a tolerance keeps 0.1 + 0.2 from missing the step at 0.3.
_TIME_EPS = 1e-9


@dataclass
class Wire:
    """One cable from an output to an input; `in_flight` holds (delivery time, value), oldest first."""

    source: WiredIO
    output: str
    dest: WiredIO
    input: str
    delay_s: float
    jitter_s: float = 0.0
    in_flight: deque[tuple[float, bool]] = field(default_factory=deque)


@dataclass
class _InputFault:
    kind: str                # "drop", "stick", "bounce"
    until: float | None      # station time the fault ends, None: until sim_restore
    value: bool = False      # for "stick"


class WiredIO:
    """One station side's digital I/O on the simulated wiring (made by `Wiring.side`)."""

    def __init__(self, wiring: Wiring, name: str, signals: Mapping[str, Direction]) -> None:
        for signal, direction in signals.items():
            if direction not in ("in", "out"):
                raise ValueError(f"{name}: signal {signal!r} has direction {direction!r}; use 'in' or 'out'")
        self.name = name
        self._wiring = wiring
        self._signals = dict(signals)
        self._outputs = {s: False for s, d in signals.items() if d == "out"}
        self._delivered = {s: False for s, d in signals.items() if d == "in"}   # what the wire brought
        self._inputs = dict(self._delivered)                                    # what a read returns
        self._faults: dict[str, _InputFault] = {}
        self._link_lost = False
        self._connected = False

    # --- Device ----------------------------------------------------------------------------------

    def connect(self, timeout_s: float) -> None:
        if self._link_lost:
            raise DeviceFault(self.name, "link lost (simulated)", code="link_lost")
        self._connected = True

    def close(self) -> None:
        self._connected = False

    def fault(self) -> DeviceFault | None:
        if self._link_lost:
            return DeviceFault(self.name, "link lost (simulated)", code="link_lost")
        return None

    # --- DigitalIO -------------------------------------------------------------------------------

    def signals(self) -> Mapping[str, Direction]:
        return dict(self._signals)

    def read(self, signal: str) -> bool:
        if signal in self._inputs:
            return self._inputs[signal]
        if signal in self._outputs:
            return self._outputs[signal]
        raise KeyError(f"{self.name}: no signal {signal!r}")

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        description = f"{self.name}.{signal} = {int(value)}"
        if signal not in self._signals:
            return OpStatus.failed(DeviceFault(self.name, f"no signal {signal!r}", code="unknown_signal"),
                                   description)
        if signal not in self._outputs:
            return OpStatus.failed(DeviceFault(self.name, f"{signal} is an input", code="not_output"),
                                   description)
        if self._link_lost:
            return OpStatus.failed(DeviceFault(self.name, "link lost (simulated)", code="link_lost"),
                                   description)
        value = bool(value)
        if self._outputs[signal] != value:
            self._outputs[signal] = value
            self._wiring._emit(self, signal, value)
        return OpStatus.finished(None, description)

    # --- test hooks ------------------------------------------------------------------------------

    def sim_drop(self, signal: str, duration_s: float | None = None) -> None:
        """The input reads false for `duration_s` (None: until `sim_restore`)."""
        self._set_fault(signal, "drop", duration_s)

    def sim_stick(self, signal: str, value: bool | None = None, duration_s: float | None = None) -> None:
        """The input is frozen at `value` (None: the value it reads now)."""
        self._set_fault(signal, "stick", duration_s, self.read(signal) if value is None else bool(value))

    def sim_bounce(self, signal: str, duration_s: float | None = None) -> None:
        """The input chatters: every step it reads a random value."""
        self._set_fault(signal, "bounce", duration_s)

    def sim_restore(self, signal: str | None = None) -> None:
        """End the fault on `signal` (None: on every input) at the next step."""
        if signal is None:
            self._faults.clear()
        else:
            self._faults.pop(signal, None)

    def sim_link_lost(self, lost: bool = True) -> None:
        self._link_lost = lost

    def sim_faults(self) -> dict[str, str]:
        """The inputs that have a fault now, with its kind."""
        return {signal: fault.kind for signal, fault in self._faults.items()}

    def values(self) -> dict[str, bool]:
        """Every signal's value now (inputs as read), for a recorder."""
        return {**self._outputs, **self._inputs}

    def _set_fault(self, signal: str, kind: str, duration_s: float | None, value: bool = False) -> None:
        if signal not in self._inputs:
            where = "an output" if signal in self._outputs else "not a signal"
            raise ValueError(f"{self.name}: {signal!r} is {where}; faults are set on the input a wire reaches")
        if duration_s is not None and duration_s < 0:
            raise ValueError(f"fault duration must not be negative, got {duration_s}")
        until = None if duration_s is None else self._wiring.clock.now() + duration_s
        self._faults[signal] = _InputFault(kind, until, value)

    def _step(self, now: float, rng: np.random.Generator) -> None:
        if not self._faults:
            self._inputs.update(self._delivered)
            return
        for signal, ending in list(self._faults.items()):
            if ending.until is not None and now >= ending.until - _TIME_EPS:
                del self._faults[signal]
        for signal, delivered in self._delivered.items():
            fault = self._faults.get(signal)
            if fault is None:
                self._inputs[signal] = delivered
            elif fault.kind == "drop":
                self._inputs[signal] = False
            elif fault.kind == "stick":
                self._inputs[signal] = fault.value
            else:
                self._inputs[signal] = bool(rng.integers(2))


class Wiring:
    """All the wires between a line's station sides, stepped once per tick on the station clock."""

    def __init__(self, clock: Clock, rng: np.random.Generator) -> None:
        self.clock = clock
        self._rng = rng
        self._sides: dict[str, WiredIO] = {}
        self._wires: list[Wire] = []
        self._from: dict[tuple[str, str], list[Wire]] = {}
        self._into: dict[tuple[str, str], Wire] = {}

    def side(self, name: str, signals: Mapping[str, Direction]) -> WiredIO:
        """A station side's I/O with these signals; names are unique across the wiring."""
        if name in self._sides:
            raise ValueError(f"wiring already has a side named {name!r}")
        io = WiredIO(self, name, signals)
        self._sides[name] = io
        return io

    def connect(self, source: WiredIO, output: str, dest: WiredIO, input: str, *,
                delay_s: float = 0.0, jitter_s: float = 0.0) -> Wire:
        """Run a wire from `source.output` to `dest.input`; an output may feed several inputs."""
        if source.signals().get(output) != "out":
            raise ValueError(f"{source.name}: {output!r} is not an output")
        if dest.signals().get(input) != "in":
            raise ValueError(f"{dest.name}: {input!r} is not an input")
        if (dest.name, input) in self._into:
            raise ValueError(f"{dest.name}.{input} is already wired")
        if delay_s < 0 or jitter_s < 0:
            raise ValueError(f"delay and jitter must not be negative, got {delay_s}, {jitter_s}")
        wire = Wire(source, output, dest, input, float(delay_s), float(jitter_s))
        self._wires.append(wire)
        self._from.setdefault((source.name, output), []).append(wire)
        self._into[(dest.name, input)] = wire
        # A new wire carries the output's present level, like a cable plugged into a live terminal.
        if source.read(output):
            self._schedule(wire, self.clock.now(), True)
        return wire

    def wires(self) -> list[Wire]:
        return list(self._wires)

    def step(self, now: float) -> None:
        """Deliver every change due by `now`, then apply the input faults."""
        for wire in self._wires:
            while wire.in_flight and wire.in_flight[0][0] <= now + _TIME_EPS:
                _, value = wire.in_flight.popleft()
                wire.dest._delivered[wire.input] = value
        for io in self._sides.values():
            io._step(now, self._rng)

    def _emit(self, source: WiredIO, output: str, value: bool) -> None:
        now = self.clock.now()
        for wire in self._from.get((source.name, output), ()):
            self._schedule(wire, now, value)

    def _schedule(self, wire: Wire, now: float, value: bool) -> None:
        due = now + wire.delay_s
        if wire.jitter_s > 0:
            due += float(self._rng.uniform(0.0, wire.jitter_s))
        if wire.in_flight:
            due = max(due, wire.in_flight[-1][0])  # FIFO: a cable never reorders
        wire.in_flight.append((due, value))

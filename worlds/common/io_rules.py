"""Simulated wiring that answers: an input that follows an output (or a condition) after a delay, a pulse,
a periodic signal, an answer that sometimes never comes.

A station file says it in its ``[sim.inputs]`` table, one entry per input the world drives, so a
peripheral without a simulator of its own (a press's "done", a door switch, a light barrier) can be
simulated without writing Python::

    [sim.inputs.digital_in2]
    follows = "digital_out1"          # on 0.5 s after digital_out1 turns on, off when it turns off
    delay_s = 0.5

    [sim.inputs.digital_in3]
    every_s = 20.0                    # a 0.2 s pulse every 20 s (an operator's request button)
    pulse_s = 0.2

A *condition* is one or more names joined by ``and``, each optionally preceded by ``not``: the
robot's signals (``digital_out0``, ``tool_in1``) and the places' states (``press.loaded``,
``press.empty``). It is read, never evaluated.

Every answer is on the station clock and every fault draw comes from a random stream seeded by the
world's seed and the input's name, so the same seed gives the same run, and adding a rule for one
input does not change the draws of another.
"""

from __future__ import annotations

import random
import re
from collections.abc import Callable, Collection
from dataclasses import dataclass, field

EPS_S = 1e-9
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)?$")


@dataclass(frozen=True)
class SignalCondition:
    """Names joined by ``and``, each maybe negated: true when every term reads as required."""

    terms: tuple[tuple[str, bool], ...]     # (name, wanted value)
    text: str

    @property
    def names(self) -> list[str]:
        return [name for name, _ in self.terms]

    def holds(self, read: Callable[[str], bool]) -> bool:
        return all(read(name) == wanted for name, wanted in self.terms)

    def __str__(self) -> str:
        return self.text


def parse_signal_condition(text: str, known: Collection[str]) -> SignalCondition:
    """`text` as a `SignalCondition`; ValueError naming the part that does not read or is unknown."""
    if not isinstance(text, str) or not text.strip():
        raise ValueError("expected a condition such as \"digital_out0\" or \"digital_out0 and press.loaded\"")
    terms = []
    for part in re.split(r"\s+and\s+", text.strip()):
        words = part.split()
        negated = len(words) == 2 and words[0] == "not"
        name = words[-1] if len(words) in (1, 2) else ""
        if (len(words) == 2 and not negated) or not _NAME.match(name) or name in ("and", "not"):
            raise ValueError(f"cannot read {part.strip()!r} in {text!r}: write NAME or not NAME, joined by 'and'")
        if name not in known:
            raise ValueError(f"unknown signal {name!r} in {text!r} (known: {', '.join(sorted(known))})")
        terms.append((name, not negated))
    return SignalCondition(tuple(terms), " ".join(text.split()))


@dataclass
class InputRule:
    """What drives one simulated input.

    *Following* (`condition`, no `pulse_s`): on `delay_s` after the condition turns true, off
    `off_delay_s` after it turns false (a relay with on- and off-delay). *Pulse* (`condition` and
    `pulse_s`): each time the condition turns true, on after `delay_s` for `pulse_s`. *Periodic*
    (`every_s`, no condition): a `pulse_s` pulse every `every_s`, the first `delay_s` after the start.
    `fault_rate`: the share of answers (rises, pulses) that never come, drawn per answer.
    `invert`: the input reads the opposite (a normally-closed contact).
    """

    input: str
    condition: SignalCondition | None = None
    delay_s: float = 0.0
    off_delay_s: float = 0.0
    pulse_s: float = 0.0
    every_s: float = 0.0
    fault_rate: float = 0.0
    invert: bool = False
    seed: int = 0
    value: bool = False
    answers: int = 0            # answers given (rises of the input)
    missed: int = 0             # answers that never came (the fault rate, or a jam)
    blocked: bool = False       # a test hook: no answer comes while set (a jammed press)
    _was: bool = False
    _changes: list[tuple[float, bool]] = field(default_factory=list)
    _next_period: float | None = None
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if (self.condition is None) == (self.every_s <= 0):
            raise ValueError(f"{self.input}: give either follows = CONDITION or every_s = SECONDS")
        if self.every_s > 0 and self.pulse_s <= 0:
            raise ValueError(f"{self.input}: a periodic signal needs pulse_s > 0 (how long each pulse lasts)")
        if self.every_s > 0 and self.pulse_s >= self.every_s:
            raise ValueError(f"{self.input}: pulse_s must be shorter than every_s")
        if not 0.0 <= self.fault_rate <= 1.0:
            raise ValueError(f"{self.input}: fault_rate is a share from 0 to 1, got {self.fault_rate:g}")
        # A string seed is hashed the same way in every process (random.seed, version 2).
        self._rng = random.Random(f"{self.seed}:{self.input}")

    def _answers(self) -> bool:
        """Draw whether this answer comes (always one draw per answer, so the stream stays aligned)."""
        lost = self._rng.random() < self.fault_rate
        if lost or self.blocked:
            self.missed += 1
            return False
        return True

    def step(self, now: float, read: Callable[[str], bool]) -> bool:
        """The input's value at station time `now` (call once per world step, time never going back)."""
        if self.condition is not None:
            holds = self.condition.holds(read)
            if holds and not self._was:
                if self.pulse_s <= 0:
                    self._changes = []      # a pending off-delay is cancelled: the condition is back
                if self._answers():
                    self._changes.append((now + self.delay_s, True))
                    if self.pulse_s > 0:
                        self._changes.append((now + self.delay_s + self.pulse_s, False))
            elif self._was and not holds and self.pulse_s <= 0:
                self._changes = [(now + self.off_delay_s, False)]
            self._was = holds
        else:
            if self._next_period is None:
                self._next_period = now + self.delay_s
            while self._next_period <= now + EPS_S:
                start = self._next_period
                if self._answers():
                    self._changes += [(start, True), (start + self.pulse_s, False)]
                self._next_period = start + self.every_s
        self._changes.sort(key=lambda change: change[0])
        while self._changes and self._changes[0][0] <= now + EPS_S:
            _, value = self._changes.pop(0)
            if value and not self.value:
                self.answers += 1
            self.value = value
        return self.value != self.invert

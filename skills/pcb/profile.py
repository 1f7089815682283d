"""Hot-air dwell profiles: how long the nozzle blows at which stand-off before the part is lifted.

A profile is one or more stages, written ``STANDOFF:SECONDS`` and separated by commas, e.g.
``"8:4, 1.5:14"``: 4 s with the nozzle 8 mm above the part's top (preheat: the air that reaches the
part is much cooler), then 14 s at 1.5 mm (reflow). The hot air stays on from the first stage to the
lift. Rework stations are programmed the same way, per package: a large QFP needs several times the
heat of an 0603 (its joints' heat capacity), and too long a dwell overheats the part and the board.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cell.tree.ports import PortType

MAX_STANDOFF_MM = 50.0
MAX_STAGE_S = 600.0


@dataclass(frozen=True)
class DwellProfile:
    """Stages of (stand-off above the part's top in mm, seconds)."""

    stages: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        if not self.stages:
            raise ValueError("a dwell profile needs at least one stage STANDOFF:SECONDS")
        for standoff, seconds in self.stages:
            if not 0.0 <= standoff <= MAX_STANDOFF_MM:
                raise ValueError(f"stand-off {standoff:g} mm is outside 0..{MAX_STANDOFF_MM:g} mm")
            if not 0.0 < seconds <= MAX_STAGE_S:
                raise ValueError(f"dwell {seconds:g} s is outside (0, {MAX_STAGE_S:g}] s")

    @classmethod
    def parse(cls, text: str) -> DwellProfile:
        stages = []
        for piece in text.split(","):
            piece = piece.strip()
            if not piece:
                continue
            standoff, sep, seconds = piece.partition(":")
            if not sep:
                raise ValueError(f"expected STANDOFF:SECONDS stages separated by commas, got {piece!r}")
            try:
                stages.append((float(standoff), float(seconds)))
            except ValueError:
                raise ValueError(f"expected numbers in STANDOFF:SECONDS, got {piece!r}") from None
        return cls(tuple(stages))

    @property
    def total_s(self) -> float:
        return sum(s for _, s in self.stages)

    def __str__(self) -> str:
        return ", ".join(f"{a:g}:{b:g}" for a, b in self.stages)


def _coerce(value: Any) -> DwellProfile:
    if isinstance(value, DwellProfile):
        return value
    if isinstance(value, str):
        return DwellProfile.parse(value)
    raise TypeError(f"expected a dwell profile 'STANDOFF:SECONDS, ...', got {value!r}")


PROFILE = PortType("DwellProfile", DwellProfile.parse, _coerce, to_text=str, model_type="std::string")

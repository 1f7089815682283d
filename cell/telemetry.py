"""The station's observation bus: what skills and devices saw, for whoever watches.

Skills publish what a person debugging the cell wants to see (a camera frame with its overlays, a
measurement and verdict tagged with the part id, a motion target, an IBVS error); the recorder, the
daemon's operator page and scenario checks subscribe. Publishing never waits: listeners must be quick
and hand heavy work (JPEG encoding) to their own threads. Skills do not know who listens.

Topics and their payloads (all keyword arguments):
- ``frame``: camera (role), image (ndarray), timestamp, seq, overlays (list of `Overlay`)
- ``measurement``: part_id, part (type or None), values (dict of numbers), verdict, reasons
- ``located``: part_id, part, x_mm, y_mm, angle_deg, score, camera
- ``target``: robot (role), pose (`algo.geometry.Pose`) or joints
- ``part``: part_id, step, location (a part moved or its fate is known)
- ``zone``: zone, side, state, signals (dict)
- any other topic a station adds (``ibvs``, ``laser``, ...)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

Listener = Callable[[str, dict[str, Any]], None]


@dataclass(frozen=True)
class Overlay:
    """Something drawn over an image, in its pixel coordinates.

    kind: ``contour`` (points: Nx2), ``circle`` (center, radius), ``line`` / ``arrow`` (points: 2x2),
    ``point`` (center), ``text`` (center, label). colour as (r, g, b).
    """

    kind: str
    points: Sequence[Sequence[float]] = ()
    center: tuple[float, float] | None = None
    radius: float = 0.0
    label: str = ""
    colour: tuple[int, int, int] = (0, 255, 0)
    extra: dict[str, Any] = field(default_factory=dict)


class Telemetry:
    def __init__(self) -> None:
        self._listeners: list[tuple[set[str] | None, Listener]] = []

    def subscribe(self, listener: Listener, topics: Sequence[str] | None = None) -> None:
        self._listeners.append((set(topics) if topics is not None else None, listener))

    def publish(self, topic: str, **payload: Any) -> None:
        for topics, listener in self._listeners:
            if topics is None or topic in topics:
                listener(topic, payload)

    @property
    def active(self) -> bool:
        """True when someone listens: a skill may skip building an expensive payload otherwise."""
        return bool(self._listeners)

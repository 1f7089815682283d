"""Where every part of the QC cell is: the feeder, the gripper, a storage slot, the reject bin, dropped.

In a line (`worlds.line.world`) two more: the mobile robot's deck (``amr``, a part handed over) and
``delivered`` (the AMR took it away to the start of the line); there the feeder is the neighbour's
unloading section, where the SCARA lays the parts it brings.

The world moves parts only through `Places.move`, which takes a part out of the container it is in
and puts it in the next one, and logs the arrival. `check()` proves the bookkeeping: every part is in
exactly one container and says so itself (never nowhere, never two places), no slot holds two parts,
the gripper holds at most one. `audit()` compares the station's part records with this ground
truth: what the station says it did against where the parts really are and what they really are.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from catalog.parts import PartGeometry
from worlds.imaging.render import PlacedPart
from worlds.qc.parts import MadePart

FEEDER = "feeder"
GRIPPER = "gripper"
REJECT_BIN = "reject_bin"
DROPPED = "dropped"
SHIPPED = "shipped"          # on a full pallet the operator took away
AMR = "amr"                  # on the mobile robot's deck at the dock (a line's hand-off)
DELIVERED = "delivered"      # the mobile robot took it away (it left the cell)
STORAGE_PREFIX = "storage:"
# Where a part's quality fate is decided: the station's record names one of these as its destination.
FATE_PLACES = (REJECT_BIN, AMR)


def storage_place(slot: int) -> str:
    return f"{STORAGE_PREFIX}{slot}"


@dataclass(eq=False)
class SimPart:
    """One physical part in the cell."""

    id: str
    geometry: PartGeometry
    made: MadePart | None               # None: a foreign object a test put there (a blocker in a slot)
    place: str
    lying: PlacedPart | None = None     # where it lies on a surface (feeder table, pallet, floor)
    top_z: float = 0.0                  # height of its top face (mm, robot base frame)
    held: tuple[float, float, float] | None = None  # in the gripper: part origin x, y and angle in the tool frame
    history: list[tuple[float, str]] = field(default_factory=list)

    @property
    def foreign(self) -> bool:
        return self.made is None

    def to_json(self) -> dict[str, Any]:
        made = self.made
        return {"id": self.id, "place": self.place,
                "made_as": made.made_as if made is not None else None,
                "defect": made.defect if made is not None else "foreign",
                "truth_reasons": list(made.truth_reasons) if made is not None else [],
                "at": [round(self.lying.x_mm, 3), round(self.lying.y_mm, 3)] if self.lying is not None else None}


class Places:
    """Every container of the cell and the parts in it."""

    def __init__(self, slots: int) -> None:
        self.parts: list[SimPart] = []
        self.feeder: list[SimPart] = []
        self.gripper: list[SimPart] = []
        self.slots: list[list[SimPart]] = [[] for _ in range(slots)]
        self.reject_bin: list[SimPart] = []
        self.dropped: list[SimPart] = []
        self.shipped: list[SimPart] = []
        self.amr: list[SimPart] = []
        self.delivered: list[SimPart] = []
        # Called with (part, place, now) after every move (a line mirrors the cell's places in its own).
        self.listeners: list[Callable[[SimPart, str, float], None]] = []
        # Arrivals where a part's fate is decided (a slot, the bin) or where it was lost: (time, part, place).
        self.arrivals: list[tuple[float, SimPart, str]] = []
        self.version = 0                 # counts every change, so the world recomputes only after one
        self.made_count = 0

    def _container(self, place: str) -> list[SimPart]:
        if place.startswith(STORAGE_PREFIX):
            return self.slots[int(place[len(STORAGE_PREFIX):])]
        return {FEEDER: self.feeder, GRIPPER: self.gripper, REJECT_BIN: self.reject_bin, DROPPED: self.dropped,
                SHIPPED: self.shipped, AMR: self.amr, DELIVERED: self.delivered}[place]

    def add(self, part: SimPart, now: float) -> None:
        self.parts.append(part)
        self._container(part.place).append(part)
        part.history.append((now, part.place))
        self.version += 1
        if not part.foreign:
            self.made_count += 1

    def move(self, part: SimPart, place: str, now: float) -> None:
        old = self._container(part.place)
        old.remove(part)
        self._container(place).append(part)
        part.place = place
        part.history.append((now, place))
        self.version += 1
        if place.startswith(STORAGE_PREFIX) or place in (*FATE_PLACES, DROPPED):
            self.arrivals.append((now, part, place))
        for listener in self.listeners:
            listener(part, place, now)

    def made(self) -> list[SimPart]:
        """Parts the feeder made (no foreign blockers)."""
        return [p for p in self.parts if not p.foreign]

    def in_storage(self) -> list[SimPart]:
        return [p for slot in self.slots for p in slot] + self.shipped

    # -- invariants -------------------------------------------------------------------------------
    def check(self, held_id: str | None = None) -> list[str]:
        """Why the bookkeeping is inconsistent (empty when it is not)."""
        problems: list[str] = []
        containers: list[tuple[str, list[SimPart]]] = [
            (FEEDER, self.feeder), (GRIPPER, self.gripper), (REJECT_BIN, self.reject_bin), (DROPPED, self.dropped),
            (SHIPPED, self.shipped), (AMR, self.amr), (DELIVERED, self.delivered),
            *((storage_place(k), slot) for k, slot in enumerate(self.slots))]
        seen: dict[int, str] = {}
        for place, items in containers:
            for part in items:
                if id(part) in seen:
                    problems.append(f"part {part.id} is in two places: {seen[id(part)]} and {place}")
                seen[id(part)] = place
                if part.place != place:
                    problems.append(f"part {part.id} is in {place} but says it is in {part.place}")
        for part in self.parts:
            if id(part) not in seen:
                problems.append(f"part {part.id} is nowhere (it says {part.place})")
        if len(self.gripper) > 1:
            problems.append(f"the gripper holds {len(self.gripper)} parts: {', '.join(p.id for p in self.gripper)}")
        for k, slot in enumerate(self.slots):
            if len(slot) > 1:
                problems.append(f"storage slot {k} holds {len(slot)} parts: {', '.join(p.id for p in slot)}")
        held = self.gripper[0].id if self.gripper else None
        if held != held_id:
            problems.append(f"the vacuum cup holds {held_id or 'nothing'} but the gripper place has "
                            f"{held or 'nothing'}")
        for part in self.gripper:
            if part.held is None:
                problems.append(f"part {part.id} is in the gripper without a grip")
        return problems

    # -- the station's records against the truth ------------------------------------------------
    def audit(self, records: Iterable[Any]) -> tuple[list[str], int]:
        """Disagreements between part records and the truth, and the number of lost parts.

        `records` are the run's part records (`cell.records.PartRecord` or anything with its fields).
        A finished record is matched with the last unmatched arrival at its destination before it was
        finished (the station finishes a record as soon as it has put the part down); a part's arrival
        counts once, where it first came to one of those places. A part is lost
        when it is neither in the feeder, a slot (or a shipped pallet), the reject bin, nor accounted
        for by an interrupted record (a part in the gripper or dropped when the run stopped).
        """
        problems: list[str] = []
        rows = [_Row(r) if isinstance(r, dict) else r for r in records]
        done = sorted((r for r in rows if r.status == "done"), key=lambda r: (r.finished_station or 0.0, r.id))
        # A part's fate is where it first arrived among those places; a later move (a stored part taken
        # on to the mobile robot in a line) is not a new fate.
        fate: list[tuple[float, SimPart, str]] = []
        fated: set[int] = set()
        for t, part, place in self.arrivals:
            if (place in FATE_PLACES or place.startswith(STORAGE_PREFIX)) and id(part) not in fated:
                fated.add(id(part))
                fate.append((t, part, place))
        used: set[int] = set()
        for record in done:
            finished = (record.finished_station or 0.0) + 1e-6
            candidates = [i for i, (t, _, place) in enumerate(fate)
                          if i not in used and place == record.destination and t <= finished]
            if not candidates:
                problems.append(f"{record.id}: recorded in {record.destination}, but no part arrived there")
                continue
            i = candidates[-1]
            used.add(i)
            problems.extend(_compare(record, fate[i][1]))
        for i, (t, part, place) in enumerate(fate):
            if i not in used and not part.foreign:
                problems.append(f"part {part.id} arrived in {place} at {t:.2f} s with no finished record")
        interrupted = [r for r in rows if r.status == "interrupted" and r.location in (GRIPPER, DROPPED)]
        unaccounted = [p for p in self.made() if p.place in (GRIPPER, DROPPED)]
        return problems, max(0, len(unaccounted) - len(interrupted))


class _Row:
    """A part record given as a dict (`PartRecord.to_json()`), read like the record itself."""

    def __init__(self, data: dict[str, Any]) -> None:
        self.__dict__.update(data)

    def __getattr__(self, name: str) -> Any:
        return None


def _compare(record: Any, part: SimPart) -> list[str]:
    made = part.made
    if made is None:
        return [f"{record.id}: the part in {record.destination} is a foreign object, not a part the feeder made"]
    problems = []
    truth = "accept" if made.good else "reject"
    where = record.destination
    if record.verdict != truth:
        why = "it is within every tolerance" if made.good else f"it has {', '.join(made.truth_reasons)}"
        problems.append(f"{record.id}: verdict {record.verdict} for part {part.id} ({made.made_as or 'foreign shape'}, "
                        f"made {made.defect or 'good'}), but {why}")
    if (where.startswith(STORAGE_PREFIX) or where == AMR) and record.verdict != "accept":
        problems.append(f"{record.id}: a rejected part was put in {where}")
    if where == REJECT_BIN and record.verdict != "reject":
        problems.append(f"{record.id}: an accepted part was put in the reject bin")
    if not made.good and record.verdict == "reject" and set(record.reasons or ()) != set(made.truth_reasons):
        problems.append(f"{record.id}: reasons {sorted(record.reasons or ())} for part {part.id}, truth "
                        f"{sorted(made.truth_reasons)}")
    if made.true_type is not None and record.part_type not in (None, "unknown", made.true_type):
        problems.append(f"{record.id}: recorded as {record.part_type}, but part {part.id} is a {made.true_type}")
    return problems


def count_places(parts: Sequence[SimPart]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for part in parts:
        key = "storage" if part.place.startswith(STORAGE_PREFIX) or part.place == SHIPPED else part.place
        counts[key] = counts.get(key, 0) + 1
    return counts

"""Blackboards with BehaviorTree.CPP's scoping rules, one set per loaded tree (never class-level).

The root tree has a root scope; every ``<SubTree>`` gets its own scope whose parent is the scope of
the tree that contains it (``Blackboard::create(parent)``). A key is looked up as BT.CPP's
``Blackboard::getEntry`` does:

1. ``@key`` always means the root scope;
2. a key stored in this scope;
3. a key remapped by the SubTree element (``port="{outer}"``) lives in the parent, as ``outer``;
4. with ``_autoremap="true"``, every key not starting with ``_`` lives in the parent under its name;
5. otherwise the key is this scope's own.

Remapping is fixed when the tree is built, so each scope caches where a key lives; port bindings
hold the owning scope directly and a read is one dict lookup.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Mapping
from typing import Any

from algo.geometry import Pose
from cell.tree.ports import STR, PortType

Journal = deque  # deque[tuple[Blackboard, str]], bounded: see `new_journal`

JOURNAL_LIMIT = 100_000


def new_journal() -> deque[tuple[Blackboard, str]]:
    return deque(maxlen=JOURNAL_LIMIT)


class Blackboard:
    """One blackboard scope. Implements the script language's environment (get/contains/set)."""

    __slots__ = ("_resolved", "autoremap", "enums", "journal", "name", "parent", "remap", "root",
                 "sequence", "types", "values")

    def __init__(self, parent: Blackboard | None = None, *, autoremap: bool = False, name: str = "",
                 enums: Mapping[str, int] | None = None) -> None:
        self.parent = parent
        self.root: Blackboard = parent.root if parent is not None else self
        self.autoremap = autoremap
        self.name = name
        self.values: dict[str, Any] = {}
        self.types: dict[str, PortType] = {}
        # BT.CPP's per-entry ``sequence_id``: how many times each entry was written (WasEntryUpdated & co.).
        self.sequence: dict[str, int] = {}
        self.remap: dict[str, str] = {}
        self._resolved: dict[str, tuple[Blackboard, str]] = {}
        self.enums: Mapping[str, int] = enums if enums is not None else (
            parent.enums if parent is not None else {})
        # Shared by every scope of one tree: (scope, key) of each write, drained by the recorder each
        # tick. Bounded, so a run nobody records cannot grow it (the recorder also snapshots in full).
        self.journal: Journal | None = parent.journal if parent is not None else None

    # -- where a key lives --------------------------------------------------------------------------
    def resolve(self, key: str) -> tuple[Blackboard, str]:
        """The scope that owns `key` and its name there."""
        hit = self._resolved.get(key)
        if hit is not None:
            return hit
        if key.startswith("@"):
            hit = (self.root, key[1:])
        elif key in self.values:
            hit = (self, key)
        elif self.parent is not None and key in self.remap:
            hit = self.parent.resolve(self.remap[key])
        elif self.parent is not None and self.autoremap and not key.startswith("_"):
            hit = self.parent.resolve(key)
        else:
            hit = (self, key)
        self._resolved[key] = hit
        return hit

    def add_remapping(self, internal: str, external: str) -> None:
        self.remap[internal] = external
        self._resolved.pop(internal, None)

    # -- the script environment -----------------------------------------------------------------------
    def get(self, key: str) -> Any:
        owner, k = self.resolve(key)
        return owner.values[k]

    def contains(self, key: str) -> bool:
        owner, k = self.resolve(key)
        return k in owner.values

    def set(self, key: str, value: Any) -> None:
        owner, k = self.resolve(key)
        if isinstance(value, str):
            declared = owner.types.get(k)
            if declared is not None and declared.strong and declared is not STR:
                # BT.CPP: a string written into an entry of another type is parsed as that type.
                value = declared.parse(value)
        owner.values[k] = value
        sequence = owner.sequence
        sequence[k] = sequence.get(k, 0) + 1
        journal = self.journal
        if journal is not None:
            journal.append((owner, k))

    def sequence_id(self, key: str) -> int | None:
        """How many times the entry `key` was written, or None when there is no such entry."""
        owner, k = self.resolve(key)
        if k in owner.values or k in owner.types:
            return owner.sequence.get(k, 0)
        return None

    def unset(self, key: str) -> None:
        """Remove this scope's own entry `key`: its value and the type ports gave it, as BT.CPP's
        ``Blackboard::unset`` erases from its own storage only. A key that lives in a parent (remapped,
        ``_autoremap``) or an ``@key`` is not this scope's: nothing is removed."""
        if key.startswith("@") or self._lives_elsewhere(key):
            return
        self.types.pop(key, None)
        self.sequence.pop(key, None)
        if key in self.values:
            del self.values[key]
            if self.journal is not None:
                self.journal.append((self, key))

    def _lives_elsewhere(self, key: str) -> bool:
        owner, _ = self.resolve(key)
        return owner is not self

    def set_local(self, key: str, value: Any) -> None:
        """Store in this scope itself, whatever the remapping (SubTree literal ports)."""
        self.values[key] = value
        self.sequence[key] = self.sequence.get(key, 0) + 1
        self._resolved[key] = (self, key)

    # -- declared types ---------------------------------------------------------------------------------
    def declare(self, key: str, port_type: PortType) -> str | None:
        """Record the type a port gives `key`; return a message if another port gave it another type."""
        owner, k = self.resolve(key)
        previous = owner.types.get(k)
        if previous is None or not previous.strong:
            owner.types[k] = port_type
            return None
        if port_type.strong and previous.name != port_type.name and STR not in (previous, port_type):
            return (f"blackboard entry '{k}' is used as {previous.name} by one port and as "
                    f"{port_type.name} by another")
        return None

    def keys(self) -> list[str]:
        return list(self.values)

    def to_json(self) -> dict[str, Any]:
        return {k: json_value(v) for k, v in self.values.items()}

    def __repr__(self) -> str:
        return f"Blackboard({self.name or 'root'}, {len(self.values)} entries)"


def json_value(value: Any) -> Any:
    """A blackboard value as JSON: numbers, strings, booleans, lists; anything else as text."""
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, Pose):
        return value.as_list()
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, list | tuple):
        return [json_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): json_value(v) for k, v in value.items()}
    to_json = getattr(value, "to_json", None)
    if callable(to_json):
        return json_value(to_json())
    tolist = getattr(value, "tolist", None)
    if callable(tolist):
        return json_value(tolist())
    return str(value)

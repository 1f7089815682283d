"""What a running script sees: the blackboard scope it reads and writes, and the enum names."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

__all__ = ["ScriptEnv"]


class ScriptEnv(Protocol):
    """The blackboard scope of the node running the script (the tree loader implements it).

    Keys arrive as written in the script, ``@`` included for the root blackboard; the scope
    resolves remapping. `get` may return None for an entry that exists but holds no value yet (a
    declared port never written): scripts treat that as BT.CPP's empty value. `set` receives the
    value already converted to the type the entry holds (see `cell.tree.script`); for an entry with
    no value yet, or one holding a non-scalar type, a string is passed on unconverted and the scope
    converts it with the entry's port type (BT.CPP's per-entry string converter) or rejects it.
    """

    def get(self, key: str) -> Any:
        """The entry's value; KeyError when there is no such entry."""
        ...

    def contains(self, key: str) -> bool:
        """Whether the entry exists (it may still hold no value)."""
        ...

    def set(self, key: str, value: Any) -> None:
        """Create or overwrite the entry."""
        ...

    @property
    def enums(self) -> Mapping[str, int]:
        """Enum names usable as values in scripts (BT.CPP ``registerScriptingEnum``)."""
        ...

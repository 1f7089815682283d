"""The dict-backed script environment the script tests share."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


class DictEnv:
    """A blackboard scope over a dict; `None` values stand for entries that exist with no value."""

    def __init__(self, values: Mapping[str, Any] | None = None, enums: Mapping[str, int] | None = None) -> None:
        self.values: dict[str, Any] = dict(values or {})
        self._enums: dict[str, int] = dict(enums or {})

    def get(self, key: str) -> Any:
        return self.values[key]

    def contains(self, key: str) -> bool:
        return key in self.values

    def set(self, key: str, value: Any) -> None:
        self.values[key] = value

    @property
    def enums(self) -> Mapping[str, int]:
        return self._enums

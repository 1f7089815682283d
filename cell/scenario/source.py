"""A scenario file's text, parsed, with the line of every key, also inside arrays of tables.

`devices.params.TomlSource` finds the line of a dotted key; a scenario is mostly arrays of tables
(``[[events]]``, ``[[expect]]``), whose entries all share one key path. `ScenarioSource` numbers
them: the third ``[[events]]`` table is ``events[3]`` (counted from 1, as a person reads the file), so
an error in it reads ``FILE:LINE: error: events[3].at: malformed time ...`` with the line of that key.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from devices.params import Params, TomlSource

_ARRAY_HEADER = re.compile(r"^\s*\[\[\s*([A-Za-z0-9_\-]+)\s*\]\]\s*(#.*)?$")
_TABLE_HEADER = re.compile(r"^\s*\[[^\[]")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-]+|\"[^\"]*\"|'[^']*')\s*=")


def entry_name(array: str, number: int) -> str:
    """How entry `number` (from 1) of the array of tables `array` is named in messages."""
    return f"{array}[{number}]"


class ScenarioSource(TomlSource):
    def __init__(self, path: str | Path, text: str | None = None) -> None:
        super().__init__(path, text)
        self._entry_lines: dict[tuple[str, ...], int] = {}
        counts: dict[str, int] = {}
        current: str | None = None
        for number, line in enumerate(self.text.splitlines(), start=1):
            header = _ARRAY_HEADER.match(line)
            if header:
                array = header.group(1)
                counts[array] = counts.get(array, 0) + 1
                current = entry_name(array, counts[array])
                self._entry_lines[(current,)] = number
                continue
            if _TABLE_HEADER.match(line):
                current = None
                continue
            key = _KEY.match(line)
            if key and current is not None:
                name = key.group(1).strip("\"'")
                self._entry_lines.setdefault((current, name), number)
                brace = line.find("{", key.end())
                if brace >= 0:
                    for inner in re.finditer(r"([A-Za-z0-9_\-]+)\s*=", line[brace:]):
                        self._entry_lines.setdefault((current, name, inner.group(1)), number)

    def line_of(self, keys: Sequence[str]) -> int | None:
        probe = tuple(keys)
        while probe:
            if probe in self._entry_lines:
                return self._entry_lines[probe]
            probe = probe[:-1]
        return super().line_of(keys)

    def entries(self, params: Params, array: str) -> list[Params]:
        """The tables of the array `array` in `params` (the top level), each named ``array[N]``."""
        raw = params.raw(array, [])
        if isinstance(raw, dict):
            raw = [raw]
        if not isinstance(raw, list) or not all(isinstance(item, dict) for item in raw):
            raise params.error(array, f"expected tables: write each one as [[{array}]]")
        return [Params(item, source=self, prefix=(entry_name(array, i),), path=self.path)
                for i, item in enumerate(raw, start=1)]

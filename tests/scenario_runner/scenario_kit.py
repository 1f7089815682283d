"""Helpers of the scenario runner's tests: scenario files written into a temporary folder, on the
starter station of the scenario library."""

from __future__ import annotations

import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
LIBRARY = REPO / "tests" / "scenarios"
STARTER = LIBRARY / "stations" / "starter.toml"


def write(folder: Path, name: str, body: str, *, station: Path | str = STARTER) -> Path:
    """`folder/name.scenario.toml` with `body` (dedented); ``{station}`` in it is the starter station."""
    path = folder / f"{name}.scenario.toml"
    path.write_text(textwrap.dedent(body).lstrip().replace("{station}", str(station)), encoding="utf-8")
    return path


def line_of(path: Path, needle: str) -> int:
    """The 1-based line of the first line of `path` that contains `needle`."""
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if needle in line:
            return number
    raise AssertionError(f"{needle!r} not in {path}")

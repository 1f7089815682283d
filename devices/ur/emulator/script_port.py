"""The script ports (30001 primary, 30002 secondary, 30003 real-time): programs sent as text.

A UR controller compiles a program once its top-level ``def NAME():`` (or ``sec NAME():``) block is
closed by an ``end`` in column 0, and runs it at once, replacing the running program. The emulator
recognises those blocks; ur-rtde's ``rtde_control`` is "run" by `ControlScript` on the register
level, anything else is logged and ends at once. The emulator does not send the primary/secondary
robot-state packages those ports stream on a real controller (ur-rtde never reads them).
"""

from __future__ import annotations

import asyncio
import re
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from devices.ur.emulator.emulator import URControllerEmulator

_START = re.compile(r"^(def|sec)\s+([A-Za-z_][A-Za-z0-9_]*)\s*\(\s*\)\s*:\s*$")


def take_programs(buffer: str) -> tuple[list[tuple[str, str, str]], str]:
    """Split complete programs off the front of `buffer`: ([(kind, name, text)], rest)."""
    programs: list[tuple[str, str, str]] = []
    lines = buffer.split("\n")
    complete = lines[:-1]                    # the last element is a partial line (or "")
    start: int | None = None
    header: tuple[str, str] | None = None
    consumed = 0
    for i, line in enumerate(complete):
        if start is None:
            match = _START.match(line)
            if match:
                start, header = i, (match.group(1), match.group(2))
            else:
                consumed = i + 1             # a stray line outside any program: dropped
        elif line.rstrip() == "end" and not line[:1].isspace():
            assert header is not None
            programs.append((header[0], header[1], "\n".join(complete[start:i + 1]) + "\n"))
            start, header = None, None
            consumed = i + 1
    return programs, "\n".join(lines[consumed:])


async def serve(emulator: URControllerEmulator, reader: asyncio.StreamReader) -> None:
    buffer = ""
    try:
        while True:
            data = await reader.read(65536)
            if not data:
                break
            if emulator.faults.silent:
                continue
            buffer += data.decode(errors="replace")
            programs, buffer = take_programs(buffer)
            for kind, name, text in programs:
                if kind == "def":
                    emulator.model.start_program(name, text)
                else:
                    emulator.model.log(f"secondary program {name} received (not interpreted)")
            if len(buffer) > 4_000_000:
                buffer = ""                  # never-ending garbage: a controller would reject it too
    except (ConnectionError, OSError):
        pass

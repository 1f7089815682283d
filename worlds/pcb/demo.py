"""The demo board the PCB repair simulation, its tests and its benchmark use when no board file is given.

A 100 x 70 mm controller board: a TQFP-32 microcontroller, two SOIC-8s, SOT-23 transistors, 0603 /
0805 / 1206 resistors and capacitors and a red LED, at several rotations, with room between them for
the laser spots to fall on mask, pads and silkscreen.
"""

from __future__ import annotations

from catalog.boards import BoardComponent, BoardLayout

_ROWS: tuple[tuple[str, float, float, float, float, float, str, bool], ...] = (
    # ref, x, y, size_x, size_y, rotation, package, remove
    ("U1", 30.0, 38.0, 7.0, 7.0, 0.0, "TQFP-32", True),
    ("U2", 62.0, 46.0, 4.9, 3.9, 0.0, "SOIC-8", True),
    ("U3", 82.0, 30.0, 4.9, 3.9, 90.0, "SOIC-8", True),
    ("Q1", 48.0, 22.0, 2.9, 1.3, 0.0, "SOT-23", True),
    ("Q2", 66.0, 20.0, 2.9, 1.3, 180.0, "SOT-23", True),
    ("R1", 14.0, 56.0, 2.0, 1.25, 0.0, "0805", True),
    ("R2", 22.0, 20.0, 2.0, 1.25, 90.0, "0805", True),
    ("R3", 46.0, 56.0, 1.6, 0.8, 0.0, "0603", True),
    ("R4", 76.0, 58.0, 3.2, 1.6, 45.0, "1206", True),
    ("C1", 40.0, 30.0, 2.0, 1.25, 90.0, "0805", True),
    ("C2", 56.0, 32.0, 1.6, 0.8, 0.0, "0603", True),
    ("C3", 88.0, 48.0, 3.2, 1.6, 0.0, "1206", True),
    ("C4", 14.0, 30.0, 2.0, 1.25, 0.0, "0805", True),
    ("LED1", 92.0, 62.0, 2.0, 1.25, 0.0, "LED0805", False),
)


def demo_board() -> BoardLayout:
    return BoardLayout(tuple(BoardComponent(*row, line=i + 2) for i, row in enumerate(_ROWS)),
                       source="<demo board>")

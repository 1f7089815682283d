"""The board coordinate file: which SMD components a PCB carries, where, and which ones to remove.

A repair job names its components in a CSV file (documented in ``docs/board-file.md``), one row per
component, in the board's own frame (mm, x right and y up seen from the component side, angles
counter-clockwise in degrees)::

    ref,x_mm,y_mm,size_x_mm,size_y_mm,rotation_deg,package,remove
    R1,12.5,30.0,2.0,1.25,0,0805,yes

The simulator renders the board from it and the station visits the components flagged for removal.
Every problem is reported as ``PATH:LINE:COLUMN: error: MESSAGE`` (columns count characters from 1),
all problems of a file at once, so a person fixes the file in one pass.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from devices.params import ConfigError, ConfigErrors

REQUIRED_COLUMNS = ("ref", "x_mm", "y_mm", "size_x_mm", "size_y_mm")
OPTIONAL_COLUMNS = ("rotation_deg", "package", "remove")
_YES = {"yes", "y", "true", "1"}
_NO = {"no", "n", "false", "0"}
_REF = re.compile(r"^[A-Za-z][A-Za-z0-9_.\-]*$")
# Largest board a bench-top repair station takes; anything bigger is a typo in units (inch, um).
_MAX_COORD_MM = 2000.0
_MAX_SIZE_MM = 100.0

_Fail = Callable[[str, "int | None", "int | None"], None]


class BoardFileError(ConfigError):
    """One problem in a board file: ``PATH:LINE:COLUMN: error: MESSAGE``."""

    def __init__(self, message: str, *, path: str | Path | None, line: int | None,
                 column: int | None = None) -> None:
        self.column = column
        super().__init__(message, path=path, line=line)

    def format(self) -> str:
        where = self.path or "<board>"
        if self.line is not None:
            where = f"{where}:{self.line}"
            if self.column is not None:
                where = f"{where}:{self.column}"
        return f"{where}: error: {self.message}"


@dataclass(frozen=True, slots=True)
class BoardComponent:
    """One SMD component as the board file gives it (board frame, mm and degrees)."""

    ref: str
    x_mm: float
    y_mm: float
    size_x_mm: float            # outline along the component's own x axis, before rotation
    size_y_mm: float
    rotation_deg: float = 0.0   # counter-clockwise, seen from the component side
    package: str = ""           # e.g. 0805, SOT-23, SOIC-8, TQFP-32 (the simulator draws from it)
    remove: bool = True
    line: int = 0               # where it is written, for messages about it later

    @property
    def rotation_rad(self) -> float:
        return math.radians(self.rotation_deg)


@dataclass(frozen=True)
class BoardLayout:
    """All components of one board, in file order; `to_remove()` is the repair job."""

    components: tuple[BoardComponent, ...]
    source: str = "<board>"

    def __post_init__(self) -> None:
        refs = [c.ref for c in self.components]
        if len(set(refs)) != len(refs):
            raise ValueError(f"{self.source}: duplicate reference designators")

    def __iter__(self) -> Iterator[BoardComponent]:
        return iter(self.components)

    def __len__(self) -> int:
        return len(self.components)

    def get(self, ref: str) -> BoardComponent:
        for c in self.components:
            if c.ref == ref:
                return c
        raise KeyError(f"{self.source}: no component {ref!r} on this board")

    def to_remove(self) -> tuple[BoardComponent, ...]:
        return tuple(c for c in self.components if c.remove)

    def extent_mm(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) over every component's rotated outline."""
        xs: list[float] = []
        ys: list[float] = []
        for c in self.components:
            half = 0.5 * math.hypot(c.size_x_mm, c.size_y_mm)
            xs += [c.x_mm - half, c.x_mm + half]
            ys += [c.y_mm - half, c.y_mm + half]
        if not xs:
            return (0.0, 0.0, 0.0, 0.0)
        return (min(xs), min(ys), max(xs), max(ys))


def write_board_file(path: str | Path, components: Iterable[BoardComponent]) -> None:
    """Write components in the documented format (what `load_board_file` reads back)."""
    with Path(path).open("w", encoding="utf-8", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow([*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS])
        for c in components:
            writer.writerow([c.ref, f"{c.x_mm:g}", f"{c.y_mm:g}", f"{c.size_x_mm:g}", f"{c.size_y_mm:g}",
                             f"{c.rotation_deg:g}", c.package, "yes" if c.remove else "no"])


def load_board_file(path: str | Path) -> BoardLayout:
    """Read a board file; raise `BoardFileError` (one problem) or `ConfigErrors` (several)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise BoardFileError(f"cannot read board file: {exc.strerror or exc}", path=p, line=None) from None
    except UnicodeDecodeError:
        raise BoardFileError("not a text file (expected UTF-8 CSV)", path=p, line=None) from None
    return parse_board_text(text, source=str(p))


def parse_board_text(text: str, *, source: str = "<board>") -> BoardLayout:
    """Parse board-file text; `source` names the file in messages."""
    errors: list[BoardFileError] = []

    def fail(message: str, line: int | None, column: int | None) -> None:
        errors.append(BoardFileError(message, path=source, line=line, column=column))

    header: list[str] | None = None
    header_line = 0
    columns: dict[str, int] = {}
    components: list[BoardComponent] = []
    seen: dict[str, int] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        fields, starts, problem = _split_line(raw)
        if problem is not None:
            fail(problem, number, starts[-1] if starts else 1)
            continue
        if header is None:
            header, header_line = [f.strip().lower() for f in fields], number
            columns = _read_header(header, starts, number, fail)
            if not all(name in columns for name in REQUIRED_COLUMNS):
                break
            continue
        if len(fields) != len(header):
            col = starts[min(len(fields), len(header)) - 1] if fields else 1
            fail(f"expected {len(header)} fields as in the header on line {header_line}, "
                 f"got {len(fields)}", number, col)
            continue
        row = _read_row(fields, starts, columns, number, fail)
        if row is None:
            continue
        if row.ref in seen:
            fail(f"ref: {row.ref!r} is already used on line {seen[row.ref]}", number,
                 starts[columns["ref"]])
            continue
        seen[row.ref] = number
        components.append(row)
    if header is None:
        fail("empty board file: expected a header line " + ",".join(REQUIRED_COLUMNS), 1, None)
    if errors:
        if len(errors) == 1:
            raise errors[0]
        raise ConfigErrors(errors)
    return BoardLayout(tuple(components), source=source)


def _split_line(raw: str) -> tuple[list[str], list[int], str | None]:
    """Fields of one physical line (the csv module's rules) and the 1-based column each starts at."""
    starts = [1]
    in_quotes = False
    for i, ch in enumerate(raw):
        if ch == '"':
            in_quotes = not in_quotes
        elif ch == "," and not in_quotes:
            starts.append(i + 2)
    if in_quotes:
        return [], starts, "unterminated quote (a field cannot span lines)"
    try:
        fields = next(csv.reader([raw], strict=True))
    except csv.Error as exc:
        return [], starts, f"not valid CSV: {exc}"
    return fields, starts, None


def _read_header(header: Sequence[str], starts: Sequence[int], line: int, fail: _Fail) -> dict[str, int]:
    known = (*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS)
    columns: dict[str, int] = {}
    for index, name in enumerate(header):
        if name not in known:
            fail(f"unknown column {name!r} (known: {', '.join(known)})", line, starts[index])
        elif name in columns:
            fail(f"column {name!r} appears twice", line, starts[index])
        else:
            columns[name] = index
    missing = [name for name in REQUIRED_COLUMNS if name not in columns]
    if missing:
        fail(f"header lacks the required column(s) {', '.join(missing)}", line, 1)
    return columns


def _read_row(fields: Sequence[str], starts: Sequence[int], columns: dict[str, int], line: int,
              fail: _Fail) -> BoardComponent | None:
    ok = True

    def cell(name: str) -> tuple[str, int] | None:
        index = columns.get(name)
        return None if index is None else (fields[index].strip(), starts[index])

    def number(name: str, *, positive: bool = False, limit: float = _MAX_COORD_MM,
               default: float | None = None) -> float:
        nonlocal ok
        got = cell(name)
        if got is None or (got[0] == "" and default is not None):
            return default if default is not None else 0.0
        value, col = got
        try:
            x = float(value)
        except ValueError:
            fail(f"{name}: expected a number, got {value!r}", line, col)
            ok = False
            return 0.0
        if not math.isfinite(x):
            fail(f"{name}: expected a finite number, got {value!r}", line, col)
            ok = False
        elif positive and x <= 0:
            fail(f"{name}: expected a size > 0 mm, got {value}", line, col)
            ok = False
        elif abs(x) > limit:
            fail(f"{name}: {value} is out of range (|value| <= {limit:g}; the file is in mm)", line, col)
            ok = False
        return x

    ref_value, ref_col = cell("ref") or ("", 1)
    if not ref_value:
        fail("ref: empty reference designator", line, ref_col)
        ok = False
    elif not _REF.match(ref_value):
        fail(f"ref: {ref_value!r} is not a reference designator (letters then letters/digits, "
             "e.g. R12, U3)", line, ref_col)
        ok = False
    x = number("x_mm")
    y = number("y_mm")
    sx = number("size_x_mm", positive=True, limit=_MAX_SIZE_MM)
    sy = number("size_y_mm", positive=True, limit=_MAX_SIZE_MM)
    rot = number("rotation_deg", limit=360.0, default=0.0)
    package = (cell("package") or ("", 0))[0]
    remove = True
    got = cell("remove")
    if got is not None:
        word, col = got
        if word.lower() in _YES:
            remove = True
        elif word.lower() in _NO:
            remove = False
        else:
            fail(f"remove: expected yes or no, got {word!r}", line, col)
            ok = False
    if not ok:
        return None
    return BoardComponent(ref_value, x, y, sx, sy, rot, package, remove, line)

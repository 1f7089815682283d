"""The board coordinate file: parsing, the documented errors with file, line and column, round trip."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from catalog.boards import (
    BoardComponent,
    BoardFileError,
    load_board_file,
    parse_board_text,
    write_board_file,
)
from devices.params import ConfigErrors

GOOD = """\
# controller board rev B
ref,x_mm,y_mm,size_x_mm,size_y_mm,rotation_deg,package,remove
U1,30.0,38.0,7.0,7.0,0,TQFP-32,yes

Q2,66,20,2.9,1.3,180,SOT-23,no
"R1",14,56,2,1.25,,0805,TRUE
"""


def test_good_file_reads_every_column(tmp_path: Path) -> None:
    path = tmp_path / "board.csv"
    path.write_text(GOOD, encoding="utf-8")
    layout = load_board_file(path)
    assert [c.ref for c in layout] == ["U1", "Q2", "R1"]
    u1 = layout.get("U1")
    assert (u1.x_mm, u1.y_mm, u1.size_x_mm, u1.size_y_mm, u1.package, u1.remove) == (30.0, 38.0, 7.0, 7.0,
                                                                                    "TQFP-32", True)
    assert layout.get("Q2").rotation_deg == 180.0 and not layout.get("Q2").remove
    assert layout.get("R1").rotation_deg == 0.0          # empty optional number: its default
    assert [c.ref for c in layout.to_remove()] == ["U1", "R1"]
    assert layout.get("Q2").line == 5


def test_columns_in_any_order_and_optional_ones_absent() -> None:
    layout = parse_board_text("size_y_mm,ref,y_mm,x_mm,size_x_mm\n1.25,C1,2,3,2\n")
    c = layout.get("C1")
    assert (c.x_mm, c.y_mm, c.size_x_mm, c.size_y_mm, c.remove, c.package) == (3.0, 2.0, 2.0, 1.25, True, "")


@pytest.mark.parametrize(("text", "expected"), [
    ("ref,x_mm,y_mm,size_x_mm,size_y_mm\nR1,1x,2,2,1\n", "b.csv:2:4: error: x_mm: expected a number, got '1x'"),
    ("ref,x_mm,y_mm,size_x_mm,size_y_mm\nR1,1,2,2,-1\n", "b.csv:2:10: error: size_y_mm: expected a size > 0 mm"),
    ("ref,x_mm,y_mm,size_x_mm,size_y_mm\nR1,1,2,2,nan\n", "b.csv:2:10: error: size_y_mm: expected a finite"),
    ("ref,x_mm,y_mm,size_x_mm,size_y_mm\nR1,25400,2,2,1\n", "b.csv:2:4: error: x_mm: 25400 is out of range"),
    ("ref,x_mm,y_mm,size_x_mm,size_y_mm,remove\nR1,1,2,2,1,maybe\n", "b.csv:2:12: error: remove: expected yes or no"),
    ("ref,x_mm,y_mm,size_x_mm,size_y_mm\n1R,1,2,2,1\n", "b.csv:2:1: error: ref: '1R' is not a reference"),
    ("ref,x_mm,y_mm,size_x_mm,size_y_mm\n,1,2,2,1\n", "b.csv:2:1: error: ref: empty reference designator"),
    ("ref,x_mm,y_mm,size_x_mm,size_y_mm\nR1,1,2,2\n", "b.csv:2:8: error: expected 5 fields as in the header"),
    ("ref,x_mm,y_mm,size_x_mm,size_y_mm,side\nR1,1,2,2,1,top\n", "b.csv:1:35: error: unknown column 'side'"),
    ("ref,x_mm,y_mm,size_x_mm\nR1,1,2,2\n", "b.csv:1:1: error: header lacks the required column(s) size_y_mm"),
    ("ref,x_mm,x_mm,y_mm,size_x_mm,size_y_mm\n", "b.csv:1:10: error: column 'x_mm' appears twice"),
    ("ref,x_mm,y_mm,size_x_mm,size_y_mm\n\"R1,1,2,2,1\n", "b.csv:2:1: error: unterminated quote"),
    ("# only a comment\n", "b.csv:1: error: empty board file"),
])
def test_each_error_names_file_line_and_column(text: str, expected: str) -> None:
    with pytest.raises(BoardFileError) as info:
        parse_board_text(text, source="b.csv")
    assert info.value.format().startswith(expected), info.value.format()


def test_duplicate_ref_names_the_first_line() -> None:
    with pytest.raises(BoardFileError, match=r"b.csv:3:1: error: ref: 'R1' is already used on line 2"):
        parse_board_text("ref,x_mm,y_mm,size_x_mm,size_y_mm\nR1,1,2,2,1\nR1,3,4,2,1\n", source="b.csv")


def test_every_problem_of_a_file_is_reported_at_once() -> None:
    text = "ref,x_mm,y_mm,size_x_mm,size_y_mm\nR1,a,2,2,1\nR2,1,b,2,1\nR3,1,2,2,1\n"
    with pytest.raises(ConfigErrors) as info:
        parse_board_text(text, source="b.csv")
    lines = str(info.value).splitlines()
    assert lines == ["b.csv:2:4: error: x_mm: expected a number, got 'a'",
                     "b.csv:3:6: error: y_mm: expected a number, got 'b'"]


def test_unreadable_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(BoardFileError, match="cannot read board file"):
        load_board_file(tmp_path / "missing.csv")
    binary = tmp_path / "board.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(BoardFileError, match="not a text file"):
        load_board_file(binary)


_refs = st.from_regex(r"[A-Z]{1,3}[0-9]{1,3}", fullmatch=True)
_mm = st.floats(-500, 500, allow_nan=False).map(lambda v: round(v, 3))
_size = st.floats(0.2, 50, allow_nan=False).map(lambda v: round(v, 3))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(_mm, _mm, _size, _size, st.floats(-180, 180).map(lambda v: round(v, 2)),
                          st.sampled_from(["0805", "SOT-23", "SOIC-8", ""]), st.booleans()),
                min_size=1, max_size=12),
       st.lists(_refs, min_size=12, max_size=12, unique=True))
def test_write_then_load_gives_the_same_components(tmp_path_factory: pytest.TempPathFactory,
                                                   rows: list[tuple], refs: list[str]) -> None:
    comps = [BoardComponent(refs[i], *row) for i, row in enumerate(rows)]
    path = tmp_path_factory.mktemp("board") / "b.csv"
    write_board_file(path, comps)
    back = load_board_file(path)
    assert [(c.ref, c.x_mm, c.y_mm, c.size_x_mm, c.size_y_mm, c.rotation_deg, c.package, c.remove)
            for c in back] == [(c.ref, c.x_mm, c.y_mm, c.size_x_mm, c.size_y_mm, c.rotation_deg, c.package,
                                c.remove) for c in comps]

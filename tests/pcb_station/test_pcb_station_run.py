"""``cell run pcb_repair --sim --json`` as a user runs it: every component of the demo board removed,
each estimate within the issue's margins of the simulated truth, one part record per component, and
the same seed giving the same run."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import pytest
from pcb_station_kit import SMALL_BOARD

from cell.cli.main import main
from cell.records import read_all_parts

# Issue 11's targets for X/Y and depth (the paper: 3-6 mm and up to 3 mm).
XY_MARGIN_MM = 0.2
DEPTH_MARGIN_MM = 0.2


def run(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    code = main(["run", "pcb_repair", "--sim", "--json", "--quiet", *args])
    out = capsys.readouterr().out
    assert code == 0, out
    summary: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return summary


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    db = tmp_path_factory.mktemp("demo") / "parts.sqlite"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["run", "pcb_repair", "--sim", "--json", "--quiet", "--seed", "3", "--db", str(db)])
    assert code == 0, out.getvalue()
    return json.loads(out.getvalue().strip().splitlines()[-1]), db


def test_every_component_of_the_demo_board_comes_off(demo_run: tuple[dict[str, Any], Path]) -> None:
    summary, _ = demo_run
    assert summary["result"] == "SUCCESS" and summary["alarms"] == []
    assert summary["components_total"] == 13 and summary["components_removed"] == 13
    assert summary["components_recorded_removed"] == 13 and summary["verdict_mismatches"] == []
    assert summary["removed_outside_job"] == []
    assert summary["components"]["LED1"]["state"] == "on_board"      # not in the job: untouched
    # The board really lay off its nominal place: the servo had work to do.
    assert max(abs(v) for v in summary["board_offset_mm"]) > 1.0


def test_estimates_are_within_the_margins(demo_run: tuple[dict[str, Any], Path]) -> None:
    summary, _ = demo_run
    assert 0 < summary["xy_err_mm_max"] <= XY_MARGIN_MM
    assert 0 < summary["depth_err_mm_max"] <= DEPTH_MARGIN_MM
    for ref, c in summary["components"].items():
        if not c["in_job"]:
            continue
        # The JSON the issue asks for: estimate, truth, error, alignment time and iterations.
        for key in ("x_mm", "y_mm", "z_mm", "true_x_mm", "true_y_mm", "xy_err_mm", "depth_mm", "depth_err_mm",
                    "align_time_s", "iterations"):
            assert key in c, (ref, key)
        assert c["xy_err_mm"] == pytest.approx(((c["x_mm"] - c["true_x_mm"]) ** 2
                                                + (c["y_mm"] - c["true_y_mm"]) ** 2) ** 0.5, abs=2e-4)
        assert abs(c["z_mm"] - c["true_z_mm"]) <= DEPTH_MARGIN_MM
        assert 1 <= c["iterations"] <= 40 and c["align_time_s"] > 0
        assert c["peak_c"] >= 217.0 and c["overheat_s"] == 0.0      # molten, never overheated


def test_one_part_record_per_component(demo_run: tuple[dict[str, Any], Path]) -> None:
    summary, db = demo_run
    parts = read_all_parts(db)
    assert summary["records"] == summary["records_done"] == 13 and len(parts) == 13
    assert [p.data["ref"] for p in parts] == ["U1", "U2", "U3", "Q1", "Q2", "R1", "R2", "R3", "R4", "C1", "C2",
                                              "C3", "C4"]
    for p in parts:
        assert p.status == "done" and p.verdict == "removed" and p.reasons == [] and p.destination == "scrap"
        assert p.located["iterations"] >= 1 and p.measurement["depth_mm"] > 0


def test_another_board_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    board = tmp_path / "two.csv"
    board.write_text(SMALL_BOARD, encoding="utf-8")
    summary = run(capsys, "--board", str(board), "--db", str(tmp_path / "p.sqlite"))
    assert summary["components_total"] == 2 and summary["components_removed"] == 2
    assert set(summary["components"]) == {"R1", "U2"}
    assert summary["xy_err_mm_max"] <= XY_MARGIN_MM and summary["depth_err_mm_max"] <= DEPTH_MARGIN_MM


def test_same_seed_same_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    board = tmp_path / "two.csv"
    board.write_text(SMALL_BOARD, encoding="utf-8")

    def outcome(seed: int, n: int) -> dict[str, Any]:
        s = run(capsys, "--board", str(board), "--seed", str(seed), "--db", str(tmp_path / f"p{n}.sqlite"))
        return {k: s[k] for k in ("board_offset_mm", "components", "ticks", "sim_time_s")}

    first, again, other = outcome(5, 1), outcome(5, 2), outcome(6, 3)
    assert first == again
    assert other["board_offset_mm"] != first["board_offset_mm"]


def test_bad_board_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "pcb_repair", "--sim", "--json", "--board", str(tmp_path / "none.csv")]) == 1
    assert "no such file" in json.loads(capsys.readouterr().out)["error"]
    broken = tmp_path / "broken.csv"
    broken.write_text("ref,x_mm,y_mm,size_x_mm,size_y_mm\nR1,1x,2,1,1\n", encoding="utf-8")
    assert main(["run", "pcb_repair", "--sim", "--json", "--board", str(broken),
                 "--db", str(tmp_path / "p.sqlite")]) == 1
    assert "broken.csv:2:4: error: x_mm: expected a number" in json.loads(capsys.readouterr().out)["error"]

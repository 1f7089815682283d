"""The sorting line end to end on its simulated world: the shipped station, the real Modbus master on a
pty line to pymodbus slave servers, simulated arms, belts and cameras."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sorting_kit import run_line

from cell.cli.main import main


def test_a_fault_free_run_sorts_every_object_by_shape_and_size(tmp_path: Path) -> None:
    run = run_line(tmp_path, parts=8, seed=11)
    s = run.summary
    assert s["parts_in"] == 8 and s["parts_sorted"] == 8
    assert s["lost"] == 0 and s["misplaced"] == 0 and s["type_mismatches"] == 0
    # What went into the bins is the truth of what arrived: per shape (conveyor) and per size (bin).
    assert s["shapes"] == s["truth"]["shapes"] and s["sizes"] == s["truth"]["sizes"]
    assert sum(s["bins"].values()) == 8
    for obj in run.world.objects:
        assert obj.in_bin() == (obj.kind.conveyor, obj.kind.code), obj.history
        # Table -> master's cup -> its conveyor -> its slave's cup -> the bin of its size.
        assert [p for _, p in obj.history] == ["table", "master_cup", f"conveyor_{obj.kind.conveyor}",
                                               f"slave_{obj.kind.conveyor}", f"bin_{obj.kind.conveyor}_{obj.kind.code}"]
    assert run.records_done == 8
    assert not [a for a in run.alarms if a.alarm_class != "info"], [str(a) for a in run.alarms]
    assert s["bus"]["settle_timeouts"] == 0
    assert not s["stalled"]


def test_the_same_seed_gives_the_same_run_and_another_seed_another(tmp_path: Path) -> None:
    first = run_line(tmp_path / "a", parts=5, seed=3)
    second = run_line(tmp_path / "b", parts=5, seed=3)
    assert first.summary == second.summary
    assert (first.sim_time_s, first.ticks) == (second.sim_time_s, second.ticks)
    assert [o.history for o in first.world.objects] == [o.history for o in second.world.objects]
    other = run_line(tmp_path / "c", parts=5, seed=4)
    assert [(o.kind.shape, o.kind.size, o.thickness_mm) for o in other.world.objects] != \
        [(o.kind.shape, o.kind.size, o.thickness_mm) for o in first.world.objects]


def test_cell_run_ends_with_one_json_line_of_counts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", "sorting_line", "--sim", "--parts", "4", "--seed", "5", "--json", "--quiet",
                 "--db", str(tmp_path / "records.sqlite")])
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 0
    summary = json.loads(out[-1])
    assert summary["station"] == "sorting_line" and summary["sim"] is True
    assert summary["parts_in"] == 4 and summary["lost"] == 0 and summary["misplaced"] == 0
    assert sum(summary["shapes"].values()) == 4 and sum(summary["sizes"].values()) == 4
    assert summary["shapes"] == summary["truth"]["shapes"]
    assert summary["records_done"] == 4 and summary["alarms"] == []
    assert summary["sim_time_s"] > 0 and summary["ticks"] > 0

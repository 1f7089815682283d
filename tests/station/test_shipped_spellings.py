"""The shipped station and line files are written the current way: `cell run FILE --sim` says no
deprecation line for any of them (docs/devices.md, "Simulated devices": the old spellings)."""

from __future__ import annotations

import logging
import tomllib
from pathlib import Path

import pytest

from cell.station.config import load_station_config, shipped_trees_dir
from cell.station.line import Line, LineOptions, find_line, load_line_config, station_cell
from devices import kinds

TREES = shipped_trees_dir()
# What `cell run NAME --sim` can run: a station with its own [sim] world, or a line.
RUNNABLE = sorted(p.name for p in TREES.glob("*.toml") if "sim" in (t := tomllib.loads(p.read_text("utf-8")))
                  or "line" in t)


def device_kinds(path: Path) -> list[tuple[str, str]]:
    """(role, kind) of every device a TOML file declares."""
    devices = tomllib.loads(path.read_text(encoding="utf-8")).get("devices", {})
    return [(role, str(table.get("kind", ""))) for role, table in devices.items() if isinstance(table, dict)]


def deprecation_lines(path: Path, caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The deprecation lines building the file's devices under --sim says (as `cell run FILE --sim` does)."""
    monkeypatch.setattr(kinds, "_said", set())     # each line is said once per process: say it again here
    line_path = find_line(str(path))
    config = load_line_config(line_path) if line_path is not None else station_cell(load_station_config(path))
    line = Line(config, options=LineOptions(sim=True))
    with caplog.at_level(logging.WARNING, logger="cell.devices"):
        try:
            line.build()
        finally:
            line.close()
    return [r.getMessage() for r in caplog.records if "deprecated" in r.getMessage()]


def test_the_shipped_runnable_files_are_found() -> None:
    assert {"line.toml", "qc_station.toml", "sorting_line.toml", "scara_pick_place.toml"} <= set(RUNNABLE)


@pytest.mark.parametrize("name", sorted(p.name for p in TREES.glob("*.toml")))
def test_no_shipped_file_names_an_old_kind(name: str) -> None:
    old = [(role, kind) for role, kind in device_kinds(TREES / name)
           if kind == kinds.SIM_KIND or ((k := kinds.kind_named(kind)) is not None and k.replaced_by is not None)]
    assert old == []


@pytest.mark.parametrize("name", RUNNABLE)
def test_running_a_shipped_file_with_sim_says_no_deprecation(
        name: str, caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    assert deprecation_lines(TREES / name, caplog, monkeypatch) == []


def test_an_old_spelling_is_said(tmp_path: Path, caplog: pytest.LogCaptureFixture,
                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """The check above sees a deprecation line when there is one."""
    (tmp_path / "old.xml").write_text('<root BTCPP_format="4" main_tree_to_execute="Main"><BehaviorTree ID="Main">'
                                      '<AlwaysSuccess/></BehaviorTree></root>\n', encoding="utf-8")
    toml = tmp_path / "old.toml"
    toml.write_text('[station]\ntree = "old.xml"\n\n[devices]\nrobot = { kind = "sim", model = "ur5" }\n\n'
                    '[sim]\nworld = "basic_cell"\n', encoding="utf-8")
    assert deprecation_lines(toml, caplog, monkeypatch) == [
        f'{toml}:5: deprecated: devices.robot.kind: kind = "sim", model = "ur5" is the old spelling: write '
        'kind = "ur_rtde" (under --sim every device is simulated)']

"""`cell validate` checks a station's and a line's ``[sim]`` table as ``--sim`` reads it (its world's
parameters, ``[sim.places.*]``, ``[sim.inputs.*]``), each problem at its file and line, in the same run
as the TOML and XML problems, and without building or connecting a device."""

from __future__ import annotations

import shutil
from pathlib import Path

from station_files import cell, line_of, problems, qc_copy

from cell.cli.cmd_validate import validation_problems
from cell.station.config import shipped_trees_dir
from cell.tree.registry import NodeRegistry


def found(path: Path) -> list[str]:
    return [p.format() for p in validation_problems(path, NodeRegistry.default())]


def edit(path: Path, old: str, new: str) -> Path:
    text = path.read_text(encoding="utf-8")
    assert old in text, (path, old)
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


def machine_tending(directory: Path) -> Path:
    """A station of the basic cell, as `cell new --template machine-tending` writes it."""
    proc = cell("new", "mt", "--template", "machine-tending", "--dir", str(directory),
                "--scenarios", str(directory / "scenarios"))
    assert proc.returncode == 0, proc.stderr
    return directory / "mt.toml"


def test_a_sim_problem_and_an_xml_problem_come_in_one_run(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path, ("qc_station.toml", "size = [50.0, 140.0]", "size = [50.0]"),
                   ("qc_subtrees.xml", "<MoveTo ", "<MoveToo "))
    proc = cell("validate", str(toml))
    assert proc.returncode == 1
    sub = tmp_path / "qc_subtrees.xml"
    assert sorted(problems(proc)) == sorted([
        f"{toml}:{line_of(toml, 'size = [50.0]')}: error: sim.picking_zone.size: expected 2 numbers, got 1",
        f"{sub}:{line_of(sub, '<MoveToo ')}: error: unknown node 'MoveToo' (did you mean 'MoveTo'?)"])


def test_an_unknown_sim_key_is_reported_at_its_line(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path, ("qc_station.toml", "defect_rate = 0.25", "defect_rat = 0.25"))
    (problem,) = found(toml)
    assert problem.startswith(f"{toml}:{line_of(toml, 'defect_rat')}: error: sim.defect_rat: unknown key"), problem


def test_a_misspelt_world_is_reported(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path, ("qc_station.toml", 'world = "qc_cell"', 'world = "qc_cel"'))
    (problem,) = found(toml)
    assert problem.startswith(f"{toml}:{line_of(toml, 'qc_cel')}: error: sim.world: unknown simulated world "
                              "'qc_cel' (installed: "), problem
    assert "qc_cell" in problem


def test_a_place_s_unknown_key_is_reported(tmp_path: Path) -> None:
    toml = edit(machine_tending(tmp_path), "cycle_s = ", "cycle_time = 1.0\ncycle_s = ")
    (problem,) = found(toml)
    assert problem.startswith(f"{toml}:{line_of(toml, 'cycle_time')}: error: sim.places.press.cycle_time: "
                              "unknown key"), problem


def test_an_input_rule_on_no_input_of_the_robot_is_reported(tmp_path: Path) -> None:
    toml = machine_tending(tmp_path)
    with toml.open("a", encoding="utf-8") as f:
        f.write('\n[sim.inputs.digital_in42]\nfollows = "digital_out1"\n')
    (problem,) = found(toml)
    assert problem.startswith(f"{toml}:{line_of(toml, '[sim.inputs.digital_in42]')}: error: "), problem
    assert "not an input of the robot" in problem, problem


def test_a_line_s_sim_table_is_checked(tmp_path: Path) -> None:
    src = shipped_trees_dir()
    for f in src.iterdir():
        if f.name.startswith(("line", "qc_")):
            (shutil.copytree if f.is_dir() else shutil.copy)(f, tmp_path / f.name)
    line = edit(tmp_path / "line.toml", "[sim]\n", "[sim]\nwobble = 1\n")
    (problem,) = found(line)
    assert problem.startswith(f"{line}:{line_of(line, 'wobble')}: error: sim.wobble: unknown key"), problem


def test_the_shipped_stations_still_validate_without_their_devices() -> None:
    # sorting_line's slave bus names /dev/ttyUSB0, pcb_repair's ClearCore a serial port: neither is opened.
    for name in ("sorting_line.toml", "pcb_repair.toml", "scara_pick_place.toml", "line.toml"):
        assert found(shipped_trees_dir() / name) == [], name

"""The line file's [cells] table: cells read, checked file:line, and one cell's own line cut out."""

from __future__ import annotations

from pathlib import Path

import pytest

from cell.line.cells import cell_line_config, read_cells
from cell.station.line import load_line_config
from devices.params import ConfigError, ConfigErrors

ROOT = Path(__file__).resolve().parents[2]
LINE = ROOT / "trees" / "line.toml"


def test_the_line_of_seed_004_is_two_cells_started_downstream_first() -> None:
    cells = read_cells(load_line_config(LINE))
    assert cells.cells["qc"].stations == ("ur5", "scara")
    assert cells.cells["amr"].stations == ("amr",)
    assert cells.start_order == ("amr", "qc")
    assert cells.upstream_of("amr") == ["qc"]
    assert cells.output == "amr"                             # the parts the AMR delivered leave the line
    assert (cells.cells["qc"].buffer, cells.cells["qc"].transport_s) == (3, 2.0)


def test_a_cell_keeps_its_own_stations_wires_and_world() -> None:
    config = load_line_config(LINE)
    qc = cell_line_config(config, "qc")
    assert set(qc.stations) == {"ur5", "scara"}
    assert qc.wires and all({w.source, w.dest} == {"ur5", "scara"} for w in qc.wires)
    sensors = qc.sim.params.data["sensors"]
    assert "deck_full" not in sensors                       # the AMR's sensor is the other cell's
    assert sensors["slot_full"] == ["ur5.digital_in0", "scara.in5"]
    amr = cell_line_config(config, "amr")
    assert set(amr.stations) == {"amr"} and amr.wires == []
    assert "qc" not in amr.sim.params.data                  # [sim.qc] names station ur5
    assert set(amr.sim.params.data.get("volumes", {})) == set()
    assert amr.sim.params.data["sensors"] == {"deck_full": ["amr.in1"]}
    assert qc.sim.params.data["exit"]["ready"] == ["ur5.digital_in2"]   # the dock is the QC cell's exit
    assert "ready" not in amr.sim.params.data.get("exit", {})


def test_a_buffer_belongs_to_a_cell_with_a_next_one(tmp_path: Path) -> None:
    path = _line(tmp_path, '[cells.qc]\nstations = ["ur5", "scara"]\nspawn = true\nnext = "amr"\nbuffer = 0\n\n'
                           '[cells.amr]\nstations = ["amr"]\nspawn = true\ntransport_s = 1.0\n')
    errors = _errors(path)
    assert any(":" in e and "buffer" in e for e in errors)
    assert any("transport_s" in e and "has no `next`" in e for e in errors)


def _line(tmp_path: Path, cells: str) -> Path:
    """trees/line.toml with its stations by absolute path and `cells` as its [cells] table."""
    text = LINE.read_text()
    head = text[:text.index("\n[cells]") + 1]
    for key, name in (("ur5", "qc_line"), ("scara", "line_scara"), ("amr", "line_amr")):
        head = head.replace(f'{key} = "{name}"', f'{key} = "{ROOT / "trees" / name}.toml"')
    path = tmp_path / "line.toml"
    path.write_text(head + cells)
    return path


def _errors(path: Path) -> list[str]:
    with pytest.raises((ConfigError, ConfigErrors)) as info:
        read_cells(load_line_config(path))
    exc = info.value
    return [e.format() for e in exc.errors] if isinstance(exc, ConfigErrors) else [exc.format()]


def test_a_collision_zone_split_over_two_cells_is_refused_naming_the_line(tmp_path: Path) -> None:
    path = _line(tmp_path, '[cells.arm]\nstations = ["ur5", "amr"]\nspawn = true\n\n'
                           '[cells.scara]\nstations = ["scara"]\nspawn = true\n')
    errors = _errors(path)
    lines = path.read_text().splitlines()
    assert any("collision zone 'pick'" in e and "inside one cell" in e for e in errors), errors
    zone_error = next(e for e in errors if "collision zone" in e)
    number = int(zone_error.split(":")[1])
    assert lines[number - 1].startswith("stations") and "ur5" in lines[number - 1]


def test_every_problem_of_the_cells_is_reported_at_once(tmp_path: Path) -> None:
    path = _line(tmp_path, '[cells.qc]\nstations = ["ur5", "scara", "nope"]\nspawn = true\n\n'
                           '[cells.amr]\nstations = ["amr"]\nspawn = true\nendpoint = "opc.tcp://10.0.0.7:4841"\n\n'
                           '[cells.far]\nstations = ["amr"]\nendpoint = "http://x"\nnext = "nowhere"\n')
    errors = _errors(path)
    text = "\n".join(errors)
    assert "no station 'nope'" in text
    assert "spawn = true" in text and "one of the two" in text
    assert "expected opc.tcp://HOST:PORT" in text
    assert all(str(path) in e and e.split(":")[1].isdigit() for e in errors), errors
    assert len(errors) == 3


def test_a_station_in_no_cell_and_a_loop_of_cells_are_refused(tmp_path: Path) -> None:
    path = _line(tmp_path, '[cells.qc]\nstations = ["ur5", "scara"]\nspawn = true\nnext = "qc2"\n\n'
                           '[cells.qc2]\nstations = []\nspawn = true\nnext = "qc"\n')
    text = "\n".join(_errors(path))
    assert "a list of station keys" in text
    path = _line(tmp_path, '[cells.qc]\nstations = ["ur5", "scara"]\nspawn = true\nnext = "amr"\n\n'
                           '[cells.amr]\nstations = ["amr"]\nspawn = true\nnext = "qc"\nhold_upstream_on = ["late"]\n')
    text = "\n".join(_errors(path))
    assert "hold_upstream_on: a list of blocked, starved, held, unreachable" in text
    path = _line(tmp_path, '[cells.qc]\nstations = ["ur5", "scara"]\nspawn = true\nnext = "amr"\n\n'
                           '[cells.amr]\nstations = ["amr"]\nspawn = true\nnext = "qc"\n')
    assert any("make a loop" in e for e in _errors(path))
    path = _line(tmp_path, '[cells.qc]\nstations = ["ur5", "scara"]\nspawn = true\n')
    assert any("station 'amr' of line.stations is in no cell" in e for e in _errors(path))


def test_cell_line_reports_a_bad_cells_table_in_one_line_per_problem(tmp_path: Path) -> None:
    import subprocess
    import sys

    path = _line(tmp_path, '[cells.qc]\nstations = ["ur5", "scara"]\nspwan = true\n')
    out = subprocess.run([sys.executable, "-m", "cell", "line", str(path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 1
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert lines and all(line.startswith(f"{path}:") for line in lines), out.stderr


def test_cell_validate_reports_the_cells_problems_with_the_stations(tmp_path: Path) -> None:
    import subprocess
    import sys

    path = _line(tmp_path, '[cells.arm]\nstations = ["ur5", "amr"]\nspawn = true\n\n'
                           '[cells.scara]\nstations = ["scara"]\nendpoint = "opc.tcp://nowhere"\n')
    out = subprocess.run([sys.executable, "-m", "cell", "validate", str(path)], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 1
    lines = [line for line in out.stderr.strip().splitlines() if ": error: " in line]
    assert len(lines) == 2, out.stderr
    assert any("collision zone 'pick'" in line for line in lines), out.stderr
    assert any("expected opc.tcp://HOST:PORT" in line for line in lines), out.stderr
    assert all(line.startswith(f"{path}:") for line in lines), out.stderr

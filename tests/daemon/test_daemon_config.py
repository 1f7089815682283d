"""The station file's [daemon], [lifecycle] and [alarms] tables: every bad value is an error with the file,
line and key; a `cell daemon` with one never gets as far as a device."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cell.alarms import ALARM_CLASSES, Alarm
from cell.daemon.acting_trees import ACTING_KEYS, read_acting_trees
from cell.daemon.alarm_policy import read_alarm_policy
from cell.daemon.settings import read_daemon_settings
from cell.errors import ConfigError
from cell.lifecycle import ACTING_STATES, PackMLState
from cell.station.config import load_station_config
from cell.tree.document import load_document

XML = """<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main"><AlwaysSuccess/></BehaviorTree>
  <BehaviorTree ID="Park"><AlwaysSuccess/></BehaviorTree>
</root>
"""


def _config(tmp_path: Path, toml: str) -> Path:
    (tmp_path / "st.xml").write_text(XML)
    (tmp_path / "st.toml").write_text(toml)
    return tmp_path / "st.toml"


def _lifecycle(tmp_path: Path, toml: str) -> dict[PackMLState, str]:
    config = load_station_config(_config(tmp_path, toml))
    return read_acting_trees(config, load_document(config.tree_path))


def test_lifecycle_trees_are_read_and_checked(tmp_path: Path) -> None:
    assert _lifecycle(tmp_path, '[lifecycle]\nstopping = "Park"\nresetting = "Park"\n') == {
        PackMLState.Stopping: "Park", PackMLState.Resetting: "Park"}
    assert set(ACTING_KEYS.values()) == ACTING_STATES and all(k == s.name.lower() for k, s in ACTING_KEYS.items())


@pytest.mark.parametrize(("toml", "line", "message"), [
    ('[lifecycle]\n\nstopping = "Nowhere"\n', 3,
     'lifecycle.stopping: no <BehaviorTree ID="Nowhere"> in {xml} (trees: Park)'),
    ('[lifecycle]\naborting = "Main"\n', 2,
     "lifecycle.aborting: 'Main' is the main tree, which runs in Execute: name a tree of its own for Aborting"),
    ('[lifecycle]\nexecute = "Park"\n', 2, "lifecycle.execute: Execute runs the main tree"),
    ('[lifecycle]\nstoping = "Park"\n', 2, "lifecycle.stoping: unknown key"),
    ('[lifecycle]\nholding = 3\n', 2, "lifecycle.holding: expected a string, got an integer 3"),
])
def test_lifecycle_errors_name_the_file_and_line(tmp_path: Path, toml: str, line: int, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        _lifecycle(tmp_path, toml)
    text = info.value.format()
    assert text.startswith(f"{tmp_path / 'st.toml'}:{line}: error: "), text
    assert message.format(xml=tmp_path / "st.xml") in text


def test_alarm_table_classes_defaults_and_warnings(tmp_path: Path) -> None:
    config = load_station_config(_config(tmp_path, '[alarms]\nprotective_stop = "hold"\ntree_failure = "abort"\n'
                                                   'protective_stp = "hold"\n'))
    policy = read_alarm_policy(config)
    assert policy.codes["protective_stop"] == "hold" and policy.codes["tree_failure"] == "abort"
    assert policy.codes["device_fault"] == "abort" and policy.codes["exception"] == "abort"
    (warning,) = policy.warnings
    assert warning.startswith(f"{config.path}:4: warning: alarms.protective_stp: no device or skill")

    def alarm(source: str, code: str, alarm_class: str = "abort") -> Alarm:
        return Alarm(1, source, "why", code, alarm_class, 0.0)

    roles = ["robot", "io"]
    assert policy.class_of(alarm("robot", "protective_stop"), roles) == "hold"       # its code
    assert policy.class_of(alarm("robot", "link_lost", "info"), roles) == "abort"    # a device: device_fault
    assert policy.class_of(alarm("cycle/sort", "storage_full", "hold"), roles) == "hold"   # its raiser's class


@pytest.mark.parametrize(("toml", "message"), [
    ('[alarms]\nprotective_stop = "pause"\n', "alarms.protective_stop: expected one of 'abort', 'hold', 'stop', "
                                              "'info', got 'pause'"),
    ('[alarms]\n"Protective Stop" = "hold"\n', "alarms.Protective Stop: an alarm code is a lower-case word"),
    ('[daemon]\nport = 70000\n', "daemon.port: expected a value <= 65535, got 70000"),
    ('[daemon]\nstop_timeout_s = -1\n', "daemon.stop_timeout_s: expected a positive number"),
    ('[daemon]\nprot = 8000\n', "daemon.prot: unknown key"),
])
def test_alarm_and_daemon_table_errors(tmp_path: Path, toml: str, message: str) -> None:
    config = load_station_config(_config(tmp_path, toml))
    with pytest.raises(ConfigError) as info:
        read_alarm_policy(config) if "[alarms]" in toml else read_daemon_settings(config)
    text = info.value.format()
    assert text.startswith(f"{config.path}:2: error: ") and message in text, text


@settings(max_examples=60, deadline=None)
@given(st.dictionaries(st.from_regex(r"[a-z][a-z0-9_]{0,12}", fullmatch=True), st.sampled_from(ALARM_CLASSES),
                       max_size=6))
def test_any_well_formed_alarm_table_is_read_back(tmp_path_factory: pytest.TempPathFactory,
                                                  table: dict[str, str]) -> None:
    tmp = tmp_path_factory.mktemp("alarms")
    body = "".join(f'{code} = "{cls}"\n' for code, cls in table.items())
    policy = read_alarm_policy(load_station_config(_config(tmp, "[alarms]\n" + body)))
    for code, cls in table.items():
        assert policy.codes[code] == cls


def test_daemon_settings_defaults_and_command_line_overrides(tmp_path: Path) -> None:
    config = load_station_config(_config(tmp_path, '[daemon]\nport = 9000\nlate_tick_ms = 4\nautostart = true\n'))
    settings_ = read_daemon_settings(config)
    assert (settings_.host, settings_.port, settings_.late_tick_s, settings_.autostart) == (
        "127.0.0.1", 9000, 0.004, True)
    overridden = settings_.overridden(port=0, host=None, stop_timeout_s=5.0)
    assert (overridden.port, overridden.host, overridden.stop_timeout_s) == (0, "127.0.0.1", 5.0)


def test_cell_daemon_with_a_bad_station_file_exits_1_with_the_line(tmp_path: Path) -> None:
    station = _config(tmp_path, '[lifecycle]\nclearing = "Nowhere"\n')
    env = {**os.environ, "CELL_DATA_DIR": str(tmp_path / "data")}
    done = subprocess.run([sys.executable, "-m", "cell", "daemon", str(station), "--sim", "--port", "0"],
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1].startswith(f"{station}:2: error: lifecycle.clearing: no <BehaviorTree")
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "data" / "daemon.token").exists()   # it failed before making anything

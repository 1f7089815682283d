"""`kind = "ur_rtde"` in a station file: typed keys, clear errors with file, line and key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from algo.geometry import Pose
from cell.clock import WallClock
from devices.factory import BuildContext
from devices.interfaces import DigitalIO, Robot
from devices.params import ConfigError, TomlSource
from devices.ur.adapter import URRobot, build


def context(table: str, tmp_path: Path) -> BuildContext:
    source = TomlSource.from_text(f"[devices.robot]\nkind = \"ur_rtde\"\n{table}\n", path=tmp_path / "cell.toml")
    params = source.params().table("devices").table("robot")
    params.mark_read("kind")
    from devices.params import Params
    rest = Params({k: v for k, v in params.data.items() if k != "kind"}, source=source, prefix=("devices", "robot"))
    return BuildContext(role="robot", kind="ur_rtde", params=rest, clock=WallClock(), station_dir=tmp_path)


def test_only_the_host_is_required(tmp_path: Path) -> None:
    robot = build(context('host = "192.168.1.10"', tmp_path))
    assert isinstance(robot, URRobot) and robot.name == "robot"
    assert isinstance(robot, Robot) and isinstance(robot, DigitalIO)
    assert robot.settings.host == "192.168.1.10"
    assert robot.settings.request_timeout_s == 1.0 and robot.settings.tcp_offset is None
    assert robot.fault() is not None and robot.fault().code == "not_connected"   # type: ignore[union-attr]


def test_every_key_is_read_with_its_type(tmp_path: Path) -> None:
    robot = build(context("\n".join([
        'host = "10.0.0.5"', "request_timeout_s = 0.5", "stale_after_s = 0.25", "probe_timeout_s = 1",
        "frequency = 125", "upper_range_registers = true", "tcp_offset = [0, 0, 150, 0, 0, 0]",
        "joint_limits_min = [-3.14, -3.14, -3.14, -3.14, -3.14, -3.14]",
        "joint_limits_max = [3.14, 0, 3.14, 3.14, 3.14, 3.14]",
        "arrival_tolerance_mm = 0.5", "arrival_tolerance_rad = 0.005"]), tmp_path))
    s = robot.settings
    assert (s.request_timeout_s, s.stale_after_s, s.probe_timeout_s, s.frequency) == (0.5, 0.25, 1.0, 125.0)
    assert s.upper_range_registers and s.tcp_offset == Pose(0, 0, 150, 0, 0, 0)
    assert robot.joint_limits()[1] == (-3.14, 0.0)
    # The limits are the adapter's own check before the library.
    status = robot.move_joints([0.0, 0.5, 0.0, 0.0, 0.0, 0.0], 1.0, 1.0)
    assert status.done and status.error is not None and status.error.code == "joint_limit"
    assert math.isnan(robot.tcp_pose().x)              # nothing known before connect


@pytest.mark.parametrize(("table", "line", "words"), [
    ("", 1, "host: missing (required)"),
    ('host = "x"\nrequest_timeout_s = "fast"', 4, "request_timeout_s: expected a number"),
    ('host = "x"\nrequest_timeout_s = -1', 4, "expected a positive number"),
    ('host = "x"\ntcp_offset = [0, 0, 150]', 4, "tcp_offset: expected 6 numbers"),
    ('host = "x"\nhots = "y"', 4, "hots: unknown key"),
    ('host = "x"\njoint_limits_min = [1, 0, 0, 0, 0, 0]\njoint_limits_max = [0, 1, 1, 1, 1, 1]', 4,
     "joint 0: the low limit"),
    ('host = "  "', 3, "host: expected the controller's address"),
])
def test_a_bad_value_names_the_file_line_and_key(tmp_path: Path, table: str, line: int, words: str) -> None:
    with pytest.raises(ConfigError) as caught:
        build(context(table, tmp_path))
    text = str(caught.value)
    assert text.startswith(f"{tmp_path / 'cell.toml'}:")
    assert words in text
    assert caught.value.line == line

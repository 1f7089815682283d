"""`cell devices check STATION`: every real device of a station, ok or the error, within the timeout."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

import cell.station.devices as station_devices
from cell.cli.main import main
from devices import cameras, gripper
from devices.factory import DeviceFactory
from devices.ur import adapter
from devices.ur.emulator import URControllerEmulator

OURS: dict[str, DeviceFactory] = {"ur_rtde": adapter.build, "opencv": cameras.build_opencv,
                                  "image_folder": cameras.build_image_folder, "io_vacuum": gripper.build}


@pytest.fixture(autouse=True)
def our_kinds(monkeypatch: pytest.MonkeyPatch) -> None:
    """Resolve our device kinds even before pyproject.toml registers their entry points."""
    if all(kind in station_devices.device_kinds() for kind in OURS):
        return
    found = station_devices.device_factory
    monkeypatch.setattr(station_devices, "device_factory", lambda kind: OURS.get(kind) or found(kind))


def station(tmp_path: Path, devices: str) -> Path:
    (tmp_path / "frames").mkdir()
    import cv2
    import numpy as np
    cv2.imwrite(str(tmp_path / "frames" / "a.png"), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "qc.xml").write_text('<root BTCPP_format="4" main_tree_to_execute="Main">'
                                     '<BehaviorTree ID="Main"><AlwaysSuccess/></BehaviorTree></root>\n')
    path = tmp_path / "qc.toml"
    path.write_text(f"[station]\nname = \"qc\"\n\n[devices]\n{devices}\n")
    return path


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["devices", "check", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_json_reports_every_device_with_the_exact_fields(tmp_path: Path, emulator: URControllerEmulator,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    path = station(tmp_path, "\n".join([
        f'robot = {{ kind = "ur_rtde", host = "{emulator.host}", request_timeout_s = 0.6 }}',
        'io = "robot"',
        'gripper = { kind = "io_vacuum", io = "robot", output = "tool_out0", sensor = "tool_in0" }',
        'flange_camera = { kind = "opencv", index = 57 }',
        'replay = { kind = "image_folder", path = "frames" }',
    ]))
    started = time.monotonic()
    code, out, _ = run(capsys, str(path), "--timeout", "4", "--json")
    assert time.monotonic() - started < 4 + 1.5
    report = json.loads(out)
    assert list(report) == ["devices"]
    rows = {row["role"]: row for row in report["devices"]}
    assert list(rows) == ["robot", "gripper", "flange_camera", "replay"]       # aliases are not devices
    for row in rows.values():
        assert list(row) == ["role", "kind", "ok", "error", "seconds"]
        assert isinstance(row["ok"], bool) and isinstance(row["seconds"], float)
        assert row["error"] is None if row["ok"] else isinstance(row["error"], str)
    assert rows["robot"]["ok"] and rows["robot"]["kind"] == "ur_rtde"
    assert rows["gripper"]["ok"] and rows["replay"]["ok"]
    assert not rows["flange_camera"]["ok"] and "not plugged in" in rows["flange_camera"]["error"]
    assert code == 1                                  # one device failed


def test_only_checks_the_named_roles_and_exit_0_when_all_are_ok(tmp_path: Path, emulator: URControllerEmulator,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    path = station(tmp_path, f'robot = {{ kind = "ur_rtde", host = "{emulator.host}" }}\nio = "robot"\n'
                             'flange_camera = { kind = "opencv", index = 57 }')
    code, out, _ = run(capsys, str(path), "--only", "robot", "--only", "io", "--json")
    rows = json.loads(out)["devices"]
    assert [(r["role"], r["ok"]) for r in rows] == [("robot", True), ("io", True)]
    assert code == 0
    code, out, _ = run(capsys, str(path), "--only", "robot")
    assert code == 0 and out.split()[:3] == ["robot", "ur_rtde", "ok"]


def test_a_silent_controller_is_reported_within_the_timeout(tmp_path: Path, silent_peer: str,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    path = station(tmp_path, f'robot = {{ kind = "ur_rtde", host = "{silent_peer}" }}')
    started = time.monotonic()
    code, out, _ = run(capsys, str(path), "--timeout", "1", "--json")
    assert time.monotonic() - started < 1 + 1.0
    (row,) = json.loads(out)["devices"]
    assert code == 1 and not row["ok"] and "no answer" in row["error"]


def test_a_device_built_on_a_failed_one_fails_too(tmp_path: Path, silent_peer: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    path = station(tmp_path, "\n".join([
        f'robot = {{ kind = "ur_rtde", host = "{silent_peer}" }}', 'io = "robot"',
        'gripper = { kind = "io_vacuum", io = "robot", output = "tool_out0", sensor = "tool_in0" }',
        'replay = { kind = "image_folder", path = "frames" }']))
    code, out, _ = run(capsys, str(path), "--timeout", "1", "--json")
    rows = {row["role"]: row for row in json.loads(out)["devices"]}
    assert code == 1 and not rows["robot"]["ok"]
    assert not rows["gripper"]["ok"] and rows["gripper"]["error"] == "it works through robot, which failed"
    assert rows["replay"]["ok"]


def test_a_bad_device_table_is_that_devices_error(tmp_path: Path, emulator: URControllerEmulator,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    path = station(tmp_path, f'robot = {{ kind = "ur_rtde", host = "{emulator.host}" }}\n'
                             'camera = { kind = "opencv", index = 0, widht = 640 }')
    code, out, _ = run(capsys, str(path), "--json")
    rows = {r["role"]: r for r in json.loads(out)["devices"]}
    assert rows["robot"]["ok"]
    assert not rows["camera"]["ok"] and f"{path}:6: error: devices.camera.widht: unknown key" in rows["camera"]["error"]
    assert code == 1


def test_user_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = station(tmp_path, 'robot = { kind = "ur_rtde", host = "127.0.0.1" }')
    code, out, err = run(capsys, str(path), "--only", "arm", "--json")
    assert code == 1 and "no device 'arm'" in json.loads(out)["error"]
    code, _, err = run(capsys, str(path), "--timeout", "0")
    assert code == 1 and err.startswith("error: --timeout")

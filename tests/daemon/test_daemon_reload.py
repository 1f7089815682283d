"""Hot reload on the starter station `cell new` writes: a valid change applies at rest and never in
Execute, an invalid one leaves the running version with PATH:LINE errors in the status, a change of the
devices needs a restart, and `POST /api/reload` forces a check."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from daemon_kit import DaemonProcess

from cell.cli.main import main


@pytest.fixture
def starter(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Path:
    assert main(["new", "demo", "--dir", str(tmp_path / "trees")]) == 0
    capsys.readouterr()
    return tmp_path / "trees"


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (old, path)
    path.write_text(text.replace(old, new))


def test_hot_reload_valid_invalid_and_restart_needed(starter: Path, tmp_path: Path) -> None:
    xml, toml = starter / "demo.xml", starter / "demo.toml"
    daemon = DaemonProcess(toml, tmp_path / "data").start()
    try:
        assert daemon.status()["reload"]["version"] == 1

        # Valid, while Stopped: applied at once (the watcher looks about once a second).
        _edit(xml, 'name="go to ready"', 'name="go home first"')
        status = daemon.wait_for("version 2 applied", lambda s: s["reload"]["version"] == 2, timeout_s=15)
        assert status["reload"]["applied"][-1]["state"] == "Stopped"
        assert str(xml) in status["reload"]["applied"][-1]["changed"]

        # Valid, in Execute: it waits; Stop brings the station to rest and it applies.
        daemon.ok("reset")
        daemon.wait_state("Idle")
        daemon.ok("start")
        daemon.wait_for("the renamed node runs", lambda s: s["tree"]["active"] == "go home first")
        _edit(xml, 'name="back to ready"', 'name="home again"')
        status = daemon.wait_for("version 3 pending", lambda s: (s["reload"]["pending"] or {}).get("version") == 3,
                                 timeout_s=15)
        assert status["state"] == "Execute" and status["reload"]["version"] == 2
        daemon.ok("stop")
        daemon.wait_for("version 3 applied", lambda s: s["reload"]["version"] == 3 and s["state"] == "Stopped")
        valid_xml = xml.read_text()

        # Invalid: the running version stays, the errors name the file and line.
        _edit(xml, '<Place name="put it down"', '<Jump name="put it down"')
        status = daemon.wait_for("errors shown", lambda s: s["reload"]["errors"] != [], timeout_s=15)
        assert status["reload"]["version"] == 3 and status["reload"]["pending"] is None
        assert any(re.fullmatch(rf"{re.escape(str(xml))}:\d+: error: unknown node 'Jump'.*", line)
                   for line in status["reload"]["errors"]), status["reload"]["errors"]
        code, forced = daemon.post("/api/reload", engineer=True)
        assert code == 200 and forced["checked"] is True and forced["errors"] == status["reload"]["errors"]

        # A [lifecycle] tree that does not exist: a config error with the TOML's file and line.
        xml.write_text(valid_xml)
        toml.write_text(toml.read_text() + '\n[lifecycle]\nstopping = "NoSuchTree"\n')
        code, forced = daemon.post("/api/reload", engineer=True)
        line = len(toml.read_text().splitlines())
        assert code == 200 and forced["errors"][0].startswith(
            f"{toml}:{line}: error: lifecycle.stopping: no <BehaviorTree ID=\"NoSuchTree\">"), forced

        # Back to what runs: nothing pending, no errors.
        _edit(toml, '\n[lifecycle]\nstopping = "NoSuchTree"\n', "")
        code, forced = daemon.post("/api/reload", engineer=True)
        assert code == 200 and (forced["errors"], forced["pending"], forced["version"]) == ([], None, 3)

        # [devices] cannot change under a running station.
        _edit(toml, 'output = "tool_out0"', 'output = "tool_out1"')
        code, forced = daemon.post("/api/reload", engineer=True)
        assert code == 200 and forced["restart_needed"] == "restart needed: [devices] changed (gripper)"
        assert forced["version"] == 3 and forced["pending"] is None
        assert "reload: restart needed: [devices] changed (gripper); the running version stays" in daemon.log()
    finally:
        daemon.stop()


def test_a_station_daemon_takes_requests_naming_itself_and_refuses_another_station(starter: Path,
                                                                                  tmp_path: Path) -> None:
    # What a line daemon takes ("station": NAME, cell.daemon.line_daemon) a station's daemon checks.
    daemon = DaemonProcess(starter / "demo.toml", tmp_path / "data").start()
    try:
        code, refused = daemon.post("/api/command", {"command": "reset", "station": "press"})
        assert code == 400 and refused["error"] == "this daemon runs station demo alone, not 'press'"
        code, refused = daemon.post("/api/reload", {"station": "press"}, engineer=True)
        assert code == 400 and "not 'press'" in refused["error"]
        assert daemon.status()["state"] == "Stopped"
        code, reply = daemon.post("/api/command", {"command": "reset", "station": "demo"})
        assert code == 200 and reply["command"] == "Reset"
        code, reply = daemon.post("/api/reload", {"station": "demo"}, engineer=True)
        assert code == 200 and reply["checked"] is True and reply["version"] == 1
    finally:
        daemon.stop()

"""Hot reload and one-station commands on a line daemon, over real HTTP and with `cell ctl`, on a copy of
the zone-line test line (tests/zone_line/stations): a valid change of one station's files applies when
that station rests while the others run on, an invalid one leaves that station's running version with
PATH:LINE errors, a change of the line file itself needs a restart."""

from __future__ import annotations

import re
import shutil
import signal
from pathlib import Path

import pytest
from daemon_kit import DaemonProcess

from cell.cli.main import main

MINI_LINE = Path(__file__).resolve().parents[1] / "zone_line" / "stations"


@pytest.fixture
def line_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "line"
    shutil.copytree(MINI_LINE, folder)
    return folder / "mini_line.toml"


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (old, path)
    path.write_text(text.replace(old, new, 1))


def _reload(daemon: DaemonProcess, station: str) -> dict:
    code, reply = daemon.post("/api/reload", {"station": station}, engineer=True)
    assert code == 200, (code, reply)
    return dict(reply)


def test_one_station_reloads_at_rest_while_the_others_run(line_copy: Path, tmp_path: Path) -> None:
    folder = line_copy.parent
    amr_xml, ur5_xml = folder / "mini_amr.xml", folder / "mini_ur5.xml"
    daemon = DaemonProcess(line_copy, tmp_path / "data").start()
    try:
        status = daemon.status()
        assert {k: s["reload"]["version"] for k, s in status["stations"].items()} == {"ur5": 1, "scara": 1, "amr": 1}

        # Valid, every station Stopped: the AMR's new version applies at once, the others keep theirs.
        _edit(amr_xml, 'name="unload"', 'name="unload at the start"')
        status = daemon.wait_for("amr version 2", lambda s: s["stations"]["amr"]["reload"]["version"] == 2, 15)
        assert status["stations"]["amr"]["reload"]["applied"][-1]["state"] == "Stopped"
        assert (status["stations"]["ur5"]["reload"]["version"], status["stations"]["scara"]["reload"]["version"]) \
            == (1, 1)

        daemon.ok("reset")
        daemon.wait_state("Idle")
        daemon.ok("start")
        daemon.wait_state("Execute")

        # Valid, in Execute: it waits, and says why; the check on demand says the same.
        _edit(amr_xml, 'name="ready"', 'name="ready at the dock"')
        daemon.wait_for("amr version 3 pending",
                        lambda s: (s["stations"]["amr"]["reload"]["pending"] or {}).get("version") == 3, 15)
        reply = _reload(daemon, "amr")
        # (a forced check builds the files anew: the version waiting gets a new number)
        assert reply["station"] == "amr" and reply["version"] == 2 and reply["pending"]["version"] > 2
        assert reply["waiting"] == (f"amr is in Execute: version {reply['pending']['version']} applies when it "
                                    "rests (Stopped, Idle, Held, Aborted)"), reply
        assert list(reply["stations"]) == ["amr"]

        # Hold the AMR alone: its version 3 goes in while it is Held, and the UR5 and SCARA tick on in Execute.
        ticks_before = {k: s["tick"] for k, s in daemon.status()["stations"].items()}
        code, held = daemon.request("POST", "/api/command", {"command": "hold", "station": "amr"}, token=daemon.token)
        assert code == 200 and held["station"] == "amr", held
        status = daemon.wait_for("amr's new version applied in Held",
                                 lambda s: s["stations"]["amr"]["reload"]["version"] > 2, 30)
        assert status["stations"]["amr"]["reload"]["applied"][-1]["state"] == "Held"
        assert status["stations"]["amr"]["state"] == "Held"
        for key in ("ur5", "scara"):
            assert status["stations"][key]["state"] == "Execute"
            assert status["stations"][key]["reload"]["version"] == 1
        daemon.wait_for("the UR5 and SCARA ticking on in Execute", lambda s: all(
            s["stations"][k]["tick"] > ticks_before[k] and s["stations"][k]["state"] == "Execute"
            for k in ("ur5", "scara")))
        assert status["state"] == "ur5 Execute, scara Execute, amr Held" and status["state_number"] is None
        assert status["allowed"] == ["Stop", "Abort"]   # what every station takes now

        # Invalid, on a running station: its version stays, the errors name the file and line.
        _edit(ur5_xml, "<MoveTo ", "<Jump ")
        reply = _reload(daemon, "ur5")
        assert reply["version"] == 1 and reply["pending"] is None
        assert any(re.fullmatch(rf"{re.escape(str(ur5_xml))}:\d+: error: unknown node 'Jump'.*", line)
                   for line in reply["errors"]), reply["errors"]
        assert daemon.status()["stations"]["ur5"]["state"] == "Execute"

        # Every station at once; the line file itself is read at start only.
        _edit(line_copy, "tick_hz = 20", "tick_hz = 25")
        code, every = daemon.post("/api/reload", {}, engineer=True)
        assert code == 200 and set(every["stations"]) == {"ur5", "scara", "amr"}
        assert every["stations"]["ur5"]["errors"] and every["stations"]["amr"]["errors"] == []
        assert every["restart_needed"].startswith("restart needed: the line file")
        assert daemon.status()["line_file"]["restart_needed"] == every["restart_needed"]

        # Refusals: a station the line does not have, the operator's token on the engineer's route.
        code, unknown = daemon.post("/api/reload", {"station": "press"}, engineer=True)
        assert code == 400 and unknown["error"] == "no station 'press' in this line (stations: ur5, scara, amr)"
        code, _ = daemon.post("/api/reload", {"station": "amr"})
        assert code == 403
        code, refused = daemon.request("POST", "/api/command", {"command": "unhold", "station": "ur5"},
                                       token=daemon.token)
        assert code == 409 and refused["error"].startswith("ur5: Unhold is not allowed in Execute"), refused

        daemon.signal(signal.SIGTERM)
        assert daemon.wait() == 0
    finally:
        daemon.stop()
    assert re.search(r"reload: version \d+ applied in Held", daemon.log())
    # The line's stations share one log: each reload line names its station.
    assert "amr: reload: version 2 applied in Stopped" in daemon.log()


def test_cell_ctl_speaks_to_a_line_daemon(line_copy: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "data"
    daemon = DaemonProcess(line_copy, data).start()
    monkeypatch.setenv("CELL_DATA_DIR", str(data))   # where `cell ctl` finds the daemon and its tokens
    monkeypatch.delenv("CELL_DAEMON_URL", raising=False)
    try:
        capsys.readouterr()
        assert main(["ctl", "status"]) == 0
        out = capsys.readouterr().out
        assert out.startswith("line mini_line (simulated): Stopped (2)\n"), out
        for key, name in (("ur5", "mini_ur5"), ("scara", "mini_scara"), ("amr", "mini_amr")):
            assert f"station {key} ({name}): Stopped (2), mode Production; allowed: Reset, Abort" in out

        # One station by its key (found by the runtime file the line daemon wrote, which lists them).
        assert main(["ctl", "reset", "--station", "amr"]) == 0
        assert capsys.readouterr().out.startswith("amr: Reset: ")
        daemon.wait_for("amr Idle", lambda s: s["stations"]["amr"]["state"] == "Idle")
        assert {k: s["state"] for k, s in daemon.status()["stations"].items()} == {
            "ur5": "Stopped", "scara": "Stopped", "amr": "Idle"}
        assert main(["ctl", "status", "--station", "mini_amr"]) == 0   # by its station name too
        assert "line mini_line (simulated): ur5 Stopped, scara Stopped, amr Idle" in capsys.readouterr().out

        # The line refuses, naming the station, a command one of them cannot take now; nothing moves.
        assert main(["ctl", "reset"]) == 1
        err = capsys.readouterr().err
        assert "amr: Reset is not allowed in Idle" in err, err
        # Every station: the line's own name, or no --station.
        assert main(["ctl", "stop", "--station", "amr"]) == 0
        daemon.wait_for("amr Stopped", lambda s: s["stations"]["amr"]["state"] == "Stopped")
        assert main(["ctl", "reset", "--station", "mini_line"]) == 0
        daemon.wait_state("Idle")

        assert main(["ctl", "reload", "--station", "scara"]) == 0
        assert capsys.readouterr().out.splitlines()[-2:] == [
            "running version 1", "the station files match the running version"]
        assert main(["ctl", "reload"]) == 0
        lines = capsys.readouterr().out.splitlines()
        assert [line for line in lines if line.endswith("running version 1")] == [
            "ur5: running version 1", "scara: running version 1", "amr: running version 1"]
        assert main(["ctl", "reset", "--station", "press"]) == 1
        assert "no daemon of station press is running" in capsys.readouterr().err
    finally:
        daemon.stop()

"""The control API over real HTTP: the token, what needs it and what does not, bad requests, `cell ctl`,
the token file, and systemd's notifications."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from daemon_kit import STATIONS, DaemonProcess, gate, to_stopped

from cell.cli.main import main
from cell.errors import CellError


def test_status_and_alarms_need_no_token(gated: DaemonProcess) -> None:
    to_stopped(gated)
    status = gated.status()
    assert status["station"] == "gated" and status["sim"] is True
    assert (status["state"], status["state_number"], status["mode"]) == ("Stopped", 2, "Production")
    assert status["allowed"] == ["Reset", "Abort"]
    assert status["ticks"]["rate_hz"] == 100.0 and status["ticks"]["ticks"] > 0
    assert status["counters"]["parts_in"] == 0 and status["alarms"] == []
    assert status["reload"]["version"] == 1 and status["reload"]["errors"] == []
    alarms = gated.get("/api/alarms")
    assert {"active", "history", "counts", "shelf"} <= set(alarms)


def test_commands_need_the_token(gated: DaemonProcess) -> None:
    to_stopped(gated)
    for path, body in (("/api/command", {"command": "reset"}), ("/api/alarms/ack", {}), ("/api/reload", {}),
                       ("/api/sim/hook", {"device": "robot", "hook": "protective_stop"})):
        code, payload = gated.request("POST", path, body)
        assert code == 401 and "Authorization: Bearer TOKEN" in payload["error"], (path, payload)
        code, payload = gated.request("POST", path, body, token="not-the-token-" + "x" * 30)
        assert code == 401, (path, payload)
        code, payload = gated.request("POST", path, body, headers={"Authorization": f"Basic {gated.token}"})
        assert code == 401, (path, payload)
    status = gated.status()
    assert status["state"] == "Stopped" and status["devices"]["robot"] is None
    assert gated.token not in gated.log()


def test_bad_requests_get_clear_errors(gated: DaemonProcess) -> None:
    to_stopped(gated)
    code, payload = gated.command("go")
    assert code == 400 and payload["error"].startswith("unknown command 'go': commands are Reset, Start, Stop")
    code, payload = gated.request("POST", "/api/command", raw=b"{not json", token=gated.token)
    assert code == 400 and "not JSON" in payload["error"]
    code, payload = gated.request("POST", "/api/command", ["start"], token=gated.token)
    assert code == 400 and "JSON object" in payload["error"]
    code, payload = gated.post("/api/command", {"command": 3})
    assert code == 400 and "command name" in payload["error"]
    code, payload = gated.post("/api/alarms/ack", {"id": 999})
    assert code == 404 and "no active alarm #999" in payload["error"]
    code, payload = gated.post("/api/sim/hook", {"device": "camera", "hook": "protective_stop"})
    assert code == 404 and "no device 'camera'" in payload["error"]
    code, payload = gated.post("/api/sim/hook", {"device": "robot", "hook": "explode"})
    assert code == 404 and "sim_protective_stop" in payload["error"]
    code, payload = gated.request("GET", "/api/nothing")
    assert code == 404
    assert gated.status()["state"] == "Stopped"


def test_a_refusal_says_why_and_what_is_allowed(gated: DaemonProcess) -> None:
    to_stopped(gated)
    code, payload = gated.command("start")
    assert code == 409
    assert payload == {"error": "Start is not allowed in Stopped: allowed are Reset, Abort", "state": "Stopped",
                       "state_number": 2, "allowed": ["Reset", "Abort"]}


def test_token_file_is_private_and_not_in_the_page(gated: DaemonProcess) -> None:
    token_file = gated.data_dir / "daemon.token"
    assert stat.S_IMODE(token_file.stat().st_mode) == 0o600
    assert len(gated.token) >= 40
    for path in ("/", "/page.js", "/page.css"):
        code, body = gated.request("GET", path)
        assert code == 200 and gated.token not in body
    code, body = gated.request("GET", "/")
    assert "<title>cell</title>" in body


def _ctl(gated: DaemonProcess, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
         *args: str, url: str | None = None) -> tuple[int, str, str]:
    """`cell ctl` in this process (its entry point, real HTTP): exit code, stdout, stderr."""
    monkeypatch.setenv("CELL_DATA_DIR", str(gated.data_dir))
    code = main(["ctl", "--url", url or gated.url, *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_cell_ctl_commands_refusals_and_status(gated: DaemonProcess, capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    to_stopped(gated)
    gate(gated, "digital_in7", True)
    try:
        code, out, err = _ctl(gated, capsys, monkeypatch, "reset")
        assert code == 0 and out.startswith("Reset: "), err
        gated.wait_state("Idle")
        code, out, err = _ctl(gated, capsys, monkeypatch, "hold")
        assert code == 1
        assert "error: Hold is not allowed in Idle: allowed are Start, Stop, Abort" in err
        code, out, err = _ctl(gated, capsys, monkeypatch, "status")
        assert code == 0 and "gated (simulated): Idle (4)" in out
        # Once through the installed entry point in its own process, as an operator types it.
        env = {**os.environ, "CELL_DATA_DIR": str(gated.data_dir)}
        done = subprocess.run([sys.executable, "-m", "cell", "ctl", "--url", gated.url, "status", "--json"],
                              env=env, capture_output=True, text=True, timeout=60)
        assert done.returncode == 0 and json.loads(done.stdout)["state"] == "Idle", done.stderr
    finally:
        gate(gated, "digital_in7", False)
        to_stopped(gated)
    code, out, err = _ctl(gated, capsys, monkeypatch, "status", url="http://127.0.0.1:9/")
    assert code == 1 and "no daemon answers at http://127.0.0.1:9/" in err


def test_systemd_hears_ready_status_and_the_watchdog(gated: DaemonProcess,
                                                     notify_socket: tuple[list[str], Path]) -> None:
    seen, _ = notify_socket
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not ({"READY=1", "WATCHDOG=1"} <= set(seen)):
        time.sleep(0.05)
    assert "READY=1" in seen and "WATCHDOG=1" in seen
    assert any(line.startswith("STATUS=gated") for line in seen)
    assert f"MAINPID={gated.proc.pid if gated.proc else 0}" in seen


def test_a_foreign_host_name_reads_nothing(gated: DaemonProcess) -> None:
    # DNS rebinding: a page on evil.example re-points its name at 127.0.0.1; the browser sends its Host.
    port = gated.url.rstrip("/").rsplit(":", 1)[1]
    for path in ("/api/status", "/", "/api/alarms", "/api/events"):
        for host in ("evil.example", f"evil.example:{port}", "127.0.0.1.evil.example", "localhost.:80", "[::2]"):
            code, payload = gated.request("GET", path, headers={"Host": host})
            assert code == 403 and "is not a name of this daemon" in payload["error"], (path, host, payload)
            assert "pid" not in payload and "station" not in payload
    for host in ("127.0.0.1", f"127.0.0.1:{port}", "localhost", f"LOCALHOST:{port}", "[::1]", f"[::1]:{port}"):
        code, payload = gated.request("GET", "/api/status", headers={"Host": host})
        assert code == 200 and payload["station"] == "gated", host
    code, _ = gated.request("POST", "/api/command", {"command": "reset"}, token=gated.token,
                            headers={"Host": "evil.example"})
    assert code == 403 and gated.status()["state"] == "Stopped"


def test_commands_are_json_with_the_token_exactly(gated: DaemonProcess) -> None:
    to_stopped(gated)
    body = json.dumps({"command": "reset"}).encode()
    for kind in ("text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x"):
        code, payload = gated.request("POST", "/api/command", raw=body, token=gated.token,
                                      headers={"Content-Type": kind})
        assert code == 415 and "Content-Type: application/json" in payload["error"], (kind, payload)
    for header in (f"Bearer  {gated.token}", f"Bearer {gated.token}  x", f"Bearer\t{gated.token}",
                   f"Bearer {gated.token},"):
        code, payload = gated.request("POST", "/api/command", {"command": "reset"}, headers={"Authorization": header})
        assert code == 401, (header, payload)
    assert gated.status()["state"] == "Stopped"
    log = gated.log()
    assert "http 127.0.0.1: /api/command refused: no valid token" in log and "http http" not in log
    code, payload = gated.request("POST", "/api/command", raw=body, token=gated.token,
                                  headers={"Content-Type": "application/json; charset=utf-8"})
    assert code == 200 and payload["command"] == "Reset", payload
    to_stopped(gated)


def test_cell_ctl_finds_a_daemon_on_any_port_without_url(gated: DaemonProcess, capsys: pytest.CaptureFixture[str],
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    to_stopped(gated)
    monkeypatch.setenv("CELL_DATA_DIR", str(gated.data_dir))
    monkeypatch.delenv("CELL_DAEMON_URL", raising=False)
    [announced] = (gated.data_dir / "daemons").glob("*.json")
    assert stat.S_IMODE(announced.stat().st_mode) == 0o600 and gated.token not in announced.read_text()
    assert main(["ctl", "status"]) == 0   # the daemon listens on a port picked at start (--port 0)
    assert "gated (simulated): Stopped (2)" in capsys.readouterr().out
    assert main(["ctl", "status", "--station", "gated"]) == 0
    capsys.readouterr()
    assert main(["ctl", "status", "--station", "other"]) == 1
    assert "no daemon of station other is running" in capsys.readouterr().err


def test_runtime_files_of_dead_daemons_are_stale(tmp_path: Path) -> None:
    from cell.daemon.runtime_file import find_daemon, running_daemons, write_runtime_file

    mine = write_runtime_file("alpha", "http://127.0.0.1:1234/", tmp_path / "t", tmp_path)
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                          timeout=60)
    dead = tmp_path / f"beta.{gone.stdout.strip()}.json"
    dead.write_text(json.dumps({"station": "beta", "url": "http://127.0.0.1:9/", "pid": int(gone.stdout)}))
    (tmp_path / "garbled.1.json").write_text("{not json")
    assert [d.station for d in running_daemons(tmp_path)] == ["alpha"]
    assert not dead.exists() and not (tmp_path / "garbled.1.json").exists() and mine.exists()
    found = find_daemon(None, tmp_path)
    assert found is not None and found.url == "http://127.0.0.1:1234/" and found.token_file == str(tmp_path / "t")
    twin = tmp_path / "gamma.1.json"   # pid 1 runs (init): a second live daemon
    twin.write_text(json.dumps({"station": "gamma", "url": "http://127.0.0.1:5678/", "pid": 1}))
    with pytest.raises(CellError, match=r"several daemons run: alpha .* gamma .*--station NAME or --url"):
        find_daemon(None, tmp_path)
    assert find_daemon("gamma", tmp_path) is not None and find_daemon("delta", tmp_path) is None


def test_the_runtime_file_is_gone_after_the_daemon(tmp_path: Path) -> None:
    daemon = DaemonProcess(STATIONS / "gated.toml", tmp_path).start()
    try:
        assert len(list((tmp_path / "daemons").glob("*.json"))) == 1
    finally:
        daemon.stop(orderly=True)
    assert list((tmp_path / "daemons").glob("*.json")) == []

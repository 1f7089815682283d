"""`cell line` over two cells in separate processes: start order, the line's API and PackML unit, a cut
link, a killed cell, SIGTERM. One supervisor for the module; the tests run in file order on it (each
leaves the line running in Execute for the next)."""

from __future__ import annotations

import asyncio
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from asyncua import Client, ua
from line_kit import STATIONS, Supervisor, cell_of, executing, pid_alive, systemd_socket

CUT_S = 30.0          # the network cut


@pytest.fixture(scope="module")
def line(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Supervisor]:
    """The two-cell line as systemd runs it (Type=notify, WatchdogSec=2): `heard` is what systemd heard."""
    data_dir = tmp_path_factory.mktemp("line")
    with systemd_socket(data_dir / "notify.sock") as heard:
        sup = Supervisor(STATIONS / "two_cells.toml", data_dir,
                         env={"NOTIFY_SOCKET": str(data_dir / "notify.sock"), "WATCHDOG_USEC": "2000000"})
        sup.heard = heard
        sup.start()
        try:
            sup.until(lambda s: s["running"] and all(c["reachable"] and (c["tags"] or {}).get("state") == "Execute"
                                                     for c in s["cells"].values()), "both cells in Execute", 240)
            yield sup
        finally:
            sup.kill_all()


def test_systemd_hears_the_supervisor_and_not_its_cells(line: Supervisor) -> None:
    assert line.proc is not None
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not {"READY=1", "WATCHDOG=1", "STATUS=Execute (6)"} <= set(line.heard):
        time.sleep(0.2)
    assert {"READY=1", "WATCHDOG=1", "STATUS=Execute (6)"} <= set(line.heard), line.heard[-20:]
    assert any(said.startswith("STATUS=two_cells: ") for said in line.heard)
    # The supervisor is the unit's main process; its cells never speak for the unit.
    assert [said for said in line.heard if said.startswith("MAINPID=")] == [f"MAINPID={line.proc.pid}"]
    assert line.heard.count("READY=1") == 1


def test_cells_run_as_their_own_processes_started_downstream_first(line: Supervisor) -> None:
    status = line.until(lambda s: cell_of(s, "pack")["tags"]["processed"] >= 10
                        and s["oee"]["cells"]["pack"]["apt_s"] >= 2, "pack processed 10 parts, 2 s in Execute")
    assert status["start_order"] == ["pack", "feed"]
    pids = {cell_of(status, n)["pid"] for n in ("feed", "pack")}
    assert len(pids) == 2 and status["pid"] not in pids and all(pid_alive(p) for p in pids)
    assert "started (pack -> feed)" in line.tail(400)
    oee = status["oee"]
    pack = oee["cells"]["pack"]
    tags = cell_of(status, "pack")["tags"]
    assert pack["produced"] == tags["processed"] and pack["good"] == tags["processed"] - tags["defective"]
    assert pack["quality"] == pytest.approx(pack["good"] / pack["produced"])
    assert 0 < tags["defective"] < tags["processed"]               # every fifth part is rejected
    assert oee["produced"] == tags["processed"]                    # the output cell's counts are the line's
    assert 0.0 < pack["availability"] <= 1.0
    assert oee["oee"] == pytest.approx(oee["availability"] * oee["performance"] * oee["quality"])


async def _line_unit(endpoint: str, password: str, name: str) -> tuple[list[int], str]:
    seen = []
    client = Client(endpoint, timeout=10)
    client.set_user("operator")
    client.set_password(password)
    async with client:
        ns = await client.get_namespace_index("urn:cell:packml")
        state = client.get_node(ua.NodeId(ua.String(f"{name}.Status.StateCurrent"), ua.Int16(ns)))
        seen.append(await state.read_value())
        machine = client.get_node(ua.NodeId(ua.String(f"{name}.BaseStateMachine"), ua.Int16(ns)))
        hold = client.get_node(ua.NodeId(ua.String(f"{name}.BaseStateMachine.Hold"), ua.Int16(ns)))
        result = await machine.call_method(hold)
        deadline = time.monotonic() + 60
        while await state.read_value() != 11 and time.monotonic() < deadline:
            await asyncio.sleep(0.1)
        seen.append(await state.read_value())
        unhold = client.get_node(ua.NodeId(ua.String(f"{name}.BaseStateMachine.Unhold"), ua.Int16(ns)))
        await machine.call_method(unhold)
        return seen, str(result)


def test_the_line_is_a_packml_unit_of_its_own_over_opcua(line: Supervisor) -> None:
    password = (line.data_dir / "opcua.password").read_text().strip()
    seen, _ = asyncio.run(asyncio.wait_for(_line_unit(line.opcua, password, "two_cells"), 120))
    assert seen == [6, 11]                           # Execute, then Held once both cells held
    line.until(executing, "both cells back in Execute after Unhold")


def test_a_cut_link_shows_the_cell_unreachable_holds_upstream_and_recovers(line: Supervisor) -> None:
    before = line.until(executing, "the line in Execute")
    pack_pid = cell_of(before, "pack")["pid"]
    os.kill(pack_pid, signal.SIGSTOP)        # the cell stops answering on every port: a cut link
    cut_at = time.monotonic()
    try:
        held = line.until(lambda s: not cell_of(s, "pack")["reachable"] and cell_of(s, "feed")["held_by"] == "pack"
                          and cell_of(s, "feed")["tags"]["state"] == "Held", "pack unreachable, feed held")
        assert "unreachable" in cell_of(held, "pack")["causes"]
        # Held for the whole cut (bounded by CUT_S, then the link comes back).
        while time.monotonic() - cut_at < CUT_S:
            s = line.status()
            assert s is not None and cell_of(s, "feed")["tags"]["state"] == "Held"
            time.sleep(1.0)
    finally:
        os.kill(pack_pid, signal.SIGCONT)
    after = line.until(executing, "pack reachable again, feed unheld")
    assert cell_of(after, "pack")["pid"] == pack_pid and cell_of(after, "pack")["restarts"] == 0
    assert cell_of(after, "pack")["lost"] == 1
    assert cell_of(after, "feed")["lost"] == 0 and cell_of(after, "feed")["pid"] == cell_of(before, "feed")["pid"]


def test_a_killed_cell_is_restarted_and_brought_back_without_touching_the_others(line: Supervisor) -> None:
    before = line.until(executing, "the line in Execute")
    feed_pid, pack_pid = cell_of(before, "feed")["pid"], cell_of(before, "pack")["pid"]
    pack_processed = cell_of(before, "pack")["tags"]["processed"]
    os.kill(feed_pid, signal.SIGKILL)
    # The restarted daemon reports the part the kill interrupted and refuses Reset until an operator
    # acknowledges it (cell.daemon.recovery): the supervisor waits for that, it does not acknowledge.
    waiting = line.until(lambda s: "acknowledged" in (cell_of(s, "feed")["waiting_for"] or ""),
                         "feed restarted, waiting for the operator's ack", 240)
    assert cell_of(waiting, "feed")["restarts"] == 1 and cell_of(waiting, "feed")["tags"]["state"] == "Stopped"
    _ack_cell(line.data_dir / "line" / "two_cells" / "feed")
    after = line.until(lambda s: cell_of(s, "feed")["restarts"] == 1 and executing(s), "feed restarted, Execute",
                       240)
    assert cell_of(after, "feed")["pid"] != feed_pid and not pid_alive(feed_pid)
    assert cell_of(after, "pack")["pid"] == pack_pid
    assert cell_of(after, "pack")["tags"]["processed"] >= pack_processed     # pack kept its run
    assert "started again" in cell_of(after, "feed")["events"]


def test_an_aborted_cell_stops_the_line_and_the_api_starts_it_again(line: Supervisor) -> None:
    line.until(executing, "the line in Execute")
    pack_dir = line.data_dir / "line" / "two_cells" / "pack"
    _ctl(pack_dir, "abort")                          # on the cell itself, as a fault would
    stopped = line.until(lambda s: not s["running"] and cell_of(s, "feed")["tags"]["state"] == "Stopped",
                         "the line stopped by pack's abort")
    assert stopped["stopped_by"] == "pack: aborted"
    assert cell_of(stopped, "pack")["tags"]["state"] == "Aborted"
    _ctl(pack_dir, "clear")                          # the operator clears the fault ...
    line.until(lambda s: cell_of(s, "pack")["tags"]["state"] == "Stopped", "pack cleared")
    reply = line.command("start")                    # ... and starts the line on its API
    assert reply["state"] == "Execute"
    after = line.until(executing, "both cells in Execute again")
    assert after["running"] and after["stopped_by"] is None


def _ctl(data_dir: Path, action: str) -> None:
    """`cell ctl ACTION` on a cell's own control API (its URL from its log, its token from its data dir)."""
    import subprocess
    import sys

    url = [line.split("listening on ")[1].strip() for line in (data_dir / "daemon.log").read_text().splitlines()
           if "listening on " in line][-1]
    out = subprocess.run([sys.executable, "-m", "cell", "ctl", action, "--url", url, "--token-file",
                          str(data_dir / "daemon.token")], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr


def _ack_cell(data_dir: Path) -> None:
    _ctl(data_dir, "ack")


def test_sigterm_stops_every_cell_and_leaves_no_process(line: Supervisor) -> None:
    status = line.until(executing, "the line in Execute")
    pids = [cell_of(status, n)["pid"] for n in ("feed", "pack")]
    assert line.stop() == 0
    assert not any(pid_alive(p) for p in pids)
    assert "STOPPING=1" in line.heard
    log = line.tail(60)
    assert "cell feed: exited 0" in log and "cell pack: exited 0" in log
    # feed (upstream) was stopped before pack
    assert log.index("cell feed: exited") < log.index("cell pack: exited")


def test_a_supervisor_killed_takes_its_cells_with_it(tmp_path: Path) -> None:
    sup = Supervisor(STATIONS / "two_cells.toml", tmp_path, "--no-start").start()
    try:
        status = sup.until(lambda s: all(c["reachable"] for c in s["cells"].values()), "both cells reachable", 240)
        pids = [c["pid"] for c in status["cells"].values()]
        assert sup.proc is not None
        sup.proc.kill()
        sup.proc.wait(10)
        deadline = time.monotonic() + 60
        while any(pid_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(pid_alive(p) for p in pids)     # the parent-death signal ended them
    finally:
        sup.kill_all()

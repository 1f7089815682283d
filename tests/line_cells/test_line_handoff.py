"""Parts handed over between two cells in separate processes through a real Mosquitto broker
(cell.line.handoff): the downstream cell's records carry the upstream part id, a full buffer blocks
the upstream cell, and with parts in flight a kill -9 of either cell, a 30 s cut link and a broker
restart lose and duplicate no part (checked at the end by every part's genealogy). One supervisor
for the module; the tests run in file order on it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from handoff_check import account, ctl, rows
from line_kit import STATIONS, Supervisor, cell_of, executing, free_port, pid_alive
from mosquitto_kit import Broker, need_mosquitto

LINE = STATIONS / "handoff_cells.toml"
CUT_S = 30.0
CAPACITY = 5            # [cells.feed] buffer


@pytest.fixture(scope="module")
def broker(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Broker]:
    need_mosquitto()
    broker = Broker(tmp_path_factory.mktemp("broker"), free_port())
    broker.start()
    yield broker
    broker.stop()


@pytest.fixture(scope="module")
def line(broker: Broker, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Supervisor]:
    sup = Supervisor(LINE, tmp_path_factory.mktemp("line"), "--mqtt", broker.url).start()
    try:
        sup.until(executing, "both cells in Execute", 300)
        yield sup
    finally:
        sup.kill_all()


def _done(status: dict[str, Any], name: str = "pack") -> int:
    tags = cell_of(status, name)["tags"]
    return int(tags["processed"]) if tags else -1


def _cells_dir(line: Supervisor) -> Path:
    return line.data_dir / "line" / "handoff_cells"


def _db(line: Supervisor, cell: str) -> Path:
    return _cells_dir(line) / cell / f"hand_{cell}-sim.sqlite"


def _brought_back(line: Supervisor, cell: str, pid: int, timeout_s: float = 300.0) -> dict[str, Any]:
    """The killed cell restarted and the line in Execute again. A part the kill interrupted makes the
    restarted daemon refuse Reset until an operator acknowledges it (cell.daemon.recovery): the test is
    the operator, and acknowledges whenever the supervisor says it waits for that."""
    deadline = time.monotonic() + timeout_s
    last_ack = 0.0
    while time.monotonic() < deadline:
        s = line.status()
        if s is not None and cell_of(s, cell)["pid"] != pid:
            if executing(s):
                return s
            if "acknowledged" in (cell_of(s, cell)["waiting_for"] or "") and time.monotonic() - last_ack > 5.0:
                ctl(_cells_dir(line) / cell, "ack")
                last_ack = time.monotonic()
        time.sleep(0.5)
    raise AssertionError(f"not within {timeout_s:g} s: {cell} restarted and the line in Execute\n{line.tail()}")


def _more(line: Supervisor, n: int, what: str) -> dict[str, Any]:
    base = _done(line.until(executing, f"the line in Execute ({what})", 240))
    return line.until(lambda s: executing(s) and _done(s) >= base + n, f"{n} more parts out ({what})", 240)


def test_the_downstream_records_carry_the_upstream_part_and_a_full_buffer_blocks(line: Supervisor) -> None:
    status = line.until(lambda s: cell_of(s, "feed")["tags"]["blocked"], "feed blocked: the buffer to pack full")
    assert "blocked" in cell_of(status, "feed")["causes"]          # the supervisor shows it
    _more(line, 20, "after the first block")
    taken = rows(_db(line, "pack"), "SELECT data FROM parts WHERE status = 'done' ORDER BY started_wall")
    first = json.loads(str(taken[0][0]))
    assert first["part"] == "feed:hand_feed-000001"              # the first part the feed recorded
    assert first["source"]["cell"] == "feed" and first["source"]["record"] == "hand_feed-000001"
    assert Path(first["source"]["database"]) == _db(line, "feed")
    # The genealogy command: both cells' records of one part, and --json.
    out = subprocess.run([sys.executable, "-m", "cell", "parts", "--genealogy", "feed:hand_feed-000003", "--line",
                          str(LINE), "--sim", "--data-dir", str(_cells_dir(line)), "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    g = json.loads(out.stdout)
    assert g["complete"] and [r["cell"] for r in g["records"]] == ["feed", "pack"]
    assert g["records"][0]["handed_to"] == "pack" and g["records"][1]["from"]["record"] == "hand_feed-000003"


def test_the_buffer_never_held_more_than_its_capacity(line: Supervisor) -> None:
    """Handoff k went out only once part k - capacity had been taken downstream (their wall times)."""
    _more(line, 10, "for the buffer")
    handed = [float(str(r[0])) for r in rows(_db(line, "feed"), "SELECT wall FROM handoffs ORDER BY seq")]
    taken = [float(str(r[0])) for r in rows(_db(line, "pack"),
                                            "SELECT p.started_wall FROM inbox i JOIN parts p ON p.id = i.record "
                                            "WHERE i.status = 'taken' ORDER BY i.seq")]
    assert len(handed) > CAPACITY + 10 and len(taken) > 10
    for k in range(CAPACITY, min(len(handed), len(taken) + CAPACITY)):
        assert handed[k] >= taken[k - CAPACITY] - 0.5, f"handoff {k + 1} before take {k + 1 - CAPACITY}"


@pytest.mark.parametrize("cell", ["pack", "feed"])
def test_a_cell_killed_with_parts_in_flight_restarts_alone(line: Supervisor, cell: str) -> None:
    before = line.until(lambda s: executing(s) and int(s["cells"]["pack"]["tags"]["processed"]) > 0,
                        "the line in Execute")
    pid = cell_of(before, cell)["pid"]
    other = "feed" if cell == "pack" else "pack"
    os.kill(pid, signal.SIGKILL)
    after = _brought_back(line, cell, pid)
    assert not pid_alive(pid)
    assert cell_of(after, other)["pid"] == cell_of(before, other)["pid"]   # the other cell went on
    _more(line, 20, f"after the kill of {cell}")


def test_a_cut_link_of_the_downstream_cell(line: Supervisor) -> None:
    before = line.until(executing, "the line in Execute")
    pid = cell_of(before, "pack")["pid"]
    os.kill(pid, signal.SIGSTOP)
    cut_at = time.monotonic()
    try:
        line.until(lambda s: not cell_of(s, "pack")["reachable"], "pack unreachable")
        while time.monotonic() - cut_at < CUT_S:
            time.sleep(1.0)
    finally:
        os.kill(pid, signal.SIGCONT)
    after = _more(line, 20, "after the cut")
    assert cell_of(after, "pack")["pid"] == pid


def test_a_broker_restart_with_parts_in_flight(line: Supervisor, broker: Broker) -> None:
    _more(line, 5, "before the broker restart")
    broker.stop()
    try:
        # Without the broker no part reaches pack and no count reaches feed: the buffer fills.
        line.until(lambda s: cell_of(s, "feed")["tags"]["blocked"], "feed blocked while the broker is down")
    finally:
        broker.start()
    _more(line, 20, "after the broker restart")


def test_no_part_was_lost_or_duplicated(line: Supervisor) -> None:
    assert line.stop() == 0
    result = account(LINE, _cells_dir(line), "feed", _db(line, "feed"), _db(line, "pack"))
    assert result.handed > 100
    assert result.lost == [] and result.duplicated == [] and result.other == []
    assert len(result.in_buffer) + len(result.in_outbox) <= CAPACITY          # what the stop left in the buffer
    assert len(result.in_work) <= 1                                           # ... and in pack's hands
    assert len(result.cut_after_handover) <= 1        # the kill of feed, if it fell between HandOver and FinishPart
    assert result.complete == result.handed - len(result.in_buffer) - len(result.in_outbox) - len(result.in_work) \
        - len(result.cut_after_handover)
    parts = rows(_db(line, "pack"), "SELECT json_extract(data, '$.part') FROM parts WHERE status = 'done'")
    assert len(parts) == len({p[0] for p in parts}) == result.complete

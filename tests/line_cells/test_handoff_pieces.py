"""The handoff's two ends on real station databases, without a broker: the message a hand-over writes
(with its row and step, one transaction), the inbox that drops a second delivery, the take that makes
the downstream record, the buffer count that closes the exit, and a kill's interrupted take back at the
entry. (The broker between them: test_line_handoff.py.)"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from cell.clock import SimClock
from cell.line.handoff import Handoff, HandoffPlan, buffer_topic, handoff_topic
from cell.records import PartRecords


def _ends(tmp_path: Path, capacity: int = 2) -> tuple[Handoff, Handoff, SimClock]:
    clock = SimClock(0.02)
    up_records = PartRecords(tmp_path / "feed.sqlite", "feed", clock=clock, sim=True)
    down_records = PartRecords(tmp_path / "pack.sqlite", "pack", clock=clock, sim=True)
    up = Handoff(HandoffPlan("l", "up", "down", capacity, {}), up_records, "feed")
    down = Handoff(HandoffPlan("l", "down", None, 4, {"up": 1.0}), down_records, "pack")
    return up, down, clock


def _outbox(handoff: Handoff, topic: str) -> list[dict[str, object]]:
    with handoff.records.transaction() as db:
        rows = db.execute("SELECT payload FROM outbox WHERE topic = ? ORDER BY seq", (topic,)).fetchall()
    return [json.loads(r[0]) for r in rows]


def _deliver(up: Handoff, down: Handoff) -> None:
    """What the broker does: every handoff message of `up` to `down`'s subscriber, in order."""
    for payload in _outbox(up, handoff_topic("l", "up")):
        with down.records.transaction() as db:
            down._on_handoff(db, payload)


def test_a_part_goes_over_once_with_its_record_and_the_buffer_closes_the_exit(tmp_path: Path) -> None:
    up, down, clock = _ends(tmp_path)
    assert not up.exit_open() and up.blocked()              # the next cell has not said it listens
    up._on_buffer({"taken": {"up": 0}})
    assert up.exit_open()
    records = [up.records.begin(part_type="block") for _ in range(2)]
    parts = [up.hand_over(r, clock.now()) for r in records]
    assert parts == ["up:feed-000001", "up:feed-000002"]
    assert not up.exit_open() and up.in_buffer() == 2       # capacity 2: blocked
    message = _outbox(up, handoff_topic("l", "up"))[0]
    assert message["from"] == {"cell": "up", "station": "feed", "database": str(up.records.path),
                               "record": "feed-000001"}
    assert message["seq"] == 1 and message["to"] == "down" and message["type"] == "block"
    assert [s["step"] for s in up.records.steps("feed-000001")] == ["started", "handed_over"]
    _deliver(up, down)
    _deliver(up, down)                                      # QoS 1 again: recognised by part id
    assert down.received == 2 and down.duplicates == 2 and down.waiting() == 2
    assert down.take(location="entry", now=clock.now()) is None     # 1 s of transport not over
    assert down.starved()
    clock.advance(60)
    assert [a.part for a in down.arrivals(clock.now())] == parts
    taken = down.take(location="entry", now=clock.now())
    assert taken == ("pack-000001", "up:feed-000001")
    record = down.records.parts()[0]
    assert record.data == {"part": "up:feed-000001", "source": message["from"]}
    counts = _outbox(down, buffer_topic("l", "down"))
    assert counts[-1]["taken"] == {"up": 1} and counts[-1]["waiting"] == 1
    up._on_buffer(counts[-1])
    assert up.exit_open() and up.in_buffer() == 1
    assert not down.starved()                               # a taken part in work


def test_a_take_a_kill_interrupted_is_back_at_the_entry(tmp_path: Path) -> None:
    up, down, clock = _ends(tmp_path)
    up._on_buffer({"taken": {"up": 0}})
    up.hand_over(up.records.begin(part_type="block"), clock.now())
    _deliver(up, down)
    clock.advance(100)
    record, part = down.take(location="entry", now=clock.now()) or ("", "")
    down.records.close()
    # The next run of the downstream station: its unfinished record is interrupted, the part waits again.
    again = PartRecords(tmp_path / "pack.sqlite", "pack", clock=clock, sim=True)
    second = Handoff(HandoffPlan("l", "down", None, 4, {"up": 1.0}), again, "pack")
    assert [r.status for r in again.parts()] == ["interrupted"]
    assert second.waiting() == 1
    assert [a.part for a in second.arrivals(clock.now())] == [part]   # received by an earlier run: there now
    retaken = second.take(location="entry", now=clock.now())
    assert retaken is not None and retaken[1] == part and retaken[0] != record


def test_a_stored_part_hands_over_the_last_record_finished_into_its_slot(tmp_path: Path) -> None:
    up, _down, clock = _ends(tmp_path, capacity=10)
    up._on_buffer({"taken": {"up": 0}})
    first, second = up.records.begin(), up.records.begin()
    up.records.finish(first, verdict="accept", reasons=[], destination="storage:0")
    up.hand_over(first, clock.now())                         # slot 0 emptied for the AMR ...
    up.records.finish(second, verdict="accept", reasons=[], destination="storage:0")   # ... and filled again
    assert up.stored_record(0) == second
    assert up.stored_record(1) is None


def _cell(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cell", *args], capture_output=True, text=True, timeout=120)


def test_genealogy_and_sim_speed_mistakes_are_one_line_errors(tmp_path: Path) -> None:
    line = str(Path(__file__).parent / "stations" / "handoff_cells.toml")
    for args, expected in (
            (("parts", "--genealogy", "feed:hand_feed-000001"), "--genealogy PART and --line LINE go together"),
            (("line", line, "--sim-speed", "3"), "--sim-speed 3: a factor 0.1..100, with --sim"),
            (("daemon", "trees/qc_station.toml", "--sim", "--sim-speed", "3"), "is a station file")):
        out = _cell(*args)
        assert out.returncode != 0 and expected in out.stderr and "Traceback" not in out.stderr
        assert len(out.stderr.strip().splitlines()) == 1
    # No database there: each missing one named, exit 1, no traceback.
    out = _cell("parts", "--genealogy", "feed:hand_feed-000001", "--line", line, "--sim", "--data-dir", str(tmp_path))
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert f"no database of station hand_feed at {tmp_path / 'feed' / 'hand_feed-sim.sqlite'}" in out.stderr
    assert "no database of station hand_pack" in out.stderr

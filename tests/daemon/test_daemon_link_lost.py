"""The robot's link lost mid-cycle, through a real `cell daemon` over HTTP (the simulated UR5's
`sim_link_lost` / `sim_restore_link`, which report as the real adapter does).

The station aborts (no [alarms] entry for link_lost: a device fault aborts), the part stays in the
gripper, and Clear is refused while the fault stands, which it does after the link is back: the
adapter reconnects only when `connect()` is called. A refused Clear starts a reconnect; with the
cable back it succeeds and Clear is accepted.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from daemon_kit import STATIONS, DaemonProcess


@pytest.fixture
def cycle(tmp_path: Path) -> Iterator[DaemonProcess]:
    daemon = DaemonProcess(STATIONS / "cycle.toml", tmp_path, args=["--db", str(tmp_path / "parts.sqlite")],
                           plugin=True)
    yield daemon
    daemon.stop()


def test_a_link_lost_mid_carry_aborts_keeps_the_part_and_clear_waits_for_a_reconnect(
        cycle: DaemonProcess) -> None:
    cycle.start()
    cycle.ok("reset")
    cycle.wait_state("Idle")
    cycle.ok("start")
    cycle.wait_state("Execute")
    cycle.wait_for("carrying a part", lambda s: s["tree"]["active"] == "cycle/put it down"
                   and s["world"]["where"].get("gripper") == 1, timeout_s=30)

    cycle.hook("robot", "link_lost", "cable pulled")
    aborted = cycle.wait_state("Aborted")
    lost = [a for a in aborted["alarms"] if a["code"] == "link_lost" and a["source"] == "robot"]
    assert len(lost) == 1 and lost[0]["alarm_class"] == "abort" and lost[0]["cause_present"]
    assert "cable pulled; reconnect to retry" in lost[0]["reason"]
    assert aborted["devices"]["robot"]["code"] == "link_lost"
    assert aborted["world"]["where"].get("gripper") == 1          # the part stays in the cup
    # The Aborting tree cannot switch anything through the dead link: it says so, and the controller
    # keeps its outputs as they were (the "hot air" of the test station stays on).
    assert any(a["code"] == "tree_failure" and "hot air off: robot: cable pulled" in a["reason"]
               for a in aborted["alarms"]), aborted["alarms"]
    assert aborted["io"]["robot"]["tool_out1"]

    code, refusal = cycle.command("clear")
    assert code == 409 and "cable pulled; reconnect to retry (link_lost)" in refusal["error"]

    # That refusal started a reconnect, which fails while the cable is out; nothing reconnects by itself.
    cycle.wait_for("the failed reconnect", lambda s: any("robot: reconnect failed" in e["message"]
                                                         or "reconnect failed" in e["message"]
                                                         for e in s["events"]), timeout_s=10)
    cycle.hook("robot", "restore_link")
    time.sleep(0.5)                                               # nobody reconnects meanwhile
    status = cycle.status()
    assert status["devices"]["robot"] is not None and status["devices"]["robot"]["code"] == "link_lost"
    # Clear again with the cable back: refused, and a reconnect starts; then Clear is accepted.
    code, refusal = cycle.command("clear")
    assert code == 409 and "(link_lost)" in refusal["error"]
    assert "reconnecting robot: give Clear again once the fault is gone" in refusal["error"]
    cycle.wait_for("reconnected", lambda s: s["devices"]["robot"] is None and s["causes"] == [], timeout_s=15)
    cycle.ok("clear")
    cycle.wait_state("Stopped")
    cycle.ok("reset")
    cycle.wait_state("Idle")
    assert cycle.status()["world"]["where"].get("gripper") == 1   # still held through all of it
    log = cycle.log()
    assert "Execute -> Aborting (Abort; alarm #" in log and "reconnected" in log

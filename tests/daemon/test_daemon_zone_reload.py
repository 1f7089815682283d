"""Hot reload of a station with a collision zone, on a line daemon over real HTTP (a copy of the zone-line
test line, tests/zone_line/stations): the new version shares the running zone service, so the zone is
still polled after the reload and both hand-overs go on; a new [zones] table needs a restart."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from daemon_kit import DaemonProcess

MINI_LINE = Path(__file__).resolve().parents[1] / "zone_line" / "stations"


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (old, path)
    path.write_text(text.replace(old, new, 1))


def test_the_zone_is_still_polled_after_a_reload_of_its_station(tmp_path: Path) -> None:
    folder = tmp_path / "line"
    shutil.copytree(MINI_LINE, folder)
    ur5_xml, ur5_toml = folder / "mini_ur5.xml", folder / "mini_ur5.toml"
    daemon = DaemonProcess(folder / "mini_line.toml", tmp_path / "data").start()
    try:
        # At rest, both stations with [zones] take a new version of their tree.
        _edit(ur5_xml, 'name="pick"', 'name="pick from the slot"')
        _edit(folder / "mini_scara.xml", 'name="put it down"', 'name="put it in the slot"')
        daemon.wait_for("both new versions applied", lambda s: all(
            s["stations"][k]["reload"]["version"] == 2 for k in ("ur5", "scara")), 20)

        daemon.ok("reset")
        daemon.wait_state("Idle")
        daemon.ok("start")
        daemon.wait_state("Execute")
        # The SCARA's unload needs the UR5's grant and the UR5's pick the SCARA's: each station's zone
        # side answers only from its poller, so both running nodes below mean both pollers run.
        seen: set[tuple[str, Any]] = set()

        def visited(status: dict[str, Any]) -> bool:
            seen.update((k, s["tree"]["active"]) for k, s in status["stations"].items())
            zone_alarms = [a for a in status["alarms"] if str(a.get("code", "")).startswith("zone_")]
            assert zone_alarms == [], zone_alarms
            return {("scara", "put it in the slot"), ("ur5", "pick from the slot")} <= seen

        daemon.wait_for("both zone hand-overs after the reload", visited, 90)

        # The zone service is made once per station build: a changed [zones] table is not taken live.
        _edit(ur5_toml, "grant_timeout_s = 3.0", "grant_timeout_s = 4.0")
        code, reply = daemon.post("/api/reload", {"station": "ur5"}, engineer=True)
        assert code == 200 and reply["restart_needed"] == "restart needed: [zones] changed", reply
        assert reply["version"] == 2 and reply["pending"] is None
    finally:
        daemon.stop()

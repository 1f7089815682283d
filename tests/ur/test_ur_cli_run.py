"""`cell run STATION` on real devices (the UR through ur-rtde against the emulator): the station ticks at
its own rate on the wall clock, and a tree that fails says why and exits 1."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from cell.cli.main import main
from cell.clock import WallClock
from devices.ur.emulator import URControllerEmulator


def _station(tmp_path: Path, host: str, tree: str, tick_hz: int = 50) -> Path:
    (tmp_path / "real.xml").write_text('<root BTCPP_format="4" main_tree_to_execute="Main">'
                                       f'<BehaviorTree ID="Main">{tree}</BehaviorTree></root>\n')
    path = tmp_path / "real.toml"
    path.write_text(f'[station]\nname = "real"\ntick_hz = {tick_hz}\n\n[devices]\n'
                    f'robot = {{ kind = "ur_rtde", host = "{host}", request_timeout_s = 0.6 }}\nio = "robot"\n\n'
                    '[joints]\nfar = [9.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]\n')
    return path


def _run(capsys: pytest.CaptureFixture[str], path: Path, tmp_path: Path) -> tuple[int, dict[str, object]]:
    code = main(["run", str(path), "--json", "--quiet", "--db", str(tmp_path / "parts.sqlite")])
    return code, json.loads(capsys.readouterr().out.splitlines()[-1])


def test_a_real_station_ticks_at_its_rate_not_flat_out(tmp_path: Path, emulator: URControllerEmulator,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    # 0.6 s at 50 Hz is about 30 ticks; a loop that does not wait would tick hundreds of thousands of times.
    code, summary = _run(capsys, _station(tmp_path, emulator.host, '<Sleep msec="600"/>'), tmp_path)
    assert code == 0 and summary["result"] == "SUCCESS" and summary["sim"] is False
    assert 2 <= int(summary["ticks"]) <= 0.6 * 50 + 5   # type: ignore[call-overload]


def test_a_failing_tree_on_real_devices_says_why_and_exits_1(tmp_path: Path, emulator: URControllerEmulator,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    code, summary = _run(capsys, _station(tmp_path, emulator.host, '<MoveHome name="to far" joints="far"/>'),
                         tmp_path)
    assert code == 1 and summary["result"] == "FAILURE"
    assert str(summary["failure"]).startswith("to far: not moving:"), summary


def test_the_wall_clock_waits_for_each_tick_and_does_not_burst_after_a_late_one() -> None:
    clock = WallClock(0.01)
    started = time.monotonic()
    for _ in range(10):
        clock.advance()
    assert time.monotonic() - started >= 0.1 - 1e-3     # never sooner than the schedule
    time.sleep(0.05)                                     # a tick that overran by five periods
    late = time.monotonic()
    clock.advance()
    clock.advance()
    # The schedule restarted after the late tick: the next advance waited a whole period again.
    assert time.monotonic() - late >= 0.01 - 1e-3
    with pytest.raises(ValueError, match="positive"):
        WallClock(0.0)

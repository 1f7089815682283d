"""`cell daemon LINE` on real devices (a UR through ur-rtde against the emulator on loopback, no
``--sim``): the simulators' test hooks and fault injection are refused as a station daemon refuses
them, and a `LineController` built without them refuses a hook that reaches it by another way."""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import pytest
from daemon_kit import DaemonProcess

from cell.daemon.line_controller import LineController
from cell.daemon.requests import NotFound, Request
from cell.records import PartRecords
from cell.station.line import Line, LineOptions
from cell.tree.registry import NodeRegistry
from devices.ur.emulator import URControllerEmulator

LINE = Path(__file__).resolve().parents[2] / "trees" / "line.toml"
REFUSED = (404, {"error": "/api/sim/hook is a test hook of simulated runs: start the daemon with --sim"})


@pytest.fixture
def emulator() -> Iterator[URControllerEmulator]:
    emu = URControllerEmulator.on_free_address(home=(0.2, -1.7, 1.9, -1.8, -1.57, 0.3))
    yield emu
    emu.close()


def _real_line(tmp_path: Path, host: str) -> Path:
    (tmp_path / "real.xml").write_text('<root BTCPP_format="4" main_tree_to_execute="Main">'
                                       '<BehaviorTree ID="Main"><Sleep msec="100000"/></BehaviorTree></root>\n')
    (tmp_path / "real.toml").write_text(
        '[station]\nname = "real"\ntick_hz = 50\n\n[devices]\n'
        f'robot = {{ kind = "ur_rtde", host = "{host}", request_timeout_s = 0.6 }}\nio = "robot"\n')
    line = tmp_path / "real_line.toml"
    line.write_text('[line]\nname = "real_line"\ntick_hz = 50\n\n[line.stations]\nreal = "real.toml"\n')
    return line


def test_a_line_on_real_devices_refuses_test_hooks_as_a_station_does(
        tmp_path: Path, emulator: URControllerEmulator) -> None:
    daemon = DaemonProcess(_real_line(tmp_path, emulator.host), tmp_path / "data", sim=False).start()
    try:
        status = daemon.status()
        assert status["sim"] is False and set(status["stations"]) == {"real"}
        for body in ({"station": "real", "device": "robot", "hook": "protective_stop"},
                     {"device": "robot", "hook": "set_input", "args": ["digital_in0", True]}):
            assert daemon.post("/api/sim/hook", body, engineer=True) == REFUSED
            assert daemon.post("/api/sim/hook", body) == REFUSED
        assert daemon.status()["stations"]["real"]["alarms"] == []
    finally:
        daemon.stop()


def _apply(controller: LineController, kind: str, **args: Any) -> Future[Any]:
    reply: Future[Any] = Future()
    controller.apply(Request(kind, "test", args, reply))
    controller.answer_requests()
    return reply


def test_a_line_controller_without_sim_hooks_refuses_a_hook_that_reaches_it(tmp_path: Path) -> None:
    line = Line.open(LINE, registry=NodeRegistry.default(), options=LineOptions(sim=True, seed=1))
    records = {key: PartRecords(tmp_path / f"{key}.sqlite", key, clock=line.clock) for key in line.stations}
    try:
        real = LineController(line.stations, records, lambda change: None, line.clock.now)
        hook = {"station": "ur5", "device": "robot", "hook": "protective_stop", "args": ["by a test"]}
        with pytest.raises(NotFound, match=r"^sim hooks exist only in a daemon started with --sim$"):
            _apply(real, "sim_hook", **hook).result(timeout=1)
        simulated = LineController(line.stations, records, lambda change: None, line.clock.now, sim_hooks=True)
        answer = _apply(simulated, "sim_hook", **hook).result(timeout=1)
        assert (answer["station"], answer["device"], answer["hook"]) == ("ur5", "robot", "sim_protective_stop")
    finally:
        line.close()
        for one in records.values():
            one.close()

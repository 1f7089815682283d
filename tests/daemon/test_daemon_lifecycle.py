"""Every command from every PackML state over real HTTP, against the standard's table.

The gated station holds the daemon in any state: each acting state's tree waits for the gate input
digital_in7 and the main tree for digital_in6, both driven through the test-only sim hook. The table
is the one written out by hand in tests/lifecycle/test_packml.py.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from daemon_kit import DaemonProcess, gate, packml_standard, to_stopped

PACKML = packml_standard()
STANDARD: dict[str, dict[str, str]] = PACKML.STANDARD
PATHS: dict[str, list[str]] = PACKML.PATHS
COMMAND_ORDER: list[str] = PACKML.COMMAND_ORDER
PACKTAGS: dict[str, int] = PACKML.PACKTAGS
ACTING: set[str] = PACKML.ACTING


def _left(state: str) -> Callable[[dict[str, Any]], bool]:
    return lambda status: bool(status["state"] != state)


def drive(daemon: DaemonProcess, state: str) -> None:
    """From Stopped to `state` along the standard's shortest path, one real request at a time."""
    to_stopped(daemon)
    for event in PATHS[state]:
        before = daemon.status()["state"]
        if event == "SC":
            signal = "digital_in6" if before == "Execute" else "digital_in7"
            gate(daemon, signal, True)
            daemon.wait_for(f"SC of {before}", _left(before))
            gate(daemon, signal, False)
        else:
            reply = daemon.ok(event.lower())
            assert reply["entered"] == STANDARD[before][event]
    assert daemon.status()["state"] == state


@pytest.mark.parametrize("state", list(STANDARD))
def test_every_command_from_every_state(gated: DaemonProcess, state: str) -> None:
    drive(gated, state)
    status = gated.wait_for("the first tick of the state's tree", lambda s: s["tick"] > 0 and (
        s["tree"]["running"] is None or s["tree"]["active_nodes"] != []))
    allowed = [c for c in COMMAND_ORDER if c in STANDARD[state]]
    assert (status["state"], status["state_number"], status["allowed"]) == (state, PACKTAGS[state], allowed)
    expected_tree = "Main" if state == "Execute" else f"{state}Tree" if state in ACTING else None
    assert status["tree"]["running"] == expected_tree

    for command in COMMAND_ORDER:
        if command in STANDARD[state]:
            continue
        code, payload = gated.command(command.lower())
        assert code == 409, (command, payload)
        assert payload["state"] == state and payload["state_number"] == PACKTAGS[state]
        assert payload["allowed"] == allowed
        assert payload["error"].startswith(f"{command} is not allowed in {state}")
    assert gated.status()["state"] == state

    for i, command in enumerate(allowed):
        if i:
            drive(gated, state)
        code, payload = gated.command(command)
        assert code == 200, (command, payload)
        assert payload["command"] == command and payload["entered"] == STANDARD[state][command]
    to_stopped(gated)


def test_sc_is_not_a_command(gated: DaemonProcess) -> None:
    to_stopped(gated)
    code, payload = gated.command("SC")
    assert code == 400 and "unknown command 'SC'" in payload["error"]
    assert gated.status()["state"] == "Stopped"

"""The network services' event loop: uvloop where installed, asyncio's own where not, the same either way."""

from __future__ import annotations

import asyncio
import json
import sys
import urllib.request

import pytest

from cell.daemon.http_api import ControlAPI
from cell.daemon.service_loop import ServiceLoop, loop_name, new_loop
from cell.errors import CellError


class _Backend:
    """The least a control API needs to answer a status read."""

    def status(self) -> dict[str, object]:
        return {"station": "loop_probe", "state": "Idle"}


def _serve_status_on(service_loop: ServiceLoop) -> dict[str, object]:
    api = ControlAPI(_Backend(), token="t" * 32, service_loop=service_loop).start()   # type: ignore[arg-type]
    try:
        with urllib.request.urlopen(f"{api.url}api/status", timeout=10) as answer:
            return dict(json.loads(answer.read()))
    finally:
        api.close()
        service_loop.close()


@pytest.mark.skipif(sys.platform == "win32", reason="uvloop has no Windows build")
def test_the_control_api_serves_on_uvloop_where_it_is_installed() -> None:
    pytest.importorskip("uvloop")   # a dependency on this platform: installed by the test command
    service_loop = ServiceLoop()
    assert loop_name(service_loop.loop) == "uvloop"
    assert _serve_status_on(service_loop)["station"] == "loop_probe"


def test_without_uvloop_the_loop_is_asyncio_s_own_and_serves_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "uvloop", None)   # as on a machine without it: the import fails
    loop = new_loop()
    try:
        assert isinstance(loop, asyncio.BaseEventLoop) and loop_name(loop) == "asyncio"
    finally:
        loop.close()
    service_loop = ServiceLoop()
    assert loop_name(service_loop.loop) == "asyncio"
    assert _serve_status_on(service_loop)["station"] == "loop_probe"


def test_cell_event_loop_chooses_the_loop_and_a_wrong_name_says_what_it_takes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CELL_EVENT_LOOP", "asyncio")
    loop = new_loop()
    try:
        assert loop_name(loop) == "asyncio"
    finally:
        loop.close()
    monkeypatch.setenv("CELL_EVENT_LOOP", "trio")
    with pytest.raises(CellError, match=r"CELL_EVENT_LOOP='trio': expected uvloop or asyncio"):
        new_loop()

"""The operator page of a line daemon (`cell daemon trees/line.toml --sim`) in headless chromium: every
station's card with its state, parts, OEE and files; the line's commands (every station) and each
station's own; an alarm of one station in the line's alarm table, acknowledged from the page.

CI sets CELL_REQUIRE_BROWSER=1 (browser_kit): there a missing browser fails. With CELL_SCREENSHOTS=DIR
the test leaves DIR/hmi-line.png (docs/img/hmi-line.png is one).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from browser_kit import needs_browser, start_browser
from daemon_kit import DaemonProcess

LINE = Path(__file__).resolve().parents[2] / "trees" / "line.toml"
KEYS = ("ur5", "scara", "amr")
pytestmark = needs_browser


@pytest.fixture
def browser() -> Iterator[Any]:
    driver = start_browser(1400, 1300)
    try:
        yield driver
    finally:
        driver.quit()


def _wait(browser: Any, what: str, predicate: Callable[[Any], Any], timeout_s: float = 30.0) -> Any:
    from selenium.common.exceptions import StaleElementReferenceException
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(browser, timeout_s, ignored_exceptions=[StaleElementReferenceException]).until(
        predicate, f"the page never showed {what}")


def _cards(browser: Any) -> dict[str, dict[str, Any]]:
    """Each station card's text, state and enabled buttons, read in one go in the page."""
    cards = browser.execute_script("""return [...document.querySelectorAll('#line-board .station-card')].map(c => [
        c.dataset.station, c.dataset.state, c.innerText,
        [...c.querySelectorAll('.station-buttons button')].filter(b => !b.disabled).map(b => b.dataset.command)])""")
    return {key: {"state": state, "text": text, "enabled": set(enabled)} for key, state, text, enabled in cards}


def _line_buttons(browser: Any) -> set[str]:
    return set(browser.execute_script(
        "return [...document.querySelectorAll('#buttons button')].filter(b => !b.disabled).map(b => b.dataset.command)"))


def _click(browser: Any, selector: str) -> None:
    from selenium.webdriver.common.by import By

    browser.find_element(By.CSS_SELECTOR, selector).click()


def _states(browser: Any) -> dict[str, str]:
    return {key: card["state"] for key, card in _cards(browser).items()}


def test_the_line_page_shows_every_station_and_commands_the_line_and_one_station(tmp_path: Path,
                                                                                   browser: Any) -> None:
    from selenium.webdriver.common.by import By

    daemon = DaemonProcess(LINE, tmp_path).start()
    try:
        browser.get(daemon.url)
        _wait(browser, "the three stations", lambda b: set(_cards(b)) == set(KEYS))
        assert browser.find_element(By.ID, "station").text == "line"
        assert _states(browser) == dict.fromkeys(KEYS, "Stopped")
        cards = _cards(browser)
        assert "ur5 (qc_line)" in cards["ur5"]["text"] and "files: version 1 · up to date" in cards["ur5"]["text"]
        assert all(card["enabled"] == {"reset", "abort"} for card in cards.values())
        assert _line_buttons(browser) == {"reset", "abort"}
        # One station's sections stay hidden: no tree, camera or unit modes of "the" station on a line.
        for hidden in ("tree-svg", "camera-box", "modes"):
            assert not browser.find_element(By.ID, hidden).is_displayed()

        browser.find_element(By.ID, "token").send_keys(daemon.token)
        browser.find_element(By.ID, "token-save").click()
        _click(browser, '#buttons button[data-command="reset"]')        # the line: every station
        _wait(browser, "every station Idle", lambda b: _states(b) == dict.fromkeys(KEYS, "Idle"))
        _wait(browser, "Start for the line", lambda b: "start" in _line_buttons(b))
        _click(browser, '#buttons button[data-command="start"]')
        _wait(browser, "every station in Execute", lambda b: _states(b) == dict.fromkeys(KEYS, "Execute"))
        assert browser.find_element(By.ID, "state").text == "Execute"

        # Parts reach the QC station, the line's output: its card and the line's counts say so.
        _wait(browser, "a part at the QC station",
              lambda b: re.search(r"parts in [1-9]", _cards(b)["ur5"]["text"]), timeout_s=60)
        status = daemon.status()
        assert status["output"] == "ur5" and status["counters"] == status["stations"]["ur5"]["counters"]
        assert status["stations"]["ur5"]["oee"]["availability"] is not None

        # One station's own Hold: the AMR is Held, the others run on; the line takes only what all take.
        _click(browser, '#line-board .station-card[data-station="amr"] button[data-command="hold"]')
        _wait(browser, "the AMR Held", lambda b: _states(b)["amr"] == "Held")
        assert {k: s["state"] for k, s in daemon.status()["stations"].items()} == {
            "ur5": "Execute", "scara": "Execute", "amr": "Held"}
        assert browser.find_element(By.ID, "state").text == "ur5 Execute, scara Execute, amr Held"
        _wait(browser, "the line's commands narrowed", lambda b: _line_buttons(b) == {"stop", "abort"})
        assert "unhold" in _cards(browser)["amr"]["enabled"]

        # An alarm of one station: in the line's table, naming its station, acknowledged from there.
        daemon.post("/api/sim/hook", {"station": "ur5", "device": "robot", "hook": "protective_stop",
                                      "args": ["someone stepped into the cell"]})
        rows = _wait(browser, "the UR5's alarm", lambda b: b.execute_script(
            "return [...document.querySelectorAll('#alarms tbody tr[data-station]')].map(r => "
            "[r.dataset.station, r.innerText])"))
        assert any(station == "ur5" and "ur5 · robot" in text and "protective stop" in text for station, text in rows)
        # (its zone visit fails too, a stop-class alarm: the UR5 ends Stopped)
        _wait(browser, "the UR5 out of Execute", lambda b: _states(b)["ur5"] in ("Held", "Stopped"))
        # One station's stop is not fanned out: the SCARA runs on (read now: if the UR5 stopped inside the
        # shared zone, the SCARA's own grant_timeout_s, 30 s of wall clock, later stops it on a slow machine).
        assert daemon.status()["stations"]["scara"]["state"] == "Execute"
        assert "protective stop" in _cards(browser)["ur5"]["text"]
        if os.environ.get("CELL_SCREENSHOTS"):
            browser.save_screenshot(str(Path(os.environ["CELL_SCREENSHOTS"]) / "hmi-line.png"))
        first = browser.find_element(By.CSS_SELECTOR, '#alarms tbody tr[data-station="ur5"]')
        alarm_id = int(first.get_attribute("data-alarm"))
        first.find_element(By.CSS_SELECTOR, "button.ack").click()
        daemon.wait_for(f"the UR5's alarm #{alarm_id} acknowledged", lambda s: any(
            a["id"] == alarm_id and a["acknowledged"] for a in s["stations"]["ur5"]["alarms"]))
        scara = daemon.status()["stations"]["scara"]
        assert scara["state"] == "Execute" or not any("protective stop" in str(a) for a in scara["alarms"]), scara
    finally:
        daemon.stop()

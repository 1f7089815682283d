"""The operator page as a PackML HMI on the QC station (`cell daemon qc_station --sim`), in headless
chromium: one alarm per cause with the first-out marked, production figures, unit modes and the two
roles, and the engineer's live tree with a breakpoint, a step, continue and an injected fault.

Every wait is bounded and polls the page or the API; nothing waits for a fixed time.
"""

from __future__ import annotations

import re
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from browser_kit import needs_browser, start_browser
from daemon_kit import DaemonProcess

pytestmark = needs_browser
By = pytest.importorskip("selenium.webdriver.common.by", reason="selenium is not installed").By
from selenium.common.exceptions import StaleElementReferenceException  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

QC_STATION = Path(__file__).resolve().parents[2] / "trees" / "qc_station.toml"
PHOTO = "cycle/locate and pick/to the photo pose"
MEASURE = "cycle/inspect/measure it"
TIME_OF_DAY = re.compile(r"^\d\d:\d\d:\d\d")


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    driver = start_browser()
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture
def qc(tmp_path: Path) -> Iterator[DaemonProcess]:
    daemon = DaemonProcess(QC_STATION, tmp_path / "data", args=["--autostart"]).start()
    try:
        daemon.wait_state("Execute", timeout_s=30)
        yield daemon
    finally:
        daemon.stop()


def _text(browser: Any, element_id: str) -> str:
    return str(browser.find_element(By.ID, element_id).text)


def _wait(browser: Any, what: str, predicate: Any, timeout_s: float = 30.0) -> Any:
    return WebDriverWait(browser, timeout_s, ignored_exceptions=[StaleElementReferenceException]).until(
        predicate, what)


def _open(browser: Any, daemon: DaemonProcess, *, engineer: bool = False) -> None:
    browser.get(daemon.url)
    browser.execute_script("sessionStorage.clear()")
    browser.get(daemon.url)
    browser.find_element(By.ID, "token").send_keys(daemon.token)
    browser.find_element(By.ID, "token-save").click()
    if engineer:
        browser.find_element(By.ID, "engineer-token").send_keys(daemon.engineer_token)
        browser.find_element(By.ID, "engineer-save").click()
    _wait(browser, "the state shown", lambda b: _text(b, "state") == daemon.status()["state"])


def _rows(browser: Any, table: str) -> list[dict[str, str]]:
    return list(browser.execute_script(
        f"return [...document.querySelectorAll('#{table} tbody tr')].map(r => "
        "({id: r.dataset.alarm, cause: r.dataset.cause || '', cls: r.className, text: r.innerText}))"))


def _click_node(browser: Any, path: str) -> None:
    _wait(browser, f"node {path} drawn", lambda b: b.find_elements(By.CSS_SELECTOR, f'g.node[data-path="{path}"]'))
    browser.find_element(By.CSS_SELECTOR, f'g.node[data-path="{path}"] rect').click()
    _wait(browser, f"{path} selected", lambda b: path in _text(b, "node-detail"))


def _node_class(browser: Any, path: str) -> str:
    return str(browser.find_element(By.CSS_SELECTOR, f'g.node[data-path="{path}"]').get_attribute("class"))


def test_a_protective_stop_is_one_alarm_with_the_gripper_grouped_beneath(qc: DaemonProcess, browser: Any) -> None:
    qc.wait_for("the arm moving", lambda s: s["robots"]["robot"]["moving"], timeout_s=30)
    qc.hook("robot", "protective_stop", "someone stepped into the cell")
    status = qc.wait_for("the gripper's fault grouped under the robot's", lambda s: s["state"] == "Held" and any(
        c["source"] == "gripper" for a in s["alarms"] for c in a["consequences"]))
    assert [a["source"] for a in status["alarms"]] == ["robot"]           # annunciated: one
    root = status["alarms"][0]
    assert root["first_out"] and status["first_out"]["id"] == root["id"]  # PackML StopReason
    assert status["alarm_counts"]["total"] == 1 and status["alarm_counts"]["per_code"] == {"protective_stop": 1}
    assert len(status["causes"]) == 1 and status["causes"][0].startswith("robot:")

    _open(browser, qc)
    rows = _wait(browser, "the alarm rows", lambda b: len(_rows(b, "alarms")) == 2 and _rows(b, "alarms"))
    first, grouped = rows
    assert first["id"] == str(root["id"]) and "FIRST OUT" in first["text"] and "protective stop" in first["text"]
    assert "consequence" in grouped["cls"] and grouped["cause"] == first["id"]
    assert "gripper" in grouped["text"] and f"follows #{root['id']}" in grouped["text"]
    assert len(browser.find_elements(By.CSS_SELECTOR, "#alarms tbody button.ack")) == 1   # one to acknowledge
    assert "robot" in _text(browser, "first-out") and "gripper" not in _text(browser, "causes")
    raised = first["text"].split("\t")[4]
    assert TIME_OF_DAY.match(raised), raised   # a time of day, not station seconds

    browser.find_element(By.CSS_SELECTOR, "#alarms tbody button.ack").click()
    history = qc.wait_for("both acknowledged", lambda s: all(
        a["acknowledged_time"] is not None for a in s["alarm_history"]))["alarm_history"]
    assert {a["source"] for a in history} == {"robot", "gripper"}

    qc.hook("robot", "unlock_protective_stop")
    _wait(browser, "Unhold allowed", lambda b: b.find_element(
        By.CSS_SELECTOR, '#buttons button[data-command="unhold"]').is_enabled())
    browser.find_element(By.CSS_SELECTOR, '#buttons button[data-command="unhold"]').click()
    _wait(browser, "back in Execute", lambda b: _text(b, "state") == "Execute")
    _wait(browser, "no active alarm", lambda b: b.find_element(By.ID, "no-alarms").is_displayed())
    history_rows = _wait(browser, "the history with cleared times", lambda b: [
        r for r in _rows(b, "alarm-history") if TIME_OF_DAY.match(r["text"].split("\t")[-1])])
    assert len(history_rows) == 2 and any("↳ gripper" in r["text"] for r in history_rows)


def test_production_figures_io_names_and_the_robot_on_the_page(qc: DaemonProcess, browser: Any) -> None:
    status = qc.wait_for("two parts finished", lambda s: s["production"]["good"] + s["production"]["bad"] >= 2,
                         timeout_s=90)
    oee = status["oee"]
    assert set(oee) == {"availability", "performance", "quality", "oee"}
    assert all(0.0 <= v <= 1.0 for v in oee.values()), oee
    assert oee["oee"] == pytest.approx(oee["availability"] * oee["performance"] * oee["quality"], abs=2e-4)
    shift = status["production"]["shifts"][-1]
    assert shift["shift"] in ("early", "late", "night") and shift["good"] + shift["bad"] >= 2

    _open(browser, qc)
    _wait(browser, "the OEE shown", lambda b: re.fullmatch(r"\d+\.\d %", b.find_element(
        By.CSS_SELECTOR, '#oee dd[data-counter="OEE"]').text))
    # The plot is redrawn with every status: read it in the page, in one go (a found element goes stale).
    points = _wait(browser, "the cycle plot", lambda b: b.execute_script(
        "const p = document.querySelector('#cycle-svg polyline.cycles'); return p && p.getAttribute('points')"))
    assert len(points.split()) >= 1
    assert browser.execute_script("return !!document.querySelector('#cycle-svg line.ideal')")   # the file's ideal cycle
    # The I/O chips and the events are rebuilt as they change: read them in the page, in one go.
    chip = _wait(browser, "the I/O chip", lambda b: b.execute_script(
        "const c = document.querySelector('#io .signal[data-signal=\"digital_in0\"]'); return c && c.textContent"))
    assert chip == "part ready · digital_in0"
    robots = _text(browser, "robots")
    assert "NORMAL" in robots and "TCP" in robots and "mm" in robots
    first_event = _wait(browser, "an event", lambda b: b.execute_script(
        "const e = document.querySelector('#events li'); return e && e.textContent"))
    assert TIME_OF_DAY.match(first_event), first_event
    assert len(browser.find_elements(By.CSS_SELECTOR, "#shifts tbody tr")) >= 1
    # The last camera image, loaded by the browser, with the vision's overlays drawn over it.
    _wait(browser, "a camera image", lambda b: b.execute_script(
        "const i = document.querySelector('#camera-box img'); return i && i.complete && i.naturalWidth > 0"))
    overlays = browser.execute_script("return document.querySelectorAll('#camera-box svg.overlay > *').length")
    assert overlays, "no overlay drawn over the camera image"
    camera = max(qc.status()["cameras"].items(), key=lambda item: item[1]["timestamp"])
    assert camera[0] in ("flange_camera", "fixed_camera") and camera[1]["overlays"]


def test_unit_modes_need_the_engineer_and_filter_the_commands(qc: DaemonProcess, browser: Any) -> None:
    qc.ok("stop")
    qc.wait_state("Stopped", timeout_s=30)
    _open(browser, qc)   # the operator's token only
    browser.find_element(By.CSS_SELECTOR, '#modes button[data-mode="Manual"]').click()
    _wait(browser, "the operator is told", lambda b: "engineer token first" in _text(b, "command-result"))
    code, payload = qc.post("/api/mode", {"mode": "Manual"})
    assert code == 403 and "engineer token" in payload["error"]

    browser.find_element(By.ID, "engineer-token").send_keys(qc.engineer_token)
    browser.find_element(By.ID, "engineer-save").click()
    browser.find_element(By.CSS_SELECTOR, '#modes button[data-mode="Manual"]').click()
    _wait(browser, "Manual mode", lambda b: _text(b, "mode") == "Manual")
    browser.find_element(By.CSS_SELECTOR, '#buttons button[data-command="reset"]').click()
    _wait(browser, "Idle", lambda b: _text(b, "state") == "Idle")
    start = browser.find_element(By.CSS_SELECTOR, '#buttons button[data-command="start"]')
    assert not start.is_enabled()   # Idle allows Start, Manual mode does not
    code, payload = qc.command("start")
    assert code == 409 and "Manual mode" in payload["error"]
    browser.find_element(By.CSS_SELECTOR, '#modes button[data-mode="Production"]').click()
    _wait(browser, "Start enabled again", lambda b: b.find_element(
        By.CSS_SELECTOR, '#buttons button[data-command="start"]').is_enabled())
    code, payload = qc.post("/api/reload", {})
    assert code == 403   # reloading is the engineer's too
    assert qc.post("/api/reload", {}, engineer=True)[0] == 200


def test_a_breakpoint_pauses_the_tree_and_step_and_continue_go_on(qc: DaemonProcess, browser: Any) -> None:
    _open(browser, qc, engineer=True)
    _click_node(browser, PHOTO)
    browser.find_element(By.ID, "debug-break").click()
    _wait(browser, "paused at the breakpoint", lambda b: f"paused before {PHOTO}" in _text(b, "debug-state"),
          timeout_s=60)
    assert _text(browser, "state") == "Execute"            # the PackML state stays
    assert "running" not in _node_class(browser, PHOTO)     # paused *before* it is ticked
    assert "paused-here" in _node_class(browser, PHOTO)
    paused = qc.wait_for("the arm at rest", lambda s: not s["robots"]["robot"]["moving"])
    frozen = paused["tree"]["live"]["status"]
    later = qc.wait_for("ticks go on", lambda s: s["tick"] > paused["tick"] + 25)
    assert later["tree"]["live"]["status"] == frozen and later["debugger"]["paused"]

    browser.find_element(By.ID, "debug-step").click()
    _wait(browser, "one step", lambda b: "paused after a step" in _text(b, "debug-state"))
    assert any("paused after one step" in e["message"] for e in qc.status()["events"])
    browser.find_element(By.ID, "debug-break").click()   # remove it, then run on
    _wait(browser, "no breakpoint", lambda b: "breakpoints" not in _text(b, "debug-state"))
    browser.find_element(By.ID, "debug-continue").click()
    _wait(browser, "running again", lambda b: _text(b, "debug-state") == "running")
    done = qc.status()["counters"]["accepted"] + qc.status()["counters"]["rejected"]
    qc.wait_for("the next part finished", lambda s: s["counters"]["accepted"] + s["counters"]["rejected"] > done,
                timeout_s=90)


def test_an_injected_fault_fails_the_node_and_is_recorded_as_injected(qc: DaemonProcess, browser: Any) -> None:
    _open(browser, qc, engineer=True)
    _click_node(browser, MEASURE)
    browser.find_element(By.ID, "debug-failure").click()
    _wait(browser, "the daemon took it", lambda b: "debugger:" in _text(b, "command-result"))
    # Shown as forced until the node's next tick takes the result (which may come before the page looks).
    qc.wait_for("forced or taken", lambda s: MEASURE in s["debugger"]["forced"] or any(
        "fault injected" in e["message"] for e in s["events"]))
    # The alarm can be seen a status read before the stop it causes (under load the read may fall between
    # the two): wait for both, then check the cause.
    status = qc.wait_for("the main tree failed on it and the station stopped", lambda s: any(
        a["code"] == "tree_failure" for a in s["alarm_history"]) and s["state"] in ("Stopping", "Stopped"),
        timeout_s=90)
    assert any("fault injected (sim): result forced to FAILURE" in e["message"] and e["source"] == MEASURE
               for e in status["events"])
    db = next((qc.data_dir).glob("**/*.sqlite"))
    with sqlite3.connect(db) as con:
        steps = con.execute("SELECT step, data FROM steps WHERE step = 'fault_injected'").fetchall()
    assert len(steps) == 1 and MEASURE in steps[0][1] and '"injected": true' in steps[0][1]


def test_a_nuisance_alarm_is_shelved_with_a_reason_and_the_station_still_reacts(qc: DaemonProcess,
                                                                                  browser: Any) -> None:
    qc.hook("robot", "protective_stop", "a light curtain that trips on dust")
    status = qc.wait_for("held", lambda s: s["state"] == "Held" and s["alarms"])
    alarm_id = status["alarms"][0]["id"]
    _open(browser, qc)
    _wait(browser, "the alarm row", lambda b: b.find_elements(By.CSS_SELECTOR, "#alarms tbody button.shelve"))
    browser.find_element(By.CSS_SELECTOR, "#alarms tbody button.shelve").click()   # no reason yet: refused
    _wait(browser, "a reason asked for", lambda b: "why the alarm is shelved" in _text(b, "command-result"))
    browser.find_element(By.ID, "shelve-reason").send_keys("curtain dusty, cleaning booked")
    browser.find_element(By.CSS_SELECTOR, "#alarms tbody button.shelve").click()
    _wait(browser, "shelved", lambda b: "curtain dusty" in _text(b, "shelved"))
    _wait(browser, "not annunciated", lambda b: b.find_element(By.ID, "no-alarms").is_displayed())
    status = qc.status()
    assert status["alarms"] == [] and status["shelved"][0]["id"] == alarm_id
    assert status["state"] == "Held" and status["causes"]   # shelving hides it; the station still holds
    browser.find_element(By.CSS_SELECTOR, f'#shelved [data-alarm="{alarm_id}"] button').click()
    _wait(browser, "unshelved", lambda b: len(_rows(b, "alarms")) >= 1)
    assert qc.status()["shelved"] == []


def test_a_tree_of_hundreds_of_nodes_is_drawn_whole_and_any_node_can_be_selected(browser: Any, tmp_path: Path) -> None:
    leaves = "".join(f'<AlwaysSuccess name="leaf {i}"/>' for i in range(25))
    branches = "".join(f'<Sequence name="branch {b}">{leaves}</Sequence>' for b in range(20))
    (tmp_path / "big.xml").write_text(f'<root BTCPP_format="4" main_tree_to_execute="Main"><BehaviorTree ID="Main">'
                                      f'<Sequence name="all">{branches}</Sequence></BehaviorTree></root>')
    (tmp_path / "big.toml").write_text('[station]\ntick_hz = 50\n[sim]\nworld = "basic_cell"\n')
    daemon = DaemonProcess(tmp_path / "big.toml", tmp_path / "data").start()
    try:
        browser.get(daemon.url)
        _wait(browser, "every node drawn", lambda b: len(b.find_elements(By.CSS_SELECTOR, "#tree-svg g.node")) == 521)
        width = float(browser.find_element(By.ID, "tree-svg").get_attribute("width"))
        assert width >= 500 * 132   # leaves side by side: the box scrolls, nothing overlaps
        last = browser.find_elements(By.CSS_SELECTOR, "#tree-svg g.node")[-1].get_attribute("data-path")
        _click_node(browser, last)   # far off to the right: scrolled to and selected
        assert "AlwaysSuccess" in _text(browser, "node-detail")
    finally:
        daemon.stop()

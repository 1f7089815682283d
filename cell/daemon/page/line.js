// The operator page of a line daemon: the line's state, its commands (every station), its OEE and
// parts, then a card per station with its state, active node, causes, alarms, parts, OEE, station
// files and its own command buttons. The status shape is cell/daemon/line_status.py's; page.js
// calls LinePage.render when the status has "stations". Text only through textContent.
"use strict";

const LinePage = (() => {
  const COMMANDS = ["Reset", "Start", "Stop", "Hold", "Unhold", "Suspend", "Unsuspend", "Abort", "Clear"];
  const cards = {};   // station key -> its card's elements, built once

  function el(tag, className, text) {
    const node = document.createElement(tag);
    if (className) node.className = className;
    if (text !== undefined) node.textContent = text;
    return node;
  }

  function card(key) {
    if (cards[key]) return cards[key];
    const root = el("div", "station-card");
    root.dataset.station = key;
    const title = el("h3");
    const name = el("span", "station-name");
    const state = el("span", "station-state");
    title.append(name, state);
    const active = el("div", "detail station-active");
    const causes = el("div", "detail causes station-causes");
    const alarms = el("ul", "station-alarms");
    const parts = el("div", "detail station-parts");
    const oee = el("div", "detail station-oee");
    const files = el("div", "detail station-files");
    const errors = el("pre", "station-errors");
    const buttons = el("div", "station-buttons");
    for (const label of COMMANDS) {
      const button = el("button", label === "Abort" ? "abort" : "", label);
      button.type = "button";
      button.dataset.command = label.toLowerCase();
      button.disabled = true;
      button.addEventListener("click", () => command(label.toLowerCase(), key));   // page.js
      buttons.append(button);
    }
    root.append(title, active, causes, alarms, parts, oee, files, errors, buttons);
    $("line-board").append(root);
    cards[key] = { root, name, state, active, causes, alarms, parts, oee, files, errors, buttons };
    return cards[key];
  }

  function oeeText(o) {
    o = o || {};
    return "OEE " + pct(o.oee) + " · A " + pct(o.availability) + " · P " + pct(o.performance) + " · Q " +
      pct(o.quality);
  }

  function partsText(c) {
    if (!c) return "parts: —";
    return "parts in " + c.parts_in + " · accepted " + c.accepted + " · rejected " + c.rejected +
      " · in progress " + c.in_progress + (c.interrupted ? " · interrupted " + c.interrupted : "");
  }

  function filesText(r) {
    if (!r) return "";
    let text = "files: version " + r.version;
    if (r.waiting) text += " · " + r.waiting;
    else if (r.pending) text += " · version " + r.pending.version + " waits";
    if (r.restart_needed) text += " · " + r.restart_needed;
    if (!r.pending && !r.restart_needed && !(r.errors && r.errors.length)) text += " · up to date";
    return text;
  }

  function renderStation(key, s) {
    const c = card(key);
    c.root.dataset.state = s.state;
    c.name.textContent = key + (s.station && s.station !== key ? " (" + s.station + ")" : "");
    c.state.textContent = s.state + " (" + s.state_number + ")";
    const tree = s.tree || {};
    c.active.textContent = "tree " + (tree.running || "none") + (tree.active ? " · active " + tree.active : "");
    const causes = s.causes || [];
    c.causes.hidden = !causes.length;
    c.causes.textContent = causes.length ? "Cause still present: " + causes.join("; ") : "";
    const alarmKey = JSON.stringify((s.alarms || []).map((a) => [a.id, a.acknowledged]));
    if (c.alarms.dataset.shown !== alarmKey) {
      c.alarms.dataset.shown = alarmKey;
      c.alarms.replaceChildren();
      for (const a of s.alarms || []) {
        const li = el("li", "", "#" + a.id + " " + a.alarm_class + " " + a.source + ": " + a.reason +
          (a.acknowledged ? " (acknowledged)" : ""));
        li.dataset.alarm = a.id;
        c.alarms.append(li);
      }
    }
    c.parts.textContent = partsText(s.counters);
    c.oee.textContent = oeeText(s.oee);
    c.files.textContent = filesText(s.reload);
    const errors = (s.reload && s.reload.errors) || [];
    c.errors.hidden = !errors.length;
    c.errors.textContent = errors.join("\n");
    const allowed = new Set((s.allowed || []).map((name) => name.toLowerCase()));
    for (const button of c.buttons.children) button.disabled = !allowed.has(button.dataset.command);
  }

  function render(s) {
    $("station").textContent = s.line;
    $("sim").hidden = !s.sim;
    document.title = s.line + ": " + s.state;
    $("state").textContent = s.state;
    $("state-number").textContent = s.state_number === null || s.state_number === undefined ? "" :
      "(" + s.state_number + ")";
    $("state-box").dataset.state = s.state_number === null ? "" : s.state;
    $("state").classList.toggle("mixed", s.state_number === null);   // "ur5 Execute, amr Held": smaller
    const keys = Object.keys(s.stations);
    $("line-stations").textContent = keys.length + ": " + keys.join(", ");
    $("causes").hidden = true;
    $("first-out").hidden = true;
    const allowed = new Set((s.allowed || []).map((c) => c.toLowerCase()));
    for (const button of document.querySelectorAll("#buttons button")) {
      button.disabled = !allowed.has(button.dataset.command);
    }
    const c = s.counters || {};
    $("line-output").textContent = "parts leave at " + s.output;
    setList($("line-oee"), [["OEE", pct((s.oee || {}).oee)], ["availability", pct((s.oee || {}).availability)],
      ["performance", pct((s.oee || {}).performance)], ["quality", pct((s.oee || {}).quality)],
      ["parts finished", c.parts_in === undefined ? "—" : String(c.accepted + c.rejected)],
      ["accepted / rejected", (c.accepted ?? "—") + " / " + (c.rejected ?? "—")]]);
    const restart = (s.line_file || {}).restart_needed;
    $("line-file").textContent = restart || "";
    for (const key of keys) renderStation(key, s.stations[key]);
    for (const key of Object.keys(cards)) {
      if (!(key in s.stations)) { cards[key].root.remove(); delete cards[key]; }
    }
  }

  return { render };
})();

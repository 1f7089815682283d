// The operator page: follows the daemon's live stream (/api/events, Server-Sent Events; one poll of
// /api/status when the stream breaks), enables the commands allowed now, sends commands and
// acknowledgements with the operator's token. Everything shown is set with textContent (never HTML
// built from data), and the token lives only in this tab's sessionStorage.
"use strict";

const TOKEN_KEY = "cell-daemon-token";
const ENGINEER_KEY = "cell-daemon-engineer-token";
const STREAM_SILENT_MS = 3000;   // the stream sends a status at least every second
const RECONNECT_MS = 2000;
let stream = null;
let silentTimer = null;

function $(id) { return document.getElementById(id); }

function token() { return sessionStorage.getItem(TOKEN_KEY) || ""; }
function engineerToken() { return sessionStorage.getItem(ENGINEER_KEY) || ""; }
let wallOrigin = null;

// Station seconds as a time of day (the daemon sends the epoch time of station time 0).
function clock(t) {
  if (t === null || t === undefined) return "—";
  if (wallOrigin === null) return fmt(t, 1) + " s";
  return new Date((wallOrigin + t) * 1000).toLocaleTimeString([], { hour12: false });
}

function pct(v) { return v === null || v === undefined ? "—" : (100 * v).toFixed(1) + " %"; }

function say(text, kind) {
  const el = $("command-result");
  el.textContent = text;
  el.className = kind || "";
}

function showTokenState() {
  $("token-state").textContent = token() ? "token set for this tab" : "no token: commands need one";
}

async function post(path, body, engineer) {
  const bearer = engineer ? engineerToken() : (token() || engineerToken());
  if (!bearer) {
    if (engineer) {
      say("Type the engineer token first (it is in engineer.token next to the daemon's token file).", "error");
      $("engineer-token").focus();
    } else {
      say("Type the operator token first (it is in the daemon's token file).", "error");
      $("token").focus();
    }
    return null;
  }
  let response;
  try {
    response = await fetch(path, {
      method: "POST",
      cache: "no-store",
      headers: { "Content-Type": "application/json", "Authorization": "Bearer " + bearer },
      body: JSON.stringify(body || {}),
    });
  } catch (err) {
    say("The daemon did not answer: " + err, "error");
    return null;
  }
  let payload = {};
  try { payload = await response.json(); } catch (err) { payload = {}; }
  if (response.status === 401) {
    sessionStorage.removeItem(engineer ? ENGINEER_KEY : TOKEN_KEY);
    showTokenState();
    say("The token was refused; type it again.", "error");
    return null;
  }
  if (!response.ok) {
    say(payload.error || ("HTTP " + response.status), "error");
    return null;
  }
  return payload;
}

// `station`: one station of a line daemon (line.js), else the whole line or the one station.
async function command(name, station) {
  const reply = await post("/api/command", station ? { command: name, station: station } : { command: name });
  if (reply) say((station ? station + ": " : "") + reply.command + " accepted: " + reply.state, "ok");
  poll();
}

async function acknowledge(id, station) {
  const body = id === null ? {} : { id: id };
  if (station) body.station = station;
  const reply = await post("/api/alarms/ack", body);
  if (reply) say("acknowledged " + reply.acknowledged + " alarm(s)", "ok");
  poll();
}

function fmt(value, digits) {
  return value === null || value === undefined ? "—" : Number(value).toFixed(digits);
}

function setList(el, entries) {
  // Rebuilt only when something changed: the stream pushes often, and a stable element is easier to
  // read (and to point at) than one replaced ten times a second.
  const key = JSON.stringify(entries);
  if (el.dataset.shown === key) return;
  el.dataset.shown = key;
  el.replaceChildren();
  for (const [key, value] of entries) {
    const dt = document.createElement("dt");
    dt.textContent = key;
    const dd = document.createElement("dd");
    dd.textContent = value;
    dd.dataset.counter = key;
    el.append(dt, dd);
  }
}

function renderState(s) {
  $("station").textContent = s.station;
  $("sim").hidden = !s.sim;
  document.title = s.station + ": " + s.state;
  $("state").textContent = s.state;
  $("state-number").textContent = "(" + s.state_number + ")";
  $("state-box").dataset.state = s.state;
  $("mode").textContent = s.mode;
  $("since").textContent = clock(s.since);
  $("tree").textContent = s.tree.running || "none";
  $("active").textContent = s.tree.active || "—";
  const causes = $("causes");
  causes.hidden = !(s.causes && s.causes.length);
  causes.textContent = s.causes && s.causes.length ? "Cause still present: " + s.causes.join("; ") : "";
  const allowed = new Set((s.allowed || []).map((c) => c.toLowerCase()));
  for (const button of document.querySelectorAll("#buttons button")) {
    button.disabled = !allowed.has(button.dataset.command);
  }
  const first = s.first_out;
  $("first-out").hidden = !(first && first.active);
  $("first-out").textContent = first && first.active ? "Stop reason (first out): #" + first.id + " " + first.source +
    ": " + first.reason : "";
  for (const button of document.querySelectorAll("#modes button")) {
    button.classList.toggle("current", button.dataset.mode === s.mode);
  }
  const commands = (s.mode_commands || {})[s.mode] || [];
  $("mode-commands").textContent = s.mode + " allows " + commands.join(", ");
}

function renderProduction(s) {
  const o = s.oee || {};
  const p = s.production || {};
  setList($("oee"), [["OEE", pct(o.oee)], ["availability", pct(o.availability)],
    ["performance", pct(o.performance)], ["quality", pct(o.quality)],
    ["good / bad", (p.good ?? "—") + " / " + (p.bad ?? "—")],
    ["ideal cycle", p.ideal_cycle_s ? p.ideal_cycle_s + " s" : "not in the station file"]]);
  $("shift-now").textContent = p.shift_now ? "shift " + p.shift_now : "";
  const key = JSON.stringify([p.shifts, p.stops, p.cycle_times_s]);
  if ($("shifts").dataset.shown === key) return;
  $("shifts").dataset.shown = key;
  const body = document.querySelector("#shifts tbody");
  body.replaceChildren();
  for (const sh of p.shifts || []) {
    const row = document.createElement("tr");
    for (const text of [sh.date + " " + sh.shift, sh.good, sh.bad, pct(sh.availability), pct(sh.performance),
      pct(sh.quality), pct(sh.oee)]) {
      const td = document.createElement("td");
      td.textContent = String(text);
      row.append(td);
    }
    body.append(row);
  }
  const stops = $("stops");
  stops.replaceChildren();
  for (const stop of p.stops || []) {
    const li = document.createElement("li");
    li.textContent = stop.reason + ": " + fmt(stop.seconds, 1) + " s";
    stops.append(li);
  }
  plotCycles($("cycle-plot"), p.cycle_times_s || [], p.ideal_cycle_s);
}

// A small inline SVG of the last cycle times (no external JS), with the ideal cycle as a dashed line.
function plotCycles(box, cycles, ideal) {
  const NS = "http://www.w3.org/2000/svg", W = 320, H = 80, PAD = 4;
  box.replaceChildren();
  if (!cycles.length) { box.textContent = "no cycle yet"; return; }
  const svg = document.createElementNS(NS, "svg");
  svg.setAttribute("width", W); svg.setAttribute("height", H); svg.setAttribute("id", "cycle-svg");
  const top = Math.max(...cycles, ideal || 0) * 1.1;
  const x = (i) => PAD + (cycles.length === 1 ? 0 : i * (W - 2 * PAD) / (cycles.length - 1));
  const y = (v) => H - PAD - v / top * (H - 2 * PAD);
  if (ideal) {
    const line = document.createElementNS(NS, "line");
    line.setAttribute("x1", 0); line.setAttribute("x2", W);
    line.setAttribute("y1", y(ideal)); line.setAttribute("y2", y(ideal));
    line.setAttribute("class", "ideal");
    svg.append(line);
  }
  const path = document.createElementNS(NS, "polyline");
  path.setAttribute("points", cycles.map((v, i) => x(i).toFixed(1) + "," + y(v).toFixed(1)).join(" "));
  path.setAttribute("class", "cycles");
  svg.append(path);
  const label = document.createElementNS(NS, "text");
  label.setAttribute("x", W - PAD); label.setAttribute("y", 12); label.setAttribute("text-anchor", "end");
  label.textContent = "last " + cycles[cycles.length - 1].toFixed(1) + " s · max " + Math.max(...cycles).toFixed(1) + " s";
  svg.append(label);
  box.append(svg);
}

// The last frame a skill took, with the vision's overlays drawn as SVG in the image's pixel coordinates.
// A new frame number in the stream loads the new image; nothing polls.
let shownFrame = "";

function renderCamera(cameras) {
  const entries = Object.entries(cameras || {}).sort((a, b) => b[1].timestamp - a[1].timestamp);
  if (!entries.length) return;
  const [name, frame] = entries[0];
  const key = name + "#" + frame.seq;
  if (key === shownFrame) return;
  shownFrame = key;
  const NS = "http://www.w3.org/2000/svg";
  const box = $("camera-box");
  const wrap = document.createElement("div");
  wrap.className = "frame";
  const img = document.createElement("img");
  img.src = "/api/camera/" + encodeURIComponent(name) + "?seq=" + frame.seq;
  img.alt = name + " frame " + frame.seq;
  const svg = document.createElementNS(NS, "svg");
  svg.setAttribute("viewBox", "0 0 " + frame.width + " " + frame.height);
  svg.setAttribute("class", "overlay");
  svg.setAttribute("preserveAspectRatio", "none");
  for (const o of frame.overlays || []) {
    const colour = "rgb(" + (o.colour || [0, 255, 0]).join(",") + ")";
    let el = null;
    if ((o.kind === "contour" || o.kind === "line" || o.kind === "arrow") && o.points.length) {
      el = document.createElementNS(NS, o.kind === "contour" ? "polygon" : "polyline");
      el.setAttribute("points", o.points.map((p) => p[0] + "," + p[1]).join(" "));
    } else if ((o.kind === "circle" || o.kind === "point") && o.center) {
      el = document.createElementNS(NS, "circle");
      el.setAttribute("cx", o.center[0]); el.setAttribute("cy", o.center[1]);
      el.setAttribute("r", o.kind === "point" ? 4 : o.radius);
    } else if (o.kind === "text" && o.center) {
      el = document.createElementNS(NS, "text");
      el.setAttribute("x", o.center[0]); el.setAttribute("y", o.center[1]);
      el.textContent = o.label;
      el.setAttribute("fill", colour);
    }
    if (!el) continue;
    el.setAttribute("stroke", colour);
    if (o.kind !== "text") el.setAttribute("fill", o.kind === "point" ? colour : "none");
    el.setAttribute("class", "ov-" + o.kind);
    const title = document.createElementNS(NS, "title");
    title.textContent = o.label || o.kind;
    el.append(title);
    svg.append(el);
  }
  wrap.append(img, svg);
  box.replaceChildren(wrap);
  $("camera-name").textContent = name + " · frame " + frame.seq + " · " + (frame.overlays || []).length + " overlays";
}

function renderRobots(robots) {
  const entries = [];
  for (const [role, r] of Object.entries(robots || {})) {
    if (!r) { entries.push([role, "no state (link down?)"]); continue; }
    entries.push([role + " mode", r.mode], [role + " safety", r.safety], [role + " moving", r.moving ? "yes" : "no"],
      [role + " TCP", r.tcp.slice(0, 3).map((v) => v.toFixed(1)).join(", ") + " mm · " +
        r.tcp.slice(3).map((v) => v.toFixed(3)).join(", ") + " rad"]);
  }
  setList($("robots"), entries.length ? entries : [["robot", "none in this station"]]);
}

function renderParts(s) {
  const c = s.counters || {};
  setList($("counters"), [["in", c.parts_in], ["accepted", c.accepted], ["rejected", c.rejected],
    ["in progress", c.in_progress], ["interrupted", c.interrupted], ["recovered", c.recovered]]
    .map(([k, v]) => [k, v === undefined ? "—" : String(v)]));
  const last = s.last_finished || s.last_part;
  const box = $("last-part");
  if (!last) { box.textContent = "none yet"; return; }
  const parts = [last.id, last.part_type || "", last.verdict ? "verdict " + last.verdict : last.status];
  if (last.reasons && last.reasons.length) parts.push("reasons " + last.reasons.join(", "));
  if (last.measurement && typeof last.measurement === "object") {
    for (const [key, value] of Object.entries(last.measurement)) {
      if (typeof value === "number") parts.push(key + " " + value.toFixed(3));
    }
  }
  if (last.destination) parts.push("→ " + last.destination);
  box.textContent = parts.filter(Boolean).join(" · ");
}

let shownAlarms = "";

function renderAlarms(s) {
  const alarms = s.alarms || [];
  // Rebuilt only when something changed, so a button is not replaced under the operator's finger.
  const key = JSON.stringify(alarms.map((a) => [a.station, a.id, a.acknowledged, a.cause_present, a.alarm_class,
    a.first_out, (a.consequences || []).map((c) => c.id)]));
  if (key === shownAlarms) return;
  shownAlarms = key;
  $("no-alarms").hidden = alarms.length > 0;
  $("alarms").hidden = alarms.length === 0;
  $("ack-all").disabled = !alarms.some((a) => !a.acknowledged);
  const body = document.querySelector("#alarms tbody");
  body.replaceChildren();
  for (const a of alarms) {
    const row = document.createElement("tr");
    row.dataset.alarm = a.id;
    if (a.station) row.dataset.station = a.station;   // a line's alarm numbers are per station
    row.className = "alarm-" + a.alarm_class + (a.acknowledged ? " acknowledged" : "");
    if (a.first_out) row.className += " first-out";
    const reason = (a.first_out ? "FIRST OUT · " : "") + a.reason + (a.cause_present ? " (cause still present)" : "");
    const source = a.station ? a.station + " · " + a.source : a.source;
    for (const text of ["#" + a.id, a.alarm_class, source, reason, clock(a.time)]) {
      const td = document.createElement("td");
      td.textContent = text;
      row.append(td);
    }
    const cell = document.createElement("td");
    if (!a.acknowledged) {
      const button = document.createElement("button");
      button.type = "button";
      button.textContent = "Acknowledge";
      button.className = "ack";
      button.addEventListener("click", () => acknowledge(a.id, a.station));
      cell.append(button);
    } else {
      cell.textContent = "acknowledged";
    }
    const shelve = document.createElement("button");
    shelve.type = "button";
    shelve.textContent = "Shelve";
    shelve.className = "shelve";
    shelve.addEventListener("click", () => shelveAlarm(a.id, a.station));
    cell.append(" ", shelve);
    row.append(cell);
    body.append(row);
    // Consequential alarms: under their cause, not counted, annunciated or acknowledged on their own.
    for (const c of a.consequences || []) {
      const sub = document.createElement("tr");
      sub.className = "consequence";
      sub.dataset.alarm = c.id;
      sub.dataset.cause = a.id;
      for (const text of ["", "", "↳ " + c.source, c.reason + " (follows #" + a.id + ")", clock(c.time), ""]) {
        const td = document.createElement("td");
        td.textContent = text;
        sub.append(td);
      }
      body.append(sub);
    }
  }
}

async function shelveAlarm(id, station) {
  const reason = $("shelve-reason").value.trim();
  if (!reason) {
    say("Type why the alarm is shelved first (ISA-18.2: every shelved alarm says why).", "error");
    $("shelve-reason").focus();
    return;
  }
  const body = { id: id, reason: reason };
  if (station) body.station = station;
  const reply = await post("/api/alarms/shelve", body);
  if (reply) say("alarm #" + id + " shelved: " + reply.shelved, "ok");
}

function renderAlarmHistory(s) {
  const history = s.alarm_history || [];
  const key = JSON.stringify(history) + JSON.stringify(s.shelved || []);
  if ($("alarm-history").dataset.shown === key) return;
  $("alarm-history").dataset.shown = key;
  const body = document.querySelector("#alarm-history tbody");
  body.replaceChildren();
  for (const a of history.slice().reverse()) {
    const row = document.createElement("tr");
    row.dataset.alarm = a.id;
    if (a.caused_by) row.className = "consequence";
    const source = (a.caused_by ? "↳ " : "") + a.source + (a.first_out ? " (first out)" : "");
    for (const text of ["#" + a.id, source, a.code, clock(a.time), clock(a.acknowledged_time), clock(a.cleared_time)]) {
      const td = document.createElement("td");
      td.textContent = text;
      row.append(td);
    }
    body.append(row);
  }
  const c = s.alarm_counts || {};
  $("alarm-counts").textContent = "alarms this run: " + (c.total ?? 0) + " · per code: " +
    Object.entries(c.per_code || {}).map(([k, v]) => k + " " + v).join(", ");
  const shelved = s.shelved || [];
  const box = $("shelved");
  box.replaceChildren();
  for (const a of shelved) {
    const span = document.createElement("span");
    span.className = "shelved-alarm";
    span.dataset.alarm = a.id;
    span.textContent = "shelved #" + a.id + " " + a.source + " (" + a.shelved + ") ";
    const un = document.createElement("button");
    un.type = "button";
    un.textContent = "Unshelve";
    un.addEventListener("click", async () => {
      await post("/api/alarms/unshelve", a.station ? { id: a.id, station: a.station } : { id: a.id });
    });
    span.append(un);
    box.append(span);
  }
}

function renderReload(r) {
  if (!r) return;
  let text = "version " + r.version;
  if (r.pending) text += " · version " + r.pending.version + " waits for the station to rest";
  if (r.restart_needed) text += " · " + r.restart_needed;
  if (!r.pending && !r.restart_needed && !(r.errors && r.errors.length)) text += " · up to date";
  $("reload").textContent = text;
  const errors = $("reload-errors");
  errors.hidden = !(r.errors && r.errors.length);
  errors.textContent = (r.errors || []).join("\n");
}

function renderTicks(t) {
  if (!t) return;
  $("ticks").textContent = t.rate_hz + " Hz · " + t.ticks + " ticks · late " + t.late + " · skipped " + t.skipped +
    " · lateness p50 " + fmt(t.lateness_ms.p50, 2) + " ms, p99 " + fmt(t.lateness_ms.p99, 2) + " ms, max " +
    fmt(t.lateness_ms.max, 2) + " ms";
}

let shownIO = "";

function renderIO(io, names) {
  names = names || {};
  const key = JSON.stringify([io || {}, names]);
  if (key === shownIO) return;
  shownIO = key;
  const box = $("io");
  box.replaceChildren();
  for (const [role, signals] of Object.entries(io || {})) {
    const row = document.createElement("div");
    row.className = "io-device";
    const name = document.createElement("span");
    name.className = "role";
    name.textContent = role;
    row.append(name);
    for (const [signal, on] of Object.entries(signals)) {
      const chip = document.createElement("span");
      chip.className = "signal" + (on ? " on" : "");
      chip.dataset.signal = signal;
      const label = (names[role] || {})[signal];
      chip.textContent = label ? label + " · " + signal : signal;
      chip.title = signal + (label ? " (" + label + ")" : "") + (on ? " on" : " off");
      if (label) chip.classList.add("named");
      row.append(chip);
    }
    box.append(row);
  }
  if (!box.children.length) box.textContent = "no digital I/O";
}

let shownEvents = "";

function renderEvents(events) {
  const key = JSON.stringify((events || []).slice(-1));
  if (key === shownEvents) return;
  shownEvents = key;
  const list = $("events");
  list.replaceChildren();
  for (const e of (events || []).slice(-15).reverse()) {
    const li = document.createElement("li");
    li.textContent = clock(e.time) + "  " + e.kind + "  " + e.source + ": " + e.message;
    list.append(li);
  }
}

let shownTree = null;

function renderTree(s) {
  const tree = s.tree || {};
  const d = s.debugger || {};
  const running = tree.running || tree.main;
  const version = (s.reload && s.reload.version) || 0;
  if (running && shownTree !== running + "@" + version) {
    shownTree = running + "@" + version;
    fetch("/api/tree", { cache: "no-store" }).then((r) => r.json()).then((shapes) => {
      const shape = (shapes.trees || {})[running];
      if (shape) TreeView.setShape(shape);
    }).catch(() => { shownTree = null; });
  }
  TreeView.update(tree.live, d);
  let text = d.available ? (d.paused ? "paused " + (d.at ? "before " + d.at : "after a step") : "running") :
    "debugging needs Maintenance mode";
  if (d.breakpoints && d.breakpoints.length) text += " · breakpoints: " + d.breakpoints.join(", ");
  $("debug-state").textContent = text;
  const selected = TreeView.selectedPath() !== null;
  $("debug-break").disabled = !(d.available && selected);
  $("debug-break").textContent = selected && (d.breakpoints || []).includes(TreeView.selectedPath()) ?
    "Remove breakpoint" : "Breakpoint";
  $("debug-step").disabled = !(d.available && d.paused);
  $("debug-continue").disabled = !(d.available && d.paused);
  $("debug-success").disabled = !(d.injection && selected);
  $("debug-failure").disabled = !(d.injection && selected);
  lastDebug = d;
}

let lastDebug = {};

async function debugAction(body) {
  const reply = await post("/api/debug", body, true);
  if (reply) say("debugger: " + (reply.paused ? "paused" + (reply.at ? " before " + reply.at : "") : "running"), "ok");
}

async function setMode(mode) {
  const reply = await post("/api/mode", { mode: mode }, true);
  if (reply) say("mode " + reply.mode, "ok");
  poll();
}

let lastStatus = null;

function render(s) {
  lastStatus = s;
  if (s.wall_origin !== undefined) wallOrigin = s.wall_origin;
  const line = Boolean(s.stations);
  document.body.classList.toggle("line-mode", line);
  if (line) {
    LinePage.render(s);
    renderAlarms(s);
    renderAlarmHistory(s);   // (its table stays hidden: the line's shelved alarms)
    renderTicks(s.ticks);
    renderEvents(s.events);
    showConnection(s);
    return;
  }
  renderState(s);
  renderParts(s);
  renderProduction(s);
  renderRobots(s.robots);
  renderCamera(s.cameras);
  renderAlarms(s);
  renderAlarmHistory(s);
  renderReload(s.reload);
  renderTicks(s.ticks);
  renderIO(s.io, s.signal_names);
  renderEvents(s.events);
  renderTree(s);
  showConnection(s);
}

function showConnection(s) {
  $("connection").textContent = s.tick_age_s > 2 ? "tick thread stalled" : "connected";
  $("connection").className = "connection " + (s.tick_age_s > 2 ? "bad" : "good");
}

function unreachable(text) {
  $("connection").textContent = text;
  $("connection").className = "connection bad";
}

// One read of /api/status: after a command, and when the stream breaks (so the page is not left
// showing a state that may be gone).
async function poll() {
  try {
    const response = await fetch("/api/status", { cache: "no-store" });
    render(await response.json());
  } catch (err) {
    unreachable("daemon not reachable");
  }
}

function watchSilence() {
  clearTimeout(silentTimer);
  silentTimer = setTimeout(async () => {
    await poll();
    if ($("connection").textContent === "connected") unreachable("connected, but no live updates");
  }, STREAM_SILENT_MS);
}

function follow() {
  stream = new EventSource("/api/events");
  stream.addEventListener("status", (event) => {
    watchSilence();
    render(JSON.parse(event.data));
  });
  stream.addEventListener("bye", () => unreachable("the daemon is shutting down"));
  stream.addEventListener("error", () => {
    poll();
    // The browser retries a broken stream by itself; one it gave up on (an answer that was not a
    // stream) is opened again here.
    if (stream.readyState === EventSource.CLOSED) {
      setTimeout(follow, RECONNECT_MS);
    }
  });
  watchSilence();
}

document.addEventListener("DOMContentLoaded", () => {
  for (const button of document.querySelectorAll("#buttons button")) {
    button.addEventListener("click", () => command(button.dataset.command));
  }
  $("ack-all").addEventListener("click", () => acknowledge(null));
  for (const button of document.querySelectorAll("#modes button")) {
    button.addEventListener("click", () => setMode(button.dataset.mode));
  }
  $("engineer-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const value = $("engineer-token").value.trim();
    if (value) sessionStorage.setItem(ENGINEER_KEY, value);
    $("engineer-token").value = "";
    $("engineer-state").textContent = engineerToken() ? "engineer token set for this tab" : "";
  });
  $("debug-break").addEventListener("click", () => {
    const path = TreeView.selectedPath();
    debugAction({ action: "break", node: path, on: !(lastDebug.breakpoints || []).includes(path) });
  });
  $("debug-step").addEventListener("click", () => debugAction({ action: "step" }));
  $("debug-continue").addEventListener("click", () => debugAction({ action: "continue" }));
  $("debug-success").addEventListener("click", () =>
    debugAction({ action: "force", node: TreeView.selectedPath(), result: "SUCCESS" }));
  $("debug-failure").addEventListener("click", () =>
    debugAction({ action: "force", node: TreeView.selectedPath(), result: "FAILURE" }));
  TreeView.onSelect = () => renderTree(lastStatus || {});
  $("token-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const value = $("token").value.trim();
    if (value) sessionStorage.setItem(TOKEN_KEY, value);
    $("token").value = "";
    showTokenState();
  });
  $("token-forget").addEventListener("click", () => {
    sessionStorage.removeItem(TOKEN_KEY);
    showTokenState();
  });
  showTokenState();
  follow();
});

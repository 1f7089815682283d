#!/usr/bin/env python3
"""The line supervisor on one machine: parts per hour of the line against its slowest cell, and the
time to fan a command out to every cell.

A real `cell line` subprocess over --cells cells (default 8), each a real `cell daemon --cell` process
with its OPC UA PackML unit on loopback, each cell one plant-test station (tests/plant/stations/unit.toml:
a finished part every few ticks, no motion; its part-record skills from tests/daemon/plugin), chained
c1 -> c2 -> ... in the line file; the last is the line's output.

- ``parts_per_hour``: over --seconds in Execute, each cell's finished parts per hour (from the
  supervisor's GET /api/status, the cells' PackTags), the line's (its output cell's) and the slowest
  cell's. These cells are not coupled by a part handoff, so the line's rate is its output cell's own.
- ``handoff``: the seed-004 line handed over (trees/line.toml: the QC+SCARA cell -> the AMR cell, the
  parts through a real Mosquitto on loopback; skipped when mosquitto is not installed): over
  --handoff-seconds in Execute after the first part is out, parts per hour of the line (the AMR cell's
  finished parts), of each cell (processed, and good: the QC cell's rejects never reach the AMR) and the
  slowest cell's, side by side; and how many parts the AMR cell received in all.
- ``fanout_ms``: POST /api/command hold / unhold on the supervisor, --rounds times each: ``reply`` is the
  HTTP round trip (every cell's method call made and answered, in parallel), ``all_in_state`` until the
  supervisor's status shows every cell Held (or back in Execute); p50 and max.

    python bench/line.py --json [--cells 8] [--seconds 60] [--rounds 5] [--handoff-seconds 300]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

from cell.line.handoff import read_handoff_status
from cell.ports import free_loopback_port as free_port

ROOT = Path(__file__).resolve().parents[1]
STATION = ROOT / "tests" / "plant" / "stations" / "unit.toml"
PLUGIN = ROOT / "tests" / "daemon" / "plugin"


def line_file(directory: Path, cells: int) -> Path:
    names = [f"c{i + 1}" for i in range(cells)]
    text = ["[line]", 'description = "bench: a chain of one-station cells"', "tick_hz = 50", "", "[line.stations]"]
    text += [f'{n} = "{STATION}"' for n in names]
    text += ["", "[cells]", f'output = "{names[-1]}"']
    for i, n in enumerate(names):
        text += ["", f"[cells.{n}]", f'stations = ["{n}"]', "spawn = true", 'hold_upstream_on = ["unreachable"]']
        if i + 1 < len(names):
            text.append(f'next = "{names[i + 1]}"')
    path = directory / "bench_line.toml"
    path.write_text("\n".join(text) + "\n")
    return path


class Line:
    def __init__(self, path: Path, data: Path, *extra: str) -> None:
        self.port = free_port()
        env = {**os.environ, "CELL_DATA_DIR": str(data), "PYTHONPATH": os.pathsep.join(
            p for p in (str(PLUGIN), os.environ.get("PYTHONPATH", "")) if p)}
        self.log = open(data / "supervisor.log", "wb")   # noqa: SIM115
        self.proc = subprocess.Popen([sys.executable, "-m", "cell", "line", str(path), "--sim", "--port",
                                      str(self.port), *extra], stdout=self.log, stderr=subprocess.STDOUT, env=env)
        self.token_path = data / "daemon.token"

    def status(self) -> dict[str, Any] | None:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/api/status", timeout=10) as r:
                out: dict[str, Any] = json.load(r)
                return out
        except OSError:
            return None

    def until(self, check: Any, timeout_s: float, what: str) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise SystemExit(f"error: the supervisor exited {self.proc.returncode} waiting for {what}")
            s = self.status()
            if s is not None and check(s):
                return s
            time.sleep(0.05)
        raise SystemExit(f"error: not within {timeout_s:g} s: {what}")

    def command(self, command: str) -> float:
        token = self.token_path.read_text().strip()
        req = urllib.request.Request(f"http://127.0.0.1:{self.port}/api/command",
                                     data=json.dumps({"command": command}).encode(),
                                     headers={"Authorization": f"Bearer {token}", "Content-Type": "application/json"})
        t0 = time.perf_counter()
        with urllib.request.urlopen(req, timeout=120) as r:
            r.read()
        return (time.perf_counter() - t0) * 1000.0

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            code = self.proc.wait(300)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait(10)
        self.log.close()
        return code


def all_in(state: str) -> Any:
    return lambda s: all(c["reachable"] and (c["tags"] or {}).get("state") == state for c in s["cells"].values())


def stats(values: list[float]) -> dict[str, float]:
    ordered = sorted(values)
    return {"p50": round(ordered[len(ordered) // 2], 1), "max": round(ordered[-1], 1), "n": len(ordered)}


class Mosquitto:
    """A broker of the bench's own on a loopback port (persistence in its folder; SIGTERM to stop)."""

    def __init__(self, folder: Path) -> None:
        import getpass

        self.port = free_port()
        self.url = f"mqtt://127.0.0.1:{self.port}"
        conf = folder / "mosquitto.conf"
        conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\npersistence true\n"
                        f"persistence_location {folder}/\nuser {getpass.getuser()}\n")
        self.log = open(folder / "mosquitto.log", "wb")   # noqa: SIM115
        self.proc = subprocess.Popen(["mosquitto", "-c", str(conf)], stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=1.0):
                    return
            except OSError:
                time.sleep(0.05)
        raise SystemExit("error: mosquitto did not listen within 20 s")

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(20)
        self.log.close()


def handoff_line(seconds: float) -> dict[str, Any]:
    """parts per hour of trees/line.toml with its parts handed over, against its slowest cell."""
    import shutil

    if shutil.which("mosquitto") is None:
        return {"skipped": "mosquitto is not installed"}
    with tempfile.TemporaryDirectory(prefix="bench-handoff-") as tmp:
        broker = Mosquitto(Path(tmp))
        line = Line(ROOT / "trees" / "line.toml", Path(tmp), "--mqtt", broker.url)
        try:
            line.until(lambda s: s["running"] and all_in("Execute")(s) and
                       (s["cells"]["amr"]["tags"] or {}).get("processed", 0) >= 1, 1200, "the first part out")
            first = line.status()
            t0 = time.monotonic()
            time.sleep(seconds)             # the measuring window (a benchmark, not a synchronisation)
            last = line.status()
            dt = time.monotonic() - t0
        finally:
            line.stop()
            broker.stop()
        assert first is not None and last is not None

        def rate(cell: str, key: str) -> float:
            a, b = first["cells"][cell]["tags"], last["cells"][cell]["tags"]
            good = (b["processed"] - b["defective"]) - (a["processed"] - a["defective"])
            return (good if key == "good" else b[key] - a[key]) / dt * 3600

        cells = {c: {"processed": round(rate(c, "processed")), "good": round(rate(c, "good"))} for c in ("qc", "amr")}
        amr_db = Path(tmp) / "line" / "line" / "amr" / "line_amr-sim.sqlite"
        return {"window_s": round(dt, 1), "parts_per_hour": {
            "line": cells["amr"]["processed"], "slowest_cell": min(v["processed"] for v in cells.values()),
            "cells": cells}, "handed_over": read_handoff_status(amr_db)["inbox"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--handoff-seconds", type=float, default=300.0, dest="handoff_seconds",
                    help="the measuring window of the handed-over seed-004 line (0: leave it out)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-line-") as tmp:
        path = line_file(Path(tmp), args.cells)
        line = Line(path, Path(tmp))
        try:
            t_start = time.monotonic()
            line.until(lambda s: s["running"] and all_in("Execute")(s), 900, "every cell in Execute")
            startup_s = time.monotonic() - t_start
            first = line.status()
            t0 = time.monotonic()
            time.sleep(args.seconds)        # the measuring window (a benchmark, not a synchronisation)
            last = line.status()
            dt = time.monotonic() - t0
            assert first is not None and last is not None
            rates = {n: (last["cells"][n]["tags"]["processed"] - first["cells"][n]["tags"]["processed"]) / dt * 3600
                     for n in last["cells"]}
            reply: dict[str, list[float]] = {"hold": [], "unhold": []}
            seen: dict[str, list[float]] = {"hold": [], "unhold": []}
            for _ in range(args.rounds):
                for command, state in (("hold", "Held"), ("unhold", "Execute")):
                    t = time.perf_counter()
                    reply[command].append(line.command(command))
                    line.until(all_in(state), 120, f"every cell {state}")
                    seen[command].append((time.perf_counter() - t) * 1000.0)
            final = line.status() or {}
        finally:
            code = line.stop()
        pids = [c.get("pid") for c in (final.get("cells") or {}).values()]
        left = [p for p in pids if p and Path(f"/proc/{p}").exists()]
    out = {
        "cells": args.cells, "startup_s": round(startup_s, 1), "window_s": round(dt, 1),
        "parts_per_hour": {"line": round(rates[f"c{args.cells}"]), "slowest_cell": round(min(rates.values())),
                           "fastest_cell": round(max(rates.values())),
                           "cells": {n: round(r) for n, r in rates.items()}},
        "fanout_ms": {c: {"reply": stats(reply[c]), "all_in_state": stats(seen[c])} for c in reply},
        "oee": {k: final.get("oee", {}).get(k) for k in ("availability", "performance", "quality", "oee")},
        "supervisor_exit": code, "processes_left": len(left),
    }
    if args.handoff_seconds > 0:
        out["handoff"] = handoff_line(args.handoff_seconds)
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

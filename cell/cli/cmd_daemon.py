"""`cell daemon STATION`: run a station all shift under the PackML lifecycle; `cell ctl`: command it.

docs/daemon.md describes both, the control API, the operator page, alarms, hot reload, recovery and
running under systemd.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cell.cli.main import CommandSet
from cell.errors import CellError

COMMANDS = ("start", "stop", "hold", "unhold", "suspend", "unsuspend", "abort", "clear", "reset")
ACTIONS = (*COMMANDS, "status", "alarms", "ack", "reload")


def register(cli: CommandSet) -> None:
    p = cli.command(
        "daemon", "run a station under the PackML lifecycle, with a local control API and operator page",
        cmd_daemon,
        description="Run a station all shift: tick it at its rate under the PackML lifecycle (it starts in "
                    "Stopped; Reset then Start), serve the control API and the operator page on "
                    "http://127.0.0.1:PORT/, react to device faults and alarms per the station's [alarms], "
                    "reload changed station files when the station rests. SIGTERM/SIGINT stop it in order "
                    "(a second signal aborts), SIGHUP checks the station files. Commands need the token in "
                    "the data directory's daemon.token (made at first start). See docs/daemon.md.")
    p.add_argument("station", metavar="STATION", help="a name in trees/, or a path to the station's .toml/.xml")
    p.add_argument("--sim", action="store_true", help="simulate every device on the station's [sim] world, in "
                                                      "real time (enables the test-only /api/sim/hook)")
    p.add_argument("--seed", type=int, default=None, help="seed of the simulated world (default: the station's)")
    p.add_argument("--sim-speed", type=float, default=1.0, metavar="K", dest="sim_speed",
                   help="with --sim and a line file: run the station clock K times faster than the wall's")
    p.add_argument("--port", type=int, default=None, metavar="P",
                   help="control API port (default: [daemon] port, else 8470; 0 picks a free one)")
    p.add_argument("--host", default=None, metavar="H",
                   help="address to listen on (default 127.0.0.1; anything else is reachable from the network)")
    p.add_argument("--db", default=None, metavar="PATH", help="part record database (default: per station "
                                                                "under the data directory)")
    p.add_argument("--stop-timeout", type=float, default=None, metavar="S", dest="stop_timeout",
                   help="on SIGTERM, time allowed to reach Stopped before aborting (default 30)")
    p.add_argument("--autostart", action="store_true", default=None,
                   help="Reset and Start once up (not while an alarm needs the operator)")
    p.add_argument("--token-file", default=None, metavar="F", help="the token file (default: daemon.token in the "
                                                                     "data directory)")
    p.add_argument("--opcua", nargs="?", const="", default=None, metavar="ENDPOINT",
                   help="serve the station as a PackML unit over OPC UA (OPC 30050) on ENDPOINT (default: [plant] "
                        "opcua, else opc.tcp://127.0.0.1:4840); see docs/plant.md")
    p.add_argument("--mqtt", nargs="?", const="", default=None, metavar="URL",
                   help="publish state changes, finished parts and alarms to the MQTT broker at URL (default: "
                        "[plant] mqtt, else mqtt://127.0.0.1:1883), through an outbox that loses nothing")
    p.add_argument("--cell", default=None, metavar="NAME",
                   help="of a line file with [cells]: run only cell NAME's stations (how `cell line` spawns a cell; "
                        "docs/line.md)")
    p.add_argument("--verbose", "-v", action="store_true", help="log every station event and HTTP request")
    try:
        from cell.recording.cli import add_recording_arguments
    except ImportError:  # the recorder is optional for the daemon
        pass
    else:
        add_recording_arguments(p)

    c = cli.command(
        "ctl", "command a running daemon: start, stop, hold, ..., status, alarms, ack, reload", cmd_ctl,
        description="Talk to a running `cell daemon`. Commands (start stop hold unhold suspend unsuspend abort "
                    "clear reset, ack, reload) need the daemon's token, read from the token file; status and "
                    "alarms do not. A refused command prints the daemon's reason and exits 1.")
    c.add_argument("action", choices=ACTIONS, metavar="ACTION", help=" | ".join(ACTIONS))
    c.add_argument("alarm_id", nargs="?", type=int, default=None, metavar="ID",
                   help="for ack: the alarm number (default: every active alarm)")
    c.add_argument("--url", default=None, metavar="U", help="the daemon (default $CELL_DAEMON_URL, else the one "
                                                            "running daemon, else http://127.0.0.1:8470/)")
    c.add_argument("--station", default=None, metavar="NAME",
                   help="the running daemon of this station (when several run); of a line daemon, the one station "
                        "a command, ack or reload is for (default: every station of the line)")
    c.add_argument("--token-file", default=None, metavar="F", help="the token file (default: daemon.token in the "
                                                                     "data directory)")
    c.add_argument("--json", action="store_true", help="print the daemon's JSON answer")


def cmd_daemon(args: argparse.Namespace) -> int:
    from cell.daemon.logs import configure_logging
    from cell.daemon.runner import Daemon, DaemonOptions

    if args.port is not None and not 0 <= args.port <= 65535:
        raise CellError(f"--port {args.port}: a port is 0..65535 (0 picks a free one)")
    if args.stop_timeout is not None and not args.stop_timeout > 0:
        raise CellError("--stop-timeout must be a positive number of seconds")
    if args.opcua or args.mqtt:
        from cell.plant.settings import check_broker_url, check_endpoint

        if args.opcua:
            check_endpoint(args.opcua)
        if args.mqtt:
            check_broker_url(args.mqtt)
    configure_logging(verbose=args.verbose)
    recording = args if getattr(args, "record", None) or getattr(args, "rerun_connect", None) or getattr(
        args, "rerun_spawn", False) else None
    daemon = Daemon(DaemonOptions(
        station=args.station, sim=args.sim, seed=args.seed, host=args.host, port=args.port,
        db=Path(args.db) if args.db else None, stop_timeout_s=args.stop_timeout, autostart=args.autostart,
        token_file=Path(args.token_file) if args.token_file else None, recording=recording,
        opcua=args.opcua, mqtt=args.mqtt, cell=args.cell, sim_speed=_sim_speed(args)))
    return daemon.run()


def _sim_speed(args: argparse.Namespace) -> float:
    speed = float(args.sim_speed)
    if not 0.1 <= speed <= 100.0:
        raise CellError(f"--sim-speed {speed:g}: a factor 0.1..100")
    if speed != 1.0 and not args.sim:
        raise CellError("--sim-speed runs a simulated line faster than real time: it needs --sim")
    return speed


def cmd_ctl(args: argparse.Namespace) -> int:
    from cell.daemon.client import DaemonClient, DaemonRefused
    from cell.daemon.token import ENGINEER_TOKEN_FILE, default_token_path, read_token

    if args.alarm_id is not None and args.action != "ack":
        raise CellError(f"an alarm number only goes with ack, not with {args.action}")
    url, token_file = _where(args)
    needs_token = args.action not in ("status", "alarms")
    token_path = token_file or default_token_path()
    if args.action == "reload" and not args.token_file:
        token_path = token_path.with_name(ENGINEER_TOKEN_FILE)   # reloading is the engineer's
    token = read_token(token_path) if needs_token else None
    client = DaemonClient(url, token=token)
    # A line daemon takes the station a request is for; a station's own daemon checks it is its own.
    station = {"station": args.station} if args.station else {}
    try:
        if args.action == "status":
            reply = client.get("/api/status")
            lines = format_status(reply)
        elif args.action == "alarms":
            reply = client.get("/api/alarms")
            lines = [format_alarm(a) for a in reply.get("active", [])] or ["no active alarms"]
        elif args.action == "ack":
            alarm = {} if args.alarm_id is None else {"id": args.alarm_id}
            reply = client.post("/api/alarms/ack", {**station, **alarm})
            lines = [f"acknowledged {reply.get('acknowledged', 0)} alarm(s)"]
        elif args.action == "reload":
            reply = client.post("/api/reload", station)
            lines = format_line_reload(reply) if "stations" in reply and "station" not in reply else \
                format_reload(reply)
        else:
            reply = client.post("/api/command", {"command": args.action, **station})
            lines = [f"{reply['station'] + ': ' if reply.get('station') else ''}{reply.get('command')}: "
                     f"{reply.get('state')} ({reply.get('state_number')})"]
    except DaemonRefused as refusal:
        if args.json:
            print(json.dumps(refusal.payload))
        print(f"error: {refusal}", file=sys.stderr)
        if refusal.payload.get("allowed") is not None and not args.json:
            print(f"allowed now: {', '.join(refusal.payload['allowed']) or 'nothing'}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(reply))
    else:
        print("\n".join(lines))
    return 0


def _where(args: argparse.Namespace) -> tuple[str, Path | None]:
    """The daemon's URL and token file: --url, $CELL_DAEMON_URL, the running daemon's runtime file (of
    --station), else the default port. A daemon found by its runtime file names its own token file."""
    import os

    from cell.daemon.client import DEFAULT_URL
    from cell.daemon.runtime_file import find_daemon

    token_file = Path(args.token_file) if args.token_file else None
    url = args.url or os.environ.get("CELL_DAEMON_URL")
    if url:
        return url, token_file
    found = find_daemon(args.station)
    if found is None:
        if args.station is not None:
            raise CellError(f"no daemon of station {args.station} is running (none has announced itself in the "
                            "data directory); give --url if it runs elsewhere")
        return DEFAULT_URL, token_file
    return found.url, token_file or (Path(found.token_file) if found.token_file else None)


def format_alarm(alarm: dict[str, Any]) -> str:
    flags = []
    if alarm.get("acknowledged"):
        flags.append("acknowledged")
    if alarm.get("cause_present"):
        flags.append("cause still present")
    extra = f" [{', '.join(flags)}]" if flags else ""
    return (f"#{alarm.get('id')} [{alarm.get('alarm_class')}] {alarm.get('source')}: {alarm.get('reason')} "
            f"({alarm.get('code')}) at t={float(alarm.get('time') or 0.0):.1f} s{extra}")


def format_reload(reload: dict[str, Any]) -> list[str]:
    lines = [f"running version {reload.get('version')}"]
    pending = reload.get("pending")
    if pending:
        lines.append(f"version {pending['version']} is valid and applies when the station rests "
                     f"(changed: {', '.join(pending.get('changed', []))})")
    if reload.get("waiting"):
        lines.append(str(reload["waiting"]))
    if reload.get("restart_needed"):
        lines.append(str(reload["restart_needed"]))
    lines.extend(reload.get("errors") or [])
    if len(lines) == 1:
        lines.append("the station files match the running version")
    return lines


def format_line_reload(reply: dict[str, Any]) -> list[str]:
    """A line daemon's reload answer for every station: each station's lines, prefixed with its name."""
    lines = [f"{key}: {line}" for key, entry in (reply.get("stations") or {}).items() for line in format_reload(entry)]
    if reply.get("restart_needed"):
        lines.append(str(reply["restart_needed"]))
    return lines


def format_status(s: dict[str, Any]) -> list[str]:
    if "stations" in s:
        from cell.cli.ctl_line import format_line_status

        return format_line_status(s)
    tree = s.get("tree") or {}
    ticks = s.get("ticks") or {}
    lateness = ticks.get("lateness_ms") or {}
    counters = s.get("counters") or {}
    lines = [
        f"{s.get('station')}{' (simulated)' if s.get('sim') else ''}: {s.get('state')} ({s.get('state_number')}), "
        f"mode {s.get('mode')}",
        f"allowed: {', '.join(s.get('allowed') or []) or 'nothing until the state completes'}",
        f"tree: {tree.get('running') or 'none'}" + (f", active {tree['active']}" if tree.get("active") else ""),
        "parts: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in counters.items()),
    ]
    last = s.get("last_finished")
    if last:
        lines.append(f"last part: {last.get('id')} {last.get('verdict') or ''} -> {last.get('destination') or '?'}")
    for cause in s.get("causes") or []:
        lines.append(f"cause present: {cause}")
    alarms = s.get("alarms") or []
    lines.extend(f"alarm {format_alarm(a)}" for a in alarms)
    if not alarms:
        lines.append("alarms: none")
    if ticks:
        lines.append(f"ticks: {ticks.get('rate_hz')} Hz, {ticks.get('ticks')} ticks, late {ticks.get('late')}, "
                     f"skipped {ticks.get('skipped')}, lateness p50 {lateness.get('p50')} ms, p99 "
                     f"{lateness.get('p99')} ms, max {lateness.get('max')} ms")
    if s.get("reload"):
        lines.extend(f"reload: {line}" for line in format_reload(s["reload"]))
    plant = s.get("plant") or {}
    if plant.get("opcua"):
        lines.append(f"OPC UA: {plant['opcua']} (PackML unit)")
    mqtt = plant.get("mqtt")
    if mqtt:
        lines.append(f"MQTT: {mqtt.get('broker')} {'connected' if mqtt.get('connected') else 'not connected'}, "
                     f"{mqtt.get('acknowledged')} acknowledged, {mqtt.get('waiting')} waiting in the outbox")
    return lines

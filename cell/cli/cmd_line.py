"""`cell line LINE.toml`: supervise a line whose cells run as separate processes (docs/line.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from cell.cli.main import CommandSet
from cell.errors import CellError


def register(cli: CommandSet) -> None:
    p = cli.command(
        "line", "supervise a line of cells that run as separate processes, over OPC UA", cmd_line,
        description="Spawn the line file's [cells] (spawn = true: a `cell daemon --cell` each, its PackML unit "
                    "on a loopback OPC UA port) or reach them (endpoint = ...), Reset and Start them in order, "
                    "hold and stop them as the line file says, restart a cell whose process died, and show "
                    "the line on one API (GET /api/status: every cell, line OEE) and as a PackML unit of its "
                    "own over OPC UA. SIGTERM/SIGINT stop every cell and end the spawned processes. "
                    "See docs/line.md.")
    p.add_argument("line", metavar="LINE", help="a line file with a [cells] table (a name in trees/ or a path)")
    p.add_argument("--sim", action="store_true", help="every cell simulates its own share of the line's world")
    p.add_argument("--seed", type=int, default=None, help="seed of the simulated worlds (default: the line's)")
    p.add_argument("--sim-speed", type=float, default=1.0, metavar="K", dest="sim_speed",
                   help="with --sim: every cell's station clock runs K times faster than the wall's")
    p.add_argument("--port", type=int, default=0, metavar="P", help="the line's control API port (default: a "
                                                                   "free one; it is logged)")
    p.add_argument("--opcua", default=None, metavar="ENDPOINT",
                   help="the line's own PackML unit (default: a free port on 127.0.0.1)")
    p.add_argument("--mqtt", default=None, metavar="URL",
                   help="every spawned cell publishes its state, finished parts and alarms to this broker under "
                        "cell/<line>/<cell>/ (through its outbox: docs/plant.md)")
    p.add_argument("--parts", type=int, default=None, metavar="N",
                   help="stop the line and exit once the output cell has processed N parts")
    p.add_argument("--no-start", action="store_true", help="reach the cells but do not Reset and Start them")
    p.add_argument("--max-run-s", type=float, default=None, metavar="S",
                   help="stop the line and exit 1 after S seconds (a bound for scripted runs)")
    p.add_argument("--data-dir", default=None, metavar="DIR",
                   help="the cells' data directories go under DIR (default: <data dir>/line/<line>)")
    p.add_argument("--verbose", "-v", action="store_true", help="log more")


def cmd_line(args: argparse.Namespace) -> int:
    from cell.daemon.logs import configure_logging
    from cell.line.cells import read_cells
    from cell.line.supervisor import LineSupervisor, SupervisorOptions
    from cell.station.config import find_station
    from cell.station.line import is_line_file, load_line_config

    if not 0 <= args.port <= 65535:
        raise CellError(f"--port {args.port}: a port is 0..65535 (0 picks a free one)")
    if not 0.1 <= args.sim_speed <= 100.0 or (args.sim_speed != 1.0 and not args.sim):
        raise CellError(f"--sim-speed {args.sim_speed:g}: a factor 0.1..100, with --sim")
    if args.parts is not None and args.parts < 1:
        raise CellError("--parts must be at least 1")
    if args.opcua or args.mqtt:
        from cell.plant.settings import check_broker_url, check_endpoint

        if args.opcua:
            check_endpoint(args.opcua)
        if args.mqtt:
            check_broker_url(args.mqtt)
    path = find_station(args.line)
    if not is_line_file(path):
        raise CellError(f"{path}: not a line file (no [line] table); `cell line` runs a line of cells")
    config = load_line_config(path)
    cells = read_cells(config)
    configure_logging(verbose=args.verbose)
    supervisor = LineSupervisor(config, cells, SupervisorOptions(
        sim=args.sim, seed=args.seed, port=args.port, opcua=args.opcua, start=not args.no_start,
        parts=args.parts, max_run_s=args.max_run_s, mqtt=args.mqtt, sim_speed=args.sim_speed,
        data_dir=Path(args.data_dir) if args.data_dir else None))
    return supervisor.run()

"""`cell parts`: list or export the part records of a station."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cell.cli.main import CommandSet
from cell.errors import CellError


def register(cli: CommandSet) -> None:
    p = cli.command("parts", "list or export part records (SQLite)", cmd_parts,
                    description="List the part records of a station database: one line per part, or CSV "
                                "(--csv) or JSON (--json) for a spreadsheet or a script.")
    p.add_argument("--db", metavar="PATH", help="the database file (default: STATION's under the data directory)")
    p.add_argument("--station", metavar="STATION", help="the station whose default database to read")
    p.add_argument("--sim", action="store_true", help="the station's simulated-run database")
    p.add_argument("--csv", action="store_true", help="CSV on stdout")
    p.add_argument("--json", action="store_true", help="JSON list on stdout")
    p.add_argument("--status", choices=("done", "in_progress", "interrupted"), help="only parts in this state")
    p.add_argument("--steps", action="store_true",
                   help="each part's steps with their timestamps: with --json a \"steps\" list per part, with "
                        "--csv one row per step (part_id, step, location, wall, station_time, data)")
    p.add_argument("--genealogy", metavar="PART",
                   help="one part's records across the cells of a line (--line LINE): the line's part id, "
                        "CELL:RECORD of the cell it entered; exit 1 when incomplete, each problem on stderr")
    p.add_argument("--line", metavar="LINE", help="with --genealogy: the line file whose cells' databases to read")
    p.add_argument("--data-dir", metavar="DIR", dest="data_dir",
                   help="with --genealogy: the cells' data directories (default: <data dir>/line/<line>, as "
                        "`cell line` keeps them)")


def cmd_parts(args: argparse.Namespace) -> int:
    from cell.records import default_db_path, read_all_parts, read_all_steps, steps_csv, to_csv

    if args.genealogy is not None or args.line is not None:
        return _genealogy(args)

    if args.db:
        path = args.db
    elif args.station:
        path = str(default_db_path(args.station, sim=args.sim))
    else:
        raise CellError("give --db PATH or --station NAME")
    # Simulated runs (cell run --sim) keep their records apart from the real station's, in STATION-sim:
    # someone who only ran the simulation and asks for the station's parts is pointed there.
    sim_path = default_db_path(args.station, sim=True) if args.station and not args.db and not args.sim else None
    hint = f"; simulated runs of {args.station} record in {sim_path}: add --sim" \
        if sim_path is not None and sim_path.is_file() else ""
    if hint and not Path(path).is_file():
        raise CellError(f"no part database at {path}{hint}")
    records = read_all_parts(path)
    if hint and not records:
        print(f"no part records in {path}{hint}", file=sys.stderr)
    if args.status:
        records = [r for r in records if r.status == args.status]
    steps: dict[str, list[dict[str, object]]] = {}
    if args.steps:
        for step in read_all_steps(path):
            steps.setdefault(str(step["part_id"]), []).append(step)
    if args.csv and args.steps:
        sys.stdout.write(steps_csv([s for r in records for s in steps.get(r.id, [])]))
    elif args.csv:
        sys.stdout.write(to_csv(records))
    elif args.json:
        rows = [r.to_json() for r in records]
        if args.steps:
            for row in rows:
                row["steps"] = [{k: v for k, v in s.items() if k != "part_id"} for s in steps.get(row["id"], [])]
        print(json.dumps(rows))
    else:
        for r in records:
            reasons = ",".join(r.reasons or [])
            print(f"{r.id}  {r.status:11}  {r.part_type or '-':12}  {r.verdict or '-':7}  "
                  f"{r.destination or r.location or '-':14}  {reasons}")
        print(f"{len(records)} part(s) in {path}", file=sys.stderr)
    return 0


def _genealogy(args: argparse.Namespace) -> int:
    from cell.line.cells import read_cells
    from cell.line.genealogy import dumps, format_genealogy, genealogy
    from cell.records import default_data_dir
    from cell.station.config import find_station
    from cell.station.line import is_line_file, load_line_config

    if args.genealogy is None or args.line is None:
        raise CellError("--genealogy PART and --line LINE go together (one part, the line whose cells hold it)")
    if not args.genealogy.strip():
        raise CellError("--genealogy: give a part id (CELL:RECORD, as `cell parts --db` shows the first cell's)")
    path = find_station(args.line)
    if not is_line_file(path):
        raise CellError(f"{path}: not a line file (no [line] table)")
    config = load_line_config(path)
    cells = read_cells(config)
    cells_dir = Path(args.data_dir) if args.data_dir else default_data_dir() / "line" / config.name
    found = genealogy(config, cells, cells_dir, args.genealogy.strip(), sim=args.sim)
    if args.json:
        print(dumps(found))
    else:
        print(format_genealogy(found))
    for problem in found.problems:
        print(f"{args.genealogy}: {problem}", file=sys.stderr)
    return 0 if found.complete else 1

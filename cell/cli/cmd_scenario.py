"""`cell scenario run PATH...`: run scenario files on their simulated stations (docs/scenarios.md)."""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

from cell.cli.main import CommandSet
from cell.errors import CellError, ConfigError, ConfigErrors, error_lines


def register(cli: CommandSet) -> None:
    cli.group("scenario", "scenario tests: prove a station on its simulated devices")
    p = cli.command("run", "run scenario files (*.scenario.toml) and say which pass", cmd_scenario_run,
                    group="scenario",
                    description="Run each scenario on its station's simulated world, on the simulated clock: "
                                "one line per scenario (PASS/FAIL, simulated and wall time); for a failure, the "
                                "first broken expectation with its tick, time and signals, and the events "
                                "before it. A folder stands for every *.scenario.toml below it. Exit 1 if any "
                                "scenario failed or could not run (a scenario with a known_failure that "
                                "still fails is XFAIL and does not count; one that passes is XPASS and does).")
    p.add_argument("paths", nargs="+", metavar="PATH", help="scenario files, or folders holding them")
    p.add_argument("--json", action="store_true", help="one JSON object per scenario, then a summary object")
    p.add_argument("--record", metavar="DIR", default=None,
                   help="write a rerun recording of each scenario to DIR/FOLDER-NAME-0001.rrd: its path below the "
                        "scenarios' common folder (docs/scenarios.md, docs/recording.md)")
    p.add_argument("--log", action="store_true", help="print each scenario's event log")


def scenario_files(paths: list[str]) -> list[Path]:
    """The scenario files named by `paths` (folders: every *.scenario.toml below them, sorted)."""
    from cell.scenario.loader import SUFFIX

    found: list[Path] = []
    for text in paths:
        path = Path(text)
        if path.is_dir():
            found.extend(sorted(p for p in path.rglob(f"*{SUFFIX}") if p.is_file()))
        elif path.is_file():
            found.append(path)
        else:
            raise CellError(f"no scenario file or folder {text}")
    if not found:
        raise CellError(f"no *{SUFFIX} files in {', '.join(paths)}")
    return found


def cmd_scenario_run(args: argparse.Namespace) -> int:
    from cell.scenario.loader import load_scenario
    from cell.scenario.recording_names import recording_names
    from cell.scenario.report import result_lines
    from cell.scenario.runner import run_scenario

    files = scenario_files(args.paths)
    names = recording_names(files)
    record_dir = Path(args.record) if args.record else None
    if record_dir is not None:
        record_dir.mkdir(parents=True, exist_ok=True)
    quiet = logging.getLogger("cell")
    if not quiet.handlers:
        # The daemon's controller logs every alarm; here the scenario's own report says what matters.
        quiet.addHandler(logging.NullHandler())
    passed = failed = broken = known = 0
    wall_start = time.monotonic()
    sim_total = 0.0
    for path, name in zip(files, names):
        try:
            result = run_scenario(load_scenario(path), record_dir=record_dir, record_name=name)
        except (CellError, ConfigError, ConfigErrors) as exc:
            broken += 1
            lines = error_lines(exc)
            if args.json:
                print(json.dumps({"path": str(path), "passed": False, "error": lines}))
            else:
                print(f"ERROR {path}")
                print("\n".join(f"      {line}" for line in lines))
            continue
        sim_total += result.sim_time_s
        passed += result.outcome == "pass"
        known += result.outcome == "xfail"
        failed += not result.ok
        if args.json:
            entry = result.to_json()
            if args.log:
                entry["log"] = result.log
            print(json.dumps(entry))
        else:
            print("\n".join(result_lines(result)))
            if args.log:
                print("\n".join(f"        {line}" for line in result.log))
    wall = time.monotonic() - wall_start
    if args.json:
        print(json.dumps({"passed": passed, "failed": failed, "known_failures": known, "errors": broken,
                          "sim_time_s": round(sim_total, 3), "wall_time_s": round(wall, 3)}))
    else:
        extra = (f", {known} known failure(s)" if known else "") + (f", {broken} could not run" if broken else "")
        print(f"{passed} passed, {failed} failed{extra} in {wall:.2f} s (simulated {sim_total:.1f} s)")
    return 0 if failed == 0 and broken == 0 else 1

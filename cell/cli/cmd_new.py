"""`cell new STATION`: a starter station that validates and runs at once."""

from __future__ import annotations

import argparse
from importlib.resources import files
from pathlib import Path

from cell.cli.main import CommandSet
from cell.errors import CellError
from cell.tree.document import model_name_problem


def register(cli: CommandSet) -> None:
    p = cli.command("new", "write a starter station (trees/STATION.xml + .toml) that runs at once", cmd_new,
                    description="Write trees/STATION.xml and trees/STATION.toml: a small working tree on the "
                                "simulated cell and a commented config, for an integrator starting a new station. "
                                "Then: cell validate trees/STATION.xml; cell run STATION --sim --parts 3.")
    p.add_argument("station", metavar="STATION", help="the new station's name (letters, digits, _ and -)")
    p.add_argument("--dir", default="trees", help="where to write the files (default: ./trees)")
    p.add_argument("--force", action="store_true", help="overwrite existing files")


def cmd_new(args: argparse.Namespace) -> int:
    name = args.station
    problem = model_name_problem(name)
    if problem or not name.replace("-", "_").isidentifier():
        raise CellError(f"station name {name!r}: use letters, digits, _ and - ({problem or 'not a plain name'})")
    directory = Path(args.dir)
    targets = [directory / f"{name}.xml", directory / f"{name}.toml"]
    existing = [str(t) for t in targets if t.exists()]
    if existing and not args.force:
        raise CellError(f"{', '.join(existing)} already exist(s); use --force to overwrite")
    directory.mkdir(parents=True, exist_ok=True)
    templates = files("cell") / "templates"
    for target, template in zip(targets, ("starter.xml", "starter.toml")):
        target.write_text((templates / template).read_text(encoding="utf-8").format(name=name), encoding="utf-8")
        print(f"wrote {target}")
    print(f"next: cell validate {targets[0]}  then  cell run {targets[1]} --sim --parts 3")
    return 0

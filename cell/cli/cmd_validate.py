"""`cell validate`: every problem of a tree, station, line or catalog file in one run, before anything runs.

For a station the run covers its TOML (every table the core reads), its tree (XML, unknown nodes,
ports, device roles, the data flow), its [lifecycle] trees, and every table the tree's skills declare
(`cell.station.tables`): parsed as the station would parse them, with each pose or joint name a node
gives checked against them, and its ``[sim]`` table as ``--sim`` reads it (its world is built, no
device: `cell.station.sim_check`). A problem in one does not hide the others: a TOML file that is not
TOML still has its tree checked, alone.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cell.cli.main import CommandSet
from cell.clock import SimClock
from cell.errors import CellError, ConfigError, ConfigErrors, SourceError, SourceErrors

# The tree runtime (py_trees, numpy) is imported where it is used: `cell --help` must not pay for it.
if TYPE_CHECKING:
    from cell.station.config import SimSpec, StationConfig
    from cell.tree.document import TreeDocument
    from cell.tree.registry import NodeRegistry

_ERRORS = (SourceErrors, SourceError, CellError, ConfigError, ConfigErrors)


def register(cli: CommandSet) -> None:
    p = cli.command("validate", "check tree and station files; one PATH:LINE: error: MESSAGE line per problem",
                    cmd_validate,
                    description="Check tree files against the registered nodes and their ports, without "
                                "running them. A station file (NAME.toml) is checked too, in the same run: its "
                                "config, its tree against the station's device roles and initial blackboard, the "
                                "trees its [lifecycle] table names, and every table its skills declare ([poses], "
                                "[motion], [parts], ...), with each pose or joint name a node gives checked "
                                "against them. A tree next to a station file (trees/NAME.xml + NAME.toml) gets "
                                "the same checks. Problems go to stderr; exit 0 (and one OK line) when all are "
                                "valid.")
    p.add_argument("trees", nargs="+", metavar="TREE.xml|STATION.toml")
    p.add_argument("--json", action="store_true",
                   help="print {ok, files, problems: [{path, line, message}]} on stdout")


@dataclass(frozen=True)
class Problem:
    """One problem at a place in a file (``PATH:LINE: error: MESSAGE``)."""

    path: str
    line: int | None
    message: str

    def format(self) -> str:
        where = f"{self.path}:{self.line}" if self.line is not None else self.path
        return f"{where}: error: {self.message}"

    def to_json(self) -> dict[str, Any]:
        return {"path": self.path, "line": self.line, "message": self.message}


def problems_of(exc: BaseException, path: Path | str = "") -> list[Problem]:
    if isinstance(exc, SourceErrors | ConfigErrors):
        return [p for e in exc.errors for p in problems_of(e, path)]
    if isinstance(exc, SourceError):
        return [Problem(exc.path, exc.line, exc.message)]
    if isinstance(exc, ConfigError):
        return [Problem(exc.path or str(path), exc.line, exc.message)]
    return [Problem(str(path), None, str(exc))]


def cmd_validate(args: argparse.Namespace) -> int:
    from cell.tree.registry import NodeRegistry

    registry = NodeRegistry.default()
    found: list[Problem] = []
    for path in args.trees:
        found.extend(validation_problems(Path(path), registry))
    found = list(dict.fromkeys(found))   # a station's .toml and .xml both given: its problems once
    files = len(args.trees)
    if args.json:
        print(json.dumps({"ok": not found, "files": list(args.trees), "problems": [p.to_json() for p in found]}))
    for problem in found:
        print(problem.format(), file=sys.stderr)
    if found:
        print(f"{len(found)} problem{'s' if len(found) != 1 else ''} in {files} file(s)", file=sys.stderr)
        return 1
    if not args.json:
        print(f"OK: {files} file{'s' if files != 1 else ''} valid ({', '.join(args.trees)})")
    return 0


def validation_problems(path: Path, registry: NodeRegistry) -> list[Problem]:
    """Every problem of a tree file or a station file, once each."""
    try:
        if path.suffix == ".toml":
            found = toml_problems(path, registry)
        else:
            found = tree_problems(path, registry)
    except _ERRORS as exc:
        found = problems_of(exc, path)
    return list(dict.fromkeys(found))


def tree_problems(path: Path, registry: NodeRegistry) -> list[Problem]:
    """A tree file; with the station file beside it that names it, that station's checks."""
    from cell.station.config import read_station_config

    station = path.with_suffix(".toml")
    found: list[Problem] = []
    if station.is_file():
        try:
            config, problems = read_station_config(station, registry)
        except _ERRORS as exc:                # not readable, not UTF-8, not TOML: the tree is checked alone
            found.extend(problems_of(exc, station))
        else:
            if config.tree_path.resolve() == path.resolve():
                return [p for e in problems for p in problems_of(e, station)] + station_problems(config, registry) + \
                    sim_problems(config.sim, config.directory, station)
    return found + _tree_alone(path, registry)


def _tree_alone(path: Path, registry: NodeRegistry) -> list[Problem]:
    from cell.tree.loader import check_tree_file
    from cell.tree.node import TreeContext

    try:                                  # a subtree library (no main tree) has each of its trees checked
        check_tree_file(path, registry, TreeContext(clock=SimClock()))
    except _ERRORS as exc:
        return problems_of(exc, path)
    return []


def toml_problems(path: Path, registry: NodeRegistry) -> list[Problem]:
    """A station file; a line file (the line, then each of its stations); or a catalog a station names."""
    from cell.station.config import read_station_config
    from cell.station.line import load_line_config
    from devices.params import TomlSource

    try:
        tables = set(TomlSource(path).data)
    except ConfigError as exc:
        # Not TOML: still check the tree a station of this name would run (trees/NAME.xml).
        tree = path.with_suffix(".xml")
        return problems_of(exc, path) + (_tree_alone(tree, registry) if tree.is_file() else [])
    if "line" in tables:
        line = load_line_config(path)
        found = [p for config in line.stations.values() for p in station_problems(config, registry)]
        if "cells" in tables:   # a line of cells in separate processes (cell.line.cells)
            from cell.line.cells import read_cells

            try:
                read_cells(line)
            except (ConfigError, ConfigErrors) as exc:
                found += problems_of(exc, path)
        return found + sim_problems(line.sim, path.parent, path, what="line")
    if not tables & {"station", "devices"}:
        if "parts" in tables:
            from catalog.parts import Catalog

            Catalog.load(path)            # a part catalog (trees/qc_parts.toml): its own errors, with lines
            return []
        if "objects" in tables:
            from algo.vision.shape_class import Catalog as ObjectCatalog

            ObjectCatalog.load(path)      # the sorting line's object classes (trees/sorting_objects.toml)
            return []
        raise SourceError(str(path), None, "not a station file (no [station] or [devices] table), a line file "
                                           "([line]) or a catalog ([parts] / [objects])")
    config, problems = read_station_config(path, registry)
    return [p for e in problems for p in problems_of(e, path)] + station_problems(config, registry) + \
        sim_problems(config.sim, config.directory, path)


def sim_problems(sim: SimSpec, directory: Path, path: Path, *, what: str = "station") -> list[Problem]:
    """The ``[sim]`` table as ``--sim`` reads it: its world is built (no device is)."""
    from cell.station.sim_check import sim_table_errors

    return [p for e in sim_table_errors(sim, directory, what=what) for p in problems_of(e, path)]


def station_problems(config: StationConfig, registry: NodeRegistry) -> list[Problem]:
    """A station's tree (with its device roles and initial blackboard), its [lifecycle] trees, and the
    tables its skills declare. The tree's problems, the [lifecycle] table's and the tables' are all
    reported; the daemon refuses any of them."""
    from cell.tree.document import load_document

    if not config.tree_path.is_file():
        return []                         # reported with the [station] table
    try:
        doc = load_document(config.tree_path)
    except _ERRORS as exc:
        return problems_of(exc, config.tree_path)   # no document: nothing else can be checked
    found = _built_tree_problems(config, doc, registry)
    found.extend(_table_problems(config, doc, registry))
    return list(dict.fromkeys(found))      # each acting tree's build repeats the file's pass-1 problems


def _built_tree_problems(config: StationConfig, doc: TreeDocument, registry: NodeRegistry) -> list[Problem]:
    from cell.daemon.acting_trees import read_acting_trees
    from cell.station.trees import build_station_tree
    from cell.tree.node import TreeContext

    found: list[Problem] = []
    from cell.station.device_types import declared_device_types

    roles = declared_device_types(config)   # each role's kind's interfaces: nothing built or connected
    try:
        build_station_tree(config, registry, TreeContext(clock=SimClock()), device_roles=roles, doc=doc)
    except _ERRORS as exc:
        found.extend(problems_of(exc, config.tree_path))
    try:
        acting = read_acting_trees(config, doc)
    except _ERRORS as exc:
        found.extend(problems_of(exc, config.path))
        acting = {}
    for tree_id in dict.fromkeys(acting.values()):
        # An acting tree shares the main tree's blackboard in the daemon, so what it reads may be written
        # by the main tree: its data flow is not checked alone (pass 1 has checked every definition).
        try:
            build_station_tree(config, registry, TreeContext(clock=SimClock()), device_roles=roles, doc=doc,
                               tree_id=tree_id, check_flow=False)
        except _ERRORS as exc:
            found.extend(problems_of(exc, config.tree_path))
    return found


def _table_problems(config: StationConfig, doc: TreeDocument, registry: NodeRegistry) -> list[Problem]:
    from cell.station.tables import check_tables

    found: list[Problem] = []
    try:
        problems = check_tables(config.tables, doc, registry)
    except _ERRORS as exc:
        return problems_of(exc, config.path)
    for problem in problems:
        found.extend(problems_of(problem, config.path))
    return found

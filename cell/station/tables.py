"""Station tables declared like ports: what a skill reads from its station file, parsed once and typed.

A skill names the tables it reads next to its ports (``TABLES = (POSES, MOTION)``), as BT.CPP's
``providedPorts()`` names its ports. A `Table` says where it lives in the station file (``[poses]``),
how it is parsed and checked (errors are ``PATH:LINE: error: KEY: MESSAGE``, `devices.params`), and, when
a node may name one of its entries in a port (``pose="pick"``), which names exist. So:

- the station parses every table its trees' skills declare once, when it is built (`StationTables`),
  and a skill reads the typed result with `station_table(node, TABLE)`; nothing is parsed mid-cycle;
- `cell validate` does the same parse, and checks every literal port value that names an entry
  (`EntryRef`) against the table, reporting the node's file and line, as it does for ports;
- the names a station file may use at its top level are the core's plus those of every declared table,
  so a new station table is one file: its `Table` next to the skill that reads it.

A table that is absent reads as an empty one (the skill's defaults), unless it is ``required``: then a
node that declares it is reported at its own line, since it cannot run without the table.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable, Iterator
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from devices.params import ConfigError, ConfigErrors, Params

if TYPE_CHECKING:
    from cell.errors import SourceError
    from cell.tree.document import TreeDocument
    from cell.tree.node import Node
    from cell.tree.registry import NodeRegistry
    from cell.tree.xmlfile import Element

T = TypeVar("T")

# Top-level tables the core itself reads (config, daemon, recording, scenario, line); the skills' own
# tables come from their `Table` declarations (`station_table_names`).
CORE_TABLES = {
    "station": "name, tree file, tick rate, description",
    "devices": "role -> { kind = ..., parameters }",
    "sim": "the simulated world: world = NAME, seed, world parameters",
    "blackboard": "initial root blackboard values",
    "lifecycle": "trees for PackML acting states",
    "alarms": "alarm classes and reactions",
    "records": "part record database",
    "recording": "rerun recording",
    "daemon": "control API and tick loop",
    "plant": "OPC UA (PackML) endpoint and MQTT broker of the plant",
    "modes": "operator commands each PackML unit mode allows",
    "production": "ideal cycle time and shifts (OEE)",
    "signals": "what each I/O signal does, for the operator page",
    "line": "stations that tick together",
    "zones": "collision zones shared with neighbours (the zone service)",
}


@dataclass(frozen=True)
class EntryRef:
    """A literal port value that names an entry of a station table: ``pose="pick"`` names ``[poses] pick``.

    A port type whose parse returns one (`skills.targets.POSE_REF`) gets its literals checked at load."""

    name: str
    table: str        # the top-level table, e.g. "poses"

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True, eq=False)
class Table(Generic[T]):
    """One station table as a skill reads it.

    `read(params, tables)` parses and checks ``[name]`` (an empty `Params` when the file has none) and
    returns the typed value; it raises `ConfigError` (file, line, key) for a bad value, and may read
    other tables through `tables` (storage slots name poses). Two skills may read the same top-level
    table differently (``[calibration]`` of a camera station and of the PCB station): each `Table` is
    its own declaration, compared by identity.
    """

    name: str
    read: Callable[[Params, StationTables], T]
    description: str
    required: bool = False
    # The names a node may give in a port (`EntryRef` with table == name); None: the table has none.
    entries: Callable[[T], Collection[str]] | None = None
    what: str = ""       # what an entry is called in messages ("pose", "joint position")

    def __repr__(self) -> str:
        return f"Table({self.name!r})"

    def missing_message(self) -> str:
        return f"the station has no [{self.name}] table ({self.description})"


@dataclass
class StationTables:
    """The declared tables of one station, each parsed once (its value or its error is kept)."""

    params: Params | None                  # the whole station file; None outside a station
    directory: Path = field(default_factory=Path.cwd)
    _values: dict[int, Any] = field(default_factory=dict)
    _errors: dict[int, ConfigError | ConfigErrors] = field(default_factory=dict)
    _reading: set[int] = field(default_factory=set)

    def present(self, table: Table[Any]) -> bool:
        return self.params is not None and table.name in self.params.data

    def get(self, table: Table[T]) -> T:
        """The parsed table; the same `ConfigError` again if it did not parse."""
        key = id(table)
        if key in self._values:
            value: T = self._values[key]
            return value
        if key in self._errors:
            raise self._errors[key]
        if key in self._reading:
            raise ConfigError(f"[{table.name}] reads itself through another table")
        if table.required and not self.present(table):
            raise ConfigError(table.missing_message(), path=self._path())
        self._reading.add(key)
        try:
            value = table.read(self._table_params(table.name), self)
        except (ConfigError, ConfigErrors) as exc:
            self._errors[key] = exc
            raise
        finally:
            self._reading.discard(key)
        self._values[key] = value
        return value

    def parse(self, tables: Iterable[Table[Any]]) -> list[ConfigError]:
        """Parse each of `tables` (those present, or with defaults when absent and not required); every
        problem, once."""
        problems: list[ConfigError] = []
        for table in tables:
            if table.required and not self.present(table):
                continue              # reported at the nodes that need it (`reference_problems`)
            try:
                self.get(table)
            except ConfigErrors as exc:
                problems.extend(exc.errors)
            except ConfigError as exc:
                problems.append(exc)
        unique: dict[str, ConfigError] = {}
        for problem in problems:
            unique.setdefault(problem.format(), problem)
        return list(unique.values())

    def _table_params(self, name: str) -> Params:
        if self.params is None:
            return Params({})
        return self.params.table(name, {})

    def _path(self) -> str | None:
        return str(self.params._path) if self.params is not None and self.params._path is not None else None


def station_table(node: Node, table: Table[T]) -> T:
    """The typed `table` of the station `node` runs in (parsed at build). Outside a station an optional
    table reads as empty (the skill's defaults); a required one is a `NodeError`."""
    from cell.tree.node import NodeError

    station = node.ctx.services.station
    tables = station.tables if station is not None else None
    if tables is None:
        if table.required:
            raise NodeError(node, f"this skill needs a station with a [{table.name}] table ({table.description})")
        tables = StationTables(None)
    try:
        return tables.get(table)
    except (ConfigError, ConfigErrors) as exc:
        raise NodeError(node, str(exc)) from None


# -- what a station's trees declare --------------------------------------------------------------------------
def node_tables(cls: type) -> tuple[Table[Any], ...]:
    """The tables a node class declares (``TABLES``; none for the built-in nodes)."""
    return tuple(getattr(cls, "TABLES", ()))


def _elements(doc: TreeDocument) -> Iterator[Element]:
    for tree in doc.trees.values():
        yield from tree.element.iter()


def declared_tables(doc: TreeDocument, registry: NodeRegistry) -> list[Table[Any]]:
    """Every table the nodes of `doc` (all its trees, so also the PackML acting trees) declare, once."""
    from cell.tree.builder import resolve_spec

    found: dict[int, Table[Any]] = {}
    for element in _elements(doc):
        _, spec, _ = resolve_spec(element, registry)
        if spec is not None:
            for table in node_tables(spec.cls):
                found.setdefault(id(table), table)
    return list(found.values())


def reference_problems(doc: TreeDocument, registry: NodeRegistry, tables: StationTables) -> list[SourceError]:
    """Nodes that need a table the station lacks, and literal port values naming an entry that is not in
    its table (``pose="pikc"``), each at the node's file and line."""
    from cell.errors import SourceError
    from cell.tree.builder import resolve_spec
    from cell.tree.ports import is_blackboard_pointer

    problems: list[SourceError] = []
    for element in _elements(doc):
        name, spec, _ = resolve_spec(element, registry)
        if spec is None:
            continue
        declared = node_tables(spec.cls)
        for table in declared:
            if table.required and not tables.present(table):
                problems.append(SourceError(element.source, element.line,
                                            f"{name} reads the station's [{table.name}] table ({table.description}), "
                                            "which the station file does not have"))
        for port in spec.ports.ports:
            raw = element.get(port.name)
            if raw is None or is_blackboard_pointer(raw.strip()):
                continue
            try:
                value = port.type.parse(raw)
            except (ValueError, TypeError):
                continue              # the tree's own checks report a literal that does not parse
            if not isinstance(value, EntryRef):
                continue
            problem = _entry_problem(value, declared, tables)
            if problem:
                problems.append(SourceError(element.source, element.line, f"{name} port '{port.name}': {problem}"))
    return problems


def _entry_problem(ref: EntryRef, declared: Iterable[Table[Any]], tables: StationTables) -> str | None:
    for table in declared:
        if table.name != ref.table or table.entries is None:
            continue
        try:
            names = table.entries(tables.get(table))
        except (ConfigError, ConfigErrors):
            return None           # the table's own error is reported; a name in it cannot be checked
        if ref.name in names:
            return None
        return (f"no {table.what or 'entry'} '{ref.name}' in the station's [{table.name}] "
                f"({', '.join(sorted(names)) or 'none'})")
    return None


def check_tables(tables: StationTables, doc: TreeDocument, registry: NodeRegistry) -> list[ConfigError | SourceError]:
    """Parse every table the nodes of `doc` declare (once, into `tables`) and check what the nodes name in
    them: every problem, each with its file and line (the station file's, or the tree's). The station's
    build and `cell validate` both call it, so a station that validates starts with every table its
    skills read already parsed."""
    problems: list[ConfigError | SourceError] = list(tables.parse(declared_tables(doc, registry)))
    problems.extend(reference_problems(doc, registry, tables))
    return problems


def raise_problems(problems: list[ConfigError | SourceError]) -> None:
    """Raise `check_tables`' problems together, as `SourceErrors` (one ``PATH:LINE: error:`` line each)."""
    from cell.errors import SourceError, SourceErrors

    if problems:
        raise SourceErrors([p if isinstance(p, SourceError) else SourceError(p.path or "<config>", p.line, p.message)
                            for p in problems])


def declared_table_names(registry: NodeRegistry) -> dict[str, str]:
    """The top-level tables the node types of `registry` declare, with what each is for."""
    names: dict[str, str] = {}
    for spec in registry.specs():
        for table in node_tables(spec.cls):
            names.setdefault(table.name, table.description)
    return names


@cache
def _default_names() -> dict[str, str]:
    from cell.tree.registry import NodeRegistry

    return declared_table_names(NodeRegistry.default())


def station_table_names(registry: NodeRegistry | None = None) -> dict[str, str]:
    """Every top-level table a station file may have, with what it is for: the core's and every table a
    registered skill declares (those of `registry`, default: the installed skill packages)."""
    declared = _default_names() if registry is None else declared_table_names(registry)
    return {**CORE_TABLES, **{k: v for k, v in declared.items() if k not in CORE_TABLES}}


__all__ = ["CORE_TABLES", "EntryRef", "StationTables", "Table", "check_tables", "declared_table_names",
           "declared_tables", "raise_problems", "reference_problems", "station_table", "station_table_names"]

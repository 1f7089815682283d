"""cell: a behaviour-tree sequencer for robot cells.

Layers, imports flowing one way: `devices` (interfaces, adapters, simulators) <- `cell.tree`,
`cell.clock`, `cell.station` (the core) <- `skills` <- the applications (`cell.cli`, `cell.daemon`,
`cell.scenario`), which fill the skill registry from the ``cell.skills`` entry-point group.
"""

__version__ = "0.1.0"

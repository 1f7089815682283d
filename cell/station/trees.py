"""How a station's tree is built: `build_station_tree`, the station's file on the core loader
(`cell.tree.loader.load_tree`) with its device roles and ``[blackboard]``. `Station.build_tree` (so also
the daemon's reload and acting trees, the scenario runner) and ``cell validate`` build through it."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from cell.station.config import StationConfig
from cell.tree.blackboard import Blackboard
from cell.tree.document import TreeDocument
from cell.tree.loader import load_tree
from cell.tree.node import TreeContext
from cell.tree.registry import NodeRegistry
from cell.tree.substitution import Rule
from cell.tree.tree import Tree


def build_station_tree(config: StationConfig, registry: NodeRegistry, context: TreeContext, *,
                       device_roles: Mapping[str, type | None] | None, initial: Mapping[str, Any] | None = None,
                       substitutions: Mapping[str, Rule] | None = None, tree_id: str | None = None,
                       root_scope: Blackboard | None = None, doc: TreeDocument | None = None,
                       check_flow: bool = True) -> Tree:
    """The station's main tree (or `tree_id`), checked against its device roles, with the station's
    ``[blackboard]`` under `initial` (a tree sharing `root_scope` gets no initial values of its own).
    Raises `SourceErrors` with every problem of the file, as ``PATH:LINE: error: ...``."""
    values = {**config.blackboard, **(initial or {})} if root_scope is None else {}
    return load_tree(doc if doc is not None else config.tree_path, registry, context, initial=values,
                     device_roles=device_roles, substitutions=substitutions, tree_id=tree_id,
                     root_scope=root_scope, check_flow=check_flow)

"""The node registry: every node type a tree file may name, with its ports.

BT.CPP's ``BehaviorTreeFactory``: built-ins are registered by `NodeRegistry.with_builtins()`, skill
packages through the ``cell.skills`` entry-point group (each entry is a callable taking the registry),
so a user's own package plugs in exactly like ours. Node classes carry their declarations
(``PORTS``, ``DEVICES``, ``KIND``); the registry never guesses them.
"""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib.metadata import entry_points

from cell.errors import CellError
from cell.tree.node import Node
from cell.tree.ports import Ports

KINDS = ("Action", "Condition", "Control", "Decorator", "SubTree")
SKILL_GROUP = "cell.skills"


@dataclass(frozen=True)
class NodeSpec:
    """A registered node type."""

    name: str
    cls: type[Node]
    kind: str
    ports: Ports
    description: str
    builtin: bool
    min_children: int
    max_children: int | None
    origin: str = ""             # the module or entry point that registered it


class NodeRegistry:
    def __init__(self) -> None:
        self._specs: dict[str, NodeSpec] = {}
        self.enums: dict[str, int] = {}

    @classmethod
    def with_builtins(cls) -> NodeRegistry:
        from cell.tree.builtins import register_builtins

        registry = cls()
        register_builtins(registry)
        return registry

    @classmethod
    def default(cls) -> NodeRegistry:
        """Built-ins plus every skill package installed in the ``cell.skills`` group."""
        registry = cls.with_builtins()
        registry.load_entry_points()
        return registry

    def register(self, node_cls: type[Node], name: str | None = None, *, builtin: bool = False,
                 origin: str = "") -> NodeSpec:
        if not (isinstance(node_cls, type) and issubclass(node_cls, Node)):
            raise TypeError(f"{node_cls!r} is not a cell.tree.node.Node subclass")
        name = name or node_cls.__name__
        if name in self._specs and self._specs[name].cls is not node_cls:
            raise CellError(f"node type '{name}' is registered twice ({self._specs[name].origin or '?'} and "
                            f"{origin or node_cls.__module__})")
        if node_cls.KIND in ("Action", "Condition") and node_cls.update is Node.update and \
                node_cls.tick_status is Node.tick_status:
            raise TypeError(f"{node_cls.__name__} must implement update() (py-trees' poll)")
        if node_cls.KIND not in KINDS:
            raise TypeError(f"{node_cls.__name__}.KIND must be one of {KINDS}")
        spec = NodeSpec(
            name=name, cls=node_cls, kind=node_cls.KIND,
            ports=Ports(tuple(node_cls.PORTS), tuple(node_cls.DEVICES)),
            description=_describe(node_cls), builtin=builtin,
            min_children=node_cls.MIN_CHILDREN, max_children=node_cls.MAX_CHILDREN,
            origin=origin or node_cls.__module__,
        )
        self._specs[name] = spec
        return spec

    def register_enum(self, values: dict[str, int]) -> None:
        """Enum names usable in scripts and Switch cases (BT.CPP ``registerScriptingEnums``)."""
        self.enums.update(values)

    def load_entry_points(self, group: str = SKILL_GROUP) -> None:
        for ep in sorted(entry_points(group=group), key=lambda e: e.name):
            try:
                register: Callable[[NodeRegistry], None] = ep.load()
                register(self)
            except CellError:
                raise
            except Exception as exc:
                raise CellError(f"skill package '{ep.name}' ({ep.value}) failed to register: "
                                f"{type(exc).__name__}: {exc}") from exc

    def get(self, name: str) -> NodeSpec | None:
        return self._specs.get(name)

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def specs(self) -> Iterable[NodeSpec]:
        return self._specs.values()

    def suggest(self, name: str) -> str:
        close = difflib.get_close_matches(name, list(self._specs), n=1, cutoff=0.7)
        return f" (did you mean '{close[0]}'?)" if close else ""


def _describe(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    first = doc.split("\n\n")[0]
    return " ".join(first.split())

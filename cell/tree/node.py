"""The node base classes: BehaviorTree.CPP's tick protocol on py-trees behaviours.

Every node of a loaded tree is a `py_trees.behaviour.Behaviour`. Skills keep py-trees' lifecycle:
``setup()`` once (connections; kept out of ``__init__`` so a tree can be built with no robot),
``initialise()`` on each activation, ``update()`` polls and never blocks, ``terminate(new_status)``
cancels what runs in the outside world. What BT.CPP adds, and py-trees lacks, lives here:

- `execute_tick()` is BT.CPP's ``TreeNode::executeTick``: pre-conditions (``_failureIf``,
  ``_successIf``, ``_skipIf``, ``_while``), the node's own tick, post-conditions (``_onSuccess``,
  ``_onFailure``, ``_post``), SKIPPED. It is a plain call, not py-trees' generator, which is why a
  loaded tree ticks faster than the same shape built from py-trees' composites.
- `halt_node()` is ``haltNode``: stop a RUNNING node (``terminate(INVALID)``) then run ``_onHalted``.
  ``terminate(INVALID)`` runs only for a node that was RUNNING (BT.CPP's ``onHalted``), never twice.
- Halt order: before an asynchronous leaf (``ASYNC = True``: it starts something in the outside
  world) is initialised, every reactive ancestor halts its *other* running branch, so the old
  action's ``terminate`` runs before the new action starts (the race of BT.CPP issue #1031) --
  unless the leaf finished in the tick it started the last time it ran (`instant`). Such a leaf
  (a lamp, a valve) supersedes nothing when it finishes again at once, so halting the running
  branch for it would restart that branch on every tick (a livelock); when it does supersede
  (RUNNING, or the reactive node's stopping status) the parent halts the running branch right
  after it, as BT.CPP does. docs/tree-format.md states the rule.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from py_trees.behaviour import Behaviour

from cell.services import Services
from cell.tree.ports import STR, DevicePort, Port
from cell.tree.script_errors import ScriptError
from cell.tree.status import FAILURE, IDLE, RUNNING, SKIPPED, SUCCESS, Status, TickResult
from devices.base import Clock

if TYPE_CHECKING:
    from cell.tree.blackboard import Blackboard
    from cell.tree.script import Script


class NodeError(Exception):
    """An error while ticking a node (BT.CPP's ``NodeExecutionError``): the tree stops with it."""

    def __init__(self, node: Node | None, message: str) -> None:
        self.node = node
        self.message = message
        where = f"{node.path} ({node.registration_id}" + (f", {node.source}:{node.line})" if node.line
                                                          else ")") if node is not None else ""
        super().__init__(f"{where}: {message}" if where else message)


class PortError(NodeError):
    """An input that cannot be read: no value on the blackboard, or one that does not convert."""


@dataclass
class TreeContext:
    """What a tree's nodes share: the station clock, the devices by role, the station's `Services`
    (typed: ``ctx.services.records``, ``.alarms``, ``.station`` ...; all None outside a station)."""

    clock: Clock
    devices: Mapping[str, Any] = field(default_factory=dict)
    services: Services = field(default_factory=Services)
    enums: dict[str, int] = field(default_factory=dict)


class Binding:
    """How one port of one node instance reaches its value: a literal, or a blackboard key."""

    __slots__ = ("is_literal", "key", "literal", "owner", "owner_key", "port", "scope")

    def __init__(self, port: Port, scope: Blackboard, *, literal: Any = None, key: str | None = None) -> None:
        self.port = port
        self.scope = scope
        self.is_literal = key is None
        self.literal = literal
        self.key = key
        self.owner: Blackboard | None = None
        self.owner_key = ""
        if key is not None:
            self.owner, self.owner_key = scope.resolve(key)

    def read(self, node: Node) -> Any:
        if self.is_literal:
            return self.literal
        owner = self.owner
        assert owner is not None
        try:
            value = owner.values[self.owner_key]
        except KeyError:
            raise PortError(node, f"input port '{self.port.name}': blackboard entry '{self.key}' "
                                  "has no value") from None
        ptype = self.port.type
        if not ptype.strong:
            return value
        try:
            if isinstance(value, str):
                return value if ptype is STR else ptype.parse(value)
            return ptype.coerce(value)
        except (TypeError, ValueError) as exc:
            raise PortError(node, f"input port '{self.port.name}' ({ptype.name}) from '{self.key}': "
                                  f"{exc}") from None

    def available(self) -> bool:
        if self.is_literal:
            return True
        assert self.owner is not None
        return self.owner_key in self.owner.values

    def write(self, value: Any) -> None:
        assert self.key is not None
        self.scope.set(self.key, value)


class Conditions:
    """A node's pre/post-condition scripts (BT.CPP ``PreCond`` / ``PostCond``), compiled at load."""

    __slots__ = ("failure_if", "on_failure", "on_halted", "on_success", "post", "skip_if", "success_if",
                 "while_")

    ATTRIBUTES: ClassVar[dict[str, str]] = {
        "_failureIf": "failure_if", "_successIf": "success_if", "_skipIf": "skip_if", "_while": "while_",
        "_onSuccess": "on_success", "_onFailure": "on_failure", "_onHalted": "on_halted", "_post": "post",
    }

    def __init__(self) -> None:
        self.failure_if: Script | None = None
        self.success_if: Script | None = None
        self.skip_if: Script | None = None
        self.while_: Script | None = None
        self.on_success: Script | None = None
        self.on_failure: Script | None = None
        self.on_halted: Script | None = None
        self.post: Script | None = None


class Node(Behaviour):
    """Base of every node in a loaded tree. Subclasses set the class attributes below."""

    KIND: ClassVar[str] = "Action"                 # Action | Condition | Control | Decorator | SubTree
    PORTS: ClassVar[tuple[Port, ...]] = ()
    DEVICES: ClassVar[tuple[DevicePort, ...]] = ()
    ASYNC: ClassVar[bool] = False                  # starts something outside the tree; may return RUNNING
    MIN_CHILDREN: ClassVar[int] = 0
    MAX_CHILDREN: ClassVar[int | None] = 0
    # Per-instance flags, set on the instance only when they change (rare), so a node's attributes stay
    # few enough for CPython's fast attribute access (its shared-key instance dicts hold at most 30 names).
    # An asynchronous leaf whose last start finished in that same tick: it does not halt a reactive
    # ancestor's running branch before it starts again (see the module docstring).
    instant: bool = False
    # Children all skipped after this node had started: it is IDLE, but what halting it does
    # (``_onHalted``, TryCatch's catch) waits for its parent to reset it, as in BT.CPP.
    halt_pending: bool = False

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.registration_id = type(self).__name__
        self.path = name
        self.uid = 0
        self.source = ""
        self.line = 0
        self.ctx: TreeContext = _NO_CONTEXT
        self.scope: Blackboard | None = None
        self.inputs: dict[str, Binding] = {}
        self.outputs: dict[str, Binding] = {}
        self.conditions: Conditions | None = None
        self.device: dict[str, Any] = {}
        self.attributes: dict[str, str] = {}
        self.on_status: Callable[[Node, Status], None] | None = None

    # -- ports ------------------------------------------------------------------------------------
    def get_input(self, name: str) -> Any:
        """The value of input port `name` (converted to its type); `PortError` when it has none."""
        binding = self.inputs.get(name)
        if binding is None:
            raise PortError(self, f"input port '{name}' is not set and has no default")
        return binding.read(self)

    def has_input(self, name: str) -> bool:
        binding = self.inputs.get(name)
        return binding is not None and binding.available()

    def set_output(self, name: str, value: Any) -> bool:
        """Write output port `name`; False (and nothing written) when the port is not connected."""
        binding = self.outputs.get(name)
        if binding is None:
            return False
        binding.write(value)
        return True

    @property
    def clock(self) -> Clock:
        return self.ctx.clock

    def update(self) -> Status:
        """py-trees' poll of a leaf; controls and decorators use `tick_status` instead."""
        raise NotImplementedError(f"{type(self).__name__} implements neither update() nor tick_status()")

    # -- BT.CPP's tick protocol ----------------------------------------------------------------------
    def execute_tick(self) -> TickResult:
        cond = self.conditions
        try:
            if cond is None:
                result = self.tick_status()
            else:
                result = self._tick_with_conditions(cond)
        except ScriptError as exc:
            # A script that fails while running (a Script's code, a _skipIf, a condition) stops the tree
            # with this node named, like any other node error; a child's failure arrives already wrapped.
            raise NodeError(self, f"script error: {exc}") from exc
        if result is SKIPPED:
            # "Preserve the IDLE state if skipped": a control whose children were all skipped marked
            # itself RUNNING during the tick; BT.CPP leaves it so, we put it (and anything under it) back
            # to IDLE, so no node reads RUNNING while nothing runs.
            if self.status is not IDLE:
                self._skipped_after_start()
        elif result is not self.status:
            self._set_status(result)
        return result

    def tick_status(self) -> TickResult:
        """The node's own tick (BT.CPP ``tick()``). Leaves: py-trees' initialise/update/terminate."""
        try:
            starting = self.status is not RUNNING
            if starting:
                if self.ASYNC and not self.instant:
                    _halt_other_branches(self)
                self.initialise()
            status = self.update()
            if starting:
                self.instant = status is not RUNNING
            if status is not RUNNING:
                if status is not SUCCESS and status is not FAILURE:
                    raise NodeError(self, f"update() returned {status!r}; a leaf returns SUCCESS, FAILURE or RUNNING")
                self.terminate(status)
        except NodeError:
            raise
        except Exception as exc:
            # A skill's bug (in initialise, update or terminate) stops the tree with the node named, and
            # the station turns it into an alarm; it never escapes as a bare traceback.
            raise NodeError(self, f"{type(exc).__name__}: {exc}") from exc
        return status

    def _tick_with_conditions(self, cond: Conditions) -> TickResult:
        scope = self.scope
        assert scope is not None
        result: TickResult | None = None
        if self.status is IDLE:
            if cond.failure_if is not None and cond.failure_if.run_bool(scope):
                result = FAILURE
            elif cond.success_if is not None and cond.success_if.run_bool(scope):
                result = SUCCESS
            elif (cond.skip_if is not None and cond.skip_if.run_bool(scope)) or (
                    cond.while_ is not None and not cond.while_.run_bool(scope)):
                result = SKIPPED
        elif self.status is RUNNING and cond.while_ is not None and not cond.while_.run_bool(scope):
            self.halt_node()
            result = SKIPPED
        if result is None:
            result = self.tick_status()
        if result is SUCCESS:
            if cond.on_success is not None:
                cond.on_success.run(scope)
            if cond.post is not None:
                cond.post.run(scope)
        elif result is FAILURE:
            if cond.on_failure is not None:
                cond.on_failure.run(scope)
            if cond.post is not None:
                cond.post.run(scope)
        return result

    def halt_node(self) -> None:
        """Stop this RUNNING node and its running descendants, then run its ``_onHalted`` script."""
        self.halt()
        self.run_on_halted()

    def run_on_halted(self) -> None:
        cond = self.conditions
        if cond is not None and cond.on_halted is not None:
            assert self.scope is not None
            cond.on_halted.run(self.scope)

    def halt_effects(self) -> None:
        """What halting a started node does besides stopping it: ``_onHalted`` (TryCatch adds its catch).
        Run later for a node whose children were all skipped (see `_skipped_after_start`)."""
        self.run_on_halted()

    def has_halt_effects(self) -> bool:
        cond = self.conditions
        return cond is not None and cond.on_halted is not None

    def _skipped_after_start(self) -> None:
        """Back to IDLE now, state and children reset; the halt's effects when the parent resets this node.

        BT.CPP leaves such a node RUNNING, so its parent's later reset halts it: ``_onHalted`` runs then, and
        TryCatch's ``catch_on_halt`` catch runs after what the parent ticked in between (issue 16 §4).
        """
        self.reset_status()
        self.halt()   # with the status IDLE already, this resets state only: no catch, no terminate
        if self.has_halt_effects():
            self.halt_pending = True
            # Ticked again before the reset, BT.CPP's node goes on and is not halted: the next tick clears
            # the pending halt. An instance attribute shadows execute_tick for that one call, so the
            # ordinary tick path pays nothing for this rare case.
            self.__dict__["execute_tick"] = self._ticked_again
            parent = self.parent
            if isinstance(parent, ControlNode | DecoratorNode):
                parent.child_halts_pending = True

    def _ticked_again(self) -> TickResult:
        self._drop_pending_halt()
        return self.execute_tick()

    def _drop_pending_halt(self) -> None:
        self.halt_pending = False
        self.__dict__.pop("execute_tick", None)

    def run_pending_halt(self) -> None:
        """The halt effects an all-skipped tick left for the parent's reset (`_skipped_after_start`)."""
        if self.halt_pending:
            self._drop_pending_halt()
            self.halt_effects()

    def halt(self) -> None:
        """BT.CPP ``halt()``: a leaf cancels its work through py-trees' ``terminate(INVALID)``.

        A `terminate` that raises must not stop the halt of the rest of the tree (the next node may be the
        one switching the hot air off): the error becomes an alarm and halting goes on.
        """
        if self.status is RUNNING:
            try:
                self.terminate(IDLE)
            except Exception as exc:
                alarms = self.ctx.services.alarms
                if alarms is not None:
                    alarms.raise_alarm(self.path, f"terminate raised {type(exc).__name__}: {exc}",
                                       code="halt_failed", alarm_class="abort")
        self.reset_status()

    def reset_status(self) -> None:
        if self.status is not IDLE:
            self._set_status(IDLE)

    def _set_status(self, status: Status) -> None:
        self.status = status
        hook = self.on_status
        if hook is not None:
            hook(self, status)

    # -- py-trees compatibility -----------------------------------------------------------------------
    def tick(self) -> Iterator[Behaviour]:
        """py-trees' generator protocol, for code that drives behaviours with ``tick()``."""
        self.execute_tick()
        yield self

    def tick_once(self) -> None:
        self.execute_tick()

    def stop(self, new_status: Status = IDLE) -> None:
        if new_status is IDLE:
            if self.status is RUNNING:
                self.halt_node()
            else:
                self.reset_status()
        else:
            self.terminate(new_status)
            self._set_status(new_status)

    def __repr__(self) -> str:
        return f"<{self.registration_id} {self.path!r} {self.status.name}>"


class _NoClock:
    simulated = True

    def now(self) -> float:
        raise NodeError(None, "this node was built without a clock")


_NO_CONTEXT = TreeContext(clock=_NoClock())


class Action(Node):
    """A leaf that acts. Skills subclass this (or `Condition`) and implement py-trees' lifecycle."""

    KIND = "Action"


class Condition(Node):
    """A leaf that only checks, never RUNNING, never changes the outside world."""

    KIND = "Condition"


class ControlNode(Node):
    """A node with one or more children (BT.CPP ``ControlNode``)."""

    KIND = "Control"
    MIN_CHILDREN = 1
    MAX_CHILDREN: ClassVar[int | None] = None
    REACTIVE: ClassVar[bool] = False

    child_halts_pending: bool = False     # a child's halt waits for this node's reset (see Node.halt_pending)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.running_child: int = -1

    def add_child(self, child: Behaviour) -> None:
        child.parent = self
        self.children.append(child)

    def tick_status(self) -> TickResult:
        raise NotImplementedError

    def halt(self) -> None:
        self.reset_children()
        self.reset_status()

    def reset_children(self) -> None:
        if self.child_halts_pending:
            self.run_pending_halts(None)
        for child in self.children:
            if child.status is RUNNING:
                child.halt_node()  # type: ignore[attr-defined]
            child.reset_status()  # type: ignore[attr-defined]

    def halt_child(self, index: int) -> None:
        if self.child_halts_pending:
            self.run_pending_halts(index)
        child = self.children[index]
        if child.status is RUNNING:
            child.halt_node()  # type: ignore[attr-defined]
        child.reset_status()  # type: ignore[attr-defined]

    def run_pending_halts(self, only: int | None) -> None:
        """The halt effects of children left IDLE by an all-skipped tick (`Node._skipped_after_start`)."""
        pending = False
        for index, child in enumerate(self.children):
            if child.halt_pending:  # type: ignore[attr-defined]
                if only is None or index == only:
                    child.run_pending_halt()  # type: ignore[attr-defined]
                else:
                    pending = True
        self.child_halts_pending = pending

    def halt_children(self, first: int = 0) -> None:
        for i in range(first, len(self.children)):
            self.halt_child(i)


class DecoratorNode(Node):
    """A node with exactly one child (BT.CPP ``DecoratorNode``)."""

    KIND = "Decorator"
    MIN_CHILDREN = 1
    MAX_CHILDREN = 1

    @property
    def child(self) -> Node:
        return self.children[0]  # type: ignore[return-value]

    child_halts_pending: bool = False

    def add_child(self, child: Behaviour) -> None:
        if self.children:
            raise ValueError(f"decorator {self.name} already has a child")
        child.parent = self
        self.children.append(child)
        self.decorated = child

    def execute_tick(self) -> TickResult:
        result = Node.execute_tick(self)
        child = self.children[0]
        if child.status is SUCCESS or child.status is FAILURE:
            child.reset_status()  # type: ignore[attr-defined]
        return result

    def tick_status(self) -> TickResult:
        raise NotImplementedError

    def halt(self) -> None:
        self.reset_child()
        self.reset_status()

    def reset_child(self) -> None:
        child: Node = self.children[0]  # type: ignore[assignment]
        if self.child_halts_pending:
            self.child_halts_pending = False
            child.run_pending_halt()
        if child.status is RUNNING:
            child.halt_node()
        child.reset_status()


def _halt_other_branches(node: Node) -> None:
    """Before `node` starts: each reactive ancestor halts its running child in another branch.

    Only a reactive ancestor's *later* child can be running while an earlier one is ticked, so this
    is the halt of a branch the starting action may supersede (BT.CPP issue #1031).
    """
    child: Behaviour = node
    parent = node.parent
    while parent is not None:
        if isinstance(parent, ControlNode) and parent.REACTIVE and parent.running_child >= 0:
            running = parent.running_child
            if parent.children[running] is not child:
                parent.running_child = -1
                parent.halt_child(running)
        child = parent
        parent = parent.parent

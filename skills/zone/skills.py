"""The collision-zone skills: `InZone` around a visit, `RequestZone` / `ReleaseZone` apart, `ZoneHeld`.

`InZone` is the one to use: it reserves the zone, ticks its child (the moves into the zone, the work
there and the move out) only while the zone is ours, and always gives the zone back: on success, on
failure, and when it is halted (a reactive parent, a Timeout, or the whole tree halted by Stop or
Abort). The robot is commanded into the zone only at a tick where the zone is GRANTED and the grant
bit still reads true (`ZoneRequester.may_enter`); a grant lost while inside halts the child (its
motion skill stops the robot) and fails with the reason. A halt while the robot may be in the zone
keeps the zone held until the robot has left it and come to rest (the station's zone service watches
the tool leave the zone's box), so the neighbour never enters while our robot may still be there.

`RobotInZone` tells a Stopping or Holding tree whether the robot must be brought out first.

`RequestZone` and `ReleaseZone` split the same steps for trees that need them apart (reserve before
a long approach, release after a move that is not a child); between the two, guard the moves with
`ZoneHeld` in a ReactiveSequence. `ReleaseZone` also resets a zone left in FAULT once the robot is out.

The zone's bits, robot, box and timeouts come from the station's ``[zones]`` table
(`skills.zone.config`); the machines live in the ``zones`` station service (`skills.zone.service`).
"""

from __future__ import annotations

import enum
from typing import Any

from cell.tree.node import DecoratorNode, NodeError
from cell.tree.ports import BOOL, STR, InputPort
from cell.tree.skill import ConditionSkill, Skill, SkillBase
from cell.tree.status import FAILURE, IDLE, RUNNING, SKIPPED, SUCCESS, Status, TickResult
from skills.zone.protocol import ZoneRequester, ZoneState
from skills.zone.service import ZoneService, ZoneSide, zone_service

_ZONE = InputPort("zone", STR, description="the zone's name in the station's [zones] table")


class _Phase(enum.Enum):
    START = "start"        # nothing reserved yet (or waiting for the last visit's release to finish)
    WAITING = "waiting"    # REQ is up, waiting for a standing grant
    INSIDE = "inside"      # entered() called: the child runs


class _ZoneUser:
    """What the zone skills share: finding their zone side, and the checks before a request."""

    zones: ZoneService | None = None

    def _setup_zone(self, node: SkillBase) -> None:
        self.zones = zone_service(node)
        binding = node.inputs.get("zone")
        if binding is not None and binding.is_literal:
            try:
                self.zones.side(binding.literal).need_requester()
            except KeyError as exc:
                raise NodeError(node, str(exc.args[0])) from None

    def _side(self, node: SkillBase) -> tuple[ZoneSide, ZoneRequester]:
        if self.zones is None:
            self._setup_zone(node)
        assert self.zones is not None
        try:
            side = self.zones.side(node.get_input("zone"))
            return side, side.need_requester()
        except KeyError as exc:
            raise NodeError(node, str(exc.args[0])) from None

    @staticmethod
    def _not_ready(node: SkillBase, side: ZoneSide, req: ZoneRequester) -> str | None:
        """Why no request can be made now ('' to wait a tick, None to go ahead)."""
        if side.holder not in (None, node.path):
            return f"zone {side.name} is reserved by {side.holder}"
        if side.exit_pending or not req.robot_clear:
            return (f"the robot is still in zone {side.name} from an earlier visit: move it out first (the zone "
                    "stays reserved until then)")
        state = req.state
        if state is ZoneState.FAULT:
            return f"zone {side.name} is in FAULT: {req.fault_reason} (ReleaseZone resets it once the robot is out)"
        if state is ZoneState.LEAVING:
            return ""   # the last visit's release is finishing (bounded by release_timeout_s)
        if state is not ZoneState.FREE:
            return f"zone {side.name} is already {state.name} (reserved outside this node)"
        return None


class InZone(_ZoneUser, SkillBase, DecoratorNode):
    """Reserve the collision zone `zone`, run the child (the whole visit: in, work, out) while it is ours,
    then give it back. FAILURE with the reason when no grant comes in time, when the grant is lost while
    inside (the child is halted: the robot stops), or when the child ends with the robot still in the
    zone. Halted (Stop, Abort, a reactive parent): the child is halted first, then the zone is released,
    at once with the robot out, else once the robot has left the zone."""

    PORTS = (_ZONE,)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.phase = _Phase.START

    def setup(self, **kwargs: Any) -> None:
        self._setup_zone(self)

    def tick_status(self) -> TickResult:
        side, req = self._side(self)
        if self.status is not RUNNING:
            self.phase = _Phase.START
            self.failure_reason = ""
            self._set_status(RUNNING)
        if self.phase is _Phase.START:
            problem = self._not_ready(self, side, req)
            if problem == "":
                return RUNNING
            if problem is not None:
                return self.fail(problem)
            req.request()
            side.holder = self.path
            self.phase = _Phase.WAITING
        if self.phase is _Phase.WAITING:
            if req.state is ZoneState.FAULT:
                side.holder = None
                self.phase = _Phase.START
                return self.fail(f"zone {side.name}: {req.fault_reason}")
            if req.state is not ZoneState.GRANTED or not req.may_enter():
                return RUNNING
            req.entered()   # right before the child commands the move in, at this tick
            self.phase = _Phase.INSIDE
            self.log(f"zone {side.name} granted: entering")
        if req.state is not ZoneState.INSIDE or not req.may_enter():
            reason = req.fault_reason or f"the grant from {side.spec.peer} is no longer standing"
            self._end_visit(side)
            return self.fail(f"zone {side.name}: {reason}; the visit was stopped")
        result = self.child.execute_tick()
        if result is RUNNING:
            return RUNNING
        out = self._end_visit(side)
        if result is SUCCESS and not out:
            return self.fail(f"the visit ended with the robot still in zone {side.name} (or not yet at rest); "
                             "it stays reserved until the robot has left")
        if result is FAILURE:
            self.failure_reason = getattr(self.child, "failure_reason", "") or "the visit failed"
        elif result is SKIPPED:
            self.reset_status()   # BT.CPP: a skipped node stays IDLE and tells its parent SKIPPED
        return result

    def _end_visit(self, side: ZoneSide) -> bool:
        """Halt the child if it runs (the robot stops), then give the zone back; True if the robot was out."""
        self.reset_child()
        self.phase = _Phase.START
        out = side.finish_visit()
        if not out:
            self.log(f"zone {side.name}: released once the robot has left it")
        return out

    def halt(self) -> None:
        if self.phase is not _Phase.START:
            side, _ = self._side(self)
            self._end_visit(side)
            self.log(f"halted: zone {side.name} given back")
        else:
            self.reset_child()
        self.reset_status()


class RequestZone(_ZoneUser, Skill):
    """Reserve the collision zone `zone` and wait for a standing grant; SUCCESS means "enter now": the
    zone counts as entered from this tick, so the next node should be the move in. FAILURE with the reason
    when no grant comes in time. Halted while waiting: the request is withdrawn. Give the zone back with
    `ReleaseZone`, and guard the moves between with `ZoneHeld`."""

    PORTS = (_ZONE,)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.requested = False

    def setup(self, **kwargs: Any) -> None:
        self._setup_zone(self)

    def initialise(self) -> None:
        super().initialise()
        self.requested = False

    def update(self) -> Status:
        side, req = self._side(self)
        if not self.requested:
            problem = self._not_ready(self, side, req)
            if problem == "":
                return RUNNING
            if problem is not None:
                return self.fail(problem)
            req.request()
            side.holder = self.path
            self.requested = True
        if req.state is ZoneState.FAULT:
            side.holder = None
            self.requested = False
            return self.fail(f"zone {side.name}: {req.fault_reason}")
        if req.state is ZoneState.GRANTED and req.may_enter():
            req.entered()
            self.requested = False
            return SUCCESS
        return RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status is IDLE and self.requested:
            side, _ = self._side(self)
            side.finish_visit()
            self.requested = False
            self.log(f"halted: request for zone {side.name} withdrawn")


class ReleaseZone(_ZoneUser, Skill):
    """Give the collision zone `zone` back (after `RequestZone`, or after a fault): with the robot out of
    the zone it is released at once, and with `wait` SUCCESS comes once the peer has taken its grant
    back. From FAULT with the robot out it is reset. With the robot still in the zone: FAILURE, and the
    zone stays reserved until the robot has left it (the station releases it then)."""

    PORTS = (_ZONE, InputPort("wait", BOOL, True, "wait until the zone is FREE again (the peer's grant fell)"))
    ASYNC = False   # it only lowers our own request

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.problem: str | None = None

    def setup(self, **kwargs: Any) -> None:
        self._setup_zone(self)

    def initialise(self) -> None:
        super().initialise()
        self.problem = None
        side, req = self._side(self)
        if not side.finish_visit():
            self.problem = (f"the robot is still in zone {side.name} (or not yet at rest): move it out first (the "
                            "zone stays reserved until it has left)")
            return
        if req.state is ZoneState.FAULT:
            self.log(f"zone {side.name}: reset after '{req.fault_reason}'")
            req.reset()

    def update(self) -> Status:
        if self.problem is not None:
            return self.fail(self.problem)
        side, req = self._side(self)
        if req.state is ZoneState.FREE or not self.get_input("wait"):
            return SUCCESS
        if req.state is ZoneState.FAULT:
            return self.fail(f"zone {side.name}: {req.fault_reason}")
        return RUNNING


class ZoneHeld(_ZoneUser, ConditionSkill):
    """SUCCESS while the zone `zone` is ours and its grant still stands at this tick (GRANTED or INSIDE,
    grant and the peer's clear bit true); the guard of moves between `RequestZone` and `ReleaseZone`."""

    PORTS = (_ZONE,)

    def setup(self, **kwargs: Any) -> None:
        self._setup_zone(self)

    def update(self) -> Status:
        _, req = self._side(self)
        return SUCCESS if req.may_enter() else FAILURE


class RobotInZone(_ZoneUser, ConditionSkill):
    """SUCCESS while the robot's tool is inside the zone `zone`'s box (the world as the zone's exit watch
    sees it), whoever holds the zone; for a Stopping or Holding tree that brings a stopped robot out
    (``Fallback``: not in the zone, or move it out)."""

    PORTS = (_ZONE,)

    def setup(self, **kwargs: Any) -> None:
        self._setup_zone(self)
        binding = self.inputs.get("zone")
        if self.zones is not None and binding is not None and binding.is_literal:
            side = self.zones.side(binding.literal)
            if side.robot is None or side.spec.box is None:
                raise NodeError(self, f"zone {side.name} has no robot and box here: this station never enters it")

    def update(self) -> Status:
        side, _ = self._side(self)
        return SUCCESS if side.robot_in_zone() else FAILURE


def register(registry: Any) -> None:
    for cls in (InZone, RequestZone, ReleaseZone, ZoneHeld, RobotInZone):
        registry.register(cls, origin="skills.zone")

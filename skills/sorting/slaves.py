"""Skills that command the slave arms over their Modbus RTU bus: TellSlave, WaitSlaveDone, WaitSlaveObject.

Paper 002, section V: "The type of object and robot's joint angles are sent by the master to robots
on the Modbus network": joint angles with function 16 (three holding registers from address 1,
degrees x 100), the type with function 06 (register 4, a character). The bus adapter
(`devices.modbus.master`, kind ``modbus_slave_arms``) does the framing; these skills decide what to
send and wait for it. The joint angles come from a pose in the slave's own frame (``[job.slave_poses]``,
`devices.sorting.layout`) through the arms' inverse kinematics (`devices.sorting.kinematics`), so
the tree names places (``pick``, ``bin_S``), not numbers.

Every wait is bounded by its ``timeout_ms``; a fault of the unit (no answer, CRC error, exception
response) is an alarm of class ``hold`` naming the unit and the function code, and the skill fails.
With the bus's ``fault_scope = "unit"`` only that slave's tree is held; the other slaves keep working.
While the bus as a whole is fine (it reports no fault of its own) the alarm says it is that unit's
(data ``fault_scope = "unit"``, ``unit = NAME``), and the daemon's alarm policy gives it the station's
``unit_fault`` class (``info`` by default) instead of holding the whole station
(`cell.daemon.alarm_policy`). A fault that holds every slave (``fault_scope = "bus"``, or no unit
answering) stays a ``hold`` of the station.
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

from algo.geometry import Pose
from cell.tree.node import NodeError
from cell.tree.ports import BOOL, FLOAT, FLOATS, INT, STR, DevicePort, InputPort, OutputPort
from cell.tree.skill import Skill
from cell.tree.status import RUNNING, SUCCESS, Status
from devices.base import DeviceFault, OpStatus
from devices.modbus.slave_arm import BusExchange, SlaveArm
from devices.sorting.kinematics import ParallelArmKinematics, ReachError
from devices.sorting.layout import LineLayout
from skills.sorting.station import LINE_LAYOUT, line_layout
from skills.targets import POSE_REF, NamedTarget

_HOLD = "hold"


@runtime_checkable
class SlaveBus(Protocol):
    """A bus of slave arm controllers (`devices.modbus.master.SlaveArmBus`): one `SlaveArm` per unit name."""

    def arm(self, name: str) -> SlaveArm: ...

    def fault(self) -> DeviceFault | None: ...


_BUS = DevicePort("bus", SlaveBus, "the slave arms' Modbus RTU bus", default_role="slave_bus")


class _SlaveSkill(Skill):
    """What the slave skills share: the unit, its standing fault as an alarm, a bounded deadline."""

    DEVICES = (_BUS,)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.problem: str | None = None
        self.deadline = 0.0

    def setup(self, **kwargs: Any) -> None:
        timeout = self.inputs.get("timeout_ms")
        if timeout is not None and timeout.is_literal and not self.get_input("timeout_ms") > 0:
            raise NodeError(self, "timeout_ms must be positive: every wait on a slave is bounded")
        slave = self.inputs.get("slave")
        if "bus" in self.device and slave is not None and slave.is_literal:
            try:
                self.dev("bus").arm(self.get_input("slave"))
            except KeyError as exc:
                raise NodeError(self, str(exc.args[0])) from None

    def slave_arm(self) -> SlaveArm | None:
        """The unit, or None with `problem` set (unknown name, standing fault: alarm raised)."""
        try:
            arm: SlaveArm = self.dev("bus").arm(self.get_input("slave"))
        except KeyError as exc:
            self.problem = str(exc.args[0])
            return None
        return arm

    def start_deadline(self) -> None:
        timeout = self.get_input("timeout_ms")
        if not timeout > 0:
            self.problem = f"timeout_ms must be positive, got {timeout}"
        self.deadline = self.clock.now() + timeout / 1000.0

    def timed_out(self) -> bool:
        return self.clock.now() > self.deadline

    def unit_fault(self, fault: DeviceFault) -> Status:
        """An alarm on the slave (its tree holds its conveyor), then FAILURE. The alarm is the unit's own
        while the bus still serves the other units."""
        scope: dict[str, str] = {}
        if self.dev("bus").fault() is None:
            scope = {"fault_scope": "unit", "unit": str(self.get_input("slave"))}
        self.raise_alarm(fault.device, fault.reason, code=fault.code, alarm_class=_HOLD, **scope)
        return self.fail(f"{fault.device}: {fault.reason}")

    def overdue(self, arm: SlaveArm, reason: str) -> Status:
        """A bounded wait ran out: an alarm on the slave (its line is held), then FAILURE."""
        source = getattr(arm, "device_name", arm.name)
        return self.unit_fault(DeviceFault(source, reason, code="timeout"))


class TellSlave(_SlaveSkill):
    """Send a slave its joint angles (FC16) and/or the object type (FC06), then wait for the acknowledgements.

    The angles come from `pose` (a name in ``[job.slave_poses]`` or ``x;y;z`` in the slave's frame; `dz_mm`
    is added to its height, e.g. the object's height above the belt) through the arms' inverse kinematics,
    or directly from `angles` (degrees). The angles go first; the type only once they are acknowledged.
    A slave that is in fault or does not acknowledge within `timeout_ms` fails the skill with an alarm
    naming the unit and the function."""

    TABLES = (LINE_LAYOUT,)
    PORTS = (
        InputPort("slave", STR, description="the slave's unit name on the bus (conveyor_1, ...)"),
        InputPort("pose", POSE_REF, None, "where the slave's cup goes: a name in [job.slave_poses] or x;y;z "
                                          "(mm, the slave's frame)"),
        InputPort("dz_mm", FLOAT, 0.0, "added to the pose's height (the object's height above the belt)"),
        InputPort("angles", FLOATS, [], "joint angles in degrees, instead of a pose"),
        InputPort("type", STR, "", "the object type to send, one character (FC06); empty: none"),
        InputPort("timeout_ms", INT, 2000, "time allowed for each acknowledgement"),
        OutputPort("sent_deg", FLOATS, None, "the joint angles sent (deg)"),
    )

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.steps: list[Any] = []
        self.current: OpStatus[BusExchange] | None = None
        self.layout: LineLayout | None = None
        self.kinematics = ParallelArmKinematics()

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.layout = line_layout(self)
        self.kinematics = ParallelArmKinematics(self.layout.arm)
        pose = self.inputs.get("pose")
        if pose is not None and pose.is_literal and isinstance(pose.literal, NamedTarget):
            try:
                self.layout.slave_pose(pose.literal.name)
            except KeyError as exc:
                raise NodeError(self, str(exc.args[0])) from None

    def angles_deg(self) -> list[float] | None:
        """The joint angles to send (deg), None for none; `ValueError` says why they cannot be had."""
        ref = self.get_input("pose")
        given = self.get_input("angles")
        if ref is not None and given:
            raise ValueError("give either pose or angles, not both")
        if given:
            if len(given) != self.kinematics.joint_count:
                raise ValueError(f"angles: expected {self.kinematics.joint_count} joint angles, got {len(given)}")
            return [float(a) for a in given]
        if ref is None:
            return None
        assert self.layout is not None
        pose = self.layout.slave_pose(ref.name) if isinstance(ref, NamedTarget) else ref
        target = Pose(pose.x, pose.y, pose.z + self.get_input("dz_mm"))
        try:
            q = self.kinematics.inverse(target)
        except ReachError as exc:
            raise ValueError(f"slave pose {ref}: {exc}") from None
        return [math.degrees(v) for v in q]

    def initialise(self) -> None:
        super().initialise()
        self.problem = None
        self.current = None
        self.steps = []
        self.start_deadline()
        arm = self.slave_arm()
        if arm is None:
            return
        try:
            angles = self.angles_deg()
        except (KeyError, ValueError) as exc:
            self.problem = str(exc.args[0] if exc.args else exc)
            return
        code = self.get_input("type")
        if angles is None and not code:
            self.problem = "nothing to send: give a pose, angles or a type"
            return
        if angles is not None:
            a1, a2, a3 = angles
            self.set_output("sent_deg", angles)
            self.steps.append(lambda: arm.write_angles(a1, a2, a3))
        if code:
            self.steps.append(lambda: arm.write_type(code))
        self.current = self.steps.pop(0)()

    def update(self) -> Status:
        if self.problem is not None:
            return self.fail(self.problem)
        current = self.current
        assert current is not None
        while True:
            if not current.done:
                if self.timed_out():
                    return self.overdue(self.dev("bus").arm(self.get_input("slave")),
                                        f"{current.description}: not acknowledged within "
                                        f"{self.get_input('timeout_ms')} ms")
                return RUNNING
            if current.error is not None:
                return self.unit_fault(current.error)
            if not self.steps:
                return SUCCESS
            self.start_deadline()
            current = self.current = self.steps.pop(0)()


class _SlaveWatch(_SlaveSkill):
    """A skill that only watches one slave until `watch` says it is done or its deadline passes; an unknown
    unit fails and a standing fault of the unit is its alarm, before `watch` is asked."""

    ASYNC = False   # starts nothing: it watches

    def initialise(self) -> None:
        super().initialise()
        self.problem = None
        self.start_deadline()

    def update(self) -> Status:
        arm = self.slave_arm()
        if self.problem is not None or arm is None:
            return self.fail(self.problem or "no such slave")
        fault = arm.fault()
        if fault is not None:
            return self.unit_fault(fault)
        return self.watch(arm)

    def watch(self, arm: SlaveArm) -> Status:
        raise NotImplementedError


class WaitSlaveDone(_SlaveWatch):
    """RUNNING while the slave arm moves (its status register, polled by the bus); SUCCESS when it is at
    rest; FAILURE if it still moves after `timeout_ms`, or with an alarm if the unit is in fault."""

    PORTS = (
        InputPort("slave", STR, description="the slave's unit name on the bus"),
        InputPort("timeout_ms", INT, 10000, "time allowed for the move"),
    )

    def watch(self, arm: SlaveArm) -> Status:
        if arm.status().done:
            return SUCCESS
        if self.timed_out():
            return self.overdue(arm, f"unit {arm.unit}: still moving after {self.get_input('timeout_ms')} ms")
        return RUNNING


class WaitSlaveObject(_SlaveWatch):
    """RUNNING until the proximity sensor of the slave's conveyor reads `level` (true: an object has arrived;
    false: it has been taken away); FAILURE after `timeout_ms` with the likely cause, or with an alarm
    if the unit is in fault."""

    PORTS = (
        InputPort("slave", STR, description="the slave's unit name on the bus"),
        InputPort("level", BOOL, True, "the sensor value to wait for"),
        InputPort("timeout_ms", INT, 30000, "time allowed (e.g. the belt's run plus a margin)"),
    )

    def watch(self, arm: SlaveArm) -> Status:
        level = self.get_input("level")
        if arm.proximity() == level:
            return SUCCESS
        if self.timed_out():
            ms = self.get_input("timeout_ms")
            if level:
                return self.overdue(arm, f"unit {arm.unit}: no object reached the proximity sensor within {ms} ms: "
                                         "is the conveyor stuck?")
            return self.overdue(arm, f"unit {arm.unit}: the object is still at the proximity sensor after {ms} ms: "
                                     "the slave did not take it")
        return RUNNING

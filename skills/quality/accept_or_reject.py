"""AcceptOrReject: where the measured part goes, by its verdict (seed 004, section 4, step 4).

Accepted parts go to the next free slot of the storage pallet, rejected ones to the reject bin
(`skills.quality.storage`). The slots the station has filled are counted in `slots_used` (a
blackboard entry an operator can set); an empty-pallet signal resets the count after the operator
swapped the pallet. After a restart the count is taken up where it was: at the first part routed,
an empty pallet (its signal) starts at slot 0; otherwise the slot after the last one the part
records name, so a part is never put where one already lies.

A full pallet is waited out for ``[storage] swap_wait_s`` (the operator may be on the way), then it
raises an alarm of class ``hold`` and fails with the reason: the part stays in the gripper with the
vacuum on, and the station's tree resumes from the held part once the pallet is swapped. A part
routed twice (the cycle resumed after a hold) keeps the slot it was given.
"""

from __future__ import annotations

from typing import Any, ClassVar

from algo.geometry import Pose
from cell.errors import CellError
from cell.tree.node import NodeError
from cell.tree.ports import INT, STR, DevicePort, InOutPort, InputPort, OutputPort, Port
from cell.tree.skill import Skill
from cell.tree.status import RUNNING, SUCCESS, Status
from devices.interfaces import DigitalIO
from skills.quality.storage import STORAGE, StationStorage, station_storage
from skills.targets import JOINTS, JOINTS_REF, POSE_REF, POSES

REJECT_BIN = "reject_bin"


def storage_destination(slot: int) -> str:
    return f"storage:{slot}"


class AcceptOrReject(Skill):
    """Route the part by `verdict`: accept -> the next free storage slot, reject -> the reject bin.
    Outputs where to put it (`place_pose`), the joint position to carry it through (`via`) and the
    destination's name. A full storage: an alarm of class hold and FAILURE (the part stays held)."""

    TABLES = (STORAGE, POSES, JOINTS)
    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("verdict", STR, description="accept or reject (MeasurePart's verdict)"),
        InputPort("part_id", STR, "", "the part's record id"),
        InOutPort("slots_used", INT, 0, "storage slots already filled on this pallet"),
        OutputPort("place_pose", POSE_REF, None, "where to put the part down (tool pose)"),
        OutputPort("via", JOINTS_REF, None, "joint position to carry the part through ([joints] name)"),
        OutputPort("destination", STR, None, "storage:K or reject_bin"),
    )
    DEVICES: ClassVar[tuple[DevicePort, ...]] = (
        DevicePort("io", DigitalIO, "reads the pallet's full and empty signals", optional=True),
    )
    ASYNC = False   # it may wait, but starts nothing in the outside world

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.storage: StationStorage | None = None
        self.last: tuple[str, int] | None = None       # (part id, slot) of the last part routed to storage
        self.resumed = False                            # the count was taken up after a (re)start
        self.waiting_since: float | None = None
        self.problem: str | None = None

    def setup(self, **kwargs: Any) -> None:
        if self.ctx.services.station is None:
            return
        self.storage = station_storage(self)
        if (self.storage.full_signal or self.storage.empty_signal) and "io" not in self.device:
            raise NodeError(self, "[storage] names pallet signals, but this node has no io device")

    def initialise(self) -> None:
        super().initialise()
        self.waiting_since = None
        self.problem = None
        verdict = self.get_input("verdict")
        if verdict not in ("accept", "reject"):
            self.problem = f"verdict must be accept or reject, got {verdict!r}"

    def _signal(self, name: str | None) -> bool:
        if name is None:
            return False
        io: DigitalIO = self.dev("io")
        try:
            return bool(io.read(name))
        except KeyError:
            raise NodeError(self, f"[storage] signal '{name}' is not a signal of {getattr(io, 'name', 'io')}") from None

    def update(self) -> Status:
        if self.problem is not None:
            return self.fail(self.problem)
        storage = self.storage or station_storage(self)
        part_id = self.get_input("part_id") if self.has_input("part_id") else ""
        if self.get_input("verdict") == "reject":
            return self._route(part_id, REJECT_BIN, storage.bin_pose, storage.bin_via)
        if part_id and self.last is not None and self.last[0] == part_id:
            slot = self.last[1]
            return self._route(part_id, storage_destination(slot), storage.slot_pose(slot), storage.via)
        used = self.get_input("slots_used") if self.has_input("slots_used") else 0
        if not self.resumed:
            self.resumed = True
            used = self._resume(storage, used)
        if used >= storage.slots and self._signal(storage.empty_signal):
            self.log(f"an empty pallet is in place: {storage.slots} slots free again")
            used = 0
            self.set_output("slots_used", 0)
        full_signal = self._signal(storage.full_signal)
        if used < storage.slots and not full_signal:
            self.set_output("slots_used", used + 1)
            self.last = (part_id, used)
            return self._route(part_id, storage_destination(used), storage.slot_pose(used), storage.via)
        why = ("the pallet's full signal " + str(storage.full_signal) + " is on" if full_signal
               else f"all {storage.slots} slots are filled")
        now = self.clock.now()
        if self.waiting_since is None:
            self.waiting_since = now
            if storage.swap_wait_s > 0:
                self.log(f"storage full ({why}): waiting up to {storage.swap_wait_s:g} s for an empty pallet")
        if now - self.waiting_since < storage.swap_wait_s:
            return RUNNING
        reason = f"storage full: {why}; swap the pallet (the part stays in the gripper)"
        self.raise_alarm("storage", reason, code="storage_full", alarm_class="hold")
        return self.fail(reason)

    def _resume(self, storage: StationStorage, used: int) -> int:
        """The slot count at the first part after a (re)start (see the module docstring)."""
        if storage.empty_signal is not None and self._signal(storage.empty_signal):
            count = 0
        else:
            records = self.ctx.services.records
            stored = [p for p in records.parts(status="done") if (p.destination or "").startswith("storage:")] \
                if records is not None else []
            if not stored:
                return used
            last = max(stored, key=lambda p: (p.finished_wall or 0.0, p.id))
            count = int((last.destination or "").split(":", 1)[1]) + 1
        if count != used:
            self.log(f"taking up the pallet where it was: {count} of {storage.slots} slots filled")
            self.set_output("slots_used", count)
        return count

    def _route(self, part_id: str, destination: str, pose: Pose, via: Any) -> Status:
        self.set_output("place_pose", pose)
        self.set_output("destination", destination)
        if via is not None:
            self.set_output("via", via)
        records = self.ctx.services.records
        if records is not None and part_id:
            try:
                records.step(part_id, "routed", location="gripper", destination=destination)
            except CellError as exc:
                self.log(f"part record: {exc}", "warning")
        telemetry = self.ctx.services.telemetry
        if telemetry is not None:
            telemetry.publish("part", part_id=part_id, step="routed", location="gripper", destination=destination)
        self.log(f"{part_id or 'part'} -> {destination}")
        return SUCCESS

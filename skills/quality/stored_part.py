"""StoredPart: which part to take back out of the storage pallet, for a neighbour (seed 004, section 6).

In the line the station keeps accepted parts in its local storage while the mobile robot is away,
and takes them out again for it when it comes: "transporting elements from the local warehouse area
to the LD-90 mobile robot". The pallet fills in slot order (`AcceptOrReject`: slot ``slots_used`` is
the next free one), so the part to take is the last one put down, in slot ``slots_used - 1``; once
it is picked the tree lowers ``slots_used`` (``slots_used -= 1``), and the next accepted part goes
back into that slot. Taking the last one first keeps every slot below ``slots_used`` filled and every
slot from it up empty, which is what `AcceptOrReject` assumes after a restart too.
"""

from __future__ import annotations

from typing import Any, ClassVar

from cell.tree.ports import INT, InputPort, OutputPort, Port
from cell.tree.skill import Skill
from cell.tree.status import SUCCESS, Status
from skills.quality.storage import STORAGE, StationStorage, station_storage
from skills.targets import JOINTS, JOINTS_REF, POSE_REF, POSES


class StoredPart(Skill):
    """The last part put in storage: its slot's pose to pick it from (`pick_pose`), the joint position to
    reach the pallet through (`via`) and the slot. FAILURE when the storage is empty."""

    TABLES = (STORAGE, POSES, JOINTS)
    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("slots_used", INT, description="storage slots filled on this pallet (AcceptOrReject's count)"),
        OutputPort("pick_pose", POSE_REF, None, "where the part lies: the slot's place pose (tool pose)"),
        OutputPort("via", JOINTS_REF, None, "joint position to reach the pallet through ([storage] via)"),
        OutputPort("slot", INT, None, "the slot it lies in"),
    )
    ASYNC = False   # it only reads the station's [storage]

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.storage: StationStorage | None = None

    def setup(self, **kwargs: Any) -> None:
        if self.ctx.services.station is not None:
            self.storage = station_storage(self)

    def update(self) -> Status:
        storage = self.storage or station_storage(self)
        used = self.get_input("slots_used")
        if used <= 0:
            return self.fail("the storage is empty: no part to take out")
        if used > storage.slots:
            return self.fail(f"slots_used is {used}, but the pallet has {storage.slots} slots")
        slot = used - 1
        self.set_output("pick_pose", storage.slot_pose(slot))
        self.set_output("slot", slot)
        if storage.via is not None:
            self.set_output("via", storage.via)
        self.log(f"the part in storage:{slot} is next out")
        return SUCCESS

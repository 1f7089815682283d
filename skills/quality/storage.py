"""The station's ``[storage]`` table: the storage pallet's slots and the reject bin.

::

    [storage]
    origin = "400;150;3;3.14159;0;0"    # place pose of slot 0 (tool pose, mm and rad)
    pitch = [95.0, 95.0]                # mm from column to column (along x) and row to row (along y)
    rows = 3
    cols = 4
    via = "over_storage"                # joint position to carry parts through ([joints]; optional)
    full_signal = "digital_in1"         # input: the pallet takes no more parts (optional)
    empty_signal = "digital_in3"        # input: an empty pallet stands there (optional)
    swap_wait_s = 60.0                  # pallet full: wait this long for a fresh one, then hold
    [storage.reject_bin]
    pose = "650;-100;150;3.14159;0;0"   # where the part is let go over the bin
    via = "over_reject"

Slot k is row ``k // cols``, column ``k % cols``: the pose of slot 0 moved by ``col * pitch[0]`` in x
and ``row * pitch[1]`` in y. The station counts the slots it has filled; an empty-pallet signal tells
it the operator swapped the pallet, a full-pallet signal that it must not add a part whatever its
count says.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from algo.geometry import Pose
from cell.station.tables import StationTables, Table, station_table
from devices.params import ConfigError, Params
from skills.targets import JOINTS, POSES, NamedTarget


@dataclass
class StationStorage:
    origin: Pose
    pitch: tuple[float, float]
    rows: int
    cols: int
    via: NamedTarget | None
    bin_pose: Pose
    bin_via: NamedTarget | None
    full_signal: str | None
    empty_signal: str | None
    swap_wait_s: float

    @property
    def slots(self) -> int:
        return self.rows * self.cols

    def slot_pose(self, slot: int) -> Pose:
        row, col = divmod(slot, self.cols)
        return self.origin.moved(col * self.pitch[0], row * self.pitch[1])

    @classmethod
    def from_table(cls, t: Params, poses: dict[str, Pose], joints: dict[str, list[float]]) -> StationStorage:
        origin = _pose(t, "origin", poses)
        pitch = t.get_floats("pitch", length=2)
        rows = t.get_int("rows", min=1)
        cols = t.get_int("cols", min=1)
        via = _joints(t, "via", joints)
        full = t.get_str("full_signal", None)
        empty = t.get_str("empty_signal", None)
        wait = t.get_float("swap_wait_s", 0.0, min=0.0)
        b = t.table("reject_bin")
        bin_pose = _pose(b, "pose", poses)
        bin_via = _joints(b, "via", joints)
        b.finish()
        if (via is None) != (bin_via is None):
            missing = "reject_bin.via" if bin_via is None else "via"
            raise t.error(missing if missing == "via" else None,
                          f"give a via joint position for both the pallet and the reject bin ({missing} is missing)")
        t.finish()
        return cls(origin, (pitch[0], pitch[1]), rows, cols, via, bin_pose, bin_via, full, empty, wait)


def _pose(t: Params, key: str, poses: dict[str, Pose]) -> Pose:
    raw = t.raw(key)
    try:
        if isinstance(raw, str):
            if ";" not in raw:
                if raw not in poses:
                    raise ValueError(f"no pose '{raw}' in [poses] (poses: {', '.join(sorted(poses)) or 'none'})")
                return poses[raw]
            return Pose.parse(raw)
        return Pose.from_seq(t.get_floats(key))
    except ConfigError:
        raise                    # already names the file, line and key
    except ValueError as exc:
        raise t.error(key, str(exc)) from None


def _joints(t: Params, key: str, joints: dict[str, list[float]]) -> NamedTarget | None:
    name = t.get_str(key, None)
    if name is None:
        return None
    if name not in joints:
        raise t.error(key, f"no joint position '{name}' in [joints] (names: {', '.join(sorted(joints)) or 'none'})")
    return NamedTarget(name, "joints")


def _read_storage(table: Params, tables: StationTables) -> StationStorage:
    return StationStorage.from_table(table, tables.get(POSES), tables.get(JOINTS))


STORAGE: Table[StationStorage] = Table("storage", _read_storage, "storage pallet and reject bin", required=True)


def station_storage(node: Any) -> StationStorage:
    """The station's [storage], parsed when the station was built."""
    return station_table(node, STORAGE)

"""The ``[sim]`` table of the simulated sorting line, read with its types (see `worlds.sorting.world`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from devices.params import Params


@dataclass(frozen=True)
class CameraRig:
    centre_mm: tuple[float, float] = (225.0, 0.0)
    height_mm: float = 250.0
    focal_px: float = 600.0
    baseline_mm: float = 60.0
    noise_sd: float = 2.0
    blur_sigma_px: float = 0.8
    left: str = "left_camera"
    right: str = "right_camera"


@dataclass(frozen=True)
class ScheduledFault:
    at_s: float
    kind: str                    # silent_unit, corrupt, stuck_conveyor
    args: tuple[int, ...]
    for_s: float = math.inf


@dataclass(frozen=True)
class SortingSimConfig:
    """The ``[sim]`` table of the sorting line (module docstring)."""

    parts: int = 0
    arrival_s: tuple[float, float] = (2.0, 5.0)
    slots_mm: tuple[tuple[float, float], ...] = ((215.0, -45.0), (295.0, -45.0), (215.0, 45.0), (295.0, 45.0))
    slot_jitter_mm: float = 6.0
    thickness_mm: tuple[float, float] = (5.0, 15.0)
    catch_xy_mm: float = 8.0
    catch_z_mm: float = 4.0
    max_drop_mm: float = 25.0
    stall_s: float = 30.0
    line_baud: int = 0
    poll_interval_s: float = 0.01
    bus_timeout_s: float = 0.5
    bus_fault_poll_s: float = 5.0
    settle_limit_s: float = 2.0
    slave_joint_speed_deg_s: float = 90.0
    cameras: CameraRig = CameraRig()
    faults: tuple[ScheduledFault, ...] = ()

    @classmethod
    def from_params(cls, p: Params) -> SortingSimConfig:
        d = cls()

        def window(key: str, default: tuple[float, float], *, positive: bool = False) -> tuple[float, float]:
            lo, hi = p.get_floats(key, list(default), length=2)
            if not lo <= hi or (positive and lo <= 0):
                raise p.error(key, f"expected [low, high] with {'0 < ' if positive else ''}low <= high, "
                                   f"got [{lo:g}, {hi:g}]")
            return (lo, hi)

        slots_raw = p.raw("slots_mm", [list(s) for s in d.slots_mm])
        if (not isinstance(slots_raw, list) or not slots_raw
                or not all(isinstance(s, list) and len(s) == 2
                           and all(isinstance(v, int | float) and not isinstance(v, bool) for v in s)
                           for s in slots_raw)):
            raise p.error("slots_mm", "expected a list of [x, y] table spots in mm")
        cam = p.table("cameras", {})
        centre = cam.get_floats("centre_mm", list(d.cameras.centre_mm), length=2)
        cameras = CameraRig(
            centre_mm=(centre[0], centre[1]),
            height_mm=cam.get_float("height_mm", d.cameras.height_mm, positive=True),
            focal_px=cam.get_float("focal_px", d.cameras.focal_px, positive=True),
            baseline_mm=cam.get_float("baseline_mm", d.cameras.baseline_mm, positive=True),
            noise_sd=cam.get_float("noise_sd", d.cameras.noise_sd, min=0.0),
            blur_sigma_px=cam.get_float("blur_sigma_px", d.cameras.blur_sigma_px, min=0.0),
            left=cam.get_str("left", d.cameras.left),
            right=cam.get_str("right", d.cameras.right),
        )
        cam.finish()
        config = cls(
            parts=p.get_int("parts", d.parts, min=0),
            arrival_s=window("arrival_s", d.arrival_s, positive=True),
            slots_mm=tuple((float(s[0]), float(s[1])) for s in slots_raw),
            slot_jitter_mm=p.get_float("slot_jitter_mm", d.slot_jitter_mm, min=0.0),
            thickness_mm=window("thickness_mm", d.thickness_mm, positive=True),
            catch_xy_mm=p.get_float("catch_xy_mm", d.catch_xy_mm, positive=True),
            catch_z_mm=p.get_float("catch_z_mm", d.catch_z_mm, positive=True),
            max_drop_mm=p.get_float("max_drop_mm", d.max_drop_mm, positive=True),
            stall_s=p.get_float("stall_s", d.stall_s, positive=True),
            line_baud=p.get_int("line_baud", d.line_baud, min=0),
            poll_interval_s=p.get_float("poll_interval_s", d.poll_interval_s, positive=True, max=1.0),
            bus_timeout_s=p.get_float("bus_timeout_s", d.bus_timeout_s, positive=True, max=10.0),
            bus_fault_poll_s=p.get_float("bus_fault_poll_s", d.bus_fault_poll_s, positive=True, max=600.0),
            settle_limit_s=p.get_float("settle_limit_s", d.settle_limit_s, positive=True),
            slave_joint_speed_deg_s=p.get_float("slave_joint_speed_deg_s", d.slave_joint_speed_deg_s,
                                                positive=True),
            cameras=cameras,
            faults=_faults(p),
        )
        p.finish()
        return config


def _faults(p: Params) -> tuple[ScheduledFault, ...]:
    raw = p.raw("faults", [])
    if not isinstance(raw, list) or not all(isinstance(f, dict) for f in raw):
        raise p.error("faults", "expected a list of tables, e.g. [{ at_s = 30.0, silent_unit = 2 }]")
    out: list[ScheduledFault] = []
    for i, entry in enumerate(raw):
        f = Params(entry, source=p.source, prefix=(*p.prefix, "faults"), path=p.source.path if p.source else None)
        at = f.get_float("at_s", min=0.0)
        kinds = [k for k in ("silent_unit", "corrupt", "stuck_conveyor") if k in f]
        if len(kinds) != 1:
            raise f.error(None, f"fault {i + 1}: give exactly one of silent_unit, corrupt, stuck_conveyor")
        kind = kinds[0]
        if kind == "corrupt":
            unit, function, count = (int(v) for v in f.get_floats("corrupt", length=3))
            args: tuple[int, ...] = (unit, function, count)
        else:
            args = (f.get_int(kind, min=1),)
        for_s = f.get_float("for_s", math.inf, positive=True)
        f.finish()
        out.append(ScheduledFault(at, kind, args, for_s))
    return tuple(sorted(out, key=lambda fault: fault.at_s))

"""What each role of a station's [devices] is, from its kind alone: for `cell validate`, which checks a
tree's device ports (`cell.tree.builder`) the way the station build does, but builds and connects nothing.

A kind declares its interfaces (`devices.kinds.DeviceKind.provides`); a role gets a class made of them,
named after the kind, so the port check reads "role 'gripper' (io_vacuum) is not a Robot". An alias
(``io = "robot"``) is the device it names; the old ``kind = "sim", model = "X"`` is kind X. A kind that
declares nothing, or one that is not installed (reported with [devices]), maps to None: not checked.
"""

from __future__ import annotations

from functools import cache

from cell.station.config import StationConfig
from devices.kinds import OLD_MODELS, SIM_KIND, kind_named


def declared_device_types(config: StationConfig) -> dict[str, type | None]:
    """role -> the class of what its kind provides, or None when that is not known without building it."""

    def kind_of(role: str) -> str | None:
        seen: set[str] = set()
        spec = config.devices.get(role)
        while spec is not None and spec.alias_of is not None and spec.role not in seen:
            seen.add(spec.role)
            spec = config.devices.get(spec.alias_of)
        if spec is None or spec.alias_of is not None:
            return None
        if spec.kind == SIM_KIND:
            model = spec.params.data.get("model")
            return OLD_MODELS.get(model, model) if isinstance(model, str) else None
        return spec.kind

    types: dict[str, type | None] = {}
    for role in config.devices:
        name = kind_of(role)
        types[role] = _kind_type(name) if name is not None else None
    return types


@cache
def _kind_type(name: str) -> type | None:
    kind = kind_named(name)
    if kind is None or not kind.provides:
        return None
    return type(name, kind.provides, {"__doc__": f"what a '{name}' device provides (cell validate)"})

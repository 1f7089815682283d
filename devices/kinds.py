"""Device kinds: for each kind a station file can name, how to build the real device and how to simulate it.

A kind is one `DeviceKind`, registered under its name in the ``cell.devices`` entry-point group
(``ur_rtde = "devices.ur.adapter:KIND"``) and kept next to its adapter. Calling it builds the real
device (it is a `DeviceFactory`); `simulate()` builds the stand-in under ``--sim``.

A kind does not know the worlds, and a world does not compare kind strings: a kind names the
*stand-in* it needs (``simulated_as = "simulate_ur5"``: a UR5 arm; ``"simulate_camera"``: a camera),
and a world offers a stand-in by having that method (it knows where the parts are and what a camera
sees). So a new robot kind that simulates as a UR5 runs in every world that has a UR5, with no change
to any world, and a world that has no such stand-in says which kinds it does simulate.

A wrapper kind (``io_names``: signal names over another device's I/O) simulates as its real self over
the simulated device it wraps, unless the world offers a stand-in of its own (``wraps=True``).

Deprecated spellings keep working with one line on stderr that says what to write instead
(docs/devices.md, "Simulated devices"): ``kind = "sim", model = "X"`` (write ``kind = "X"``), and
kinds that were simulators registered as real kinds (``scara_sim``, ``clearcore_sim``: write
``clearcore`` and run with ``--sim``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cache
from importlib.metadata import entry_points
from typing import Any

from devices.base import Device
from devices.factory import BuildContext, DeviceFactory

GROUP = "cell.devices"
SIM_KIND = "sim"                     # the deprecated ``kind = "sim", model = "..."``

# The models ``kind = "sim"`` took before each simulated device was a kind of its own.
OLD_MODELS = {"ur5": "ur_rtde", "vacuum": "io_vacuum", "camera": "opencv", "scara": "clearcore"}

log = logging.getLogger("cell.devices")
_said: set[str] = set()


@dataclass(frozen=True)
class DeviceKind:
    """One kind of device: its real factory, the stand-in that simulates it, and whether it is deprecated."""

    name: str
    build: DeviceFactory | None = None     # None: no real adapter yet (the kind runs only under --sim)
    simulated_as: str | None = None        # the world method that builds its stand-in; None: not simulated
    wraps: bool = False                    # simulated as itself over simulated devices, if no stand-in
    replaced_by: str | None = None         # deprecated: what a station file should say instead
    # What a device of this kind is (`devices.interfaces` protocols, or its adapter's class), so that
    # `cell validate` checks the tree's device ports without building it; the widest over the real device
    # and its stand-ins, so validate never refuses what the build accepts. None: not declared, not checked.
    provides: tuple[type, ...] | None = None

    def __call__(self, ctx: BuildContext) -> Device:
        """The real device (`DeviceFactory`), unconnected."""
        self._deprecation(ctx)
        if self.build is None:
            raise ctx.params.error("kind", f"kind '{self.name}' has no real adapter yet: run the station with --sim")
        return self.build(ctx)

    def simulate(self, ctx: BuildContext, world: Any) -> Device:
        """The simulated device, built by `world` (the station's ``[sim]`` world)."""
        self._deprecation(ctx)
        stand_in: Callable[[BuildContext], Device] | None = (
            getattr(world, self.simulated_as, None) if self.simulated_as else None)
        if stand_in is not None:
            return stand_in(ctx)
        if self.wraps and self.build is not None:
            return self.build(ctx)
        raise ValueError(f"{world_title(world)} has no '{self.name}' device (it simulates "
                         f"{', '.join(simulated_kinds(world)) or 'none'})")

    def _deprecation(self, ctx: BuildContext) -> None:
        if self.replaced_by is not None:
            say(ctx, f"'{self.name}' is an old kind: {self.replaced_by}")


def say(ctx: BuildContext, message: str) -> None:
    """One deprecation line per file and line, naming both."""
    where = ctx.params.error("kind", message)
    line = f"{where.path or '<config>'}{f':{where.line}' if where.line else ''}: deprecated: {where.message}"
    if line not in _said:
        _said.add(line)
        log.warning("%s", line)


@cache
def kind_named(name: str) -> DeviceKind | None:
    """The registered kind, or None. A plain factory registered the old way is a kind with no simulator."""
    found = [ep for ep in entry_points(group=GROUP) if ep.name == name]
    if not found:
        return None
    entry = found[0].load()
    if isinstance(entry, DeviceKind):
        return entry
    return DeviceKind(name, build=entry)


def simulated_kinds(world: Any) -> list[str]:
    """The kinds `world` has a stand-in for (for error messages and docs)."""
    names = sorted({ep.name for ep in entry_points(group=GROUP)})
    kinds = [kind_named(name) for name in names]
    return [k.name for k in kinds if k is not None and k.replaced_by is None and k.simulated_as
            and callable(getattr(world, k.simulated_as, None))]


def world_title(world: Any) -> str:
    return str(getattr(world, "title", None) or f"the simulated world {type(world).__name__}")


def resolve(ctx: BuildContext) -> tuple[BuildContext, DeviceKind | None]:
    """The kind a device names, the deprecated ``kind = "sim", model = ...`` read as the model's kind."""
    if ctx.kind != SIM_KIND:
        return ctx, kind_named(ctx.kind)
    model = ctx.params.get_str("model", "")
    if not model:
        raise ctx.params.error("kind", "kind = \"sim\" is the old spelling and names no model: write the device's "
                                       "own kind (ur_rtde, amr, ...) and run with --sim")
    name = OLD_MODELS.get(model, model)
    say(ctx, f"kind = \"sim\", model = \"{model}\" is the old spelling: write kind = \"{name}\" (under --sim "
             "every device is simulated)")
    return replace(ctx, kind=name), kind_named(name)


def simulate(world: Any, ctx: BuildContext) -> Device:
    """The world's stand-in for the device `ctx` names: what a world's ``device(ctx)`` returns."""
    ctx, kind = resolve(ctx)
    if kind is None:
        raise ValueError(f"{world_title(world)} has no '{ctx.kind}' device (it simulates "
                         f"{', '.join(simulated_kinds(world)) or 'none'})")
    return kind.simulate(ctx, world)


def simulated_only(name: str) -> bool:
    """A kind with no real device to build or check: the old ``sim``, or a kind with no adapter yet."""
    if name == SIM_KIND:
        return True
    kind = kind_named(name)
    return kind is not None and kind.build is None


def simulated_as(ctx: BuildContext) -> str | None:
    """The stand-in a device needs (``simulate_scara``), for a world that also picks devices otherwise."""
    _, kind = resolve(ctx)
    return kind.simulated_as if kind is not None else None

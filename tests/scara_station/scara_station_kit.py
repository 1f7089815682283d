"""Helpers for the SCARA station tests: copies of the shipped station with edits, and runs of it."""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cell.clock import SimClock
from cell.station.config import load_station_config
from cell.station.runtime import Station, StationOptions
from cell.tree.registry import NodeRegistry
from cell.tree.status import TickResult
from devices.factory import WorldContext
from worlds.scara.world import ScaraCellWorld

TREES = Path(__file__).resolve().parents[2] / "trees"
SHIPPED = TREES / "scara_pick_place.toml"


def station_copy(tmp_path: Path, name: str = "cell", *, replace: dict[str, str] | None = None,
                 append: str = "") -> Path:
    """The shipped station under `tmp_path` as NAME.toml / NAME.xml (with its calibration files), each
    ``pattern -> replacement`` of `replace` applied to the TOML once (a regex on whole lines)."""
    text = SHIPPED.read_text(encoding="utf-8")
    for pattern, replacement in (replace or {}).items():
        text, count = re.subn(pattern, replacement, text, count=1, flags=re.MULTILINE)
        assert count == 1, f"pattern {pattern!r} is not in the shipped station file"
    target = tmp_path / f"{name}.toml"
    target.write_text(text + append, encoding="utf-8")
    shutil.copy(TREES / "scara_pick_place.xml", tmp_path / f"{name}.xml")
    shutil.copytree(TREES / "scara_pick_place", tmp_path / "scara_pick_place", dirs_exist_ok=True)
    return target


@contextmanager
def station(path: str | Path = "scara_pick_place", *, parts: int, seed: int | None = None) -> Iterator[Station]:
    """A built and connected simulated station, closed afterwards."""
    config = load_station_config(path)
    st = Station(config, NodeRegistry.default(), StationOptions(sim=True, seed=seed, sim_overrides={"parts": parts}))
    try:
        st.build()
        st.connect()
        yield st
    finally:
        st.close()


def run(st: Station, max_sim_s: float = 900.0) -> TickResult:
    world = st.world
    assert isinstance(world, ScaraCellWorld)
    return st.run(until=lambda s: world.finished(), max_sim_s=max_sim_s)


def world_of(path: str | Path = "scara_pick_place", seed: int = 1, **overrides: Any) -> ScaraCellWorld:
    """The station's simulated world alone (no devices, no tree)."""
    config = load_station_config(path)
    params = config.sim.params
    if overrides:
        from devices.params import Params

        params = Params({**params.data, **overrides}, source=params.source, prefix=params.prefix)
    return ScaraCellWorld(WorldContext(params, SimClock(0.02), seed, config.directory))

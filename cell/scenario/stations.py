"""The station (or line) a scenario runs, with the scenario's overrides applied to its tables.

Skills read their tables (``[storage]``, ``[job]``, ``[alarms]`` ...) from the station's config when
they are set up, so a scenario's ``[overrides.TABLE]`` is merged into the loaded config before the
station is built: the station file on disk is never touched.
"""

from __future__ import annotations

from typing import Any

from cell.errors import SourceErrors
from cell.scenario.model import Scenario
from cell.station.config import StationConfig, load_station_config
from cell.station.line import LineConfig, load_line_config


def line_config(scenario: Scenario) -> LineConfig:
    """The scenario's line, with its ``[overrides.STATION.TABLE]`` applied to that station's tables."""
    config = load_line_config(scenario.station)
    for key, tables in scenario.overrides.items():
        if key not in config.stations:
            raise SourceErrors([scenario.where.error(f"[overrides.{key}]: the line has no station '{key}' "
                                                     f"(stations: {', '.join(config.stations)})")])
        for table, values in tables.items():
            _merge(config.stations[key].params.data.setdefault(table, {}), values)
    return config


def line_blackboards(values: dict[str, Any], config: LineConfig) -> dict[str, dict[str, Any]]:
    """A line scenario's ``[blackboard]``: ``KEY = value`` for every station, ``[blackboard.STATION]`` for one."""
    out: dict[str, dict[str, Any]] = {key: {} for key in config.stations}
    for name, value in values.items():
        if name in config.stations and isinstance(value, dict):
            out[name].update(value)
        else:
            for per in out.values():
                per[name] = value
    return out


def station_config(scenario: Scenario) -> StationConfig:
    """The scenario's station, with its ``[overrides]`` applied to the tables skills read."""
    config = load_station_config(scenario.station)
    for table, values in scenario.overrides.items():
        current = config.params.data.setdefault(table, {})
        _merge(current, values)
    return config


def _merge(into: dict[str, Any], values: dict[str, Any]) -> None:
    for key, value in values.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value

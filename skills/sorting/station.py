"""What the sorting-line skills read from their station: the line layout, the stereo rig, the catalog.

Each is parsed once per station and shared by its skills (kept in the station's ``extra``, as
`skills.targets.station_targets` does), so a bad value is reported once, with its file, line and key,
when the tree is set up, before anything moves.
"""

from __future__ import annotations

from typing import Any

from cell.tree.node import Node, NodeError
from devices.params import ConfigError
from devices.sorting.layout import LineLayout
from skills.vision.shape_class import Catalog
from skills.vision.stereo import StereoRig


def _station(node: Node, what: str) -> Any:
    station = node.ctx.services.get("station")
    if station is None:
        raise NodeError(node, f"{what} comes from the station file: run this skill in a station")
    return station


def _cached(node: Node, key: str, what: str, make: Any) -> Any:
    station = _station(node, what)
    cached = station.extra.get(key)
    if cached is None:
        try:
            cached = make(station)
        except ConfigError as exc:
            raise NodeError(node, str(exc)) from None
        station.extra[key] = cached
    return cached


def line_layout(node: Node) -> LineLayout:
    """The station's ``[job]`` layout (belts, slave poses, the arms' design)."""
    layout: LineLayout = _cached(node, "sorting_layout", "the line layout ([job])",
                                 lambda s: LineLayout.from_station_file(s.params, s.directory))
    return layout


def stereo_rig(node: Node) -> StereoRig:
    """The station's ``[vision.stereo]`` calibration (paper 002 eq. 1-4)."""
    def make(station: Any) -> StereoRig:
        vision = station.table("vision")
        if "stereo" not in vision:
            raise vision.error("stereo", "missing: the stereo rig's calibration ([vision.stereo], see "
                                         "skills.vision.stereo.StereoRig.from_params)")
        return StereoRig.from_params(vision.table("stereo"))
    rig: StereoRig = _cached(node, "stereo_rig", "the stereo calibration ([vision.stereo])", make)
    return rig


def catalog(node: Node) -> Catalog:
    """The object catalog named by ``[job] catalog``."""
    found: Catalog = _cached(node, "sorting_catalog", "the object catalog ([job] catalog)",
                             lambda s: Catalog.load(line_layout(node).catalog_path))
    return found

"""The viewer layout a station's recording opens with, so the first screen is already useful.

Left: the tree (a lane per node, and the active branch) over the log (events, alarms, verdicts,
tree transitions). Middle: the 3D cell (robot tool, targets, fixed frames) over plots (digital I/O,
joints, measurements, PackML state) in tabs. Right: each camera with its overlays. The time panel
starts on the ``tick`` timeline; ``station_time`` is one click away.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

from cell.recording.columns import TICK


def station_blueprint(tree_prefixes: Sequence[str], cameras: Sequence[str], robots: Sequence[str]) -> rrb.Blueprint:
    trees: list[rrb.View] = [rrb.StateTimelineView(origin=f"/{prefix}", name=f"Tree {prefix.split('/', 1)[-1]}")
                             for prefix in tree_prefixes] or [rrb.StateTimelineView(origin="/tree", name="Tree")]
    left = rrb.Vertical(
        *trees,
        rrb.StateTimelineView(origin="/", contents=["/packml/**", "/robot/**", "/zones/**"],
                              name="States"),
        rrb.TextLogView(origin="/", contents=["/log/**", "/parts/**"], name="Log"),
        row_shares=[3, 1, 3] if len(trees) == 1 else None,
    )
    plots: list[rrb.View] = [rrb.TimeSeriesView(origin="/io", name="I/O")]
    plots += [rrb.TimeSeriesView(origin=f"/robot/{rr.escape_entity_path_part(r)}", name=f"{r} joints")
              for r in robots]
    plots.append(rrb.TimeSeriesView(origin="/parts/measurements", name="Measurements"))
    middle = rrb.Vertical(rrb.Spatial3DView(origin="/cell", name="Cell"), rrb.Tabs(*plots), row_shares=[3, 2])
    columns: list[rrb.Container] = [left, middle]
    shares = [2, 3]
    if cameras:
        views = [rrb.Spatial2DView(origin=f"/cameras/{rr.escape_entity_path_part(cam)}", name=cam) for cam in cameras]
        columns.append(rrb.Vertical(*views))
        shares.append(2)
    return rrb.Blueprint(rrb.Horizontal(*columns, column_shares=shares), rrb.TimePanel(timeline=TICK),
                         collapse_panels=False)

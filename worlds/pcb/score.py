"""How well a PCB repair run did, measured against the simulated world's truth.

The station writes one part record per component it worked on (`skills.pcb.record`): ``data.ref``
names the component, ``located`` holds its estimated position (``x_mm``, ``y_mm`` in the robot
frame, with the alignment's ``iterations`` and ``align_time_s``) and ``measurement`` the laser
depth (``depth_mm`` from the optical centre at ``camera_z_mm``, and the board surface
``surface_z_mm`` it gives). Here each record meets what is really there: the component's true
centre, the true depth from the camera at the height it measured from, and whether the part really
left the board (its state in the world, not the station's verdict).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from worlds.pcb.world import PcbWorld


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def _table(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def _stats(values: list[float]) -> tuple[float | None, float | None]:
    if not values:
        return (None, None)
    return (round(max(values), 4), round(sum(values) / len(values), 4))


def score_repair_records(world: PcbWorld, parts: list[dict[str, Any]]) -> dict[str, Any]:
    """Per component the estimate next to the truth and its error, and the run's totals.

    `parts` are part records as `cell.records.PartRecord.to_json()` gives them, oldest first; when a
    component has several (a retried board), the last one counts.
    """
    latest: dict[str, dict[str, Any]] = {}
    for part in parts:
        data = part.get("data") or {}
        ref = data.get("ref") if isinstance(data, dict) else None
        if isinstance(ref, str) and ref in world.components:
            latest[ref] = part
    job = [c.ref for c in world.layout.to_remove()]
    board_z = world.config.board_z_mm
    xy_errors: list[float] = []
    depth_errors: list[float] = []
    align_times: list[float] = []
    iterations: list[float] = []
    components: dict[str, Any] = {}
    for comp in world.layout:
        truth = world.components[comp.ref]
        entry: dict[str, Any] = {
            "package": comp.package, "in_job": comp.remove, "state": truth.state,
            "true_x_mm": round(truth.x_mm, 4), "true_y_mm": round(truth.y_mm, 4),
            "peak_c": round(truth.joints.peak_c, 1), "overheat_s": round(truth.joints.overheat_s, 2),
        }
        record = latest.get(comp.ref)
        if record is not None:
            entry["verdict"] = record.get("verdict")
            entry["reasons"] = record.get("reasons") or []
            entry["record"] = record.get("id")
            located = _table(record.get("located"))
            x, y = _number(located.get("x_mm")), _number(located.get("y_mm"))
            if x is not None and y is not None:
                dx, dy = x - truth.x_mm, y - truth.y_mm
                err = math.hypot(dx, dy)
                entry.update(x_mm=round(x, 4), y_mm=round(y, 4), dx_mm=round(dx, 4), dy_mm=round(dy, 4),
                             xy_err_mm=round(err, 4))
                xy_errors.append(err)
            for key, sink in (("align_time_s", align_times), ("iterations", iterations)):
                value = _number(located.get(key))
                if value is not None:
                    entry[key] = round(value, 3) if key == "align_time_s" else int(value)
                    sink.append(value)
            measured = _table(record.get("measurement"))
            depth, camera_z = _number(measured.get("depth_mm")), _number(measured.get("camera_z_mm"))
            if depth is not None and camera_z is not None:
                # The camera looks straight down: its depth to the board is its height above it.
                true_depth = camera_z - board_z
                entry.update(depth_mm=round(depth, 4), true_depth_mm=round(true_depth, 4),
                             z_mm=round(camera_z - depth, 4), true_z_mm=round(board_z, 4),
                             depth_err_mm=round(abs(depth - true_depth), 4))
                depth_errors.append(abs(depth - true_depth))
        components[comp.ref] = entry
    removed = [ref for ref in job if world.components[ref].state != "on_board"]
    said_removed = [ref for ref in job if components[ref].get("verdict") == "removed"]
    xy_max, xy_mean = _stats(xy_errors)
    depth_max, depth_mean = _stats(depth_errors)
    return {
        "components_total": len(job),
        "components_removed": len(removed),
        "components_recorded": sum(1 for ref in job if ref in latest),
        "components_recorded_removed": len(said_removed),
        # The station's verdict against the truth: a part it called removed that is still there, or
        # the other way round; and parts outside the job that left the board.
        "verdict_mismatches": sorted(set(removed) ^ set(said_removed)),
        "removed_outside_job": sorted(ref for ref, c in world.components.items()
                                      if c.state != "on_board" and ref not in job),
        "xy_err_mm_max": xy_max, "xy_err_mm_mean": xy_mean,
        "depth_err_mm_max": depth_max, "depth_err_mm_mean": depth_mean,
        "align_time_s_mean": _stats(align_times)[1],
        "iterations_mean": _stats(iterations)[1],
        "iterations_max": int(max(iterations)) if iterations else None,
        "components": components,
    }

"""MeasurePart: measure the held part over the backlight with the fixed camera, and judge it.

Seed 004, section 4, step 3: in the measuring section the Mako camera's image of the part over the
backlight gives its width, height and the diameters of its holes; step 4 judges them against the
catalog (`algo.vision.measure`: known shape, +-0.5 mm overall, +-0.3 mm on holes, no missing or
extra hole in the paper's catalog). The tool must hold the part at the height the camera's
calibration was made for. A photo in which no part is seen is taken again (`attempts`); after the
last one the part is judged ``no_part`` and rejected: a part the station cannot see is not a good
part.

The measurement and verdict go into the part's record and onto telemetry (``measurement``, and the
frame with its overlays). A part found in the gripper with no record in progress (the station was
restarted with a part held) gets a record here.
"""

from __future__ import annotations

from typing import Any, ClassVar

from algo.vision.measure import NO_PART, Measurement, measure
from cell.errors import CellError
from cell.tree.ports import ANY, STR, InOutPort, OutputPort, Port
from cell.tree.status import SUCCESS, Status
from devices.interfaces import Frame
from skills.quality.camera_plane import CameraPlane
from skills.quality.locate_part import UNKNOWN
from skills.quality.overlays import measurement_overlays
from skills.quality.parts import PARTS, StationParts, station_parts
from skills.quality.photo import PhotoSkill


class MeasurePart(PhotoSkill):
    """Photo of the held part with the fixed camera over the backlight; outputs the verdict (accept or
    reject), the reasons and the measurement, and records them."""

    TABLES = (*PhotoSkill.TABLES, PARTS)
    PORTS: ClassVar[tuple[Port, ...]] = (
        *PhotoSkill.PORTS,
        InOutPort("part_id", STR, "", "the part's record id (a new record when none is in progress)"),
        OutputPort("verdict", STR, None, "accept or reject"),
        OutputPort("reasons", ANY, None, "reason codes of a reject (list of text)"),
        OutputPort("measurement", ANY, None, "width_mm, height_mm, holes, ... as recorded"),
        OutputPort("part", STR, None, "the catalog part it was measured as, or 'unknown'"),
    )
    ALARM_CLASS = "hold"

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.parts: StationParts | None = None

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        if self.ctx.services.station is not None:
            self.parts = station_parts(self)

    def work(self, image: Any, calibration: CameraPlane) -> Measurement:
        parts = self.parts or station_parts(self)
        return measure(image, parts.catalog, calibration.plane)

    def again(self, result: Measurement) -> str | None:
        if result.reasons == (NO_PART,) and self.left > 0:
            return "no part in the measuring camera's view"
        return None

    def finish(self, frame: Frame, result: Measurement) -> Status:
        m = result
        data = m.to_json()
        part_id = self.get_input("part_id") if self.has_input("part_id") else ""
        records = self.records()
        step = self.get_input("record_step") or "measured"
        if records is not None:
            try:
                if not part_id:
                    raise CellError("no record in progress")
                records.step(part_id, step, location="gripper", part_type=m.part or UNKNOWN, measurement=data,
                             verdict=m.verdict, reasons=list(m.reasons))
            except CellError:
                # Held, but no record is in progress (a restart with a part in the gripper): start one.
                part_id = records.begin(part_type=m.part or UNKNOWN, location="gripper", step="found_in_gripper")
                records.step(part_id, step, location="gripper", part_type=m.part or UNKNOWN, measurement=data,
                             verdict=m.verdict, reasons=list(m.reasons))
                self.set_output("part_id", part_id)
        self.set_output("verdict", m.verdict)
        self.set_output("reasons", list(m.reasons))
        self.set_output("measurement", data)
        self.set_output("part", m.part or UNKNOWN)
        telemetry = self.ctx.services.telemetry
        if telemetry is not None:
            values = {k: v for k, v in (("width_mm", m.width_mm), ("height_mm", m.height_mm)) if v is not None}
            values.update({f"hole{i}_diameter_mm": h.diameter_mm for i, h in enumerate(m.holes)})
            telemetry.publish("measurement", part_id=part_id, part=m.part, values=values, verdict=m.verdict,
                              reasons=list(m.reasons))
            telemetry.publish("part", part_id=part_id, step=step, location="gripper")
            if telemetry.active:
                self.publish_frame(frame, measurement_overlays(m))
        size = f"{m.width_mm:.3f} x {m.height_mm:.3f} mm" if m.width_mm is not None and m.height_mm is not None else "-"
        self.log(f"measured {m.part or 'unknown part'} {size}: {m.verdict}"
                 + (f" ({', '.join(m.reasons)})" if m.reasons else ""))
        return SUCCESS

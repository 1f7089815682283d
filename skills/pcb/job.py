"""The repair job: which components to take off a board, where the station expects them, and the
per-package figures (body height, hot-air profile) from the station's ``[job]`` table::

    [job]
    board = "pcb_demo_board.csv"        # the board file (docs/board-file.md)
    board_origin_mm = [180.0, 180.0]    # nominal robot-frame position of the board's (0, 0) on the fixture
    board_yaw_deg = 0.0                 # nominal rotation of the board's x axis
    board_z_mm = 20.0                   # nominal height of the board's top surface
    [job.heights_mm]                    # component body heights by package, mm
    default = 1.0
    "SOIC-8" = 1.5
    [job.profiles]                      # hot-air dwell profiles by package (skills.pcb.profile)
    default = "8:4, 1.5:9"

`NextComponent` walks the components flagged ``remove`` in file order: each time it is ticked it
starts a part record for the next one and puts where the station expects it on the blackboard; with
none left it returns FAILURE (the end of a ``KeepRunningUntilFailure`` loop). How many were visited
is the blackboard's ``index`` (the tree sets it to 0 when a board arrives), so a station that is
stopped and started again goes on where it was, and a new board starts from the first component.

A station halted in the middle of a component (Hold, Stop, Suspend) leaves that component's record
in progress. Ticked again, `NextComponent` finds it and outputs the same component once more, with
``resume_after`` saying where it goes on (`skills.pcb.resume`): after the lift or the drop with the
same record, or afresh under a new record with the cut-short one marked interrupted. A record still
in progress for another component (the board was taken off the fixture and the job started over)
is marked interrupted too. Without part records (a tree tried with ``cell tick``) it cannot tell,
and goes on with the next component.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from catalog.boards import BoardComponent, BoardLayout, load_board_file
from cell.records import PartRecord, PartRecords
from cell.station.tables import Table, station_table
from cell.tree.node import NodeError
from cell.tree.ports import FLOAT, FLOATS, INT, STR, DevicePort, InOutPort, OutputPort
from cell.tree.skill import Skill
from cell.tree.status import FAILURE, SUCCESS, Status
from devices.interfaces import VacuumGripper
from devices.params import ConfigError, Params
from skills.pcb.procedure import FAILURE_PORT
from skills.pcb.profile import DwellProfile
from skills.pcb.resume import AFRESH, resumption

DEFAULT_HEIGHT_MM = 1.0
DEFAULT_PROFILE = "8:4, 1.5:9"


def _by_package(table: Params, what: str, read: Any) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for key in list(table.keys()):
        try:
            values[key.upper()] = read(table, key)
        except ValueError as exc:
            if isinstance(exc, ConfigError):
                raise
            raise table.error(key, f"{what}: {exc}") from None
    return values


@dataclass(frozen=True)
class BoardJob:
    """The board, where it should lie, and what the station needs to know per package."""

    layout: BoardLayout
    board_file: Path
    origin_mm: tuple[float, float]
    yaw_rad: float
    surface_z_mm: float
    heights_mm: dict[str, float]
    profiles: dict[str, DwellProfile]

    @classmethod
    def from_params(cls, job: Params, station_dir: Path) -> BoardJob:
        board = job.get_path("board", base=station_dir)
        layout = load_board_file(board)       # its errors name the board file's line and column
        origin = job.get_floats("board_origin_mm", [0.0, 0.0], length=2)
        yaw = math.radians(job.get_float("board_yaw_deg", 0.0, min=-360.0, max=360.0))
        z = job.get_float("board_z_mm", 0.0)
        heights = _by_package(job.table("heights_mm", {}), "height",
                              lambda t, k: t.get_float(k, min=0.05, max=30.0))
        profiles = _by_package(job.table("profiles", {}), "profile",
                               lambda t, k: DwellProfile.parse(t.get_str(k)))
        job.finish()
        if not layout.to_remove():
            raise job.error("board", f"{board}: no component is flagged for removal (remove = yes)")
        return cls(layout, Path(board), (origin[0], origin[1]), yaw, z, heights, profiles)

    def nominal_xy(self, c: BoardComponent) -> tuple[float, float]:
        """Where the component is if the board lies exactly as the fixture holds it."""
        cos, sin = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return (self.origin_mm[0] + cos * c.x_mm - sin * c.y_mm, self.origin_mm[1] + sin * c.x_mm + cos * c.y_mm)

    def height_mm(self, c: BoardComponent) -> float:
        return self.heights_mm.get(c.package.upper(), self.heights_mm.get("DEFAULT", DEFAULT_HEIGHT_MM))

    def profile(self, c: BoardComponent) -> DwellProfile:
        fallback = self.profiles.get("DEFAULT", DwellProfile.parse(DEFAULT_PROFILE))
        return self.profiles.get(c.package.upper(), fallback)


BOARD_JOB: Table[BoardJob] = Table(
    "job", lambda table, tables: BoardJob.from_params(table, tables.directory),
    "the board to repair: board = \"FILE.csv\", where it lies, heights and profiles per package", required=True)


def board_job(node: Any) -> BoardJob:
    """The station's job, parsed when the station was built (a bad ``[job]`` names file and line)."""
    return station_table(node, BOARD_JOB)


class NextComponent(Skill):
    """The next component of the repair job: starts its part record and outputs where it should be
    (robot frame), its size, height and hot-air profile. FAILURE when every component was visited
    (then it starts over, for the next board). After a halt in the middle of a component it outputs
    that component again, with ``resume_after`` saying where it goes on (`skills.pcb.resume`)."""

    TABLES = (BOARD_JOB,)
    PORTS = (
        InOutPort("part_id", STR, "{part_id}", "the component's part record (read: the one begun last, to "
                                               "find a component a halt cut short)"),
        OutputPort("ref", STR, "{ref}", "reference designator"),
        OutputPort("package", STR, "{package}", "package name from the board file"),
        OutputPort("target", FLOATS, "{target}", "x;y: nominal centre in the robot frame, mm"),
        OutputPort("size", FLOATS, "{size}", "w;h: body outline along its own axes, mm"),
        OutputPort("nominal_z", FLOAT, "{nominal_z}", "nominal height of the board surface, mm"),
        OutputPort("height_mm", FLOAT, "{height_mm}", "body height above the board, mm"),
        OutputPort("profile", STR, "{profile}", "hot-air dwell profile for its package"),
        OutputPort("resume_after", STR, "{resume_after}", "'' for a component begun afresh; 'lifted' (on the "
                                                          "nozzle) or 'dropped' (in the scrap bin) for one a "
                                                          "halt cut short after that step"),
        InOutPort("index", INT, "{index}", "components of this board visited so far (0 when the board "
                                           "arrives); counts the one it outputs"),
        OutputPort("total", INT, "{total}", "components to remove from this board"),
        FAILURE_PORT,
    )
    DEVICES = (DevicePort("gripper", VacuumGripper, "the nozzle's vacuum pick-up: after a halt, whether the part "
                                                    "came off in the lift", default_role="vacuum", optional=True),)
    ASYNC = False

    def setup(self, **kwargs: Any) -> None:
        board_job(self)

    def update(self) -> Status:
        job = board_job(self)
        todo = job.layout.to_remove()
        index = self.get_input("index") if self.has_input("index") else 0
        if index < 0:
            raise NodeError(self, f"index {index} is negative: set it to 0 when a board arrives")
        records = self.ctx.services.records
        open_record = self.open_record(records)
        if open_record is not None and records is not None:   # a record is only open in a run that keeps them
            if 0 < index <= len(todo) and (open_record.data or {}).get("ref") == todo[index - 1].ref:
                return self.resume(records, job, todo, index, open_record)
            # The component it began belongs to a job that started over: a board taken away.
            self.interrupt(records, open_record, "its board's job started over (the board left the fixture)")
        if index >= len(todo):
            self.feedback_message = f"all {len(todo)} components of the board visited"
            return FAILURE
        c = todo[index]
        index += 1
        self.output(job, c, self.begin(records, job, c), index, len(todo), AFRESH)
        x, y = job.nominal_xy(c)
        self.log(f"component {index}/{len(todo)}: {c.ref} ({c.package}) expected at ({x:.2f}, {y:.2f}) mm")
        return SUCCESS

    def resume(self, records: PartRecords, job: BoardJob, todo: Sequence[BoardComponent], index: int,
               record: PartRecord) -> Status:
        """The component `record` belongs to, again, after a halt cut it short."""
        c = todo[index - 1]
        gripper = self.device.get("gripper")
        on_nozzle = bool(gripper.part_detected()) if gripper is not None else False
        how = resumption(record.last_step, on_nozzle)
        where = f"component {index}/{len(todo)}: {c.ref} ({c.package})"
        if how.redo:
            self.interrupt(records, record, "halted at step "
                                            f"'{record.last_step}' with the part on the board; done again")
            part_id = self.begin(records, job, c, retry_of=record.id)
            self.log(f"{where} again, from its alignment: the halt cut {record.id} short at step "
                     f"'{record.last_step}' ({part_id} now)")
        else:
            part_id = record.id
            note = ""
            if how.lifted_in_halt:
                note = ": it came off its pads in the lift the halt cut short"
                records.step(part_id, "lifted", location="nozzle", note=note[2:])
            self.log(f"{where} goes on after step '{how.after}' ({part_id}){note}")
        self.output(job, c, part_id, index, len(todo), how.after)
        return SUCCESS

    def open_record(self, records: PartRecords | None) -> PartRecord | None:
        """The record this skill began last, if it is still in progress in this run."""
        if records is None or not self.has_input("part_id"):
            return None
        part_id = self.get_input("part_id")
        return next((p for p in records.parts(run_id=records.run_id, status="in_progress") if p.id == part_id), None)

    def interrupt(self, records: PartRecords, record: PartRecord, why: str) -> None:
        """Close `record` as interrupted: its last step and place stay what they were."""
        records.step(record.id, "interrupted", location=record.location, reason=why)
        # The station works on one component at a time, so the run's only open record is this one.
        records.interrupt_open()
        self.log(f"part record {record.id} ({(record.data or {}).get('ref')}) interrupted: {why}", "warning")

    def begin(self, records: PartRecords | None, job: BoardJob, c: BoardComponent, **extra: Any) -> str:
        if records is None:
            return c.ref
        x, y = job.nominal_xy(c)
        part_id: str = records.begin(part_type=c.package or None, location=f"board:{c.ref}", ref=c.ref,
                                     nominal_mm=[round(x, 3), round(y, 3)], board=str(job.board_file), **extra)
        return part_id

    def output(self, job: BoardJob, c: BoardComponent, part_id: str, index: int, total: int, after: str) -> None:
        x, y = job.nominal_xy(c)
        for name, value in (("part_id", part_id), ("ref", c.ref), ("package", c.package), ("target", [x, y]),
                            ("size", [c.size_x_mm, c.size_y_mm]), ("nominal_z", job.surface_z_mm),
                            ("height_mm", job.height_mm(c)), ("profile", str(job.profile(c))),
                            ("resume_after", after), ("index", index), ("total", total), ("failure", {})):
            self.set_output(name, value)

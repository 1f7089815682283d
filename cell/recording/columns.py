"""Values gathered tick by tick and sent to rerun as columns, one chunk per entity per flush.

One ``rr.log`` of a scalar costs about 40 us on the cell PC and every call becomes its own row and,
after the SDK's batching, its own small chunk (about 1.3 kB of schema each on disk). A tick cannot
pay that per value. So each entity has a `Column` that the tick thread appends plain Python values
to (a list append, well under a microsecond), and `ColumnBatch.send` turns each column into numpy
arrays and one ``send_columns`` call every flush. Every row carries both timelines: `TICK` (the
station's tick count) and `STATION_TIME` (the station clock, simulated or wall, in seconds).

The batch has one lock: the tick thread holds it while it appends a tick's values, other threads
(the daemon's command handler, the image worker's drop counter) take it for their few rows.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
import rerun as rr

TICK = "tick"
STATION_TIME = "station_time"

C = TypeVar("C", bound="Column")


def time_columns(ticks: Sequence[int], times: Sequence[float]) -> list[rr.TimeColumn]:
    """Both timelines of a batch of rows."""
    return [rr.TimeColumn(TICK, sequence=np.asarray(ticks, dtype=np.int64)),
            rr.TimeColumn(STATION_TIME, duration=np.asarray(times, dtype=np.float64))]


def any_values(name: str, values: Sequence[Any]) -> list[Any]:
    """A component column of plain values under `name` (`rr.AnyValues`: ``part_id``, ``status``)."""
    columns: Any = rr.AnyValues.columns
    return list(columns(**{name: values}))


def send_row(rec: rr.RecordingStream, entity: str, tick: int, time_s: float, columns: Any) -> None:
    """One row at one tick (images and their overlays, sent from the image worker)."""
    rec.send_columns(entity, indexes=time_columns([tick], [time_s]), columns=columns)


class Column:
    """The rows of one entity since the last flush."""

    __slots__ = ("entity", "ticks", "times")

    def __init__(self, entity: str) -> None:
        self.entity = entity
        self.ticks: list[int] = []
        self.times: list[float] = []

    def __len__(self) -> int:
        return len(self.ticks)

    def components(self) -> list[Any]:
        raise NotImplementedError

    def clear(self) -> None:
        self.ticks.clear()
        self.times.clear()

    def send(self, rec: rr.RecordingStream) -> None:
        if not self.ticks:
            return
        rec.send_columns(self.entity, indexes=time_columns(self.ticks, self.times), columns=self.components())
        self.clear()


class ScalarColumn(Column):
    """`rr.Scalars`: one value per row, or `width` values (one series each, e.g. six joints).

    `tags` are text components on the same rows (``part_id``), so a plotted measurement says which
    part it belongs to.
    """

    __slots__ = ("tags", "values", "width")

    def __init__(self, entity: str, width: int = 1) -> None:
        super().__init__(entity)
        self.width = width
        self.values: list[Any] = []
        self.tags: dict[str, list[str]] = {}

    def add(self, tick: int, time_s: float, value: float | Sequence[float], **tags: str) -> None:
        self.ticks.append(tick)
        self.times.append(time_s)
        self.values.append(value)
        for key, text in tags.items():
            self.tags.setdefault(key, []).append(text)

    def components(self) -> list[Any]:
        values = np.asarray(self.values, dtype=np.float64).reshape(-1)
        scalars = rr.Scalars.columns(scalars=values)
        cols = list(scalars.partition([self.width] * len(self.ticks)) if self.width != 1 else scalars)
        for key, texts in self.tags.items():
            cols.extend(any_values(key, texts))
        return cols

    def clear(self) -> None:
        super().clear()
        self.values.clear()
        self.tags.clear()


class TextLogColumn(Column):
    """`rr.TextLog`: a line with a level (``INFO``, ``WARN``, ``ERROR``, ``DEBUG``), optionally tagged."""

    __slots__ = ("levels", "tags", "texts")

    def __init__(self, entity: str) -> None:
        super().__init__(entity)
        self.texts: list[str] = []
        self.levels: list[str] = []
        self.tags: dict[str, list[str]] = {}

    def add(self, tick: int, time_s: float, text: str, level: str = "INFO", **tags: str) -> None:
        self.ticks.append(tick)
        self.times.append(time_s)
        self.texts.append(text)
        self.levels.append(level)
        for key, value in tags.items():
            self.tags.setdefault(key, []).append(value)

    def components(self) -> list[Any]:
        cols = list(rr.TextLog.columns(text=self.texts, level=self.levels))
        for key, values in self.tags.items():
            cols.extend(any_values(key, values))
        return cols

    def clear(self) -> None:
        super().clear()
        self.texts.clear()
        self.levels.clear()
        self.tags.clear()


class StateColumn(Column):
    """`rr.StateChange`: the entity is in this state from this row on (a lane in the state view)."""

    __slots__ = ("states",)

    def __init__(self, entity: str) -> None:
        super().__init__(entity)
        self.states: list[str] = []

    def add(self, tick: int, time_s: float, state: str) -> None:
        self.ticks.append(tick)
        self.times.append(time_s)
        self.states.append(state)

    def components(self) -> list[Any]:
        return list(rr.StateChange.columns(state=self.states))

    def clear(self) -> None:
        super().clear()
        self.states.clear()


class TextListColumn(Column):
    """A list of texts per row under one component name (`rr.AnyValues`): the tree snapshots."""

    __slots__ = ("component", "lengths", "values")

    def __init__(self, entity: str, component: str) -> None:
        super().__init__(entity)
        self.component = component
        self.values: list[str] = []
        self.lengths: list[int] = []

    def add(self, tick: int, time_s: float, values: Sequence[str]) -> None:
        self.ticks.append(tick)
        self.times.append(time_s)
        self.values.extend(values)
        self.lengths.append(len(values))

    def components(self) -> list[Any]:
        return [column.partition(self.lengths) for column in any_values(self.component, self.values)]

    def clear(self) -> None:
        super().clear()
        self.values.clear()
        self.lengths.clear()


class PoseColumn(Column):
    """`rr.Transform3D` of a frame relative to its parent, from cell poses (mm, rotation vector rad).

    The 3D scene is in metres (the viewer's grid and camera assume them), so translations are
    divided by 1000 here, once per flush for the whole batch.
    """

    __slots__ = ("poses",)

    def __init__(self, entity: str) -> None:
        super().__init__(entity)
        self.poses: list[Sequence[float]] = []

    def add(self, tick: int, time_s: float, pose: Sequence[float]) -> None:
        self.ticks.append(tick)
        self.times.append(time_s)
        self.poses.append(pose)

    def components(self) -> list[Any]:
        poses = np.asarray(self.poses, dtype=np.float64).reshape(-1, 6)
        return list(rr.Transform3D.columns(translation=poses[:, :3] / 1000.0,
                                           quaternion=rotvec_to_quaternion(poses[:, 3:])))

    def clear(self) -> None:
        super().clear()
        self.poses.clear()


def rotvec_to_quaternion(rotvecs: np.ndarray) -> np.ndarray:
    """Rotation vectors (N x 3, axis * angle in rad) to quaternions (N x 4, x y z w), vectorised."""
    rv = np.asarray(rotvecs, dtype=np.float64).reshape(-1, 3)
    angle = np.linalg.norm(rv, axis=1)
    # sin(a/2)/a -> 1/2 as a -> 0; the guard keeps the identity exact instead of 0/0.
    safe = np.where(angle > 1e-12, angle, 1.0)
    k = np.where(angle > 1e-12, np.sin(angle / 2.0) / safe, 0.5)
    return np.column_stack([rv * k[:, None], np.cos(angle / 2.0)])


class ColumnBatch:
    """Every column with rows since the last flush, in the order the entities first appeared."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self._columns: dict[str, Column] = {}

    def column(self, entity: str, kind: type[C], factory: Callable[[], C] | None = None) -> C:
        """The column of `entity` (made on first use; an entity keeps one kind of column)."""
        col = self._columns.get(entity)
        if col is None:
            col = factory() if factory is not None else kind(entity)
            self._columns[entity] = col
        if not isinstance(col, kind):
            raise TypeError(f"entity {entity!r} is recorded as {type(col).__name__}, not {kind.__name__}")
        return col

    def scalar(self, entity: str, width: int = 1) -> ScalarColumn:
        return self.column(entity, ScalarColumn, lambda: ScalarColumn(entity, width))

    def text_log(self, entity: str) -> TextLogColumn:
        return self.column(entity, TextLogColumn)

    def state(self, entity: str) -> StateColumn:
        return self.column(entity, StateColumn)

    def pose(self, entity: str) -> PoseColumn:
        return self.column(entity, PoseColumn)

    def text_list(self, entity: str, component: str) -> TextListColumn:
        return self.column(entity, TextListColumn, lambda: TextListColumn(entity, component))

    def rows(self) -> int:
        return sum(len(c) for c in self._columns.values())

    def send(self, rec: rr.RecordingStream) -> int:
        """Send every non-empty column (one chunk each); returns the number of chunks sent."""
        sent = 0
        for col in self._columns.values():
            if len(col):
                col.send(rec)
                sent += 1
        return sent

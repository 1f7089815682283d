"""A simulated conveyor belt: objects ride from the master's drop point to the proximity sensor.

Paper 002, section III: "The conveyors move the objects to the position of the slave robot arm. The
object is detected by a proximity sensor fixed on the conveyor", and the slave's Arduino "reads the
signal from the proximity sensor to control the motor conveyor": the belt stops while an object is at
the sensor and runs again once it is taken. Objects behind the first one queue up at `spacing_mm`.
A stuck belt (`stuck`, the world's fault hook) does not move at all. Positions advance by the belt
speed times the step on the station clock.
"""

from __future__ import annotations

from devices.sorting.layout import ConveyorLayout
from worlds.sorting.objects import LineObject

_AT_SENSOR_MM = 0.5


class Belt:
    """One conveyor's motion and its proximity sensor."""

    def __init__(self, layout: ConveyorLayout, *, spacing_mm: float = 70.0) -> None:
        self.layout = layout
        self.spacing_mm = spacing_mm
        self.stuck = False
        self.objects: list[LineObject] = []     # front (nearest the sensor) first

    @property
    def place(self) -> str:
        return f"conveyor_{self.layout.number}"

    def put(self, obj: LineObject, s_mm: float, now: float) -> None:
        obj.s_mm = max(0.0, min(s_mm, self.layout.length_mm))
        obj.z = self.layout.belt_z_mm
        obj.move_to(self.place, now)
        self.objects.append(obj)
        self.objects.sort(key=lambda o: -o.s_mm)

    def take(self, obj: LineObject) -> None:
        self.objects.remove(obj)

    def sensor(self) -> bool:
        """The proximity sensor at the belt's end: an object is there."""
        return bool(self.objects) and self.objects[0].s_mm >= self.layout.length_mm - _AT_SENSOR_MM

    def running(self) -> bool:
        return not self.stuck and not self.sensor()

    def step(self, dt: float) -> None:
        if dt <= 0 or not self.running():
            return
        travel = self.layout.speed_mm_s * dt
        limit = self.layout.length_mm
        for obj in self.objects:
            obj.s_mm = min(obj.s_mm + travel, limit)
            limit = obj.s_mm - self.spacing_mm
            obj.x, obj.y = self.layout.point(obj.s_mm, self.layout.along(obj.x, obj.y)[1])

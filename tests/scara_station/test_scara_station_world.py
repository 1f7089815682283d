"""The simulated SCARA cell on its own: the cup's physics, the operator's plate exchange, the frame, the config."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scara_station_kit import station_copy, world_of

from algo.geometry import Pose
from cell.clock import SimClock
from devices.base import OpStatus
from devices.factory import BuildContext
from devices.params import ConfigError, Params
from devices.scara.sim_robot import SimulatedScara
from devices.vacuum.sim import SimVacuumGripper
from worlds.scara.world import ScaraCellWorld

CLEAR = [1.9, 1.0, 120.0]          # the station's joint position out of the camera's view


class Cell:
    """The world with its robot and cup built and connected, moved by hand."""

    def __init__(self, seed: int = 1) -> None:
        self.world = world_of(seed=seed, repeatability_mm=0.0)
        self.clock = self.world.clock
        assert isinstance(self.clock, SimClock)
        robot = self.world.device(BuildContext("robot", "clearcore", Params({"port": "/dev/ttyACM0"}), self.clock,
                                               Path("."), world=self.world))
        gripper = self.world.device(BuildContext("gripper", "io_vacuum", Params({"io": "robot", "output": "io0"}),
                                                 self.clock, Path("."), world=self.world, lookup=lambda r: robot))
        assert isinstance(robot, SimulatedScara) and isinstance(gripper, SimVacuumGripper)
        self.robot, self.gripper = robot, gripper
        robot.connect(1.0)
        self.move_joints([-0.80377, 1.76196, 120.0])

    def settle(self, seconds: float = 0.3) -> None:
        for _ in range(round(seconds / self.clock.step_s)):
            self.clock.advance()
            self.world.step(self.clock.now())

    def move_joints(self, joints: list[float]) -> None:
        status = self.robot.move_joints(joints, 3.0, 20.0)
        self._wait(status)

    def move(self, x: float, y: float, z: float) -> None:
        self._wait(self.robot.move_linear(Pose(x, y, z), 400.0, 4000.0))

    def _wait(self, status: OpStatus[None]) -> None:
        for _ in range(5000):
            if status.done:
                break
            self.clock.advance()
            self.world.step(self.clock.now())
        assert status.success, status

    def vacuum(self, on: bool) -> None:
        self.gripper.set_vacuum(on)
        self.settle()


def test_the_cup_seals_only_square_on_a_cylinder_top() -> None:
    cell = Cell()
    target = cell.world.standing()[0]
    top = cell.world.layout.cylinder_top_z
    for dx, dz, sealed in ((5.5, 0.0, False), (0.0, 3.0, False), (0.0, 10.0, False), (4.5, 1.5, True)):
        cell.move(target.x + dx, target.y, top + 40.0)
        cell.move(target.x + dx, target.y, top + dz)
        cell.vacuum(True)
        assert cell.gripper.part_detected() is sealed, (dx, dz)
        if not sealed:
            cell.vacuum(False)
    assert target.where == "gripper"
    assert cell.gripper.held_part == target.id
    assert target.offset[0] == pytest.approx(-4.5, abs=0.01)


@pytest.mark.parametrize(("off_mm", "result"), [(0.8, "in_hole"), (1.3, "on_rim")])
def test_a_cylinder_drops_in_only_within_the_clearance(off_mm: float, result: str) -> None:
    cell = Cell()
    target = cell.world.standing()[0]
    top = cell.world.layout.cylinder_top_z
    cell.move(target.x, target.y, top + 40.0)
    cell.move(target.x, target.y, top)
    cell.vacuum(True)
    cell.move(target.x, target.y, top + 40.0)
    plate = cell.world.plate
    assert plate.hole is not None
    hx, hy = plate.hole[0] + off_mm / math.sqrt(2.0), plate.hole[1] - off_mm / math.sqrt(2.0)
    cell.move(hx, hy, top + 40.0)
    cell.move(hx, hy, top)
    cell.vacuum(False)
    placement = cell.world.placements[-1]
    assert placement.result == result
    assert placement.error == pytest.approx((off_mm / math.sqrt(2.0), -off_mm / math.sqrt(2.0)), abs=0.06)
    # The operator swaps the plate only once the arm has left region B.
    cell.move(hx, hy, top + 40.0)
    assert cell.world.plate is plate
    cell.move_joints(CLEAR)
    cell.settle(0.1)
    assert cell.world.plate is not plate and cell.world.plate.filled_by is None


def test_a_cylinder_let_go_over_the_table_is_dropped() -> None:
    cell = Cell()
    target = cell.world.standing()[0]
    top = cell.world.layout.cylinder_top_z
    cell.move(target.x, target.y, top + 40.0)
    cell.move(target.x, target.y, top)
    cell.vacuum(True)
    cell.move(300.0, 100.0, 80.0)
    cell.vacuum(False)
    assert cell.world.placements[-1].result == "dropped"
    assert cell.world.placements[-1].error is None


def test_region_a_is_refilled_when_empty_and_the_arm_has_left() -> None:
    cell = Cell()
    world = cell.world
    first = {c.id for c in world.standing()}
    top = world.layout.cylinder_top_z
    for cyl in list(world.standing())[:-1]:
        cyl.where = "removed"
    last = world.standing()[0]
    cell.move(last.x, last.y, top + 40.0)
    cell.move(last.x, last.y, top)
    cell.vacuum(True)
    cell.settle(0.1)
    assert world.standing() == []                   # the arm is still over region A
    cell.move_joints(CLEAR)
    cell.settle(0.1)
    fresh = {c.id for c in world.standing()}
    assert len(fresh) == world.layout.cylinders_per_batch and not fresh & first


def test_the_frame_shows_the_hole_where_the_camera_model_puts_it() -> None:
    world = world_of(seed=8)
    plate = world.sim_set_plate(370.0, 10.0, 0.2, (10.0, 5.0))
    assert plate.hole is not None
    image = world.frame()
    model = world.camera.model
    z = world.layout.plate_top_z
    r = world.layout.hole_diameter_mm / 2
    centre = model.project(np.array([[plate.hole[0], plate.hole[1], z]]))[0]
    just_in = model.project(np.array([[plate.hole[0] + r - 1.0, plate.hole[1], z]]))[0]
    just_out = model.project(np.array([[plate.hole[0] + r + 1.0, plate.hole[1], z]]))[0]

    def at(p: np.ndarray) -> int:
        return int(image[round(p[1]), round(p[0])])

    lighting = world.camera.lighting
    assert abs(at(centre) - lighting.background) < 25 and abs(at(just_in) - lighting.background) < 25
    assert abs(at(just_out) - lighting.part) < 35
    assert image.shape == (model.size[1], model.size[0]) and image.dtype == np.uint8


def test_the_same_seed_renders_the_same_scene_and_noise() -> None:
    a, b, c = world_of(seed=9), world_of(seed=9), world_of(seed=10)
    assert np.array_equal(a.frame(), b.frame())
    assert not np.array_equal(a.frame(), c.frame())


def test_a_region_out_of_view_is_a_config_error_naming_the_key(tmp_path: Path) -> None:
    path = station_copy(tmp_path, replace={r"^region_b = \{.*$": 'region_b = { x = [310.0, 520.0], y = [-80.0, 80.0] }'})
    with pytest.raises(ConfigError) as err:
        world_of(path)
    text = str(err.value)
    assert "sim.region_b" in text and "not wholly in the camera's view" in text
    assert f"{path}:" in text


def test_a_hole_narrower_than_the_cylinder_is_a_config_error(tmp_path: Path) -> None:
    path = station_copy(tmp_path, replace={r"hole_diameter_mm = 22.0": "hole_diameter_mm = 19.0"})
    with pytest.raises(ConfigError, match=r"sim.plate.hole_diameter_mm: the hole \(19 mm\) must be wider"):
        world_of(path)


def test_an_unknown_sim_key_is_refused(tmp_path: Path) -> None:
    path = station_copy(tmp_path, append="\n[sim.lamp]\nwatts = 3\n")
    with pytest.raises(ConfigError, match=r"sim\.lamp: unknown key"):
        world_of(path)


def test_the_world_builds_no_device_it_does_not_have() -> None:
    world = world_of()
    with pytest.raises(ValueError, match="has no 'laser' device"):
        world.device(BuildContext("laser", "laser", Params({}), world.clock, Path("."), world=world))


def test_world_is_a_world() -> None:
    assert isinstance(world_of(), ScaraCellWorld)

"""Fixtures of the PCB repair tests: the simulated board world and a laser calibration taken on a plain
panel with the same end-effector (both built once per session: they are read-only in the tests that
share them)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from algo.geometry import Pose
from algo.vision import laser
from catalog.boards import BoardLayout
from cell.clock import SimClock
from worlds.pcb.demo import demo_board
from worlds.pcb.render import plain_panel
from worlds.pcb.world import PcbWorld

CAL_DEPTHS = [200.0, 225.0, 250.0, 275.0, 300.0, 325.0, 350.0, 375.0, 400.0]
DEPTH_EXPOSURE = 0.5


def _make_world(seed: int = 7) -> PcbWorld:
    return PcbWorld(demo_board(), rng=np.random.default_rng(seed), clock=SimClock())


@pytest.fixture
def new_world() -> Callable[..., PcbWorld]:
    """A fresh demo-board world for a test that changes it: ``new_world(seed)``."""
    return _make_world


@pytest.fixture(scope="session")
def shared_world() -> PcbWorld:
    """The demo board at the depth-frame exposure; read-only for the tests that share it."""
    world = _make_world()
    world.set_exposure(DEPTH_EXPOSURE)
    return world


@pytest.fixture(scope="session")
def calibration_panel(shared_world: PcbWorld) -> PcbWorld:
    card = PcbWorld(BoardLayout(()), rng=np.random.default_rng(3), clock=SimClock(),
                    features=plain_panel(160.0, 100.0), laser_rays=shared_world.laser_rays)
    card.set_exposure(DEPTH_EXPOSURE)
    return card


def _panel_pose(card: PcbWorld, depth: float, yaw: float = 0.3) -> Pose:
    x, y = card.board_to_world(80.0, 50.0)
    return Pose(x, y, card.config.board_z_mm + depth, 0.0, 0.0, yaw)


@pytest.fixture(scope="session")
def panel_view(calibration_panel: PcbWorld) -> Callable[[float], np.ndarray]:
    """The plain panel seen from `depth` mm (both spots on bare mask)."""
    return lambda depth: calibration_panel.render(_panel_pose(calibration_panel, depth))


@pytest.fixture(scope="session")
def calibration_images(panel_view: Callable[[float], np.ndarray]) -> list[np.ndarray]:
    return [panel_view(d) for d in CAL_DEPTHS]


@pytest.fixture(scope="session")
def calibration(calibration_images: list[np.ndarray]) -> laser.LaserCalibration:
    return laser.calibrate_from_images(calibration_images, CAL_DEPTHS)

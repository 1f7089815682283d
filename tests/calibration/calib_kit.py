"""Shared truth for the calibration tests: the simulated cameras, board and rig (no fixtures here)."""

from __future__ import annotations

import cv2
import numpy as np

from worlds.imaging.calibration_boards import BoardTruth, CameraTruth, Optics

# A 640 x 480 camera with an ordinary lens (k3 = 0) and an off-centre principal point.
CAMERA = CameraTruth.pinhole(640, 480, 600.0, dist=(-0.18, 0.06, 0.0004, -0.0006, 0.0), principal=(323.5, 236.2))
BOARD = BoardTruth(9, 6, 15.0)
OPTICS = Optics(blur_px=1.0, noise=2.0)
DISTANCE_MM = (180.0, 330.0)

# The sorting line's rig (seed 002, sec. VI): two parallel cameras 60 mm apart; here the right one is
# turned slightly and has its own intrinsics, so nothing in the fit can lean on symmetry.
RIGHT_CAMERA = CameraTruth.pinhole(640, 480, 610.0, dist=(-0.15, 0.05, -0.0003, 0.0005, 0.0), principal=(318.0, 242.0))
RIG_ROTATION = cv2.Rodrigues(np.array([0.004, -0.03, 0.006]))[0]
RIG_TRANSLATION = np.array([-60.0, 0.4, 0.8])

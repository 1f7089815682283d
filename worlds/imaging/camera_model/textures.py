"""Surface textures of the second image model: a woven table cloth, a diffuser, brushed metal."""

from __future__ import annotations

import math

import cv2
import numpy as np


def smooth_noise(shape: tuple[int, int], scale_px: float, rng: np.random.Generator) -> np.ndarray:
    """Zero-mean, unit-variance noise correlated over about `scale_px` pixels."""
    h, w = shape
    white = rng.standard_normal((h, w)).astype(np.float32)
    if scale_px > 0.3:
        white = np.asarray(cv2.GaussianBlur(white, (0, 0), sigmaX=scale_px), dtype=np.float32)
    sd = float(white.std()) or 1.0
    return np.asarray((white - white.mean()) / sd, dtype=np.float32)


def woven(shape: tuple[int, int], pitch_px: float, angle_rad: float, rng: np.random.Generator) -> np.ndarray:
    """A plain weave: two sets of threads crossing at right angles, over and under in turn, with
    thread-to-thread irregularity. Zero mean, about unit amplitude."""
    h, w = shape
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    u = (c * x + s * y) / pitch_px + rng.uniform(0, 1)
    v = (-s * x + c * y) / pitch_px + rng.uniform(0, 1)
    # Each thread is bright in its middle; which set is on top alternates cell by cell.
    warp = np.cos(2.0 * math.pi * u) ** 2
    weft = np.cos(2.0 * math.pi * v) ** 2
    over = (np.floor(u * 2.0) + np.floor(v * 2.0)) % 2
    cloth = np.where(over > 0, warp, weft).astype(np.float32)
    cloth += 0.35 * smooth_noise(shape, 0.7 * pitch_px, rng)
    return np.asarray((cloth - cloth.mean()) / (cloth.std() or 1.0), dtype=np.float32)


def brushed(shape: tuple[int, int], angle_rad: float, rng: np.random.Generator) -> np.ndarray:
    """Brushed metal: fine streaks along one direction. Zero mean, unit variance."""
    h, w = shape
    white = rng.standard_normal((h, w)).astype(np.float32)
    length = 15
    k = np.zeros((length, length), np.float32)
    k[length // 2, :] = 1.0 / length
    rot = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), -math.degrees(angle_rad), 1.0)
    k = np.asarray(cv2.warpAffine(k, rot, (length, length)), dtype=np.float32)
    k /= k.sum() or 1.0
    streaks = cv2.filter2D(white, -1, k)
    return np.asarray((streaks - streaks.mean()) / (streaks.std() or 1.0), dtype=np.float32)

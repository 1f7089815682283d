"""Lens and sensor of the second image model: PSF, illumination fall-off, noise, saturation, JPEG."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True, slots=True)
class Lens:
    """Blur of one camera: a Gaussian (aberrations, sensor crosstalk), a defocus disc, motion.

    `motion_px` is the length of the straight path the image moves during the exposure (a flange
    camera still settling after the move), centred on the pose the frame is stamped with.
    """

    sigma_px: float = 0.8
    defocus_radius_px: float = 0.6
    motion_px: float = 0.0
    motion_angle_rad: float = 0.0

    def kernel(self) -> np.ndarray:
        """The PSF as a normalised 2-D kernel (odd size), built on a 5x finer grid and binned."""
        fine = 5
        reach = 3.0 * self.sigma_px + self.defocus_radius_px + 0.5 * self.motion_px + 1.0
        half = max(1, math.ceil(reach))
        n = (2 * half + 1) * fine
        c = (np.arange(n) + 0.5) / fine - (half + 0.5)
        x, y = np.meshgrid(c, c)
        psf = np.zeros((n, n))
        # The motion path sampled at 9 points, each a defocus disc convolved with a Gaussian.
        steps = np.linspace(-0.5, 0.5, 9) * self.motion_px if self.motion_px > 0 else np.zeros(1)
        dx, dy = math.cos(self.motion_angle_rad), math.sin(self.motion_angle_rad)
        for s in steps:
            r = np.hypot(x - s * dx, y - s * dy)
            if self.defocus_radius_px > 0:
                disc = np.clip(self.defocus_radius_px + 0.5 / fine - r, 0.0, 1.0 / fine) * fine
            else:
                disc = (r < 0.5 / fine).astype(float)
            psf += disc
        psf = np.asarray(cv2.GaussianBlur(psf, (0, 0), sigmaX=max(self.sigma_px * fine, 0.3)), dtype=float)
        binned = psf.reshape(2 * half + 1, fine, 2 * half + 1, fine).sum(axis=(1, 3))
        return np.asarray(binned / binned.sum(), dtype=np.float32)

    def apply(self, image: np.ndarray) -> np.ndarray:
        return np.asarray(cv2.filter2D(image, cv2.CV_32F, self.kernel(), borderType=cv2.BORDER_REFLECT))


def illumination(size: tuple[int, int], focal_px: float, gradient: tuple[float, float],
                 vignetting: float, tilt_rad: float = 0.0) -> np.ndarray:
    """Relative irradiance per pixel: natural vignetting (cos^4 of the field angle, scaled so the
    corner falls by `vignetting`) times a linear light gradient across the frame."""
    w, h = size
    u = np.arange(w, dtype=np.float32) - (w - 1) / 2.0
    v = np.arange(h, dtype=np.float32) - (h - 1) / 2.0
    r2 = u[None, :] ** 2 + v[:, None] ** 2
    corner2 = ((w - 1) / 2.0) ** 2 + ((h - 1) / 2.0) ** 2
    # cos^4(atan(r / f)) = 1 / (1 + r^2 / f^2)^2: choose f so the corner reaches 1 - vignetting.
    if vignetting > 0:
        f2 = corner2 / (1.0 / math.sqrt(1.0 - vignetting) - 1.0)
        fall = 1.0 / (1.0 + r2 / f2) ** 2
    else:
        fall = np.ones_like(r2)
    c, s = math.cos(tilt_rad), math.sin(tilt_rad)
    gx, gy = gradient
    lin = 1.0 + gx * (c * u[None, :] - s * v[:, None]) / w + gy * (s * u[None, :] + c * v[:, None]) / h
    return np.asarray(fall * lin, dtype=np.float32)


@dataclass(frozen=True, slots=True)
class Sensor:
    """A CMOS sensor: electrons per 8-bit level, read noise, saturation; JPEG if the camera sends it.

    Shot noise is Poisson in electrons (EMVA 1288, section 2): with `full_well_e` at level 255 a
    level of 128 carries sqrt(128 * k) electrons of noise, k = full_well / 255.
    """

    full_well_e: float = 6000.0
    read_noise_dn: float = 1.8
    dark_level_dn: float = 2.0
    jpeg_quality: int | None = None

    def expose(self, irradiance_dn: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """8-bit frame from the noise-free signal in levels (mono or BGR)."""
        k = self.full_well_e / 255.0
        signal = np.clip(irradiance_dn, 0.0, None).astype(np.float32)
        # Shot and read noise as one Gaussian of their summed variance (one draw per pixel); below
        # 20 electrons, where the Gaussian is a poor stand-in, real Poisson draws replace the shot part.
        sd = np.sqrt(signal / np.float32(k) + np.float32(self.read_noise_dn ** 2))
        dn = signal + sd * rng.standard_normal(signal.shape, dtype=np.float32) + np.float32(self.dark_level_dn)
        low = signal * np.float32(k) < 20.0
        if low.any():
            read = self.read_noise_dn * rng.standard_normal(int(low.sum()), dtype=np.float32)
            dn[low] = rng.poisson(signal[low] * k).astype(np.float32) / np.float32(k) + read + self.dark_level_dn
        frame = np.clip(np.rint(dn), 0, 255).astype(np.uint8)
        if self.jpeg_quality is not None:
            frame = jpeg(frame, self.jpeg_quality)
        return frame


def jpeg(frame: np.ndarray, quality: int) -> np.ndarray:
    """The frame after a JPEG round trip (OpenCV's encoder: 4:2:0 chroma for colour)."""
    ok, buf = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    flag = cv2.IMREAD_COLOR if frame.ndim == 3 else cv2.IMREAD_GRAYSCALE
    return np.asarray(cv2.imdecode(buf, flag))

"""Poses as the cell writes them.

Units, everywhere in the cell: positions in millimetres, orientations as a rotation vector
(axis * angle) in radians, as a UR controller reports `getActualTCPPose` (which is in metres; the UR
adapter converts). A SCARA's tool yaw is the rotation vector (0, 0, yaw). Joint positions are in the
robot's own units: radians for revolute joints, millimetres for prismatic ones.

Text form, as BehaviorTree.CPP writes a list in a port: ``x;y;z;rx;ry;rz``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Pose:
    """A tool pose in a robot's base frame: mm and a rotation vector in rad."""

    x: float
    y: float
    z: float
    rx: float = 0.0
    ry: float = 0.0
    rz: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Pose:
        """Parse ``x;y;z;rx;ry;rz`` (6 numbers) or ``x;y;z`` (orientation zero)."""
        parts = [p.strip() for p in text.split(";")]
        if len(parts) not in (3, 6):
            raise ValueError(f"a pose is 'x;y;z;rx;ry;rz' (6 numbers, mm and rad), got {text!r}")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"a pose is 'x;y;z;rx;ry;rz' (6 numbers, mm and rad), got {text!r}") from None
        return cls(*values)

    @classmethod
    def from_seq(cls, values: Sequence[float]) -> Pose:
        if len(values) not in (3, 6):
            raise ValueError(f"a pose has 3 or 6 numbers, got {len(values)}")
        return cls(*(float(v) for v in values))

    def __iter__(self) -> Iterator[float]:
        yield from (self.x, self.y, self.z, self.rx, self.ry, self.rz)

    def as_list(self) -> list[float]:
        return [self.x, self.y, self.z, self.rx, self.ry, self.rz]

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in self)

    def position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z], dtype=float)

    def distance_to(self, other: Pose) -> float:
        return math.dist((self.x, self.y, self.z), (other.x, other.y, other.z))

    def moved(self, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> Pose:
        return Pose(self.x + dx, self.y + dy, self.z + dz, self.rx, self.ry, self.rz)

    def rotation_matrix(self) -> np.ndarray:
        return rotvec_to_matrix((self.rx, self.ry, self.rz))

    def __str__(self) -> str:
        return ";".join(f"{v:.6g}" for v in self)


def rotvec_to_matrix(rv: Sequence[float]) -> np.ndarray:
    """Rodrigues' formula: rotation vector (rad) to a 3x3 rotation matrix."""
    v = np.asarray(rv, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def matrix_to_rotvec(r: np.ndarray) -> tuple[float, float, float]:
    """Inverse of `rotvec_to_matrix` (angle in [0, pi])."""
    cos_a = max(-1.0, min(1.0, (float(np.trace(r)) - 1.0) / 2.0))
    angle = math.acos(cos_a)
    if angle < 1e-12:
        return (0.0, 0.0, 0.0)
    if math.pi - angle < 1e-6:
        # Near 180 deg the antisymmetric part vanishes: take the axis from the symmetric part.
        m = (r + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(m), 0.0, None))
        i = int(np.argmax(axis))
        axis = m[:, i] / math.sqrt(m[i, i])
        return tuple(float(a * angle) for a in axis)  # type: ignore[return-value]
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (2.0 * math.sin(angle))
    return tuple(float(a * angle) for a in axis)  # type: ignore[return-value]

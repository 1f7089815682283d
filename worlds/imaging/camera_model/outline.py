"""Part outlines as a real part has them: every corner rounded by a small fillet."""

from __future__ import annotations

import math

import numpy as np


def rounded(loop: np.ndarray, radius: float, arc_step_rad: float = math.radians(6.0)) -> np.ndarray:
    """`loop` with each corner replaced by a circular arc of `radius` tangent to both edges.

    The radius shrinks at a corner whose edges are too short to hold it (at most 40 % of the
    shorter edge). Convex and concave corners alike: a milled inside corner is rounded by the
    cutter, an outside corner by deburring. Corners flatter than 3 degrees are left as they are.
    """
    p = np.asarray(loop, dtype=float).reshape(-1, 2)
    n = len(p)
    if radius <= 0 or n < 3:
        return p
    out: list[np.ndarray] = []
    for i in range(n):
        prev, here, nxt = p[i - 1], p[i], p[(i + 1) % n]
        a, b = prev - here, nxt - here
        la, lb = float(np.hypot(*a)), float(np.hypot(*b))
        if la < 1e-9 or lb < 1e-9:
            continue
        ua, ub = a / la, b / lb
        cos_t = float(np.clip(ua @ ub, -1.0, 1.0))
        theta = math.acos(cos_t)                  # interior angle between the two edges
        if math.pi - theta < math.radians(3.0):
            out.append(here)
            continue
        # Tangent points sit r / tan(theta / 2) from the corner along each edge.
        t = radius / math.tan(0.5 * theta)
        t = min(t, 0.4 * min(la, lb))
        r = t * math.tan(0.5 * theta)
        pa, pb = here + ua * t, here + ub * t
        bis = ua + ub
        bis /= np.hypot(*bis)
        centre = here + bis * (r / math.sin(0.5 * theta))
        a0 = math.atan2(*(pa - centre)[::-1])
        a1 = math.atan2(*(pb - centre)[::-1])
        sweep = (a1 - a0 + math.pi) % (2.0 * math.pi) - math.pi
        k = max(2, int(abs(sweep) / arc_step_rad) + 1)
        ang = a0 + sweep * np.linspace(0.0, 1.0, k + 1)
        out.extend(centre + r * np.column_stack([np.cos(ang), np.sin(ang)]))
    return np.asarray(out)

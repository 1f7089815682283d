"""SCARA inverse kinematics: our closed form next to a numerical solve, on the same points.

The paper (seed 000, section 2.2.2) solves the SCARA's inverse kinematics numerically with MATLAB's
``fsolve``. The baseline here is the same idea in numpy (scipy is not installed): a damped Newton
(Levenberg-Marquardt) iteration on the two planar equations from a fixed start, as ``fsolve`` would
run from a fixed initial guess. Both solve the same reachable targets (made by the forward kinematics
from random joints inside the limits); for each: microseconds per call, the largest forward-kinematics
error of its answer, and for Newton how often it failed or landed in the other elbow.

    python bench/scara_ik.py --json [--points 2000]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from algo.geometry import Pose
from devices.scara.kinematics import ScaraKinematics, wrap_angle


def newton_ik(kin: ScaraKinematics, pose: Pose, start: tuple[float, float],
              tol_mm: float = 1e-10, max_iter: int = 200) -> tuple[tuple[float, ...], int, bool]:
    """Levenberg-Marquardt on x, y = FK(t1, t2) (what ``fsolve``'s trust-region method amounts to on
    two equations): a damped Newton step, accepted when it lowers the error, with the damping
    lowered after a good step and raised after a bad one. Returns (joints, iterations, converged)."""
    l1, l2 = kin.config.l1, kin.config.l2
    target = np.array([pose.x, pose.y])

    def residual(q: np.ndarray) -> np.ndarray:
        return target - np.array([l1 * math.cos(q[0]) + l2 * math.cos(q[0] + q[1]),
                                  l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1])])

    q = np.array(start, dtype=float)
    error = residual(q)
    cost = float(error @ error)
    damping = 1.0
    for iteration in range(1, max_iter + 1):
        if math.sqrt(cost) < tol_mm:
            return (float(q[0]), float(q[1]), pose.z), iteration, True
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        jac = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
        hessian = jac.T @ jac
        step = np.linalg.solve(hessian + damping * np.diag(np.diag(hessian) + 1e-9), jac.T @ error)
        trial = q + step
        trial_error = residual(trial)
        trial_cost = float(trial_error @ trial_error)
        if trial_cost < cost:
            q, error, cost = trial, trial_error, trial_cost
            damping = max(damping / 10.0, 1e-12)
        else:
            damping = min(damping * 10.0, 1e12)
    return (float(q[0]), float(q[1]), pose.z), max_iter, math.sqrt(cost) < tol_mm


def _targets(kin: ScaraKinematics, count: int, seed: int) -> list[tuple[Pose, tuple[float, ...]]]:
    rng = np.random.default_rng(seed)
    t1, t2, d3 = kin.config.axes[:3]
    out: list[tuple[Pose, tuple[float, ...]]] = []
    while len(out) < count:
        q = (float(rng.uniform(t1.low, t1.high)), float(rng.uniform(t2.low, t2.high)),
             float(rng.uniform(d3.low, d3.high)))
        if kin.joints_error(q) is None:
            out.append((kin.forward(q), q))
    return out


def _time_per_call(fn: Callable[[Any], object], items: Sequence[Any], repeats: int = 3) -> float:
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for item in items:
            fn(item)
        best = min(best, time.perf_counter() - start)
    return best / len(items) * 1e6


def run(points: int, seed: int) -> dict[str, object]:
    kin = ScaraKinematics()
    targets = _targets(kin, points, seed)
    elbows = [kin.elbow_of(q) for _, q in targets]

    closed = [kin.inverse(pose, elbow) for (pose, _), elbow in zip(targets, elbows)]
    closed_err = max(kin.forward(q).distance_to(pose) for q, (pose, _) in zip(closed, targets))
    closed_us = _time_per_call(lambda item: kin.inverse(item[0][0], item[1]), list(zip(targets, elbows)))

    start = kin.home_joints()[:2]
    solved = [newton_ik(kin, pose, (start[0], start[1])) for pose, _ in targets]
    newton_err = max(kin.forward(q).distance_to(pose) for (q, _, _), (pose, _) in zip(solved, targets))
    converged_err = max((kin.forward(q).distance_to(pose) for (q, _, ok), (pose, _) in zip(solved, targets)
                         if ok), default=math.nan)
    # Newton knows nothing of limits: count answers outside them even after wrapping the angles.
    outside = sum(1 for q, _, ok in solved
                  if ok and kin.joints_error((wrap_angle(q[0]), wrap_angle(q[1]), q[2])) is not None)
    newton_us = _time_per_call(lambda item: newton_ik(kin, item[0], (start[0], start[1])), targets)
    wrong_elbow = sum(1 for (q, _, ok), elbow in zip(solved, elbows) if ok and kin.elbow_of(q) != elbow)
    return {
        "benchmark": "scara_ik",
        "points": points,
        "seed": seed,
        "arm": {"l1_mm": kin.config.l1, "l2_mm": kin.config.l2},
        "closed_form": {
            "us_per_call": round(closed_us, 2),
            "max_fk_error_mm": closed_err,
            "failures": 0,
        },
        "newton_numpy": {
            "us_per_call": round(newton_us, 2),
            "max_fk_error_mm": newton_err,
            "max_fk_error_converged_mm": converged_err,
            "converged_outside_limits": outside,
            "mean_iterations": round(statistics.fmean(it for _, it, _ in solved), 2),
            "not_converged": sum(1 for _, _, ok in solved if not ok),
            "other_elbow": wrong_elbow,
            "start": [round(v, 6) for v in start],
        },
        "speedup": round(newton_us / closed_us, 1),
        "baseline": "paper: MATLAB fsolve (no timing given); here a damped Newton loop in numpy",
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--points", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    result = run(args.points, args.seed)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, label in (("closed_form", "closed form "), ("newton_numpy", "newton numpy")):
            row: Any = result[key]
            print(f"{label}  {row['us_per_call']:8.2f} us/call  max FK error {row['max_fk_error_mm']:.2e} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())

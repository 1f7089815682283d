"""The zone check's cost per tick: the tool point in a box (the model before issue 24) next to the
whole-arm geometry (a capsule per link from each arm's kinematics, the tool, a held part).

One line tick of the proof (`worlds.line.world`) judges two arms: the UR5 and the SCARA of
trees/line.toml, each at seeded random joints inside its limits. Measured per tick, in microseconds:

- ``tool_point``: both tools' poses from forward kinematics, each tested against the zone box;
- ``bodies``: both arms' capsules from their kinematics (UR5: 8 links and the tool; SCARA: 4 links
  and the tool; a held part on each), each body tested against the zone, and the smallest distance
  between the two bodies (every pair of capsules);
- ``service``: what one station's zone service does per tick: its robot's capsules against its zone;
- ``polyhedron``: ``bodies`` with the zone given as a convex polyhedron (the same box as 8 corners).

The forward kinematics is in every row (the world needs it either way); ``ratio`` is bodies over
tool point. The line ticks at 50 Hz: 20 000 us per tick of budget for three stations.

    python bench/zone_geometry.py --json [--ticks 2000] [--seed 1]
    python bench/zone_geometry.py --svg docs/zone-volumes.svg     # the drawing in docs/zone-handshake.md
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from algo.geometry import Pose
from devices.collision.arms import ArmVolumes, ScaraBody, UR5Body
from devices.collision.shapes import BoxVolume, PolyhedronVolume, ZoneVolume, min_distance
from devices.scara.kinematics import ScaraKinematics
from devices.ur.kinematics import URKinematics

ZONE = BoxVolume((340.0, 560.0), (-460.0, -200.0), (-50.0, 600.0))   # trees/line.toml, line frame
SCARA_BASE = (450.0, -700.0, 0.0)


def timed(fn: Callable[[int], Any], ticks: int, repeats: int = 5) -> float:
    """Median over `repeats` of the mean microseconds per call of fn(i), i = 0 .. ticks - 1."""
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        for i in range(ticks):
            fn(i)
        runs.append((time.perf_counter() - start) / ticks * 1e6)
    return statistics.median(runs)


# The UR5 reaching across the zone (tests/scenarios/line/elbow_across_the_zone) and the SCARA at its
# clear pose (trees/line_scara.toml), for the drawing.
REACHING = [2.59983, -0.64563, 0.80586, -1.73103, -1.57079, -0.54177]
SCARA_CLEAR = Pose(250.0, 200.0, 150.0)


def svg(path: str) -> None:
    """Side (x-z) and top (x-y) views of both arms' capsules and the zone, line frame: an orthographic
    view of a capsule is a stroke of its diameter with round caps, so the drawing is exact."""
    ur_kin, scara_kin = URKinematics(), ScaraKinematics()
    vol = ArmVolumes()
    ur = UR5Body(ur_kin, vol).capsules(REACHING, ur_kin.forward(REACHING))
    sq = scara_kin.inverse(SCARA_CLEAR)
    sc = [c.moved(SCARA_BASE) for c in ScaraBody(scara_kin, vol).capsules(sq, scara_kin.forward(sq))]
    scale, x0, x1 = 0.4, -250.0, 1050.0
    views = [("side view (x, z)", 2, (-150.0, 750.0)), ("top view (x, y)", 1, (-950.0, 350.0))]
    width = (x1 - x0) * scale + 40
    out: list[str] = []
    top = 30.0
    for title, axis, (lo, hi) in views:
        height = (hi - lo) * scale

        def px(p: tuple[float, float, float], axis: int = axis, hi: float = hi, top: float = top) -> str:
            return f"{20 + (p[0] - x0) * scale:.1f},{top + (hi - p[axis]) * scale:.1f}"

        out.append(f'<text x="20" y="{top - 8:.0f}" font-size="13">{title}, mm, the UR5\'s base at 0</text>')
        zx = [20 + (ZONE.x[0] - x0) * scale, 20 + (ZONE.x[1] - x0) * scale]
        zr = ZONE.z if axis == 2 else ZONE.y
        zy = [top + (hi - zr[1]) * scale, top + (hi - zr[0]) * scale]
        out.append(f'<rect x="{zx[0]:.1f}" y="{zy[0]:.1f}" width="{zx[1] - zx[0]:.1f}" height="{zy[1] - zy[0]:.1f}" '
                   'fill="#f4d03f" fill-opacity="0.25" stroke="#b7950b"/>')
        out.append(f'<text x="{zx[0] + 4:.1f}" y="{zy[0] + 14:.1f}" font-size="11">zone pick</text>')
        for caps, colour in ((ur, "#2e86c1"), (sc, "#c0392b")):
            for c in caps:
                width_px = max(1.0, 2 * c.radius * scale)
                out.append(f'<polyline points="{px(c.a)} {px(c.b)}" stroke="{colour}" stroke-opacity="0.55" '
                           f'stroke-width="{width_px:.1f}" stroke-linecap="round" fill="none"><title>{c.name} '
                           f'r {c.radius:g}</title></polyline>')
        top += height + 40
    body = "\n".join(out)
    text = (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0f}" height="{top:.0f}" '
            f'font-family="sans-serif">\n<rect width="100%" height="100%" fill="white"/>\n{body}\n'
            f'<text x="20" y="{top - 12:.0f}" font-size="11">blue: UR5 reaching across (tool at 760;-330;200), '
            'red: SCARA at its clear pose; generated by bench/zone_geometry.py --svg</text>\n</svg>\n')
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--svg", metavar="PATH", help="write the drawing of the arms' volumes and stop")
    args = parser.parse_args(argv)
    if args.svg:
        svg(args.svg)
        return 0
    rng = np.random.default_rng(args.seed)
    ur_kin, scara_kin = URKinematics(), ScaraKinematics()
    volumes = ArmVolumes(part_radius_mm=30.0)
    ur_body, scara_body = UR5Body(ur_kin, volumes), ScaraBody(scara_kin, volumes)
    ur_q = [rng.uniform(-np.pi, np.pi, 6).tolist() for _ in range(args.ticks)]
    limits = scara_kin.joint_limits()
    sc_q = [[float(rng.uniform(lo, hi)) for lo, hi in limits] for _ in range(args.ticks)]
    poly = PolyhedronVolume([(x, y, z) for x in ZONE.x for y in ZONE.y for z in ZONE.z])
    inside = {"ur5": 0, "scara": 0, "both": 0}

    def tool_point(i: int) -> None:
        ur = ur_kin.forward(ur_q[i])
        sc = scara_kin.forward(sc_q[i])
        a = ZONE.x[0] <= ur.x <= ZONE.x[1] and ZONE.y[0] <= ur.y <= ZONE.y[1] and ZONE.z[0] <= ur.z <= ZONE.z[1]
        x, y = sc.x + SCARA_BASE[0], sc.y + SCARA_BASE[1]
        b = ZONE.x[0] <= x <= ZONE.x[1] and ZONE.y[0] <= y <= ZONE.y[1] and ZONE.z[0] <= sc.z <= ZONE.z[1]
        _ = a and b

    def bodies_with(zone: ZoneVolume) -> Callable[[int], None]:
        def tick(i: int) -> None:
            ur = ur_body.capsules(ur_q[i], ur_kin.forward(ur_q[i]))
            sc = [c.moved(SCARA_BASE) for c in scara_body.capsules(sc_q[i], scara_kin.forward(sc_q[i]))]
            a, b = zone.intrudes(ur) is not None, zone.intrudes(sc) is not None
            min_distance(ur, sc)
            if zone is ZONE:
                inside["ur5"] += a
                inside["scara"] += b
                inside["both"] += a and b
        return tick

    def service(i: int) -> None:
        ZONE.intrudes(ur_body.capsules(ur_q[i], ur_kin.forward(ur_q[i])))

    results: dict[str, Any] = {
        "ticks": args.ticks, "seed": args.seed,
        "us_per_tick": {"tool_point": round(timed(tool_point, args.ticks), 1),
                        "bodies": round(timed(bodies_with(ZONE), args.ticks), 1),
                        "service": round(timed(service, args.ticks), 1),
                        "polyhedron": round(timed(bodies_with(poly), args.ticks), 1)},
    }
    us = results["us_per_tick"]
    results["ratio"] = round(us["bodies"] / us["tool_point"], 1)
    results["share_of_50hz_tick"] = round(us["bodies"] / 20000.0, 4)
    # How often the two models disagree on these random arms: the whole arm in the zone, the tool not.
    tool_in = sum(ZONE.contains(ur_kin.forward(q)) for q in ur_q)
    results["ur5_in_zone"] = {"tool_point": int(tool_in), "bodies": inside["ur5"] // 5}
    if args.json:
        print(json.dumps(results))
    else:
        for key, value in results.items():
            print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

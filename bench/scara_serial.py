"""Round trip per ClearCore command at 9600 and 115200 baud, next to the line-time limit.

The adapter's request/reply code (`devices.scara.adapter.ClearCoreLink`, real pyserial) talks to the
simulated ClearCore (`devices.scara.sim_controller`) through a pty null modem that holds every chunk
for a real UART's line time (10 bits per byte, 8N1). Each round trip runs from writing the request to
the checked reply; the limit beside it is the least time the wire allows: (request bytes + reply
bytes) x 10 / baud. The paper runs its serial link at 9600 baud (seed 000, section 2.6) and gives no
timing figure, so the line-time limit is the baseline.

    python bench/scara_serial.py --json [--count 30]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import serial

from devices.nullmodem import NullModem
from devices.scara import protocol as p
from devices.scara.adapter import ClearCoreLink
from devices.scara.kinematics import ScaraConfig, ScaraKinematics
from devices.scara.sim_controller import SimulatedClearCore


def _setup(link: ClearCoreLink, config: ScaraConfig) -> None:
    requests: list[p.Request] = [p.Hello(), p.Configure(3, config.l1, config.l2, config.singularity_margin, 0.0)]
    requests += [p.ConfigureAxis(i, a.steps_per_unit, a.offset, a.low, a.high, a.max_speed, a.max_accel)
                 for i, a in enumerate(config.axes)]
    requests.append(p.Home())
    for request in requests:
        if not link.request(request).ok:
            raise RuntimeError(f"controller refused {request.VERB}")
    time.sleep(0.05)


def measure(baud: int, count: int) -> list[dict[str, object]]:
    kin = ScaraKinematics()
    home = kin.home_joints()
    pose = kin.forward(home)
    commands: dict[str, p.Request] = {
        "ST status": p.Status(),
        "DO set output": p.SetOutput(2, True),
        "MJ move joints": p.MoveJoints(home, 1.0, 4.0),           # to where it is: accepted, no travel
        "ML move linear": p.MoveLinear(pose.x, pose.y, pose.z, pose.rz, 200.0, 1000.0),
        "STOP": p.Stop(),
    }
    rows: list[dict[str, object]] = []
    with NullModem(baud=baud) as modem, SimulatedClearCore(modem.port_b, baud=baud):
        port = serial.serial_for_url(modem.port_a, baudrate=baud, timeout=0.02, write_timeout=2.0)
        try:
            link = ClearCoreLink(port, device="bench", reply_timeout_s=2.0)
            _setup(link, kin.config)
            for name, request in commands.items():
                link.request(request)                       # warm-up
                trips: list[float] = []
                for _ in range(count):
                    start = time.perf_counter()
                    reply = link.request(request)
                    trips.append((time.perf_counter() - start) * 1000.0)
                    if not reply.ok:
                        raise RuntimeError(f"{name}: controller refused: {reply.code} {reply.reason}")
                    if isinstance(request, p.MoveJoints | p.MoveLinear):
                        time.sleep(0.005)                   # let the zero-length move end
                req_bytes, reply_bytes = link.last_frame_bytes
                limit_ms = p.line_time_s(req_bytes + reply_bytes, baud) * 1000.0
                trips.sort()
                rows.append({
                    "baud": baud,
                    "command": name,
                    "request_bytes": req_bytes,
                    "reply_bytes": reply_bytes,
                    "line_time_limit_ms": round(limit_ms, 3),
                    "rtt_median_ms": round(statistics.median(trips), 3),
                    "rtt_p95_ms": round(trips[max(0, int(0.95 * len(trips)) - 1)], 3),
                    "rtt_min_ms": round(trips[0], 3),
                    "median_over_limit": round(statistics.median(trips) / limit_ms, 2),
                    "count": count,
                })
        finally:
            port.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--count", type=int, default=30, help="round trips per command and baud rate")
    args = parser.parse_args(argv)
    rows = [row for baud in (9600, 115200) for row in measure(baud, args.count)]
    result = {"benchmark": "scara_serial", "link": "pty null modem, baud-throttled, 8N1",
              "baseline": "line-time limit: (request + reply bytes) x 10 bits / baud",
              "results": rows}
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for row in rows:
            print(f"{row['baud']:>6} baud  {row['command']:<16} median {row['rtt_median_ms']:7.2f} ms  "
                  f"p95 {row['rtt_p95_ms']:7.2f} ms  limit {row['line_time_limit_ms']:7.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())

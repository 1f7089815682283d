"""Round trip of the sorting line's two Modbus messages, next to the line-time limit.

For 9600 and 115200 baud, the master adapter (pymodbus RTU client) sends the paper's FC16 joint-angle
write and FC06 type write to a simulated slave (pymodbus RTU server) through a pty null modem that
throttles every frame to a real UART's line time (10 bits per byte). Each round trip is measured from
the request leaving the master to the decoded response (`BusExchange.round_trip_s`); beside it is the
least time the line allows, from the frame lengths and the baud rate: request + 3.5-character silence
+ response (Modbus over Serial Line V1.02, section 2.5.1.1). The paper (002) gives no timing figure;
the line-time limit is the baseline.

    python bench/modbus_rtt.py --json [--count 30]
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time

from cell.clock import SimClock
from devices.base import OpStatus
from devices.modbus import line_timing
from devices.modbus.master import BusSettings, SlaveArmBus
from devices.modbus.sim_slaves import SimSlaveLine
from devices.modbus.slave_arm import BusExchange


def _wait(status: OpStatus[BusExchange], limit_s: float = 5.0) -> BusExchange:
    deadline = time.monotonic() + limit_s
    while not status.done and time.monotonic() < deadline:
        time.sleep(0.0002)
    return status.result


def measure(baud: int, count: int) -> list[dict[str, object]]:
    clock = SimClock()
    rows: list[dict[str, object]] = []
    with SimSlaveLine(clock, units=(2,), baud=baud) as line:
        bus = SlaveArmBus("bench", BusSettings(port=line.master_port, baud=baud, timeout_s=1.0, retries=0,
                                               poll_interval_s=0.0, probe=False), {"arm": 2}, clock)
        bus.connect(2.0)
        try:
            arm = bus.arm("arm")
            messages = {
                "FC16 write joint angles": lambda k: arm.write_angles(10.0 + k % 7, -20.25, 90.0),
                "FC06 write type": lambda k: arm.write_type("ABC"[k % 3]),
            }
            for name, send in messages.items():
                _wait(send(0))                                # warm-up: first open of the path
                trips = [_wait(send(k)) for k in range(count)]
                rtt_ms = sorted(t.round_trip_s * 1000.0 for t in trips)
                req, resp = len(trips[-1].request), len(trips[-1].response)
                limit_ms = line_timing.round_trip_limit_s(req, resp, baud) * 1000.0
                rows.append({
                    "baud": baud,
                    "message": name,
                    "request_bytes": req,
                    "response_bytes": resp,
                    "line_time_limit_ms": round(limit_ms, 3),
                    "t35_gap_ms": round(line_timing.t35_chars_s(baud) * 1000.0, 3),
                    "rtt_median_ms": round(statistics.median(rtt_ms), 3),
                    "rtt_p95_ms": round(rtt_ms[max(0, int(0.95 * len(rtt_ms)) - 1)], 3),
                    "rtt_min_ms": round(rtt_ms[0], 3),
                    "median_over_limit": round(statistics.median(rtt_ms) / limit_ms, 2),
                    "count": count,
                })
        finally:
            bus.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--count", type=int, default=30, help="round trips per message and baud rate")
    args = parser.parse_args(argv)
    logging.getLogger("pymodbus").addHandler(logging.NullHandler())
    rows = [row for baud in (9600, 115200) for row in measure(baud, args.count)]
    result = {"benchmark": "modbus_rtt", "link": "pty null modem, baud-throttled, 8N1",
              "baseline": "line-time limit: (request + response) x 10 bits / baud + 3.5 characters",
              "results": rows}
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for row in rows:
            print(f"{row['baud']:>6} baud  {row['message']:<24} median {row['rtt_median_ms']:7.2f} ms  "
                  f"p95 {row['rtt_p95_ms']:7.2f} ms  limit {row['line_time_limit_ms']:7.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""The control API under 200 concurrent clients, next to the same daemon with none, in one run.

Starts ``cell daemon qc_station --sim --port 0 --autostart`` (a private data directory, loopback only;
bench/daemon_under_test.py), waits for Execute, then runs three phases of --phase-s seconds each:

- quiet: nobody but this script's one status read at the end of the phase;
- load: --clients clients (spread over --workers processes), each on a new connection per request as
  ``cell ctl`` makes them, reading ``GET /api/status`` every --interval seconds (0: back
  to back), all starting at the same moment (--start together, a burst of --clients requests every
  interval) or their first requests spread evenly over one interval (--start spread, as independent
  clients' would arrive), every request bounded by --timeout (15 s, ``cell ctl``'s),
  sending --accept-encoding (by default what aiohttp and browsers send: the daemon answers gzip);
- load_elsewhere: the same load against a bare aiohttp server in another process (a control: what the
  machine's extra load alone does to the daemon's ticks, with no request reaching the daemon).

The clients (--client): ``raw`` (default), asyncio streams writing one fixed GET and reading the answer by
its Content-Length (bench/raw_status_client.py says why), or ``aiohttp``, the old generator (aiohttp's
client), kept for comparison; ``raw,aiohttp`` runs both in turn in one run (a second client's phases are
named load:aiohttp and load_elsewhere:aiohttp). Either way an answer other than a complete 200 counts as
an error, and each load phase prints the generator's own CPU seconds (load_generator_cpu_s: its processes'
whole lives; ..._in_window: while the clients ran; ..._ms_per_request) and, elsewhere, the bare server's.

It also prints the CPU time of the daemon (the tick thread's process) and of its control API process in
each phase. For the load phase it prints request latency p50/p99/max, timeouts, errors and requests per second; for
both phases the daemon's own tick lateness (p50/p99/max over its last 60 s of ticks: a phase of at
least 60 s measures that phase alone) and the ticks it counted late and skipped, and the growth of the
kernel's TcpExt ListenOverflows counter (/proc/net/netstat: machine-wide, so another program's
overflows count too). The machine's load average is printed with the figures (before, after each
phase, after): on a busy 2-core machine every number gets worse.

The load processes share the daemon's cores (there is no other machine, and the clients must talk to
127.0.0.0/8 only). --load-nice and --load-cpus lower their priority or pin them to some CPUs, standing in
for clients on another machine; the JSON says what was used ("load_generator"). The clients and the bare
server run on the event loop the daemon's control API serves on (``event_loop``: uvloop where installed,
cell/daemon/service_loop.py; ``--event-loop asyncio``: asyncio's, for comparison), so the control is the
same server stack without the daemon.

    python bench/daemon_load.py --json [--station qc_station | trees/line.toml] [--clients 200]
                                [--workers 0] [--phase-s 62] [--interval 0.5] [--start together|spread]
                                [--load-nice 0] [--load-cpus 0,1] [--accept-encoding "gzip, deflate"]
                                [--client raw | aiohttp | raw,aiohttp] [--event-loop uvloop|asyncio]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing
import os
import resource
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import raw_status_client
from daemon_under_test import BenchDaemon

from cell.daemon.service_loop import EVENT_LOOP_ENV, loop_name, new_loop

# numpy and aiohttp are imported where they are used: each load process (spawned) imports this module, and
# a raw client's process should not spend its CPU, on the daemon's cores, importing what it never calls.


def listen_overflows() -> int | None:
    """TcpExt ListenOverflows from /proc/net/netstat (a header line of names, then one of values)."""
    try:
        lines = Path("/proc/net/netstat").read_text().splitlines()
    except OSError:
        return None
    for names, values in zip(lines[::2], lines[1::2], strict=False):
        if names.startswith("TcpExt:"):
            table = dict(zip(names.split()[1:], values.split()[1:], strict=False))
            return int(table["ListenOverflows"]) if "ListenOverflows" in table else None
    return None


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process `pid` (/proc/PID/stat fields 14 and 15, in clock ticks)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def children(pid: int) -> list[int]:
    """The child processes of `pid` (the daemon's control API process), from /proc."""
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            found += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return found


def tick_figures(before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    b, a = before["ticks"], after["ticks"]
    return {"ticks": a["ticks"] - b["ticks"], "late": a["late"] - b["late"], "skipped": a["skipped"] - b["skipped"],
            "lateness_ms_last_60s": a["lateness_ms"], "window_ticks": a["window"]}


async def load(url: str, clients: int, start_wall: float, seconds: float, interval_s: float,
               timeout_s: float, accept_encoding: str, client_kind: str = "raw",
               first_delays: tuple[float, ...] = ()) -> dict[str, Any]:
    """One load process: `clients` clients from `start_wall` (time.time()) for `seconds`; raw results.
    Client i makes its first request `first_delays[i]` seconds after the start (default: at the start).

    Each client makes at least one request; an answer other than 200, a short or undecodable one counts
    as an error (its status is still counted), never as a latency. "cpu_s_in_window": this process's CPU
    time over the clients' run, "cpu_s": over its whole life (interpreter start and imports included).
    """
    latencies: list[float] = []
    timeouts = errors = 0
    received = 0
    statuses: dict[int, int] = {}
    loop = asyncio.get_running_loop()
    await asyncio.sleep(max(0.0, start_wall - time.time()))   # every process starts at the same moment
    cpu_at_start = time.process_time()
    end_at = loop.time() + seconds
    parts = urlsplit(url)
    host, port = parts.hostname or "127.0.0.1", parts.port or 80
    path = parts.path.rstrip("/") + "/api/status"

    wrong: tuple[type[Exception], ...] = (raw_status_client.WrongAnswer, OSError)
    if client_kind == "raw":
        request = raw_status_client.get_request(host, port, path, accept_encoding)

        async def fetch() -> tuple[int, int]:
            answer = await raw_status_client.get(host, port, request, timeout_s)
            return answer.status, answer.wire_bytes
    else:
        import aiohttp

        wrong += (aiohttp.ClientError,)
        headers = {"Accept-Encoding": accept_encoding}
        limit = aiohttp.ClientTimeout(total=timeout_s)
        # force_close: a new connection per request, as `cell ctl` (urllib) makes them.
        session = aiohttp.ClientSession(connector=aiohttp.TCPConnector(force_close=True, limit=0),
                                        auto_decompress=True)

        async def fetch() -> tuple[int, int]:
            async with session.get(f"http://{host}:{port}{path}", timeout=limit, headers=headers) as response:
                await response.read()
                return response.status, response.content_length or 0   # bytes on the wire (compressed or not)

    async def client(first_delay: float) -> None:
        nonlocal timeouts, errors, received
        if first_delay > 0:
            await asyncio.sleep(first_delay)
        next_at = loop.time()
        while True:
            t0 = time.perf_counter()
            try:
                status, wire_bytes = await fetch()
                statuses[status] = statuses.get(status, 0) + 1
                if status == 200:
                    received += wire_bytes
                    latencies.append(time.perf_counter() - t0)
                else:
                    errors += 1
            except TimeoutError:
                timeouts += 1
            except wrong:
                errors += 1
            if loop.time() >= end_at:
                return
            next_at += interval_s
            delay = next_at - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
            else:
                next_at = loop.time()

    try:
        delays = list(first_delays) + [0.0] * (clients - len(first_delays))
        await asyncio.gather(*(client(delays[i]) for i in range(clients)))
    finally:
        if client_kind != "raw":
            await session.close()
    cpu_in_window = time.process_time() - cpu_at_start
    own = resource.getrusage(resource.RUSAGE_SELF)
    return {"latencies": latencies, "timeouts": timeouts, "errors": errors, "statuses": statuses,
            "received": received, "cpu_s_in_window": cpu_in_window, "cpu_s": own.ru_utime + own.ru_stime}


def _load_process(job: tuple[tuple[Any, ...], int, list[int] | None]) -> dict[str, Any]:
    args, nice, cpus = job
    if nice:
        os.nice(nice)
    if cpus:
        os.sched_setaffinity(0, cpus)
    with asyncio.Runner(loop_factory=new_loop) as runner:   # the daemon's own loop kind: lean clients
        return runner.run(load(*args))


DEFAULT_WORKERS = {"raw": 1, "aiohttp": 4}   # one raw process keeps 400 requests/s on schedule on a busy
# 2-core machine and spends the least CPU (one event loop batches the most events per wakeup); aiohttp's
# client needs four (one falls behind)


def workers_for(workers: int, client_kind: str) -> int:
    """--workers, or (0) the client's default."""
    return workers or DEFAULT_WORKERS[client_kind]


def first_delays(start: str, worker: int, n: int, workers: int, clients: int, interval_s: float) -> tuple[float, ...]:
    """When each of worker `worker`'s `n` clients first asks, after the start.

    spread: client k of all (worker w's j-th is k = w + j * workers) asks k / clients of an interval after
    the start, so the requests arrive evenly, as independent clients' would; together: all at the start,
    and so every interval a burst of `clients` requests (each waits behind the others).
    """
    if start != "spread":
        return ()
    return tuple((worker + j * workers) / clients * interval_s for j in range(n))


def run_load(url: str, args: argparse.Namespace, client_kind: str) -> dict[str, Any]:
    """`--clients` clients of kind `client_kind` spread over `--workers` processes (one Python thread of
    aiohttp's client cannot make 400 requests a second on a busy machine: the generator would measure
    itself). The figures include the generator's own CPU time, its footprint on the cores it shares with
    the daemon."""
    clients, seconds, interval_s = args.clients, args.phase_s, args.interval
    start_wall = time.time() + 1.0
    workers = workers_for(args.workers, client_kind)
    shares = [clients // workers + (1 if i < clients % workers else 0) for i in range(workers)]
    jobs = [((url, n, start_wall, seconds, interval_s, args.timeout, args.accept_encoding, client_kind,
              first_delays(args.start, w, n, workers, clients, interval_s)), args.load_nice, args.load_cpus)
            for w, n in enumerate(shares) if n]
    with ProcessPoolExecutor(len(jobs), mp_context=multiprocessing.get_context("spawn")) as pool:
        parts = list(pool.map(_load_process, jobs))
    latencies = [x for part in parts for x in part["latencies"]]
    statuses: dict[int, int] = {}
    for part in parts:
        for code, n in part["statuses"].items():
            statuses[code] = statuses.get(code, 0) + n
    import numpy as np

    ms = np.array(latencies) * 1000.0

    def pct(q: float) -> float | None:
        return round(float(np.percentile(ms, q)), 2) if len(ms) else None

    in_window = sum(p["cpu_s_in_window"] for p in parts)
    return {"client": client_kind, "clients": clients, "load_processes": len(jobs), "interval_s": interval_s,
            "requests": len(latencies),
            "timeouts": sum(p["timeouts"] for p in parts), "errors": sum(p["errors"] for p in parts),
            "http_status": {str(k): v for k, v in sorted(statuses.items())},
            "requests_per_s": round(len(latencies) / seconds, 1),
            "bytes_per_response": round(sum(p["received"] for p in parts) / len(latencies)) if latencies else None,
            "latency_ms": {"p50": pct(50), "p99": pct(99), "max": round(float(ms.max()), 2) if len(ms) else None},
            "load_generator_cpu_s": round(sum(p["cpu_s"] for p in parts), 2),
            "load_generator_cpu_s_in_window": round(in_window, 2),
            "load_generator_cpu_ms_per_request": round(1000.0 * in_window / len(latencies), 3) if latencies else None}


def _stand_in_server(body: bytes, ports: Any, stop: Any) -> None:
    """A bare aiohttp server in its own process serving `body` as /api/status (the control phase), gzip
    to a client that accepts it, as the daemon does."""
    import gzip

    from aiohttp import web

    from cell.daemon.http_api import accepts_gzip

    packed = gzip.compress(body, 6)

    async def status(request: web.Request) -> web.Response:
        if accepts_gzip(request.headers.get("Accept-Encoding")):
            return web.Response(body=packed, content_type="application/json", headers={"Content-Encoding": "gzip"})
        return web.Response(body=body, content_type="application/json")

    async def serve() -> None:
        app = web.Application()
        app.router.add_get("/api/status", status)
        runner = web.AppRunner(app, access_log=None)
        await runner.setup()
        site = web.TCPSite(runner, "127.0.0.1", 0, backlog=1024)
        await site.start()
        ports.put(site.port)
        while not stop.is_set():
            await asyncio.sleep(0.2)
        await runner.cleanup()

    with asyncio.Runner(loop_factory=new_loop) as runner:   # the loop the daemon's control API serves on
        runner.run(serve())


def load_elsewhere(body: bytes, args: argparse.Namespace, client_kind: str) -> dict[str, Any]:
    """The same load against a stand-in server in another process: what the machine's extra load alone
    does to the daemon's ticks, as a control for the load phase."""
    context = multiprocessing.get_context("spawn")
    ports, stop = context.Queue(), context.Event()
    server = context.Process(target=_stand_in_server, args=(body, ports, stop), daemon=True)
    server.start()
    try:
        port = ports.get(timeout=60)
        figures = run_load(f"http://127.0.0.1:{port}/", args, client_kind)
        figures["stand_in_server_cpu_s"] = round(cpu_seconds(server.pid), 2) if server.pid else None
        return figures
    finally:
        stop.set()
        server.join(timeout=30)
        if server.is_alive():
            server.kill()


CLIENTS = ("raw", "aiohttp")


def phase_plan(kinds: list[str]) -> list[tuple[str, str]]:
    """(phase name, client) in run order: quiet, then load and load_elsewhere for each client; the first
    client's phases keep their plain names, a second's are suffixed with it (load:aiohttp)."""
    plan = [("quiet", "")]
    for i, kind in enumerate(kinds):
        suffix = f":{kind}" if i else ""
        plan += [(f"load{suffix}", kind), (f"load_elsewhere{suffix}", kind)]
    return plan


def client_summary(phases: dict[str, Any], kind: str, first: bool) -> dict[str, Any]:
    """One client's figures side by side: the daemon's answers, the generator's CPU, the ticks."""
    suffix = "" if first else f":{kind}"
    loaded, elsewhere = phases[f"load{suffix}"], phases[f"load_elsewhere{suffix}"]
    return {"status_p50_ms": loaded["latency_ms"]["p50"], "status_p99_ms": loaded["latency_ms"]["p99"],
            "timeouts": loaded["timeouts"], "errors": loaded["errors"], "requests_per_s": loaded["requests_per_s"],
            "elsewhere_p99_ms": elsewhere["latency_ms"]["p99"], "elsewhere_timeouts": elsewhere["timeouts"],
            "load_generator_cpu_s": loaded["load_generator_cpu_s"],
            "load_generator_cpu_s_elsewhere": elsewhere["load_generator_cpu_s"],
            "load_generator_cpu_ms_per_request": loaded["load_generator_cpu_ms_per_request"],
            "tick_lateness_p99_ms": loaded["ticks"]["lateness_ms_last_60s"]["p99"],
            "tick_lateness_p99_ms_elsewhere": elsewhere["ticks"]["lateness_ms_last_60s"]["p99"]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--clients", type=int, default=200)
    parser.add_argument("--phase-s", type=float, default=62.0, help="length of each phase (>= 60 s: the "
                                                                     "daemon's lateness window)")
    parser.add_argument("--interval", type=float, default=0.5, help="seconds between one client's requests")
    parser.add_argument("--workers", type=int, default=0, help="load-generating processes (default: "
                        + ", ".join(f"{n} for {kind}" for kind, n in DEFAULT_WORKERS.items()) + ")")
    parser.add_argument("--timeout", type=float, default=15.0, help="one request's limit")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--station", default="qc_station", help="the station or line file the daemon runs "
                        "(trees/line.toml: a line daemon, served the same way)")
    parser.add_argument("--load-nice", type=int, default=0, help="nice increment of the load processes (0..19)")
    parser.add_argument("--load-cpus", type=lambda text: [int(c) for c in text.split(",")], default=None,
                        help="CPUs the load processes may run on, e.g. 1 (default: any)")
    parser.add_argument("--client", default="raw", type=lambda text: text.split(","),
                        help="the load client: raw (asyncio streams, bench/raw_status_client.py), aiohttp (the "
                        "old generator), or both in turn in one run: raw,aiohttp")
    parser.add_argument("--start", choices=("together", "spread"), default="together",
                        help="together: every client asks at the same moment, each interval (bursts); "
                        "spread: the clients' first requests spread evenly over one interval")
    parser.add_argument("--accept-encoding", default="gzip, deflate",
                        help='what the clients accept ("identity": uncompressed, as `cell ctl` reads)')
    parser.add_argument(
        "--event-loop",
        choices=("uvloop", "asyncio"),
        default="uvloop",
        help="the loop the daemon's control API, the clients and the bare server run on (uvloop: where installed)",
    )
    args = parser.parse_args()
    os.environ[EVENT_LOOP_ENV] = args.event_loop   # read by the daemon's server process and the spawned clients
    if not (1 <= args.clients <= 1000 and 1.0 <= args.phase_s <= 600.0 and args.interval >= 0.0
            and 0 <= args.workers <= 16):
        parser.error("--clients 1..1000, --phase-s 1..600, --interval >= 0, --workers 0..16")
    if not 0 <= args.load_nice <= 19:
        parser.error("--load-nice 0..19")
    if not args.client or any(kind not in CLIENTS for kind in args.client) or len(set(args.client)) < len(args.client):
        parser.error(f"--client: one or more of {', '.join(CLIENTS)}, each once, comma-separated")
    result: dict[str, Any] = {"benchmark": "daemon_load", "station": args.station, "cpus": os.cpu_count(),
                              "load_average_before": [round(x, 2) for x in os.getloadavg()],
                              "load_generator": {"processes": workers_for(args.workers, args.client[0]),
                                                 "processes_by_client": {kind: workers_for(args.workers, kind)
                                                                         for kind in args.client},
                                                 "nice": args.load_nice,
                                                 "cpus": args.load_cpus or sorted(os.sched_getaffinity(0)),
                                                 "accept_encoding": args.accept_encoding,
                                                 "client": args.client, "start": args.start,
                                                 "same_machine": True, "loopback": True,
                                                 "event_loop": loop_name(new_loop())}}
    with tempfile.TemporaryDirectory(prefix="cell-daemon-load-") as tmp:
        daemon = BenchDaemon(args.station, Path(tmp), ["--autostart", "--seed", str(args.seed)])
        try:
            daemon.wait_state("Execute", 120.0)
            result["url"] = daemon.url
            phases: dict[str, Any] = {}
            for name, kind in phase_plan(args.client):
                overflows = listen_overflows()
                before = daemon.status()
                cpu_before = cpu_seconds(daemon.proc.pid)
                http_before = sum(cpu_seconds(c) for c in children(daemon.proc.pid))
                if name.startswith("load_elsewhere"):
                    phases[name] = load_elsewhere(json.dumps(before).encode(), args, kind)
                elif name.startswith("load"):
                    phases[name] = run_load(daemon.url, args, kind)
                else:
                    time.sleep(args.phase_s)
                    phases[name] = {"load_generator_cpu_s": 0.0}
                after = daemon.status()
                phases[name]["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
                phases[name]["daemon_cpu_s"] = round(cpu_seconds(daemon.proc.pid) - cpu_before, 2)
                phases[name]["http_process_cpu_s"] = round(
                    sum(cpu_seconds(c) for c in children(daemon.proc.pid)) - http_before, 2)
                phases[name]["ticks"] = tick_figures(before, after)
                phases[name]["state_after"] = after["state"]
                grown = listen_overflows()
                phases[name]["listen_overflows"] = grown - overflows if grown is not None and overflows is not None \
                    else None
            result["phases"] = phases
            result["rate_hz"] = after["ticks"]["rate_hz"]
        finally:
            daemon.stop()
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    phases = result["phases"]
    loaded = phases["load"]
    result["summary"] = {
        "status_p50_ms": loaded["latency_ms"]["p50"], "status_p99_ms": loaded["latency_ms"]["p99"],
        "timeouts": loaded["timeouts"], "listen_overflows": loaded["listen_overflows"],
        "requests_per_s": loaded["requests_per_s"], "client": loaded["client"],
        "load_generator_cpu_s": loaded["load_generator_cpu_s"],
        "tick_lateness_p99_ms": {name: phase["ticks"]["lateness_ms_last_60s"]["p99"] for name, phase in phases.items()},
        "ticks_skipped": {name: phase["ticks"]["skipped"] for name, phase in phases.items()},
        "by_client": {kind: client_summary(phases, kind, i == 0) for i, kind in enumerate(args.client)}}
    if args.json:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

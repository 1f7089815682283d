#!/usr/bin/env python3
"""The plant interfaces' cost and speed: OPC UA reads and a Start round trip, MQTT records per second,
and the daemon's tick lateness at 50 Hz with OPC UA and MQTT on against off, in one run.

Everything runs on loopback: a real `cell daemon` subprocess on the plant tests' station
(tests/plant/stations/unit.toml: a finished part every few ticks, no motion), a real Mosquitto broker
started here, asyncua's client as the OPC UA client and mosquitto_sub as the MQTT reader.

- ``opcua_read_ms``: one Read of Status.StateCurrent by an operator session, p50/p99 over --reads;
- ``start_to_execute_ms``: from calling BaseStateMachine.Start in Idle to the subscribed client's data
  change of StateCurrent to Execute (6), p50/p99 over --round-trips (Reset, Start, Stop each time);
- ``mqtt_records_per_s``: finished part records (real records with their outbox rows, written first) from
  the outbox through Mosquitto until every one is acknowledged (PUBACK) and read by mosquitto_sub;
- ``tick_lateness_ms``: the daemon's own tick statistics (p50/p99 over its last 60 s window) after
  --seconds in Execute, once with nothing on and once with OPC UA (plus a subscribed client reading) and
  MQTT (plus mosquitto_sub) on. Target: p99 on within 1 ms of off.

    python bench/plant.py --json [--seconds 30] [--reads 500] [--round-trips 20] [--records 2000]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from asyncua import Client
from daemon_under_test import BenchDaemon

from cell.ports import free_loopback_port as free_port

ROOT = Path(__file__).resolve().parents[1]
STATION = ROOT / "tests" / "plant" / "stations" / "unit.toml"
PLUGIN = ROOT / "tests" / "daemon" / "plugin"
PACKML_NS = "http://opcfoundation.org/UA/PackML/"
CELL_NS = "urn:cell:packml"


def percentiles(values: list[float]) -> dict[str, float]:
    a = np.asarray(values)
    return {"p50": round(float(np.percentile(a, 50)), 3), "p99": round(float(np.percentile(a, 99)), 3),
            "n": len(values)}


class Daemon(BenchDaemon):
    """The plant tests' station under a daemon, with the test plugin on the path."""

    def __init__(self, folder: Path, args: list[str]) -> None:
        super().__init__(STATION, folder, args, env={"PYTHONPATH": str(PLUGIN)})


class Mosquitto:
    def __init__(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.url = f"mqtt://127.0.0.1:{self.port}"
        conf = folder / "mosquitto.conf"
        conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\nmax_queued_messages 1000000\n")
        self.proc = subprocess.Popen(["mosquitto", "-c", str(conf)], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=1).close()
                return
            except OSError:
                time.sleep(0.05)
        raise SystemExit("mosquitto did not start")

    def reader(self, topic: str, out: Path) -> subprocess.Popen[bytes]:
        with out.open("wb") as f:
            return subprocess.Popen(["mosquitto_sub", "-h", "127.0.0.1", "-p", str(self.port), "-t", topic, "-q", "1"],
                                    stdout=f, stderr=subprocess.DEVNULL)

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=20)


def end(proc: subprocess.Popen[bytes]) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)


async def opcua_measures(endpoint: str, password: str, reads: int, round_trips: int) -> dict[str, Any]:
    client = Client(endpoint, timeout=10)
    client.set_user("operator")
    client.set_password(password)
    async with client:
        p = await client.get_namespace_index(PACKML_NS)
        c = await client.get_namespace_index(CELL_NS)
        unit = await client.nodes.objects.get_child([f"{c}:unit"])
        state = await unit.get_child([f"{p}:Status", f"{p}:StateCurrent"])
        machine = await unit.get_child([f"{p}:BaseStateMachine"])
        read_ms = []
        for _ in range(reads):
            t0 = time.perf_counter()
            await state.read_value()
            read_ms.append((time.perf_counter() - t0) * 1000.0)
        changes: asyncio.Queue[tuple[int, float]] = asyncio.Queue()

        class Handler:
            def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
                changes.put_nowait((int(val), time.perf_counter()))

        sub = await client.create_subscription(0, Handler())
        await sub.subscribe_data_change(state, queuesize=100)

        async def until(number: int) -> float:
            while True:
                value, at = await asyncio.wait_for(changes.get(), 30)
                if value == number:
                    return at

        round_ms = []
        for _ in range(round_trips):
            await machine.call_method(f"{p}:Reset")
            await until(4)
            t0 = time.perf_counter()
            await machine.call_method(f"{p}:Start")
            round_ms.append((await until(6) - t0) * 1000.0)
            await machine.call_method(f"{p}:Stop")
            await until(2)
        await sub.delete()
    return {"opcua_read_ms": percentiles(read_ms), "start_to_execute_ms": percentiles(round_ms)}


def mqtt_throughput(folder: Path, records: int) -> dict[str, Any]:
    from cell.plant.mqtt import MqttPublisher
    from cell.plant.outbox import Outbox
    from cell.records import PartRecords

    broker = Mosquitto(folder / "broker-throughput")
    db = folder / "throughput.sqlite"
    store = PartRecords(db, "bench", sim=True)
    store.outbox_parts = ("cell/bench/bench/parts", lambda record: record.to_json())
    for _ in range(records):
        part = store.begin(part_type="block", location="source")
        store.finish(part, verdict="accept", reasons=[], destination="place", measurement={"mm": 12.5})
    store.close()
    out = folder / "throughput.out"
    reader = broker.reader("cell/bench/bench/parts", out)
    time.sleep(1.0)   # the reader subscribes before the first message (a bench, not a test: no assertion rides on it)
    t0 = time.perf_counter()
    publisher = MqttPublisher(broker.url, db, "bench", "bench").start()
    outbox = Outbox(db)
    deadline = time.monotonic() + 300
    acked_at = None
    while time.monotonic() < deadline:
        if acked_at is None and outbox.waiting() == 0:
            acked_at = time.perf_counter()
        if acked_at is not None and out.read_bytes().count(b"\n") >= records:
            break
        time.sleep(0.01)
    read_at = time.perf_counter()
    publisher.close()
    outbox.close()
    end(reader)
    broker.stop()
    got = out.read_bytes().count(b"\n")
    return {"mqtt_records_per_s": round(records / (read_at - t0), 1), "records": records, "read": got,
            "acknowledged_per_s": round(records / ((acked_at or read_at) - t0), 1)}


def tick_lateness(folder: Path, seconds: float, *, plant: bool) -> dict[str, Any]:
    broker = Mosquitto(folder / "broker-ticks") if plant else None
    endpoint = f"opc.tcp://127.0.0.1:{free_port()}"
    args = ["--opcua", endpoint, "--mqtt", broker.url] if broker is not None else []
    daemon = Daemon(folder / ("on" if plant else "off"), args)
    reader = broker.reader("cell/#", folder / "ticks.out") if broker is not None else None
    try:
        daemon.command("reset")
        daemon.wait_state("Idle")
        daemon.command("start")
        daemon.wait_state("Execute")
        if plant:
            password = (daemon.folder / "opcua.password").read_text().strip()
            asyncio.run(_watch(endpoint, password, seconds))
        else:
            time.sleep(seconds)
        status = daemon.status()
    finally:
        daemon.stop()
        if reader is not None:
            end(reader)
        if broker is not None:
            broker.stop()
    ticks = status["ticks"]
    finished = status["counters"]["accepted"] + status["counters"]["rejected"]
    return {"lateness_ms": ticks["lateness_ms"], "late": ticks["late"], "ticks": ticks["ticks"],
            "skipped": ticks["skipped"], "parts": finished}


async def _watch(endpoint: str, password: str, seconds: float) -> None:
    """A supervisor's load: subscribed to the Status and Admin tags, and reading StateCurrent 10 times a second."""
    client = Client(endpoint, timeout=10)
    client.set_user("operator")
    client.set_password(password)
    async with client:
        await client.load_data_type_definitions()
        p = await client.get_namespace_index(PACKML_NS)
        c = await client.get_namespace_index(CELL_NS)
        unit = await client.nodes.objects.get_child([f"{c}:unit"])
        nodes = [await unit.get_child([f"{p}:{a}", f"{p}:{b}"]) for a, b in (
            ("Status", "StateCurrent"), ("Status", "CurMachSpeed"), ("Admin", "ProdProcessedCount"),
            ("Admin", "ProdDefectiveCount"), ("Admin", "StateCurrentTime"), ("Admin", "AccTimeSinceReset"))]

        class Quiet:
            def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
                pass

        sub = await client.create_subscription(100, Quiet())
        await sub.subscribe_data_change(nodes)
        stop_at = time.monotonic() + seconds
        while time.monotonic() < stop_at:
            await nodes[0].read_value()
            await asyncio.sleep(0.1)
        await sub.delete()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seconds", type=float, default=30.0, help="time in Execute per tick-lateness run")
    ap.add_argument("--reads", type=int, default=500)
    ap.add_argument("--round-trips", type=int, default=20)
    ap.add_argument("--records", type=int, default=2000)
    args = ap.parse_args()
    for tool in ("mosquitto", "mosquitto_sub"):
        if shutil.which(tool) is None:
            print(f"bench/plant.py needs {tool} (apt-get install mosquitto mosquitto-clients)", file=sys.stderr)
            return 2
    result: dict[str, Any] = {"load_average": os.getloadavg()}
    with tempfile.TemporaryDirectory(prefix="cell-bench-plant-") as tmp:
        folder = Path(tmp)
        off = tick_lateness(folder, args.seconds, plant=False)
        on = tick_lateness(folder, args.seconds, plant=True)
        result["tick_lateness_ms"] = {"off": off, "on": on,
                                      "p99_on_minus_off": round(on["lateness_ms"]["p99"] - off["lateness_ms"]["p99"],
                                                                3)}
        endpoint = f"opc.tcp://127.0.0.1:{free_port()}"
        daemon = Daemon(folder / "opcua", ["--opcua", endpoint])
        try:
            password = (daemon.folder / "opcua.password").read_text().strip()
            result.update(asyncio.run(opcua_measures(endpoint, password, args.reads, args.round_trips)))
        finally:
            daemon.stop()
        result.update(mqtt_throughput(folder, args.records))
    result["load_average_after"] = os.getloadavg()
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

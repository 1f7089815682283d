"""The load clients of bench/daemon_load.py against a real aiohttp server on loopback: a 200 is read and its
gzip body decoded, and a wrong answer (404, a short body, none at all) counts as an error or a timeout,
never as a latency. A small relay in front of the server cuts or holds its answers (a fault on the wire,
the server itself unchanged)."""

from __future__ import annotations

import asyncio
import gzip
import json
import sys
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import pytest
from aiohttp import web

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import daemon_load
import raw_status_client

BODY = json.dumps({"state": "Execute", "alarms": [], "io": {f"di{i}": i % 2 == 0 for i in range(400)}}).encode()


@asynccontextmanager
async def status_server() -> AsyncIterator[int]:
    """An aiohttp server answering /api/status with BODY, gzip to a client that accepts it (as the daemon)."""
    packed = gzip.compress(BODY)

    async def status(request: web.Request) -> web.Response:
        if "gzip" in request.headers.get("Accept-Encoding", ""):
            return web.Response(body=packed, content_type="application/json", headers={"Content-Encoding": "gzip"})
        return web.Response(body=BODY, content_type="application/json")

    app = web.Application()
    app.router.add_get("/api/status", status)
    runner = web.AppRunner(app, access_log=None)
    await runner.setup()
    site = web.TCPSite(runner, "127.0.0.1", 0)
    await site.start()
    try:
        yield runner.addresses[0][1]
    finally:
        await runner.cleanup()


@asynccontextmanager
async def relay(target_port: int, answer: Callable[[bytes], bytes] | None) -> AsyncIterator[int]:
    """A TCP relay to the server that passes one request on and `answer(the server's answer)` back, or,
    with `answer` None, holds the request and never answers."""

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            request = await reader.readuntil(b"\r\n\r\n")
            if answer is None:
                await reader.read()   # until the client gives up
                return
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", target_port)
            try:
                up_writer.write(request)
                whole = await up_reader.read()   # the client asked for Connection: close
            finally:
                up_writer.close()
            writer.write(answer(whole))
            await writer.drain()
        finally:
            writer.close()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    try:
        yield server.sockets[0].getsockname()[1]
    finally:
        server.close()
        await server.wait_closed()


def run(scenario: Callable[[], Awaitable[Any]]) -> Any:
    return asyncio.run(scenario())   # type: ignore[arg-type]


def test_a_status_answer_is_read_and_its_gzip_body_decoded() -> None:
    async def scenario() -> tuple[raw_status_client.Answer, raw_status_client.Answer]:
        async with status_server() as port:
            packed = await raw_status_client.get(
                "127.0.0.1", port, raw_status_client.get_request("127.0.0.1", port, "/api/status", "gzip, deflate"),
                10.0)
            plain = await raw_status_client.get(
                "127.0.0.1", port, raw_status_client.get_request("127.0.0.1", port, "/api/status", "identity"), 10.0)
            return packed, plain

    packed, plain = run(scenario)
    assert (packed.status, packed.body) == (200, BODY)
    assert packed.wire_bytes == len(gzip.compress(BODY))   # the compressed bytes came over the wire
    assert packed.wire_bytes < len(BODY)
    assert (plain.status, plain.body, plain.wire_bytes) == (200, BODY, len(BODY))


def test_a_short_body_is_a_wrong_answer() -> None:
    async def scenario() -> None:
        async with status_server() as port, relay(port, lambda whole: whole[:-10]) as cut:
            request = raw_status_client.get_request("127.0.0.1", cut, "/api/status", "gzip")
            with pytest.raises(raw_status_client.WrongAnswer, match="short body"):
                await raw_status_client.get("127.0.0.1", cut, request, 10.0)

    run(scenario)


def test_a_gzip_body_that_does_not_decode_is_a_wrong_answer() -> None:
    def corrupt(whole: bytes) -> bytes:
        return whole[:-8] + bytes(8)   # gzip's CRC-32 and length trailer zeroed, the length kept

    async def scenario() -> None:
        async with status_server() as port, relay(port, corrupt) as bad:
            request = raw_status_client.get_request("127.0.0.1", bad, "/api/status", "gzip")
            with pytest.raises(raw_status_client.WrongAnswer, match="does not decode"):
                await raw_status_client.get("127.0.0.1", bad, request, 10.0)

    run(scenario)


def test_no_answer_within_the_bound_is_a_timeout() -> None:
    async def scenario() -> None:
        async with status_server() as port, relay(port, None) as silent:
            request = raw_status_client.get_request("127.0.0.1", silent, "/api/status", "gzip")
            with pytest.raises(TimeoutError):
                await raw_status_client.get("127.0.0.1", silent, request, 0.3)

    run(scenario)


@pytest.mark.parametrize("head", [b"SSH-2.0-OpenSSH\r\n\r\n", b"HTTP/1.1 2x0 OK\r\n\r\n",
                                  b"HTTP/1.1 200 OK\r\nno colon here\r\n\r\n"])
def test_a_head_that_is_not_http_is_a_wrong_answer(head: bytes) -> None:
    with pytest.raises(raw_status_client.WrongAnswer):
        raw_status_client.parse_head(head)


@pytest.mark.parametrize("client_kind", ["raw", "aiohttp"])
def test_the_load_counts_good_answers_as_latencies_and_wrong_ones_as_errors(client_kind: str) -> None:
    async def scenario() -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
        async with status_server() as port, relay(port, lambda whole: whole[:-10]) as cut:
            def one(url: str) -> Awaitable[dict[str, Any]]:
                return daemon_load.load(url, 3, 0.0, 0.2, 0.05, 10.0, "gzip, deflate", client_kind)
            good = await one(f"http://127.0.0.1:{port}/")
            missing = await one(f"http://127.0.0.1:{port}/elsewhere/")   # /elsewhere/api/status: 404
            short = await one(f"http://127.0.0.1:{cut}/")
            return good, missing, short

    good, missing, short = run(scenario)
    assert good["errors"] == good["timeouts"] == 0
    assert len(good["latencies"]) == good["statuses"][200] >= 3   # each client made at least one request
    assert good["received"] == len(good["latencies"]) * len(gzip.compress(BODY))
    assert missing["latencies"] == [] and missing["timeouts"] == 0
    assert missing["errors"] == missing["statuses"][404] >= 3
    assert short["latencies"] == [] and short["timeouts"] == 0 and short["errors"] >= 3
    assert good["cpu_s_in_window"] > 0.0 and good["cpu_s"] >= good["cpu_s_in_window"]


def test_spread_clients_first_ask_at_distinct_even_moments_of_one_interval() -> None:
    workers, clients, interval = 3, 10, 0.5
    shares = [4, 3, 3]
    moments = sorted(d for w, n in enumerate(shares)
                     for d in daemon_load.first_delays("spread", w, n, workers, clients, interval))
    assert moments == pytest.approx([k * interval / clients for k in range(clients)])
    assert daemon_load.first_delays("together", 1, 3, workers, clients, interval) == ()

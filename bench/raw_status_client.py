"""The lean load client of bench/daemon_load.py: one HTTP/1.1 GET on a new connection, on raw asyncio streams.

Why not aiohttp's client, as before: the benchmark runs its 200 clients on the same two cores as the daemon
it measures, and aiohttp's client (session, connector, per-request objects, header parsing in Python, cookie
and redirect handling) spent 15-24 s of CPU per 62 s phase there: the load generator was the bottleneck of
its own measurement, a bare aiohttp server did no better than the daemon. This client writes one fixed
request (built once per run) and reads exactly one answer by its Content-Length, which is all a client of
``/api/status`` needs; ``--client aiohttp`` keeps the old generator for comparison.

It is a client for a benchmark only, against servers that answer with a Content-Length (aiohttp's
``web.Response`` does): not a general HTTP client (no chunked bodies, redirects, keep-alive or TLS), and the
project serves HTTP with aiohttp, never with hand-written code. What it still checks, so that a fast wrong
answer is never counted as a fast answer: the status line, a Content-Length, the whole body (a short one is
an error), and the body's encoding (gzip and deflate are decoded; gzip's CRC and length trailer, RFC 1952
2.3.1, prove the body complete), all within one bound on the whole exchange.
"""

from __future__ import annotations

import asyncio
import zlib
from dataclasses import dataclass

HEAD_LIMIT = 64 * 1024   # asyncio's default stream limit: a status line and headers longer than this are wrong


class WrongAnswer(Exception):
    """The server's answer is not one complete HTTP/1.x response with a Content-Length."""


@dataclass(frozen=True)
class Answer:
    """One response: its status code, the body's bytes on the wire and the decoded body."""

    status: int
    wire_bytes: int
    body: bytes


def get_request(host: str, port: int, path: str, accept_encoding: str) -> bytes:
    """The request bytes: a GET naming the server in Host (the daemon checks it) and closing the connection
    after the answer, as ``cell ctl`` (urllib) does."""
    lines = [f"GET {path} HTTP/1.1", f"Host: {host}:{port}", "User-Agent: cell-bench", "Accept: */*"]
    if accept_encoding:
        lines.append(f"Accept-Encoding: {accept_encoding}")
    lines.append("Connection: close")
    return ("\r\n".join(lines) + "\r\n\r\n").encode("ascii")


def parse_head(head: bytes) -> tuple[int, dict[str, str]]:
    """Status code and headers (names lower-case) of a response head ending in an empty line (RFC 9112 4, 5)."""
    text = head.decode("latin-1")   # RFC 9112 2.2: octets; latin-1 maps each to one character
    status_line, *header_lines = text.rstrip("\r\n").split("\r\n")
    version, _, rest = status_line.partition(" ")
    code = rest[:3]
    if not version.startswith("HTTP/1.") or len(code) != 3 or not code.isdigit():
        raise WrongAnswer(f"not an HTTP/1.x status line: {status_line[:80]!r}")
    headers: dict[str, str] = {}
    for line in header_lines:
        name, colon, value = line.partition(":")
        if not colon or not name or name != name.strip():
            raise WrongAnswer(f"not a header line: {line[:80]!r}")
        key = name.lower()
        if key in headers and key == "content-length" and headers[key] != value.strip():
            raise WrongAnswer("two different Content-Length headers")
        headers[key] = value.strip()
    return int(code), headers


def decode_body(wire: bytes, encoding: str) -> bytes:
    """The body as the server meant it: gzip and deflate (zlib format, RFC 9110 8.4.1.2) decoded."""
    name = encoding.strip().lower()
    try:
        if name in ("gzip", "x-gzip"):
            # wbits 16 + 15: one gzip member, header, CRC-32 and length checked (zlib's C code; faster than
            # the gzip module's reader, which matters at 400 answers a second on the daemon's cores)
            return zlib.decompress(wire, 16 + zlib.MAX_WBITS)
        if name == "deflate":
            return zlib.decompress(wire)
    except (OSError, EOFError, zlib.error) as error:
        raise WrongAnswer(f"the {name} body does not decode: {error}") from error
    if name in ("", "identity"):
        return wire
    raise WrongAnswer(f"unknown Content-Encoding {encoding!r}")


async def get(host: str, port: int, request: bytes, timeout_s: float) -> Answer:
    """Send `request` on a new connection to host:port and read one answer, all within `timeout_s`.

    Raises TimeoutError past the bound, WrongAnswer for an answer that is not complete, OSError when the
    connection fails.
    """
    async with asyncio.timeout(timeout_s):
        reader, writer = await asyncio.open_connection(host, port, limit=HEAD_LIMIT)
        try:
            writer.write(request)
            try:
                head = await reader.readuntil(b"\r\n\r\n")
            except asyncio.IncompleteReadError as error:
                raise WrongAnswer(f"the connection closed within the head ({len(error.partial)} bytes)") from error
            except asyncio.LimitOverrunError as error:
                raise WrongAnswer(f"a response head longer than {HEAD_LIMIT} bytes") from error
            status, headers = parse_head(head)
            if "transfer-encoding" in headers:
                raise WrongAnswer(f"Transfer-Encoding {headers['transfer-encoding']!r}: this client reads "
                                  "Content-Length answers only")
            length = headers.get("content-length", "")
            if not length.isdigit():
                raise WrongAnswer(f"no valid Content-Length ({length!r})")
            try:
                wire = await reader.readexactly(int(length))
            except asyncio.IncompleteReadError as error:
                raise WrongAnswer(f"a short body: {len(error.partial)} of {length} bytes") from error
        finally:
            writer.close()
    return Answer(status, len(wire), decode_body(wire, headers.get("content-encoding", "")))

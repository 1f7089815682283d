"""Fixtures for the UR tests: controller emulators and misbehaving peers on their own loopback addresses.

Every fixture takes a random 127.x.y.z (Linux routes all of 127/8 to the loopback), so these tests
run next to each other and next to another person's test run without port clashes.
"""

from __future__ import annotations

import random
import socket
from collections.abc import Iterator

import pytest

from devices.ur.adapter import URRobot, URSettings
from devices.ur.emulator import URControllerEmulator

HOME = (0.2, -1.7, 1.9, -1.8, -1.57, 0.3)
RTDE_PORT = 30004


def random_loopback() -> str:
    rng = random.Random()
    return f"127.{rng.randint(16, 254)}.{rng.randint(0, 255)}.{rng.randint(1, 254)}"


def _bound_socket(backlog: int) -> socket.socket:
    for _ in range(20):
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            sock.bind((random_loopback(), RTDE_PORT))
        except OSError:
            sock.close()
            continue
        sock.listen(backlog)
        return sock
    raise OSError("no free loopback address")


@pytest.fixture
def emulator() -> Iterator[URControllerEmulator]:
    emu = URControllerEmulator.on_free_address(home=HOME)
    yield emu
    emu.close()


def fast_settings(host: str, **overrides: float) -> URSettings:
    """Short bounds so each failure mode is answered quickly in tests."""
    values = {"request_timeout_s": 0.6, "stale_after_s": 0.3, "probe_timeout_s": 0.5}
    values.update(overrides)
    return URSettings(host=host, **values)


@pytest.fixture
def robot(emulator: URControllerEmulator) -> Iterator[URRobot]:
    """The real adapter (real ur-rtde in its worker process), connected to the emulator."""
    adapter = URRobot("robot", fast_settings(emulator.host))
    adapter.connect(5.0)
    yield adapter
    adapter.close()


@pytest.fixture
def silent_peer() -> Iterator[str]:
    """An address whose port 30004 accepts connections (the kernel completes the handshake) and
    never sends a byte."""
    sock = _bound_socket(16)
    yield sock.getsockname()[0]
    sock.close()


@pytest.fixture
def dead_address() -> Iterator[str]:
    """An address that never answers a connection attempt: its accept queue is full, so the kernel
    drops every further SYN and the caller waits, as for a controller that is switched off."""
    sock = _bound_socket(0)
    host = sock.getsockname()[0]
    filler = socket.create_connection((host, RTDE_PORT), timeout=1.0)
    yield host
    filler.close()
    sock.close()


@pytest.fixture
def refused_address() -> str:
    """An address where nothing listens: connections are refused at once."""
    for _ in range(20):
        host = random_loopback()
        probe = socket.socket()
        try:
            probe.bind((host, RTDE_PORT))
        except OSError:
            continue
        finally:
            probe.close()
        return host
    raise OSError("no free loopback address")

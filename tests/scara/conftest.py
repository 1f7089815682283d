"""Fixtures for the SCARA tests: a connected adapter + simulated controller over a pty null modem."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from scara_link_helpers import Link, close_link, open_link


@pytest.fixture
def link() -> Iterator[Link]:
    opened = open_link()
    yield opened
    close_link(opened)

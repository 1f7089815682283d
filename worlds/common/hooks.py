"""Test-only ``sim_*`` hooks of a wrapper's inner devices, reachable through the wrapper.

A scenario calls a hook on a device by its role (``device = "ur5.robot"``, ``hook = "drop"``); when
that device wraps others (a robot whose controller I/O is a side of the line's wiring), the hooks
it should answer are its inner devices'. `inner_hook` finds one, in the order the wrapper gives
(the first inner device that has it wins), and `hook_names` lists them all, so a misspelt hook's
error names every hook there is.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

PREFIX = "sim_"


def inner_hook(wrapper: Any, name: str, inner: Iterable[Any]) -> Callable[..., Any]:
    """The ``sim_*`` method `name` of the first of `inner` that has it; AttributeError otherwise."""
    if name.startswith(PREFIX):
        for device in inner:
            hook = getattr(device, name, None)
            if callable(hook):
                return hook
    raise AttributeError(f"{type(wrapper).__name__!r} object has no attribute {name!r}")


def hook_names(inner: Iterable[Any]) -> set[str]:
    return {name for device in inner for name in dir(device)
            if name.startswith(PREFIX) and callable(getattr(device, name, None))}

"""One client connection to the emulated RTDE server (port 30004).

The session answers the setup handshake (protocol version, controller version, output and input
recipes, start / pause), applies the client's data packages to the controller and, once started,
streams one data package per output recipe at the recipe's rate, decimated from the controller's
cycle as a real controller does (125 Hz CB3, 500 Hz e-Series; a recipe asking for more gets the
controller's rate).
"""

from __future__ import annotations

import asyncio
import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING

from devices.ur.emulator import rtde_wire as wire
from devices.ur.emulator.controller import Snapshot, output_value

if TYPE_CHECKING:
    from devices.ur.emulator.emulator import URControllerEmulator

# Drop data packages rather than buffer without bound when a client stops reading.
MAX_BUFFERED = 256 * 1024


@dataclass
class OutputStream:
    recipe: wire.Recipe
    every: int                  # send on every n-th controller cycle


class RTDESession:
    """Serves one RTDE client until it disconnects or the emulator drops the link."""

    def __init__(self, emulator: URControllerEmulator, reader: asyncio.StreamReader,
                 writer: asyncio.StreamWriter, session_id: int) -> None:
        self.emulator = emulator
        self.model = emulator.model
        self.reader = reader
        self.writer = writer
        self.session_id = session_id
        self.protocol = 0
        self.outputs: list[OutputStream] = []
        self.inputs: dict[int, wire.Recipe] = {}
        self.started = False
        self.packages_sent = 0
        self.packages_received = 0

    async def run(self) -> None:
        try:
            while True:
                header = await self.reader.readexactly(wire.HEADER.size)
                size, kind = wire.HEADER.unpack(header)
                body = await self.reader.readexactly(size - wire.HEADER.size) if size > wire.HEADER.size else b""
                if self.emulator.faults.silent:
                    continue                     # accept and never answer
                self.handle(kind, body)
        except (asyncio.IncompleteReadError, ConnectionError, OSError):
            pass
        finally:
            self.emulator.release_inputs(self.session_id)

    def send(self, data: bytes) -> None:
        if self.writer.is_closing() or self.emulator.faults.silent:
            return
        self.writer.write(data)

    # -- requests -------------------------------------------------------------------------------
    def handle(self, kind: int, body: bytes) -> None:
        if kind == wire.REQUEST_PROTOCOL_VERSION:
            (version,) = struct.unpack(">H", body[:2]) if len(body) >= 2 else (0,)
            accepted = version == wire.PROTOCOL_VERSION
            if accepted:
                self.protocol = version
            self.send(wire.message(kind, bytes([1 if accepted else 0])))
        elif kind == wire.GET_URCONTROL_VERSION:
            self.send(wire.message(kind, struct.pack(">IIII", *self.model.version)))
        elif kind == wire.CONTROL_PACKAGE_SETUP_OUTPUTS:
            self._setup_outputs(body)
        elif kind == wire.CONTROL_PACKAGE_SETUP_INPUTS:
            self._setup_inputs(body)
        elif kind == wire.CONTROL_PACKAGE_START:
            self.started = True
            self.send(wire.message(kind, b"\x01"))
        elif kind == wire.CONTROL_PACKAGE_PAUSE:
            self.started = False
            self.send(wire.message(kind, b"\x01"))
        elif kind == wire.DATA_PACKAGE:
            self._data_package(body)
        # TEXT_MESSAGE from a client and unknown package types are ignored.

    def _setup_outputs(self, body: bytes) -> None:
        if len(body) < 8:
            self.send(wire.message(wire.CONTROL_PACKAGE_SETUP_OUTPUTS, b"\x00"))
            return
        (frequency,) = struct.unpack(">d", body[:8])
        names = wire.split_names(body[8:])
        types = [wire.OUTPUT_FIELDS.get(name, "NOT_FOUND") for name in names]
        if not names or "NOT_FOUND" in types or not frequency > 0:
            self.send(wire.message(wire.CONTROL_PACKAGE_SETUP_OUTPUTS, b"\x00" + ",".join(types).encode()))
            return
        recipe_id = len(self.outputs) + 1
        every = max(1, round(self.model.frequency / min(frequency, self.model.frequency)))
        self.outputs.append(OutputStream(wire.Recipe.build(recipe_id, names, types), every))
        self.send(wire.message(wire.CONTROL_PACKAGE_SETUP_OUTPUTS,
                               bytes([recipe_id]) + ",".join(types).encode()))

    def _setup_inputs(self, body: bytes) -> None:
        names = wire.split_names(body)
        types = []
        for name in names:
            kind = wire.INPUT_FIELDS.get(name, "NOT_FOUND")
            if kind != "NOT_FOUND" and not self.emulator.claim_input(self.session_id, name):
                kind = "IN_USE"
            types.append(kind)
        if not names or "NOT_FOUND" in types or "IN_USE" in types:
            self.send(wire.message(wire.CONTROL_PACKAGE_SETUP_INPUTS, b"\x00" + ",".join(types).encode()))
            return
        recipe_id = len(self.inputs) + 1
        self.inputs[recipe_id] = wire.Recipe.build(recipe_id, names, types)
        self.send(wire.message(wire.CONTROL_PACKAGE_SETUP_INPUTS, bytes([recipe_id]) + ",".join(types).encode()))

    def _data_package(self, body: bytes) -> None:
        if not body:
            return
        recipe = self.inputs.get(body[0])
        if recipe is None or len(body) - 1 != recipe.layout.size:
            self.model.log(f"RTDE: data package for unknown recipe {body[0]} or of wrong size ignored")
            return
        self.packages_received += 1
        self.model.apply_inputs(recipe.unpack(body[1:]))

    # -- the output stream ----------------------------------------------------------------------
    def on_cycle(self, snapshot: Snapshot, cycle: int) -> None:
        """Called once per controller cycle: send what is due."""
        if not self.started or self.emulator.faults.stalled or self.emulator.faults.silent:
            return
        if self.writer.is_closing():
            return
        transport = self.writer.transport
        for stream in self.outputs:
            if cycle % stream.every:
                continue
            if transport.get_write_buffer_size() > MAX_BUFFERED:
                continue
            recipe = stream.recipe
            values = [output_value(snapshot, name, kind) for name, kind in zip(recipe.names, recipe.types)]
            self.writer.write(wire.message(wire.DATA_PACKAGE, recipe.pack(values)))
            self.packages_sent += 1

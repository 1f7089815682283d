"""The dashboard server's line protocol (port 29999), as the emulated controller answers it.

One command per line, one answer per line (UR "Dashboard Server" CB-Series / e-Series guides). A
client is greeted with ``Connected: Universal Robots Dashboard Server``. ur-rtde uses
``PolyscopeVersion``, ``stop``, ``is in remote control``, ``get serial number`` and
``unlock protective stop``; the rest is here so a person can drive the emulator with ``nc``.
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from devices.ur.emulator.emulator import URControllerEmulator

GREETING = "Connected: Universal Robots Dashboard Server"


def polyscope_version_line(version: tuple[int, int, int, int]) -> str:
    major, minor, bugfix, build = version
    return f"URSoftware {major}.{minor}.{bugfix}.{build} (Emulated)"


def answer(emulator: URControllerEmulator, line: str) -> str | None:
    """The reply to one command line; None means close the connection (``quit``)."""
    model = emulator.model
    command = line.strip()
    lower = command.lower()
    with model.lock:
        state = model.arm.state()
        if lower == "quit":
            return None
        if lower == "polyscopeversion":
            return polyscope_version_line(model.version)
        if lower == "robotmode":
            return f"Robotmode: {state.mode}"
        if lower == "safetymode":
            return f"Safetymode: {state.safety}"
        if lower == "safetystatus":
            return f"Safetystatus: {state.safety}"
        if lower == "programstate":
            program = model.loaded_program or "<unnamed>"
            return f"{model.runtime} {program}"
        if lower == "running":
            return f"Program running: {'true' if model.runtime == 'PLAYING' else 'false'}"
        if lower == "stop":
            model.stop_program("stopped from the dashboard")
            return "Stopped"
        if lower == "pause":
            return "Pausing program" if model.pause_program() else "Failed to execute: pause"
        if lower == "play":
            return "Starting program" if model.resume_program() else "Failed to execute: play"
        if lower == "unlock protective stop":
            return "Protective stop releasing" if model.unlock_protective_stop() else (
                "Cannot unlock protective stop: the robot is not protective stopped")
        if lower in ("close safety popup", "close popup"):
            return "closing safety popup" if "safety" in lower else "closing popup"
        if lower.startswith("popup "):
            return "showing popup"
        if lower == "power on":
            model.clear_faults()
            return "Powering on"
        if lower == "power off":
            return "Powering off"
        if lower == "brake release":
            model.clear_faults()
            return "Brake releasing"
        if lower == "restart safety":
            model.clear_faults()
            return "Restarting safety"
        if lower == "is in remote control":
            return "true" if model.remote_control else "false"
        if lower == "get serial number":
            return model.serial_number
        if lower == "get robot model":
            return "UR5"
        if lower == "get loaded program":
            return f"Loaded program: {model.loaded_program}" if model.loaded_program else "No program loaded"
        if lower.startswith("load "):
            model.loaded_program = command[5:].strip()
            return f"Loading program: {model.loaded_program}"
        if lower == "isprogramsaved":
            return f"true {model.loaded_program or '<unnamed>'}"
        if lower.startswith("addtolog "):
            model.log(command[9:])
            return "Added log message"
        if lower == "shutdown":
            return "Shutting down"
    return f"could not understand: '{command}'"


async def serve(emulator: URControllerEmulator, reader: asyncio.StreamReader,
                writer: asyncio.StreamWriter) -> None:
    try:
        if not emulator.faults.silent:
            writer.write((GREETING + "\n").encode())
        while True:
            line = await reader.readline()
            if not line:
                break
            if emulator.faults.silent:
                continue
            reply = answer(emulator, line.decode(errors="replace"))
            if reply is None:
                writer.write(b"Disconnected\n")
                break
            writer.write((reply + "\n").encode())
    except (ConnectionError, OSError):
        pass

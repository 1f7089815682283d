"""A UR controller emulator that speaks the real protocols on a loopback address.

RTDE on 30004, the dashboard server on 29999, the script ports 30001-30003; the arm is
`devices.ur.sim.SimUR5`, moved in real time on the emulator's own clock. The real ur-rtde library
connects, uploads its control script, moves the arm and switches I/O through it; tests inject
faults (silent peer, dropped link, stalled stream, protective stop, e-stop, program stopped).

Try it by hand: ``python -m devices.ur.emulator --host 127.0.0.2`` and point the adapter (or
``nc 127.0.0.2 29999``) at it.
"""

from devices.ur.emulator.emulator import EmulatorPorts, Faults, URControllerEmulator

__all__ = ["EmulatorPorts", "Faults", "URControllerEmulator"]

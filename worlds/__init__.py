"""Simulated worlds: the physics a station runs against under ``--sim`` (where parts are, what a camera
sees), one folder per world, registered by name in the ``cell.worlds`` entry-point group.

A world builds the stand-ins device kinds ask for (`devices.kinds`: ``simulate_ur5``, ``simulate_camera``,
...); the simulators of one device kind live beside that kind in `devices/`. Shared pieces: `worlds.common`
(places, input rules, wiring, hooks) and `worlds.imaging` (the image models of simulated cameras)."""

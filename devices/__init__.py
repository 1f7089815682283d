"""Device interfaces, real adapters and simulators.

This package is the bottom layer of the cell: it imports nothing from `cell` or `skills`. A station
injects the devices it builds into the skills that name them; nothing here is a module-level singleton.

- `devices.base`: what every device has (faults, the clock it is given, polled operation status).
- `devices.interfaces`: the interfaces skills program against (robot, digital I/O, vacuum gripper,
  camera), each a `typing.Protocol` with a contract test suite in `tests/contract/`.
- `devices.geometry`: poses and their BT.CPP-style text form.
- `devices.sim`: simulators that keep state you can check, stepped on the station clock.
"""

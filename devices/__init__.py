"""Device interfaces, real adapters and simulators.

This package is the bottom layer of the cell: it imports nothing from `cell`, `skills`, `worlds` or
`catalog`. A station injects the devices it builds into the skills that name them; nothing here is a
module-level singleton.

- `devices.base`: what every device has (faults, the clock it is given, polled operation status).
- `devices.interfaces`: the interfaces skills program against (robot, digital I/O, vacuum gripper,
  camera), each a `typing.Protocol` with a contract test suite in `tests/contract/`.
- one folder per device kind (`devices.ur`, `devices.scara`, `devices.modbus`, ...): its adapter and
  its simulator side by side; `devices.sim_arm` is the simulated arm they share. Poses are
  `algo.geometry`'s; the worlds the simulators run in are the `worlds` package's.
"""

"""The SCARA of the PCB-repair paper (seed 000): kinematics, a ClearCore serial adapter, simulators.

- `devices.scara.kinematics`: the RPR arm's closed-form forward and inverse kinematics and its config.
- `devices.scara.protocol`: the line protocol to the ClearCore (``docs/clearcore-protocol.md``).
- `devices.scara.adapter`: the ``clearcore`` device kind, `Robot` and `DigitalIO` over pyserial.
- `devices.scara.motion`: the motion model both simulators share.
- `devices.scara.sim_controller`: a simulated ClearCore on a real serial link (``clearcore_sim``).
- `devices.scara.sim_robot`: a SCARA stepped on the station clock (``scara_sim``).
"""

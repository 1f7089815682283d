"""Universal Robots arms: UR5 kinematics, the real adapter over ur-rtde, and a controller emulator.

- `devices.ur.kinematics`: UR5 DH model, forward and analytic inverse kinematics, reach checks.
- `devices.ur.modes`: the controller's mode / safety / runtime words and the faults they mean.
- `devices.ur.adapter`: `URRobot` (Robot + DigitalIO) with ur-rtde isolated in a worker process
  (`devices.ur.worker`, `devices.ur.link`); ``kind = "ur_rtde"``.
- `devices.ur.emulator`: a UR controller on a loopback address (RTDE, dashboard, script ports).
"""

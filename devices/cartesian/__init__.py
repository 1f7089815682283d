"""Cartesian (gantry) robots: the simulated gantry over `devices.sim_arm.SimArm`."""

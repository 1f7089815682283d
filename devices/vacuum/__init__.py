"""Vacuum cups, ``kind = "vacuum_cup"``: the simulated cup (the io_vacuum kind's adapter is `devices.gripper`)."""

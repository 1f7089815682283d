"""Catalogs: the data skills and worlds read (part shapes and holes, PCB board layouts, grip points).

Each is read from a station's files with file:line errors (`devices.params`); nothing here talks to a
device or ticks a tree."""

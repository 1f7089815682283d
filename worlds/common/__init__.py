"""Pieces the worlds share: places that hold parts, input rules, the wiring between devices, hook names."""

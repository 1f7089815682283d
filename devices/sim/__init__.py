"""Simulators: deterministic, stepped on the station clock, with state a test can check."""

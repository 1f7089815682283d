"""Stations: a tree file plus a TOML file naming its devices, world and tables; and running them."""

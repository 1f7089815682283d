"""Scenario tests: prove a station on its simulated devices before it touches hardware.

A scenario file (``NAME.scenario.toml``, next to the station or in a test folder) names a station,
a seed and world parameters, a timeline of events on the simulated clock (inputs, PackML commands,
SIGTERM, a kill and restart, faults through the simulators' ``sim_*`` hooks), and expectations checked
during and after the run. The pieces, one idea each:

- `times`, `conditions`, `source`: times, conditions and line-numbered TOML of scenario files;
- `model`, `expectations`, `loader`: what a scenario says, and reading it with ``FILE:LINE`` errors;
- `scripted`: scripted nodes put in place of skills at build time (BT.CPP substitution rules);
- `process`: the station process (what ``cell daemon`` holds) built in this process on a SimClock;
- `signals`, `invariants`, `trace`, `failures`: what checks read, and what they report;
- `stations`: the station (or line) with the scenario's overrides; `line_process`: a line's stations;
- `runner`: the run itself; `event_log`: its deterministic log; `result`, `report`: what it gives;
- `pytest_plugin`: scenario files as pytest items (entry point ``pytest11``).

``cell scenario run PATH...`` is the command; docs/scenarios.md is the integrator's guide.
"""

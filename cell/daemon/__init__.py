"""The sequencer daemon: one station run all shift under the PackML lifecycle, with operator control.

`cell daemon STATION` builds the station, then ticks it at the station's rate until it is told to stop.
The pieces, one idea each:

- `settings`, `acting_trees`, `alarm_policy`: the station file's ``[daemon]``, ``[lifecycle]`` and
  ``[alarms]`` tables, checked before anything runs;
- `controller`: the station under the lifecycle (which tree runs in which state, state-complete,
  alarms that move the station, commands from other threads applied at the start of a tick);
- `health`: device faults polled every tick; `requests`: the thread-safe queue into the tick thread;
- `counters`: this run's part counters and the last part, read from the part records;
- `tick_loop`: the fixed-rate loop and its lateness statistics;
- `http_api`, `page/`, `token`: the local control API, the operator page it serves, the bearer token;
  `status_stream`: the live stream (Server-Sent Events); `status_body`: the status encoded once per
  snapshot version; `http_process`: the API's own process, its link to the daemon and its supervision
  (restarted when it dies); `service_loop`: an asyncio loop on its own thread; `runtime_file`: how ``cell
  ctl`` finds a running daemon; `logs`: the log lines of both processes;
- `coming_to_rest`: Holding, Suspending and Stopping end only once every robot is at rest;
- `reload`: hot reload of the station's files; `recovery`: what survives a crash and what an exit
  records (both daemons); `shutdown`:
  signals and the Stop/Abort sequence; `systemd`: readiness and watchdog notifications;
- `served`: what both daemons serve alike (the API's process, the versioned status); `station_parts`: a
  station's alarms, counters and figures taken with its snapshot; `failing_ticks`: a tick that raises
  (reported, ticked on, exit 1 after 50 in a row), for both daemons;
- `runner`: wires them together for one station, `line_daemon` (`line_controller`, `line_status`) for a
  line file's stations; `client`: what ``cell ctl`` speaks.

docs/daemon.md is the operator's and integrator's description of all of it.
"""

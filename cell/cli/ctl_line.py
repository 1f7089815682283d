"""``cell ctl status`` of a line daemon: the line's state and figures, then one block per station.

The status shape is `cell.daemon.line_status`'s; a station's daemon is printed by
`cell.cli.cmd_daemon.format_status` as before.
"""

from __future__ import annotations

from typing import Any

from cell.cli.cmd_daemon import format_alarm, format_reload


def _pct(value: Any) -> str:
    return "—" if value is None else f"{100.0 * float(value):.1f} %"


def _counts(counters: dict[str, Any] | None) -> str:
    return ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in (counters or {}).items()) or "none"


def _oee(oee: dict[str, Any] | None) -> str:
    o = oee or {}
    return (f"OEE {_pct(o.get('oee'))} (availability {_pct(o.get('availability'))}, performance "
            f"{_pct(o.get('performance'))}, quality {_pct(o.get('quality'))})")


def format_line_status(s: dict[str, Any]) -> list[str]:
    ticks = s.get("ticks") or {}
    lateness = ticks.get("lateness_ms") or {}
    number = f" ({s['state_number']})" if s.get("state_number") is not None else ""
    lines = [
        f"line {s.get('line')}{' (simulated)' if s.get('sim') else ''}: {s.get('state')}{number}",
        f"allowed for the line: {', '.join(s.get('allowed') or []) or 'nothing every station takes now'}",
        f"line parts (at {s.get('output')}): {_counts(s.get('counters'))}",
        f"line {_oee(s.get('oee'))}",
    ]
    for key, st in (s.get("stations") or {}).items():
        tree = st.get("tree") or {}
        lines.append(f"station {key} ({st.get('station')}): {st.get('state')} ({st.get('state_number')}), "
                     f"mode {st.get('mode')}; allowed: {', '.join(st.get('allowed') or []) or 'nothing'}")
        lines.append(f"  tree: {tree.get('running') or 'none'}"
                     + (f", active {tree['active']}" if tree.get("active") else ""))
        lines.append(f"  parts: {_counts(st.get('counters'))}")
        lines.append(f"  {_oee(st.get('oee'))}")
        lines.extend(f"  cause present: {cause}" for cause in st.get("causes") or [])
        lines.extend(f"  alarm {format_alarm(a)}" for a in st.get("alarms") or [])
        reload = st.get("reload")
        if reload and (reload.get("pending") or reload.get("errors") or reload.get("restart_needed")):
            lines.extend(f"  reload: {line}" for line in format_reload(reload))
        elif reload:
            lines.append(f"  reload: running version {reload.get('version')}")
    if not s.get("alarms"):
        lines.append("alarms: none")
    restart = (s.get("line_file") or {}).get("restart_needed")
    if restart:
        lines.append(restart)
    if ticks:
        lines.append(f"ticks: {ticks.get('rate_hz')} Hz, {ticks.get('ticks')} ticks, late {ticks.get('late')}, "
                     f"skipped {ticks.get('skipped')}, lateness p50 {lateness.get('p50')} ms, p99 "
                     f"{lateness.get('p99')} ms, max {lateness.get('max')} ms")
    return lines

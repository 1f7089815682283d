"""Run a UR controller emulator until Ctrl-C: ``python -m devices.ur.emulator --host 127.0.0.2``.

Point the cell's UR adapter (``host = "127.0.0.2"``) or ``nc 127.0.0.2 29999`` at it. Commands on
stdin inject what a real cell would do to the controller (type ``help``).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable

from devices.ur.emulator.emulator import URControllerEmulator

COMMANDS = """commands:
  pstop | estop | stop-program      protective stop, emergency stop, program stopped on the pendant
  unlock | clear                    unlock the protective stop; clear every fault (power on)
  drop | restore                    pull the cable (connections closed, new ones refused) / plug it back
  stall | unstall                   stop / resume the RTDE data stream (sockets stay open)
  silent | unsilent                 accept and never answer / answer again
  in N 0|1 | tool_in N 0|1          drive digital_inN / tool_inN
  status                            modes, program, pose, outputs
  quit"""


def _status(emulator: URControllerEmulator) -> str:
    model = emulator.model
    with model.lock:
        state = model.arm.state()
        outputs = [name for name in model.arm.signals() if "out" in name and model.arm.read(name)]
        inputs = [name for name in model.arm.signals() if "_in" in name and model.arm.read(name)]
        return (f"robot mode {state.mode}, safety mode {state.safety}, program {model.runtime}, "
                f"tcp {model.arm.tcp_pose()} mm, moving {state.moving}\n"
                f"outputs on: {', '.join(outputs) or '-'}; inputs on: {', '.join(inputs) or '-'}; "
                f"faults {emulator.faults}")


def _command(emulator: URControllerEmulator, line: str) -> bool:
    words = line.split()
    if not words:
        return True
    word = words[0].lower()
    actions: dict[str, Callable[[], object]] = {
        "pstop": emulator.protective_stop, "estop": emulator.emergency_stop,
        "stop-program": emulator.stop_program, "unlock": emulator.unlock_protective_stop,
        "clear": emulator.clear_faults, "drop": emulator.drop_link, "restore": emulator.restore_link,
        "stall": lambda: emulator.stall_stream(True), "unstall": lambda: emulator.stall_stream(False),
        "silent": lambda: emulator.set_silent(True), "unsilent": lambda: emulator.set_silent(False),
    }
    if word in ("quit", "exit"):
        return False
    if word in actions:
        actions[word]()
    elif word in ("in", "tool_in") and len(words) == 3 and words[1].isdigit() and words[2] in ("0", "1"):
        signal = f"{'digital_in' if word == 'in' else 'tool_in'}{words[1]}"
        try:
            emulator.set_digital_input(signal, words[2] == "1")
        except KeyError as exc:
            print(f"error: {exc.args[0]}")
            return True
    elif word == "status":
        pass
    else:
        print(COMMANDS)
        return True
    print(_status(emulator))
    return True


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m devices.ur.emulator", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--host", default="127.0.0.2", help="loopback address to serve on (default 127.0.0.2)")
    parser.add_argument("--eseries", action="store_true",
                        help="report an e-Series controller (PolyScope 5, 500 Hz) instead of a CB3 (125 Hz)")
    parser.add_argument("--quiet", action="store_true", help="no prompt and no status lines (for scripts)")
    args = parser.parse_args(argv)
    try:
        emulator = URControllerEmulator(args.host, eseries=args.eseries).start()
    except OSError as exc:
        print(f"error: cannot serve on {args.host}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    version = ".".join(str(v) for v in emulator.model.version)
    print(f"UR controller emulator on {args.host}: RTDE 30004, dashboard 29999, script 30001-30003 "
          f"(PolyScope {version}, {emulator.model.frequency:g} Hz)", flush=True)
    # SIGTERM ends the emulator as cleanly as Ctrl-C does (sockets closed, threads joined).
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        if args.quiet:
            threading.Event().wait()
        else:
            print(COMMANDS, flush=True)
            for line in sys.stdin:
                if not _command(emulator, line):
                    break
                sys.stdout.flush()
    except KeyboardInterrupt:
        pass
    finally:
        emulator.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

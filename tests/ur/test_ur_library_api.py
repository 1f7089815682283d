"""ur-rtde's own API against the emulator, call by call, as issue 5 lists it: the library runs in a
child process (its calls hold the interpreter lock, so it cannot share one with the emulator's loop)
and reports what it saw as JSON."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import threading

from devices.ur.emulator import URControllerEmulator

SCRIPT = textwrap.dedent("""
    import json, sys, time
    import rtde_control, rtde_io, rtde_receive
    host = sys.argv[1]
    seen = {}
    def settle(probe, want, within=3.0):
        # Poll a reading until it shows what was written (or give up: the assertion then says so).
        deadline = time.monotonic() + within
        value = probe()
        while value != want and time.monotonic() < deadline:
            time.sleep(0.01)
            value = probe()
        return value
    r = rtde_receive.RTDEReceiveInterface(host)
    c = rtde_control.RTDEControlInterface(host)
    io = rtde_io.RTDEIOInterface(host)
    seen["program_running"] = c.isProgramRunning()
    seen["modes"] = [r.getRobotMode(), r.getSafetyMode(), r.isProtectiveStopped(), r.isEmergencyStopped()]
    t0 = r.getTimestamp(); time.sleep(0.1); seen["timestamp_advances"] = r.getTimestamp() > t0
    pose = r.getActualTCPPose(); q0 = r.getActualQ()
    target = list(pose); target[2] -= 0.03
    seen["moveL_async"] = c.moveL(target, 0.2, 1.5, True)
    time.sleep(0.03)
    seen["progress_running"] = c.getAsyncOperationProgress()
    seen["steady_while_moving"] = c.isSteady()
    deadline = time.monotonic() + 3
    while c.getAsyncOperationProgress() >= 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    seen["progress_done"] = c.getAsyncOperationProgress()
    seen["steady_after"] = c.isSteady()
    seen["z_moved_mm"] = (pose[2] - r.getActualTCPPose()[2]) * 1000
    q = list(q0); q[0] += 0.4
    seen["moveJ_async"] = c.moveJ(q, 0.5, 2.0, True)
    time.sleep(0.3)
    c.stopJ(2.0)
    seen["stopped_short"] = abs(r.getActualQ()[0] - q[0]) > 0.05
    seen["moveL_sync"] = c.moveL(pose, 0.25, 1.5)
    seen["back_mm"] = abs(r.getActualTCPPose()[2] - pose[2]) * 1000
    seen["set_out"] = [io.setStandardDigitalOut(5, True), io.setToolDigitalOut(1, True)]
    seen["out_states"] = settle(lambda: [r.getDigitalOutState(5), bool(r.getActualDigitalOutputBits() >> 17 & 1)],
                                [True, True])
    print("READY", flush=True); sys.stdin.readline()          # the test raises digital_in3 now
    seen["in3"] = settle(lambda: r.getDigitalInState(3), True)
    print("READY", flush=True); sys.stdin.readline()          # the test injects a protective stop now
    seen["pstop"] = settle(lambda: [r.isProtectiveStopped(), r.getSafetyMode()], [True, 3])
    seen["pstop"].append(c.moveL(target, 0.2, 1.5, True))
    print(json.dumps(seen), flush=True)
    import os; os._exit(0)
""")


def test_the_library_api_listed_in_the_issue_works_against_the_emulator(emulator: URControllerEmulator) -> None:
    with subprocess.Popen([sys.executable, "-c", SCRIPT, emulator.host], stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True) as child:
        watchdog = threading.Timer(30.0, child.kill)      # a hung library must not hang the test run
        watchdog.start()
        try:
            assert child.stdout is not None and child.stdin is not None
            assert child.stdout.readline().strip() == "READY"
            emulator.set_digital_input("digital_in3", True)
            child.stdin.write("\n")
            child.stdin.flush()
            assert child.stdout.readline().strip() == "READY"
            emulator.protective_stop()
            child.stdin.write("\n")
            child.stdin.flush()
            seen = json.loads(child.stdout.readline())
        finally:
            watchdog.cancel()
            watchdog.join()
            child.kill()
    assert seen["program_running"] and seen["timestamp_advances"]
    assert seen["modes"] == [7, 1, False, False]                  # RUNNING, NORMAL
    assert seen["moveL_async"] and seen["progress_running"] >= 0 and not seen["steady_while_moving"]
    assert seen["progress_done"] < 0 and seen["steady_after"]
    assert abs(seen["z_moved_mm"] - 30.0) < 0.5
    assert seen["moveJ_async"] and seen["stopped_short"]
    assert seen["moveL_sync"] and seen["back_mm"] < 0.5
    assert seen["set_out"] == [True, True] and seen["out_states"] == [True, True]
    assert emulator.digital_output("digital_out5") and emulator.digital_output("tool_out1")
    assert seen["in3"]
    assert seen["pstop"] == [True, 3, False]                       # PROTECTIVE_STOP; moveL refused

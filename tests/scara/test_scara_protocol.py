"""The ClearCore line protocol and the firmware behind it, frame by frame (no port, no threads)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from devices.scara import protocol as p
from devices.scara.kinematics import ScaraConfig
from devices.scara.sim_controller import ClearCoreFirmware


class StepClock:
    """A hand-advanced clock for the firmware."""

    simulated = True

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def test_checksum_is_crc16_ccitt_false() -> None:
    assert p.checksum(b"123456789") == 0x29B1      # the catalogued check value of CRC-16/CCITT-FALSE


def test_a_frame_reads_as_documented() -> None:
    frame = p.encode_request(17, p.MoveJoints((0.5, 1.25, 40.0), 1.0, 4.0))
    body = b"17 MJ 0.500000 1.250000 40.000000 1.0000 4.0000"
    assert frame == body + b"*%04X\n" % p.checksum(body)
    assert p.parse_request(p.decode(frame)) == p.MoveJoints((0.5, 1.25, 40.0), 1.0, 4.0)


finite = st.floats(-1e5, 1e5, allow_nan=False)


@given(seq=st.integers(1, p.SEQ_MAX), x=finite, y=finite, z=finite, yaw=st.floats(-4, 4),
       v=st.floats(0.001, 1e4), a=st.floats(0.001, 1e4))
def test_requests_survive_the_round_trip(seq: int, x: float, y: float, z: float, yaw: float, v: float,
                                         a: float) -> None:
    request = p.MoveLinear(x, y, z, yaw, v, a)
    message = p.decode(p.encode_request(seq, request))
    assert message.seq == seq
    back = p.parse_request(message)
    assert isinstance(back, p.MoveLinear)
    assert back.x == pytest.approx(x, abs=1e-4) and back.yaw == pytest.approx(yaw, abs=1e-6)


@given(joints=st.lists(st.floats(-10, 10), min_size=3, max_size=4), mask=st.integers(0, 0x1FFF),
       moving=st.booleans(), state=st.sampled_from(p.MOVE_STATES), mode=st.sampled_from(p.MODES))
def test_status_reports_survive_the_round_trip(joints: list[float], mask: int, moving: bool, state: str,
                                               mode: str) -> None:
    report = p.StatusReport(123456, mode, moving, 42, state, "servo_fault:1", mask, mask & 0x3F,  # type: ignore[arg-type]
                            tuple(joints))
    frame = p.ack(9, report.values()).encode()
    assert len(frame) <= p.MAX_FRAME
    back = p.StatusReport.parse(p.parse_reply(p.decode(frame)).values)
    assert back.joints == pytest.approx(report.joints, abs=1e-6)
    assert (back.mode, back.moving, back.move_state, back.inputs, back.outputs) == (
        mode, moving, state, mask, mask & 0x3F)


VALID = p.encode_request(5, p.MoveJoints((0.5, 1.25, 40.0), 1.0, 4.0))


@settings(max_examples=300)
@given(index=st.integers(0, len(VALID) - 2), value=st.integers(0, 255))
def test_every_single_byte_error_is_detected(index: int, value: int) -> None:
    # CRC-16 detects every error burst up to 16 bits, so every one-byte substitution.
    if VALID[index] == value:
        return
    damaged = VALID[:index] + bytes([value]) + VALID[index + 1:]
    for piece in damaged.split(b"\n"):
        if piece:
            with pytest.raises(p.FrameError):
                p.decode(piece)


@pytest.mark.parametrize(("line", "kind"), [
    (b"\xff\x00 noise\n", "garbage"),
    (b"12 OK*12\n", "garbage"),
    (b"x" * 200 + b"\n", "too_long"),
    (b"12 OK 1 2*0000\n", "checksum"),
])
def test_bad_lines_are_classified(line: bytes, kind: str) -> None:
    with pytest.raises(p.FrameError) as info:
        p.decode(line)
    assert info.value.kind == kind


def test_nak_reasons_are_made_safe_and_short() -> None:
    frame = p.nak(3, "busy", "a * star and ünïcode " + "long " * 40).encode()
    reply = p.parse_reply(p.decode(frame))
    assert (reply.ok, reply.code, reply.seq) == (False, "busy", 3)
    assert len(frame) <= p.MAX_FRAME and "*" not in reply.reason


# -- the firmware ----------------------------------------------------------------------------------------
def _configured(clock: StepClock) -> ClearCoreFirmware:
    fw = ClearCoreFirmware(clock)
    config = ScaraConfig()
    requests: list[p.Request] = [p.Configure(3, config.l1, config.l2, config.singularity_margin, 1.0)]
    requests += [p.ConfigureAxis(i, a.steps_per_unit, a.offset, a.low, a.high, a.max_speed, a.max_accel)
                 for i, a in enumerate(config.axes)]
    requests.append(p.Home())
    for seq, request in enumerate(requests, start=1):
        assert p.parse_reply(p.decode(fw.handle_line(p.encode_request(seq, request)))).ok
    clock.t += 0.01
    fw.tick(clock.t)
    assert fw.homed
    return fw


def _send(fw: ClearCoreFirmware, seq: int, request: p.Request) -> p.Reply:
    return p.parse_reply(p.decode(fw.handle_line(p.encode_request(seq, request))))


@settings(max_examples=200, deadline=None)
@given(index=st.integers(0, len(VALID) - 2), flip=st.integers(1, 255))
def test_a_corrupted_command_is_never_executed(index: int, flip: int) -> None:
    fw = _configured(StepClock())
    executed = list(fw.executed)
    damaged = VALID[:index] + bytes([VALID[index] ^ flip]) + VALID[index + 1:]
    for piece in damaged.split(b"\n"):
        if piece:
            reply = p.parse_reply(p.decode(fw.handle_line(piece)))
            assert (reply.ok, reply.seq, reply.code) == (False, p.UNREAD_SEQ, "bad_frame")
    assert fw.executed == executed
    assert fw.motion is not None and not fw.motion.moving


def test_a_request_sent_twice_is_executed_once() -> None:
    clock = StepClock()
    fw = _configured(clock)
    frame = p.encode_request(20, p.MoveJoints((0.2, 1.0, 10.0), 1.0, 4.0))
    first, second = fw.handle_line(frame), fw.handle_line(frame)
    assert first == second
    assert [verb for seq, verb in fw.executed if seq == 20] == ["MJ"]


def test_firmware_refuses_what_it_cannot_do() -> None:
    clock = StepClock()
    fw = ClearCoreFirmware(clock)
    assert _send(fw, 1, p.MoveJoints((0.0, 1.0, 0.0), 1.0, 1.0)).code == "unconfigured"
    fw = _configured(clock)
    assert _send(fw, 10, p.MoveJoints((0.0, 3.0, 0.0), 1.0, 1.0)).code == "joint_limit"
    assert _send(fw, 11, p.MoveLinear(900.0, 0.0, 0.0, 0.0, 100.0, 100.0)).code == "unreachable"
    assert _send(fw, 12, p.MoveJoints((0.0, 1.0, 0.0), -1.0, 1.0)).code == "bad_speed"
    assert _send(fw, 13, p.MoveJoints((0.5, 1.0, 0.0), 1.0, 1.0)).ok
    assert _send(fw, 14, p.MoveJoints((0.0, 1.0, 0.0), 1.0, 1.0)).code == "busy"
    message = p.Message(15, "FLY", ())
    assert p.parse_reply(p.decode(fw.handle_line(message.encode()))).code == "unknown_command"


def test_firmware_moves_on_its_clock_and_stops_short_of_the_target() -> None:
    clock = StepClock()
    fw = _configured(clock)
    target = (1.0, 0.8, 100.0)
    assert _send(fw, 30, p.MoveJoints(target, 2.0, 8.0)).ok
    clock.t += 0.3
    report = p.StatusReport.parse(_send(fw, 31, p.Status()).values)
    assert report.moving and report.move_seq == 30 and report.move_state == "run"
    assert _send(fw, 32, p.Stop()).ok
    for _ in range(200):
        clock.t += 0.01
        fw.tick(clock.t)
    report = p.StatusReport.parse(_send(fw, 33, p.Status()).values)
    assert not report.moving and report.move_state == "stopped"
    assert 0.0 < report.joints[0] < target[0]


def test_the_watchdog_stops_a_move_when_the_host_falls_silent() -> None:
    clock = StepClock()
    fw = _configured(clock)
    assert _send(fw, 40, p.MoveJoints((2.0, -1.0, 150.0), 1.0, 4.0)).ok
    for _ in range(300):          # 3 s without a frame; the watchdog is 1 s
        clock.t += 0.01
        fw.tick(clock.t)
    report = p.StatusReport.parse(_send(fw, 41, p.Status()).values)
    assert not report.moving and report.move_state == "fault"
    assert report.joints[0] < 2.0 - 1e-3


def test_a_servo_fault_halts_and_needs_a_reset_and_homing() -> None:
    clock = StepClock()
    fw = _configured(clock)
    assert _send(fw, 50, p.MoveJoints((1.0, 1.0, 0.0), 1.0, 4.0)).ok
    clock.t += 0.2
    fw.tick(clock.t)
    fw.servo_fault_on(1)
    report = p.StatusReport.parse(_send(fw, 51, p.Status()).values)
    assert (report.mode, report.fault, report.move_state, report.moving) == ("fault", "servo_fault:1", "fault",
                                                                             False)
    assert _send(fw, 52, p.MoveJoints((0.0, 1.0, 0.0), 1.0, 4.0)).code == "fault"
    assert _send(fw, 53, p.ResetFault()).ok
    assert _send(fw, 54, p.MoveJoints((0.0, 1.0, 0.0), 1.0, 4.0)).code == "not_homed"
    assert _send(fw, 55, p.Home()).ok
    for _ in range(300):
        clock.t += 0.01
        fw.tick(clock.t)
    assert fw.homed and fw.motion is not None
    assert fw.motion.joints == pytest.approx(fw.kin.home_joints() if fw.kin else (), abs=1e-12)
    assert not math.isnan(fw.motion.joints[0])

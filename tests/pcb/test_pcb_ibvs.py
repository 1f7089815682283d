"""Visual servoing of one image point in the closed loop over the simulated board: the control law,
convergence from several mm, and each way it fails (lost track, diverging, too many iterations)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from algo.geometry import Pose
from algo.vision import ibvs, smd, tracking
from worlds.pcb.world import PcbWorld


def _intrinsics(world: PcbWorld) -> ibvs.CameraIntrinsics:
    cam = world.config.camera
    return ibvs.CameraIntrinsics.from_diagonal_fov(cam.width, cam.height, cam.dfov_deg)


def _start(world: PcbWorld, ref: str, depth: float, yaw: float, tracker: str = "template",
           settings: ibvs.ServoSettings | None = None) -> tuple[ibvs.IbvsAlignment, Pose, np.ndarray]:
    """Move above the nominal position, find the body, lock the tracker on it."""
    k = _intrinsics(world)
    nx, ny = world.nominal_component_xy(ref)
    pose = Pose(nx, ny, depth, 0.0, 0.0, yaw)
    rot = ibvs.looking_down_rotation(yaw)
    image = world.render(pose)
    comp = world.layout.get(ref)
    f = k.fx / depth
    body = smd.locate_smd_body(image, ibvs.project((nx, ny, 0.0), k, pose.position(), rot),
                               (comp.size_x_mm * f, comp.size_y_mm * f), 10.0 * f)
    align = ibvs.IbvsAlignment(tracking.make_tracker(tracker), ibvs.PointServo(k, settings))
    align.start(image, body.roi, body.xy)
    return align, pose, rot


def _run(world: PcbWorld, align: ibvs.IbvsAlignment, pose: Pose, rot: np.ndarray, depth: float,
         rng: np.random.Generator, *, mount_error: np.ndarray | None = None,
         before_frame: Callable[[int], None] | None = None) -> tuple[ibvs.ServoCommand, Pose, list[float]]:
    """The robot executes each command with a 1 % gain error and 0.02 mm noise."""
    move = mount_error if mount_error is not None else np.eye(3)
    image = world.render(pose)
    errors = []
    for frame in range(200):
        cmd = align.step(image, depth, rot)
        errors.append(cmd.error_norm_px)
        if cmd.done:
            return cmd, pose, errors
        d = move @ cmd.displacement_mm
        d = d * (1.0 + rng.normal(0.0, 0.01, 3)) + rng.normal(0.0, 0.02, 3) * np.array([1.0, 1.0, 0.0])
        pose = Pose(pose.x + d[0], pose.y + d[1], pose.z, pose.rx, pose.ry, pose.rz)
        if before_frame is not None:
            before_frame(frame)
        image = world.render(pose)
    raise AssertionError("servo never finished")


def test_interaction_matrix_is_chaumette_hutchinson_eq_11() -> None:
    x, y, z = 0.1, -0.2, 250.0
    lm = ibvs.point_interaction_matrix(x, y, z)
    expected = np.array([[-1 / z, 0, x / z, x * y, -(1 + x * x), y],
                         [0, -1 / z, y / z, 1 + y * y, -x * y, -x]])
    np.testing.assert_allclose(lm, expected)
    with pytest.raises(ValueError):
        ibvs.point_interaction_matrix(0, 0, 0.0)


def test_control_law_for_planar_translation_is_lambda_z_e() -> None:
    # With only vx, vy driven, -lambda L^+ e = lambda Z e: the camera moves toward the target.
    lm = ibvs.point_interaction_matrix(0.05, 0.02, 300.0)[:, :2]
    v = ibvs.control_velocity(lm, np.array([0.05, 0.02]), 2.0)
    np.testing.assert_allclose(v, 2.0 * 300.0 * np.array([0.05, 0.02]))


def test_back_project_inverts_project() -> None:
    k = ibvs.CameraIntrinsics.from_diagonal_fov(1280, 720, 55.0)
    rot = ibvs.looking_down_rotation(0.7)
    centre = np.array([150.0, 220.0, 300.0])
    p = np.array([162.0, 211.0, 0.0])
    px = ibvs.project(p, k, centre, rot)
    np.testing.assert_allclose(ibvs.back_project(px, 300.0, k, centre, rot), p, atol=1e-9)


@pytest.mark.parametrize(("ref", "depth", "yaw"), [("U1", 230.0, 0.4), ("Q1", 280.0, -2.0), ("R2", 350.0, 2.9),
                                                   ("C2", 280.0, 1.2)])
def test_converges_from_several_mm_in_the_loop(new_world: Callable[..., PcbWorld], ref: str, depth: float,
                                               yaw: float) -> None:
    world = new_world(11)
    nx, ny = world.nominal_component_xy(ref)
    tx, ty = world.sim_component_xy(ref)
    assert math.hypot(nx - tx, ny - ty) > 2.0       # the board really is off by several mm
    align, pose, rot = _start(world, ref, depth, yaw)
    cmd, pose, errors = _run(world, align, pose, rot, depth, np.random.default_rng(5))
    assert cmd.status == "converged", cmd.reason
    assert cmd.iteration <= 15
    assert errors[-1] < 0.5 < errors[0]
    est = ibvs.back_project(cmd.feature_px, depth, _intrinsics(world), pose.position(), rot)  # type: ignore[arg-type]
    assert math.hypot(est[0] - tx, est[1] - ty) < 0.2


def test_csrt_tracker_also_converges(new_world: Callable[..., PcbWorld]) -> None:
    world = new_world(12)
    settings = ibvs.ServoSettings(converged_px=0.6, max_step_px=8.0, max_iterations=60)
    align, pose, rot = _start(world, "U2", 280.0, 0.3, tracker="csrt", settings=settings)
    cmd, pose, _ = _run(world, align, pose, rot, 280.0, np.random.default_rng(1))
    assert cmd.status == "converged", cmd.reason
    tx, ty = world.sim_component_xy("U2")
    est = ibvs.back_project(cmd.feature_px, 280.0, _intrinsics(world), pose.position(), rot)  # type: ignore[arg-type]
    assert math.hypot(est[0] - tx, est[1] - ty) < 0.5


def test_lost_track_when_the_view_is_blocked(new_world: Callable[..., PcbWorld]) -> None:
    world = new_world(13)
    align, pose, rot = _start(world, "U1", 280.0, 0.0)

    def block_the_view(frame: int) -> None:
        if frame == 1:
            world.set_exposure(0.01)        # fume from the hot air, a hand over the board

    cmd, _, _ = _run(world, align, pose, rot, 280.0, np.random.default_rng(2), before_frame=block_the_view)
    assert (cmd.status, cmd.code) == ("failed", "lost_track")
    assert "lost the target" in cmd.reason


def test_divergence_is_detected_when_the_camera_frame_is_wrong(new_world: Callable[..., PcbWorld]) -> None:
    world = new_world(14)
    align, pose, rot = _start(world, "U2", 280.0, 0.5)
    # The robot moves the opposite way to what the servo believes (camera mounted turned 180 deg).
    flipped = np.diag([-1.0, -1.0, 1.0])
    cmd, _, errors = _run(world, align, pose, rot, 280.0, np.random.default_rng(3), mount_error=flipped)
    assert (cmd.status, cmd.code) in {("failed", "diverged"), ("failed", "left_image"), ("failed", "lost_track")}
    assert cmd.code == "diverged", cmd.reason
    assert errors[-1] > 2 * errors[0]


def test_too_many_iterations_is_a_failure_with_the_error(new_world: Callable[..., PcbWorld]) -> None:
    world = new_world(15)
    align, pose, rot = _start(world, "Q1", 280.0, 0.0, settings=ibvs.ServoSettings(gain=0.02, max_iterations=6))
    cmd, _, _ = _run(world, align, pose, rot, 280.0, np.random.default_rng(4))
    assert (cmd.status, cmd.code, cmd.iteration) == ("failed", "max_iterations", 6)
    assert "not converged after 6 iterations" in cmd.reason


def test_servo_refuses_a_point_outside_the_image() -> None:
    k = ibvs.CameraIntrinsics.from_diagonal_fov(1280, 720, 55.0)
    servo = ibvs.PointServo(k)
    cmd = servo.step((1400.0, 10.0), 300.0, np.eye(3))
    assert (cmd.status, cmd.code) == ("failed", "left_image")
    assert servo.step(None, 300.0, np.eye(3)).code == "lost_track"


def test_settings_and_tracker_names_are_checked() -> None:
    with pytest.raises(ValueError, match="gain"):
        ibvs.ServoSettings(gain=1.5)
    with pytest.raises(ValueError, match="dofs"):
        ibvs.ServoSettings(dofs=(7,))
    with pytest.raises(tracking.TrackerError, match="unknown tracker 'mosse'"):
        tracking.make_tracker("mosse")
    with pytest.raises(tracking.TrackerError, match="not inside"):
        tracking.make_tracker("template").start(np.zeros((100, 100, 3), np.uint8), (90, 90, 20, 20))


def test_template_tracker_is_sub_pixel(shared_world: PcbWorld) -> None:
    k = _intrinsics(shared_world)
    tx, ty = shared_world.sim_component_xy("U2")
    base = Pose(tx, ty, 280.0, 0.0, 0.0, 0.0)
    first = shared_world.render(base)
    tracker = tracking.make_tracker("template")
    tracker.start(first, (600, 320, 80, 80))
    for shift_mm in (0.037, 0.11, 0.5, 1.3):
        track = tracker.update(shared_world.render(base.moved(dx=shift_mm)))
        assert track is not None
        moved_px = k.fx * shift_mm / 280.0
        # Camera +x in the tool frame: the scene moves -x in the image.
        assert track.x - (600 + 39.5) == pytest.approx(-moved_px, abs=0.08)

"""The tracker and localiser against the software camera's ground truth.

Bench geometry: 640x480 webcam 1.52 m above a 2 m x 1.5 m table, mild barrel distortion,
marker 9 cm above the floor, noise 2.5 DN, blur, lighting gradient and a shadow band,
JPEG q80, and look-alike objects of both patch colours on the table.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.clock import VirtualClock
from host.interfaces import Pose2D
from host.vision.localiser import Localiser
from host.vision.marker import HsvBounds, MarkerSet, single_colour_target
from host.vision.tracker import TrackStatus
from sim.camera import Distractor, MarkerRenderer, SoftwareCamera

TRUST = 0.5  # the loop treats confidence below this as lost


def angle_error_rad(a: float, b: float) -> float:
    return math.atan2(math.sin(a - b), math.cos(a - b))


def test_ground_truth_statistics_over_the_table(renderer, sw_config):
    """Static poses all over the table (corners included: distortion), two frames each."""
    loc = Localiser(sw_config.camera, sw_config.markers)
    rng = np.random.default_rng(11)
    px_err, pos_err_mm, head_err_deg = [], [], []
    for k in range(150):
        truth = Pose2D(rng.uniform(-0.9, 0.9), rng.uniform(-0.66, 0.66), rng.uniform(-math.pi, math.pi))
        frame = renderer.render(0.0, {"robot": truth}, index=k)
        loc.reset()
        loc.localise(frame.image, 0.0)
        (res,) = loc.localise(frame.image, 1 / 30)
        assert res.track.found and res.measurement.confidence >= TRUST, (k, truth)
        tp = frame.truth["patch_px"]["robot"]
        px_err += [np.hypot(*np.subtract(res.track.front.uv_px, tp["front"])),
                   np.hypot(*np.subtract(res.track.rear.uv_px, tp["rear"]))]
        p = res.measurement.pose
        pos_err_mm.append(1000 * math.hypot(p.x_m - truth.x_m, p.y_m - truth.y_m))
        head_err_deg.append(math.degrees(angle_error_rad(p.theta_rad, truth.theta_rad)))
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
    assert rms(px_err) <= 0.2
    assert rms(head_err_deg) <= 0.4
    assert rms(pos_err_mm) <= 1.0
    assert max(np.abs(head_err_deg)) < 2.0 and max(pos_err_mm) < 3.0


def test_closed_loop_on_the_virtual_clock(sw_config):
    """A figure-eight at up to ~0.35 m/s through the software camera (latency, drops, motion blur)."""

    def truth(t: float) -> dict[str, Pose2D]:
        w = 0.6
        x, y = 0.6 * math.sin(w * t), 0.35 * math.sin(2 * w * t)
        dx, dy = 0.6 * w * math.cos(w * t), 0.7 * w * math.cos(2 * w * t)
        return {"robot": Pose2D(x, y, math.atan2(dy, dx))}

    clock = VirtualClock()
    cam = SoftwareCamera(sw_config, clock, truth, seed=3)
    loc = Localiser(sw_config.camera, sw_config.markers)
    pos, head, confident, n = [], [], 0, 0
    for ms in range(1, 8000, 5):
        clock.sleep_until(ms / 1000)
        frame = cam.read()
        if frame is None:
            continue
        (m,) = loc.measure(frame)
        n += 1
        assert m.capture_time_s == frame.capture_time_s
        if m.pose is None or m.confidence < TRUST:
            continue
        confident += 1
        t = frame.truth["poses"]["robot"]
        pos.append(1000 * math.hypot(m.pose.x_m - t.x_m, m.pose.y_m - t.y_m))
        head.append(math.degrees(angle_error_rad(m.pose.theta_rad, t.theta_rad)))
    assert n > 200
    assert confident >= 0.97 * n
    assert np.sqrt(np.mean(np.square(pos))) < 1.5
    assert np.sqrt(np.mean(np.square(head))) < 0.6


def test_reference_offset_moves_the_reported_point(sw_config, renderer):
    robot = sw_config.markers.robots[0]
    from dataclasses import replace

    shifted = MarkerSet((replace(robot, reference_offset_m=0.05),))
    frame = renderer.render(0.0, {"robot": Pose2D(0.1, 0.2, 0.7)}, index=3)
    (a,) = Localiser(sw_config.camera, sw_config.markers).localise(frame.image, 0.0)
    (b,) = Localiser(sw_config.camera, shifted).localise(frame.image, 0.0)
    dx, dy = b.measurement.pose.x_m - a.measurement.pose.x_m, b.measurement.pose.y_m - a.measurement.pose.y_m
    assert math.hypot(dx, dy) == pytest.approx(0.05, abs=0.001)
    assert math.atan2(dy, dx) == pytest.approx(0.7, abs=0.02)


def test_look_alikes_never_give_a_confident_pose(sw_config):
    """Robot off the table; the table has single look-alikes of both colours and a
    front/rear look-alike pair at the right spacing but twice the size."""
    extra = (
        Distractor("disc", 0.2, 0.1, (0.036,), (40, 170, 50)),
        Distractor("disc", 0.11, 0.1, (0.036,), (200, 100, 30)),
        Distractor("disc", -0.2, -0.3, (0.018,), (40, 170, 50)),
    )
    cfg = sw_config.with_(distractors=sw_config.distractors + extra)
    r = MarkerRenderer(cfg, seed=2)
    loc = Localiser(cfg.camera, cfg.markers)
    for k in range(20):
        frame = r.render(k / 30, {"robot": Pose2D(5.0, 5.0, 0.0)}, index=k)  # out of view
        (m,) = loc.measure(frame)
        assert m.pose is None or m.confidence < TRUST


def test_tracks_next_to_a_look_alike(renderer, sw_config):
    """Driving past the bottle cap of the patch colour (-0.55, 0.5) does not make the pose jump."""
    loc = Localiser(sw_config.camera, sw_config.markers)
    for k in range(40):
        truth = Pose2D(-0.35 - 0.006 * k, 0.44, math.pi)
        frame = renderer.render(k / 30, {"robot": truth}, index=k, velocities={"robot": (-0.18, 0.0, 0.0)})
        (m,) = loc.measure(frame)
        if k >= 1:
            assert m.pose is not None and m.confidence >= TRUST, k
            assert math.hypot(m.pose.x_m - truth.x_m, m.pose.y_m - truth.y_m) < 0.003, k


def paint_over(image: np.ndarray, uv: tuple[float, float], radius_px: float, fraction: float) -> None:
    """Cover the left ``fraction`` of a disc's diameter with a grey occluder (a hand, a cable)."""
    u, v = uv
    x0 = int(u - radius_px - 2)
    x1 = int(round(u - radius_px + 2 * radius_px * fraction))
    image[int(v - radius_px - 3) : int(v + radius_px + 4), x0:x1] = (128, 128, 128)


def test_partial_and_full_occlusion_lower_the_confidence(renderer, sw_config):
    loc = Localiser(sw_config.camera, sw_config.markers)
    truth = Pose2D(0.2, 0.1, 0.3)
    base = renderer.render(0.0, {"robot": truth}, index=1)
    for _ in range(3):
        (m,) = loc.measure(base)
    assert m.confidence == 1.0
    front = base.truth["patch_px"]["robot"]["front"]
    r_px = 0.018 / sw_config.camera.metres_per_pixel(front, 0.09)
    for fraction, t in ((0.55, 0.1), (1.0, 0.133)):
        img = base.image.copy()
        paint_over(img, front, r_px, fraction)
        (res,) = loc.localise(img, t)
        m = res.measurement
        # never a confident two-disc pose from a cut disc: either unsure, or the one-disc
        # fallback from the rear disc alone (flagged, heading not measured, at the truth)
        if m.pose is not None and m.confidence >= TRUST:
            assert res.track.one_disc == "rear" and res.track.front is None, fraction
            assert math.isnan(m.pose.theta_rad) and m.position_noise_m > 0.002
            assert math.hypot(m.pose.x_m - truth.x_m, m.pose.y_m - truth.y_m) < 0.003, fraction


def test_loss_and_reacquisition(renderer, sw_config):
    loc = Localiser(sw_config.camera, sw_config.markers)
    statuses, confs = [], []
    for k in range(30):
        if k < 10:
            pose = Pose2D(-0.3, 0.0, 0.0)
        elif k < 20:
            pose = Pose2D(9.0, 9.0, 0.0)  # carried out of view
        else:
            pose = Pose2D(0.5, -0.3, 2.0)  # put back elsewhere
        frame = renderer.render(k / 30, {"robot": pose}, index=k)
        (res,) = loc.localise(frame.image, k / 30)
        statuses.append(res.track.status)
        confs.append(res.measurement.confidence)
        if 10 <= k < 20:
            assert res.measurement.pose is None and res.measurement.confidence == 0.0
        if k == 20:
            assert res.track.found and res.measurement.confidence < TRUST  # re-acquired: not yet trusted
            assert res.measurement.pose is not None
        if k >= 21:
            assert res.measurement.confidence == 1.0
            assert math.hypot(res.measurement.pose.x_m - 0.5, res.measurement.pose.y_m + 0.3) < 0.003
    assert statuses[0] is TrackStatus.TENTATIVE and statuses[5] is TrackStatus.TRACKING
    assert statuses[19] is TrackStatus.LOST and statuses[25] is TrackStatus.TRACKING


def test_two_robots_each_with_its_own_colours(sw_config):
    from host.vision import TWO_ROBOTS_MARKER_YAML

    markers = MarkerSet.load(TWO_ROBOTS_MARKER_YAML)
    cfg = sw_config.with_(markers=markers)
    r = MarkerRenderer(cfg, seed=4)
    loc = Localiser(cfg.camera, markers)
    truth = {"robot": Pose2D(-0.2, 0.1, 0.5), "robot2": Pose2D(0.3, -0.2, -2.0)}
    frame = r.render(0.0, truth, index=1)
    for _ in range(2):
        ms = loc.measure(frame)
    assert [m.robot for m in ms] == ["robot", "robot2"]
    for m in ms:
        t = truth[m.robot]
        assert m.confidence == 1.0
        assert math.hypot(m.pose.x_m - t.x_m, m.pose.y_m - t.y_m) < 0.002
        assert abs(angle_error_rad(m.pose.theta_rad, t.theta_rad)) < math.radians(1)


def test_single_colour_target_gives_position_only(renderer, sw_config):
    front = sw_config.markers.robots[0].front
    target = single_colour_target(front.hsv, height_m=0.09, radius_m=front.radius_m)
    loc = Localiser(sw_config.camera, target)
    truth = Pose2D(0.0, 0.3, math.pi / 2)  # the green front disc is at +4.5 cm along y
    frame = renderer.render(0.0, {"robot": truth}, index=1)
    (m,) = loc.measure(frame)
    assert m.pose is not None and math.isnan(m.pose.theta_rad)
    assert math.hypot(m.pose.x_m - 0.0, m.pose.y_m - 0.345) < 0.002


def test_hue_wraps_through_zero():
    import cv2

    from host.vision.tracker import colour_mask

    img = np.zeros((4, 4, 3), np.uint8)
    img[:2] = (20, 20, 220)  # red, hue ≈ 0
    img[2:, :2] = (120, 20, 220)  # magenta-red, hue ≈ 165
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    mask = colour_mask(hsv, HsvBounds((160, 100, 100), (10, 255, 255)))
    assert mask[:2].all() and mask[2:, :2].all() and not mask[2:, 2:].any()


def test_wrong_frame_size_is_one_clear_error(sw_config):
    loc = Localiser(sw_config.camera, sw_config.markers)
    with pytest.raises(ValueError, match="1280x720"):
        loc.localise(np.zeros((720, 1280, 3), np.uint8), 0.0)


def test_driving_under_an_occluder_loses_and_refinds_without_jumping(sw_config):
    """A 6 cm wide cable 30 cm above the table across x = 0: the marker disappears under it."""
    cable = Distractor("rect", 0.0, 0.0, (0.06, 2.0), (40, 40, 45), height_m=0.3)
    cfg = sw_config.with_(distractors=(cable,))
    r = MarkerRenderer(cfg, seed=6)
    loc = Localiser(cfg.camera, cfg.markers)
    seen_after = False
    one_disc = {"front": [], "rear": []}
    for k in range(60):
        truth = Pose2D(-0.25 + 0.009 * k, 0.2, 0.0)  # 0.27 m/s along +x, under the cable around k = 28
        frame = r.render(k / 30, {"robot": truth}, index=k, velocities={"robot": (0.27, 0.0, 0.0)})
        (loc_res,) = loc.localise(frame.image, frame.capture_time_s)
        m = loc_res.measurement
        if m.pose is not None and m.confidence >= TRUST:
            # whenever it claims to know, it is right: no jump onto anything else
            err = math.hypot(m.pose.x_m - truth.x_m, m.pose.y_m - truth.y_m)
            assert err < 0.004, k
            seen_after |= truth.x_m > 0.15
            if loc_res.track.one_disc:
                # one disc under the cable: position from the other and the predicted heading
                assert math.isnan(m.pose.theta_rad) and m.position_noise_m > 0.002
                one_disc[loc_res.track.one_disc].append(err)
        else:
            assert k == 0 or abs(truth.x_m) < 0.1, k  # lost only while under the cable (k 0: tentative)
    # the front disc goes under first (the rear one carries the pose), then the rear one
    assert len(one_disc["rear"]) >= 4 and len(one_disc["front"]) >= 4
    assert max(one_disc["rear"] + one_disc["front"]) < 0.002
    assert seen_after


def test_a_disc_cut_by_the_image_border_is_not_trusted(renderer, sw_config):
    loc = Localiser(sw_config.camera, sw_config.markers)
    frame = renderer.render(0.0, {"robot": Pose2D(1.0, 0.0, 0.0)}, index=1)  # front disc at u ≈ 637.6 of 640
    for _ in range(2):
        (m,) = loc.measure(frame)
    assert m.pose is None or m.confidence < TRUST

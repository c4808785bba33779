"""The software camera: timing on the virtual clock, determinism, ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.clock import VirtualClock
from host.interfaces import Camera, Pose2D
from sim.camera import SoftwareCamera


def circle_truth(t: float) -> dict[str, Pose2D]:
    return {"robot": Pose2D(0.4 * math.cos(0.5 * t), 0.3 * math.sin(0.5 * t), 0.5 * t + math.pi / 2)}


def run_clock(clock: VirtualClock, until_s: float, step_s: float = 0.001) -> None:
    n = int(round((until_s - clock.now_s()) / step_s))
    for _ in range(n):
        clock.sleep_until(clock.now_s() + step_s)


def test_implements_camera_protocol(sw_config):
    cam = SoftwareCamera(sw_config, VirtualClock(), circle_truth, seed=1)
    assert isinstance(cam, Camera)


def test_latency_and_newest_frame(sw_config):
    cfg = sw_config.with_(drop_probability=0.0, latency_s=0.06, fps=30.0)
    clock = VirtualClock()
    cam = SoftwareCamera(cfg, clock, circle_truth, seed=1)
    run_clock(clock, 0.059)
    assert cam.read() is None  # frame 0 (t = 0) is readable only at 0.060
    run_clock(clock, 0.061)
    f = cam.read()
    assert f is not None and f.index == 0 and f.capture_time_s == 0.0
    assert f.arrival_time_s == pytest.approx(0.06)
    assert cam.read() is None  # not returned twice
    run_clock(clock, 0.5)
    f = cam.read()
    # newest readable: captured at k/30 <= 0.5 - 0.06
    k = math.floor((0.5 - 0.06) * 30 + 1e-9)
    assert f.index == k and f.capture_time_s == pytest.approx(k / 30)
    assert cam.frames_skipped > 0
    assert cam.read() is None


def test_truth_is_the_pose_at_capture_time(sw_config):
    clock = VirtualClock()
    cam = SoftwareCamera(sw_config.with_(drop_probability=0.0), clock, circle_truth, seed=2)
    run_clock(clock, 0.3)
    f = cam.read()
    assert f.truth["poses"]["robot"] == circle_truth(f.capture_time_s)["robot"]
    (u, v) = f.truth["marker_px"]["robot"]
    fu, fv = f.truth["patch_px"]["robot"]["front"]
    ru, rv = f.truth["patch_px"]["robot"]["rear"]
    assert (u, v) == pytest.approx(((fu + ru) / 2, (fv + rv) / 2), abs=0.05)


def test_deterministic_for_a_seed_and_independent_of_reads(sw_config):
    def frames(seed: int, read_every_ms: int) -> dict[int, np.ndarray]:
        clock = VirtualClock()
        cam = SoftwareCamera(sw_config, clock, circle_truth, seed=seed)
        out = {}
        for ms in range(1, 700):
            clock.sleep_until(ms / 1000)
            if ms % read_every_ms == 0:
                f = cam.read()
                if f is not None:
                    out[f.index] = f.image
        return out

    a, b, c = frames(3, 10), frames(3, 33), frames(4, 10)
    common = set(a) & set(b)
    assert common
    for k in common:
        assert np.array_equal(a[k], b[k])  # a frame's pixels do not depend on which frames were read
    assert any(not np.array_equal(a[k], c[k]) for k in set(a) & set(c))


def test_dropped_frames_leave_index_gaps(sw_config):
    clock = VirtualClock()
    cam = SoftwareCamera(sw_config.with_(drop_probability=0.3), clock, circle_truth, seed=5)
    seen = []
    for ms in range(1, 3000):
        clock.sleep_until(ms / 1000)
        f = cam.read()
        if f is not None:
            seen.append(f.index)
    gaps = np.diff(seen)
    assert cam.frames_dropped > 10
    assert np.all(gaps >= 1) and np.any(gaps > 1)
    assert len(seen) + cam.frames_dropped + cam.frames_skipped <= cam.frames_captured


def test_marker_pixels_are_painted_where_the_truth_says(renderer):
    f = renderer.render(0.0, {"robot": Pose2D(0.3, -0.2, 1.0)}, index=1)
    img = f.image.astype(int)
    for name, bgr in (("front", (40, 170, 50)), ("rear", (200, 100, 30))):
        u, v = f.truth["patch_px"]["robot"][name]
        px = img[int(round(v)), int(round(u))]
        # lit by the gradient (0.7..1), plus noise and JPEG
        assert np.argmax(px) == int(np.argmax(bgr))


def test_motion_blur_smears_along_the_motion(renderer):
    still = renderer.render(0.0, {"robot": Pose2D(0.0, 0.0, 0.0)}, index=2)
    moving = renderer.render(0.0, {"robot": Pose2D(0.0, 0.0, 0.0)}, index=2, velocities={"robot": (3.0, 0.0, 0.0)})
    assert not np.array_equal(still.image, moving.image)
    assert still.truth["patch_px"] == moving.truth["patch_px"]


def test_pose_history_gives_the_pose_at_a_past_capture_time(sw_config):
    """The plant steps first; the camera asks for poses inside the step through the history."""
    from sim.camera import PoseHistory

    history = PoseHistory()
    clock = VirtualClock()
    state = {"t": 0.0}

    def plant(t_from: float, t_to: float) -> None:  # registered before the camera
        state["t"] = t_to
        history.record(t_to, circle_truth(t_to))

    clock.on_advance(plant)
    history.record(0.0, circle_truth(0.0))
    cam = SoftwareCamera(sw_config.with_(drop_probability=0.0), clock, history, seed=1)
    for k in range(1, 40):
        clock.sleep_until(k * 0.02)  # 20 ms steps: capture times fall inside steps
    f = cam.read()
    want = circle_truth(f.capture_time_s)["robot"]
    got = f.truth["poses"]["robot"]
    assert abs(got.x_m - want.x_m) < 1e-3 and abs(got.y_m - want.y_m) < 1e-3
    assert abs(got.theta_rad - want.theta_rad) < 1e-3


def test_frame_random_numbers_are_uniform_and_keyed_by_the_frame():
    """The camera's per-frame randomness (which background, where the noise starts, drops and
    duplicates): the same key gives the same numbers, neighbouring frames independent ones."""
    from sim.camera import FrameRandom

    assert [FrameRandom(3, 17).random() for _ in range(2)] == [FrameRandom(3, 17).random()] * 2
    r = FrameRandom(3, 17)
    assert r.random() != r.random()  # successive draws differ
    first = np.array([FrameRandom(3, k, 0xD40).random() for k in range(40000)])
    second = np.array([FrameRandom(4, k, 0xD40).random() for k in range(40000)])  # another seed
    for u in (first, second):
        assert 0.0 <= u.min() and u.max() < 1.0
        counts = np.histogram(u, bins=20, range=(0.0, 1.0))[0]
        chi2 = float(((counts - 2000.0) ** 2 / 2000.0).sum())
        assert chi2 < 43.8  # 19 degrees of freedom, p = 0.001
    assert abs(np.corrcoef(first[:-1], first[1:])[0, 1]) < 0.02  # frame k says nothing of frame k + 1
    assert abs(np.corrcoef(first, second)[0, 1]) < 0.02
    picks = np.bincount([FrameRandom(1, k).integers(0, 6) for k in range(12000)], minlength=6)
    assert len(picks) == 6 and picks.min() > 1800  # every background of the pool, about equally


def test_the_drop_rate_is_the_configured_probability(sw_config):
    clock = VirtualClock()
    cam = SoftwareCamera(sw_config.with_(drop_probability=0.2), clock, circle_truth, seed=9)
    run_clock(clock, 60.0, 0.01)
    p, n = 0.2, cam.frames_captured
    assert n == 1800
    assert abs(cam.frames_dropped - p * n) < 4 * math.sqrt(n * p * (1 - p))  # 4 sigma of a binomial

"""The compiled tracker window (host/native/window.c) against the OpenCV path it replaces.

The compiled path must compute exactly what the Python/OpenCV path computes — same HSV, same
masks, same centroids, areas, colours, confidences, states — so these tests compare for
equality, not within a tolerance: every colour through BGR -> HSV, the acquisition's subsample
masks on real frames (OpenCV's calibration samples, software-camera and clutter-clip frames),
and whole tracking runs (bench scene, look-alikes, the clutter clips, occlusion, a search
region, a target without geometry) frame by frame, tracking and acquisition alike.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from host.interfaces import Pose2D
from host.vision.marker import HsvBounds, single_colour_target
from host.vision import native_window
from host.vision.native_window import WIN_GENERAL, load_window
from host.vision.tracker import MarkerTracker, TrackerConfig, TrackStatus, colour_mask
from sim.camera import Distractor, MarkerRenderer
from sim.clutter import CLUTTER_BGR_BOUNDS, ClutterClipConfig, clutter_clip
from vision_helpers import OPENCV_CALIBRATION


def _native(bounds):
    nat = load_window(bounds)
    assert nat is not None, "the compiled tracker window is not built: run 'make setup'"
    return nat


def test_the_compiled_window_is_built_and_can_be_switched_off(monkeypatch, sw_config):
    robot = sw_config.markers.robots[0]
    assert MarkerTracker(robot, sw_config.camera).native
    assert not MarkerTracker(robot, sw_config.camera, native=False).native
    monkeypatch.setenv("HOST_NATIVE_VISION", "0")
    assert not MarkerTracker(robot, sw_config.camera).native
    with pytest.raises(RuntimeError, match="make setup"):
        MarkerTracker(robot, sw_config.camera, native=True)
    monkeypatch.setenv("HOST_NATIVE_VISION", "1")
    monkeypatch.setenv("HOST_NATIVE", "0")  # every compiled helper off
    assert not MarkerTracker(robot, sw_config.camera).native


def test_hsv_equals_opencv_for_every_8bit_colour():
    nat = _native([HsvBounds((0, 0, 0), (179, 255, 255))])
    a = np.arange(1 << 24, dtype=np.uint32)
    bgr = np.stack([a & 255, (a >> 8) & 255, a >> 16], -1).astype(np.uint8).reshape(4096, 4096, 3)
    out = np.empty_like(bgr)
    nat.lib.window_bgr2hsv(nat.ffi.from_buffer(bgr), nat.ffi.from_buffer(out), bgr.size // 3)
    ref = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    assert np.array_equal(out, ref), int((out != ref).any(-1).sum())


def test_soft_weights_round_as_opencv_rounds_them():
    """cv2.transform's 8-bit weights, to the last tie: OpenCV's AVX2 build fuses the multiply-adds
    (its baseline build does not), and the window rounds as the probe found this OpenCV does. The
    probe's ties must part the two roundings, or it would be guessing."""
    nat = _native([HsvBounds((0, 0, 0), (179, 255, 255))])
    mod = type("mod", (), {"ffi": nat.ffi, "lib": nat.lib})
    fused = native_window.opencv_transform_fused(mod)
    assert fused is not None and nat.ctx.transform_fma == int(fused)
    for k, bgr in native_window.TRANSFORM_TIES:
        kernel, pixel = np.array([k], np.float32), np.array([[bgr]], np.uint8)
        assert native_window.transform(mod, pixel, kernel, True) != native_window.transform(mod, pixel, kernel, False)
    rng = np.random.default_rng(11)
    ties = 0
    for _ in range(6):  # ~one tie per 10^6 pixels: 1.2 x 10^7 pixels find a dozen
        kernel = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-600, 600, 1)]).astype(np.float32).reshape(1, 4)
        bgr = rng.integers(0, 256, (2_000_000, 1, 3), dtype=np.uint8)
        got, want = native_window.transform(mod, bgr, kernel, fused), cv2.transform(bgr, kernel).ravel()
        assert np.array_equal(got, want), int((got != want).sum())
        ties += int((native_window.transform(mod, bgr, kernel, not fused) != want).sum())
    assert ties > 0  # the comparison did meet pixels where the other rounding is wrong


def _frames():
    """Real frames: OpenCV's calibration views, a software-camera frame, clutter-clip frames, noise."""
    out = [cv2.imread(str(p)) for p in sorted(OPENCV_CALIBRATION.glob("left0[1-3].jpg"))]
    from sim.camera import load_software_camera_config

    cfg = load_software_camera_config(drop_probability=0.0)
    out.append(MarkerRenderer(cfg, seed=2).render(0.5, {"robot": Pose2D(0.2, -0.1, 0.7)}, 3).image)
    for img, truth in clutter_clip(ClutterClipConfig(frames=160), seed=3):
        if truth["index"] in (10, 150):  # plain, and with the look-alikes and the drift
            out.append(img)
    out.append(np.random.default_rng(0).integers(0, 256, (97, 203, 3), np.uint8))  # every cell mixed
    return out


BOUNDS = [
    HsvBounds((45, 90, 50), (80, 255, 255)),  # the bench marker's green
    HsvBounds((100, 120, 50), (125, 255, 255)),  # ... and blue
    HsvBounds((170, 60, 40), (8, 255, 255)),  # a red through hue 0
    HsvBounds((0, 0, 0), (179, 40, 160)),  # greys (the calibration boards)
    HsvBounds(*CLUTTER_BGR_BOUNDS, space="bgr"),
]


@pytest.mark.parametrize("pair", [(0, 1), (2, 3), (4, 0)])
def test_subsample_masks_equal_resize_cvtcolor_inrange(pair):
    """Nearest-neighbour subsample + HSV + each colour box in one pass, on region sizes that do
    and do not divide by the factor, with a search region's offset."""
    bounds = [BOUNDS[i] for i in pair]
    nat = _native(bounds)
    rng = np.random.default_rng(sum(pair))
    inside_px = 0
    for img in _frames():
        h, w = img.shape[:2]
        for f in (1, 2, 3, 4):
            x, y = int(rng.integers(0, w // 4)), int(rng.integers(0, h // 4))
            sw, sh = int(rng.integers(w // 2, w - x + 1)), int(rng.integers(h // 2, h - y + 1))
            view = img[y : y + sh, x : x + sw]
            buf, ptr = nat.frame(img, x, y)
            masks = nat.subsample_masks(ptr, img.strides[0], sw, sh, sw // f, sh // f)
            small = view if f == 1 else cv2.resize(view, (sw // f, sh // f), interpolation=cv2.INTER_NEAREST)
            hsv = cv2.cvtColor(small, cv2.COLOR_BGR2HSV)
            for i, b in enumerate(bounds):
                ref = colour_mask(small if b.space == "bgr" else hsv, b)
                assert np.array_equal(masks[i], ref), (pair, f, i, int((masks[i] != ref).sum()))
                inside_px += int(np.count_nonzero(ref))
    assert inside_px > 1000  # the boxes do catch pixels: not a comparison of empty masks


def _compare(native: MarkerTracker, python: MarkerTracker, frames, acquire: bool = True) -> dict[str, int]:
    """Run both trackers over ``frames`` ((image, t_s) pairs); every result must be equal."""
    assert native.native and not python.native
    calls = {"compiled": 0, "general": 0}
    track = native._native.track

    def counted(*a):
        ret = track(*a)
        calls["compiled"] += 1
        calls["general"] += sum(native._native.patches[i].status == WIN_GENERAL for i in range(a[4]))
        return ret

    native._native.track = counted
    seen: dict[str, int] = {"frames": 0, "found": 0, "one_disc": 0, "lost": 0, "reacquired": 0}
    for k, (img, t) in enumerate(frames):
        a, b = native.update(img, t), python.update(img, t)
        assert a == b, (k, a, b)
        assert native.track.status == python.track.status and native.track.uv == python.track.uv, k
        if acquire:
            assert native.acquire(img) == python.acquire(img), k
        seen["frames"] += 1
        seen["found"] += a.found
        seen["one_disc"] += a.one_disc is not None
        seen[a.state if a.state != "tracking" else "found"] += a.state != "tracking"
    seen.update(calls)
    return seen


def test_bench_scene_with_lookalikes_is_tracked_identically(sw_config):
    from host.cli.bench_vision import _trajectory

    robot = sw_config.markers.robots[0]
    r = MarkerRenderer(sw_config.with_(drop_probability=0.0), seed=4)
    frames = []
    for k in range(90):
        pose, vel = _trajectory(k / 30)
        frames.append((r.render(k / 30, {"robot": pose}, k, {"robot": vel}).image, k / 30))
    seen = _compare(MarkerTracker(robot, sw_config.camera, native=True),
                    MarkerTracker(robot, sw_config.camera, native=False), frames)
    assert seen["found"] >= 85 and seen["compiled"] >= 2 * 85  # tracked, and by the compiled window


def _drift(img: np.ndarray, k: int, n: int) -> np.ndarray:
    ph = 2 * math.pi * k / n
    g = 1.0 + 0.15 * math.sin(ph)
    gains = np.array([g * (1.0 + 0.06 * math.sin(ph + off)) for off in (0.0, 2.1, 4.2)], np.float32)
    return np.clip(img.astype(np.float32) * gains + 0.5, 0, 255).astype(np.uint8)


def test_two_disc_clutter_clip_is_tracked_identically(sw_config):
    """Look-alikes of both colours mid-clip, drift, the robot carried off and put back, and a
    cable it drives under (one disc hidden at a time)."""
    robot = sw_config.markers.robots[0]
    fb, rb = robot.front.bgr, robot.rear.bgr
    extra = (
        Distractor("disc", 0.35, -0.30, (0.029,), fb), Distractor("disc", 0.26, -0.30, (0.029,), rb),
        Distractor("disc", -0.10, 0.22, (0.018,), fb), Distractor("disc", 0.10, -0.14, (0.018,), rb),
        Distractor("rect", -0.45, -0.45, (0.30, 0.03), fb),
        Distractor("rect", 0.0, 0.0, (0.06, 2.0), (40, 40, 45), height_m=0.3),  # the cable
    )
    r = MarkerRenderer(sw_config.with_(distractors=extra), seed=5)
    n = 150
    frames = []
    for k in range(n):
        t = k / 30
        if 95 <= k < 115:
            pose = Pose2D(9.0, 9.0, 0.0)  # lifted off the table
        elif k < 95:
            pose = Pose2D(-0.5 + 0.25 * t, 0.05 * math.sin(t), 0.1)
        else:
            pose = Pose2D(0.6 - 0.2 * (t - 4.0), 0.35, math.pi)
        frames.append((_drift(r.render(t, {"robot": pose}, k, {"robot": (0.25, 0.0, 0.0)}).image, k, n), t))
    seen = _compare(MarkerTracker(robot, sw_config.camera, native=True),
                    MarkerTracker(robot, sw_config.camera, native=False), frames)
    # the clip exercises what it should: lost and re-acquired, one disc under the cable
    assert seen["lost"] >= 15 and seen["reacquired"] >= 1 and seen["one_disc"] >= 3, seen
    assert seen["found"] >= 110, seen


def test_small_target_without_geometry_in_a_region_is_tracked_identically():
    """host track's case: one BGR colour, no camera model (sizes learned), a seed and a
    search region, look-alikes that share the colour (blob separation in Python)."""
    bounds = HsvBounds(*CLUTTER_BGR_BOUNDS, space="bgr")
    (target,) = single_colour_target(bounds).robots
    clip = list(clutter_clip(ClutterClipConfig(frames=200), seed=3))
    u0, v0 = clip[0][1]["uv"]
    frames = [(img, truth["index"] / 30) for img, truth in clip]
    for cfg in (TrackerConfig(), TrackerConfig(seed_px=(u0 + 2, v0 - 1), roi_px=(20, 10, 600, 460))):
        seen = _compare(MarkerTracker(target, None, cfg, native=True), MarkerTracker(target, None, cfg, native=False),
                        frames)
        assert seen["found"] >= 100 and seen["compiled"] >= 100, seen
        assert seen["general"] >= 1, seen  # look-alikes in a box: the mask went on to Python


def test_a_frame_of_another_layout_is_measured_by_opencv(sw_config):
    """A non-contiguous frame (a view) cannot be handed to C: the OpenCV path measures it."""
    robot = sw_config.markers.robots[0]
    img = MarkerRenderer(sw_config.with_(distractors=()), seed=1).render(0.0, {"robot": Pose2D(0.1, 0.0, 0.3)}, 0).image
    wide = np.zeros((img.shape[0], img.shape[1] + 8, 3), np.uint8)
    wide[:, 4:-4] = img
    view = wide[:, 4:-4]
    assert not view.flags.c_contiguous
    a, b = MarkerTracker(robot, sw_config.camera, native=True), MarkerTracker(robot, sw_config.camera, native=False)
    calls = []
    a._native.track = lambda *args: calls.append(args)
    for k in range(3):
        ra, rb = a.update(view, k / 30), b.update(img, k / 30)
        assert ra == rb
    assert ra.status is TrackStatus.TRACKING and ra.front is not None and not calls


@pytest.mark.parametrize("mismatched", [False, True])
def test_windows_anywhere_are_measured_identically(sw_config, mismatched):
    """_measure_window itself on predictions off the marker by up to 90 px, swapped or mixed
    with look-alikes, margins from 2 to 90 px, at the image border, before and after the
    target is learned: the jump and spacing checks, the clipping, the one-disc choice."""
    robot = sw_config.markers.robots[0]
    fb, rb = robot.front.bgr, robot.rear.bgr
    extra = (Distractor("disc", 0.30, -0.25, (0.018,), fb), Distractor("disc", 0.22, -0.25, (0.018,), rb))
    r = MarkerRenderer(sw_config.with_(distractors=extra), seed=8)
    rng = np.random.default_rng(8)
    poses = [Pose2D(0.1, 0.05, 0.4), Pose2D(0.28, -0.2, 2.0), Pose2D(0.985, 0.1, 0.0), Pose2D(-0.3, 0.5, -1.5)]
    outcomes = {"two": 0, "one": 0, "none": 0, "tentative_jump": 0, "ramped": 0}
    if not mismatched:
        a, b = MarkerTracker(robot, sw_config.camera, native=True), MarkerTracker(robot, sw_config.camera, native=False)
    else:  # discs 12 % further apart than the tracker thinks, the rear one 15 % bigger seen through
        # a box that takes in its core only (a small box, a large soft area): the confidence ramps
        h = robot.rear.hsv
        core = HsvBounds((h.low[0], 170, h.low[2]), h.high)
        wrong = replace(robot, rear=replace(robot.rear, offset_m=1.24 * robot.rear.offset_m,
                                            radius_m=0.85 * robot.rear.radius_m, hsv=core))
        a, b = MarkerTracker(wrong, sw_config.camera, native=True), MarkerTracker(wrong, sw_config.camera, native=False)
    for k, pose in enumerate(poses * 2):
        frame = r.render(k / 30, {"robot": pose}, k)
        img = frame.image
        if k == len(poses):  # the second round with what was learned of the target
            for t in range(4):
                a.update(img, t / 30), b.update(img, t / 30)
            assert a.track.models is not None and a.track.models == b.track.models
        tp = frame.truth["patch_px"]["robot"]
        for _ in range(40):
            f, rr = np.array(tp["front"]), np.array(tp["rear"])
            kind = rng.integers(0, 3)
            if kind == 1:
                f, rr = rr, f
            elif kind == 2:
                rr = f + rng.uniform(-40, 40, 2)
            off = rng.uniform(-90, 90, 2) * rng.uniform(0, 1)
            pred = [tuple(f + off), tuple(rr + off + rng.uniform(-3, 3, 2))]
            margin, fast = float(rng.uniform(2, 60)), bool(rng.integers(0, 2))
            grow = float(rng.uniform(0, 60)) * rng.integers(0, 2)  # a hidden disc's search, half the time
            extra = (grow, 0.0) if rng.integers(0, 2) else (0.0, grow)
            a._bind(img)
            try:
                ra = a._measure_window(img, pred, margin, fast, extra)
            finally:
                a._frame_c = None
            rb_ = b._measure_window(img, pred, margin, fast, extra)
            assert ra == rb_, (k, pred, margin, fast, extra, ra, rb_)
            if ra is None:
                outcomes["none"] += 1
            else:
                outcomes["two" if ra.one_disc is None else "one"] += 1
                outcomes["tentative_jump"] += ra.confidence == a.config.tentative_confidence
                outcomes["ramped"] += 0.0 < ra.confidence < 1.0 and ra.confidence != a.config.tentative_confidence
    assert min(outcomes.values()) >= 3, outcomes


def test_a_marker_driving_out_of_the_image_is_tracked_identically(sw_config):
    """Across the image's right border: discs cut by the border (confidence capped), one
    disc left, then nothing."""
    robot = sw_config.markers.robots[0]
    r = MarkerRenderer(sw_config.with_(distractors=()), seed=9)
    frames = [(r.render(k / 30, {"robot": Pose2D(0.90 + 0.006 * k, 0.0, 0.0)}, k,
                        {"robot": (0.18, 0.0, 0.0)}).image, k / 30) for k in range(60)]
    seen = _compare(MarkerTracker(robot, sw_config.camera, native=True),
                    MarkerTracker(robot, sw_config.camera, native=False), frames)
    assert seen["found"] >= 10 and seen["lost"] >= 5, seen


def test_acquisition_blobs_equal_find_contours():
    """Random masks (noise of every density, filled and ring-shaped discs): the compiled blobs
    are findContours(RETR_EXTERNAL) + boundingRect + countNonZero's, in its order, or the call
    declines (a blob maybe in another's hole) and OpenCV decides."""
    from host.vision.tracker import _blobs

    nat = _native(BOUNDS[:1])
    rng = np.random.default_rng(0)
    out = nat.ffi.new("int32_t[]", 5 * 256)
    compiled = declined = 0
    for trial in range(1500):
        h, w = int(rng.integers(1, 90)), int(rng.integers(1, 130))
        if trial % 3 == 0:
            m = np.where(rng.random((h, w)) < rng.uniform(0, 0.6), 255, 0).astype(np.uint8)
        else:
            m = np.zeros((h, w), np.uint8)
            for _ in range(int(rng.integers(0, 8))):
                c, r = (int(rng.integers(0, w)), int(rng.integers(0, h))), int(rng.integers(0, 8))
                cv2.circle(m, c, r, 255, -1 if trial % 3 == 1 else int(rng.integers(1, 3)))
        k = nat.lib.mask_blobs(nat.ffi.from_buffer(m), w, h, out, 256)
        if k < 0:
            declined += 1
            continue
        compiled += 1
        assert [tuple(out[5 * i + j] for j in range(5)) for i in range(k)] == _blobs(m), trial
    assert compiled > 1000 and declined > 100  # both ways taken

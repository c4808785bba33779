"""The software camera's webcam faults (sim/camera.py WebcamFaults), each against the truth,
and the bench loop with all of them on (scenario bench_realistic)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from host.clock import VirtualClock
from host.interfaces import Pose2D
from host.vision import DATA_DIR
from host.vision.localiser import Localiser
from sim.camera import MarkerRenderer, SoftwareCamera, WebcamFaults, webcam_faults, with_webcam_faults
from vision_helpers import run_host

REALISTIC = DATA_DIR / "scenarios" / "bench_realistic.yaml"


def test_gains_are_what_the_truth_says(sw_config):
    """Auto-exposure and white balance: the frame is the fault-free frame times the truth's gains."""
    plain = MarkerRenderer(sw_config, seed=3)
    faulty = MarkerRenderer(with_webcam_faults(sw_config, WebcamFaults(auto_exposure=0.2, white_balance=0.06)), seed=3)
    pose = {"robot": Pose2D(0.1, 0.1, 0.3)}
    seen = []
    for t in (0.0, 1.2, 2.5, 3.7):
        a, b = plain.render(t, pose, 4), faulty.render(t, pose, 4)
        gains = np.array(b.truth["channel_gains"])
        seen.append(gains)
        region = a.image[100:380, 100:540].astype(float)  # table, away from saturation
        ratio = b.image[100:380, 100:540].reshape(-1, 3).mean(axis=0) / region.reshape(-1, 3).mean(axis=0)
        np.testing.assert_allclose(ratio, gains, atol=0.01)
    seen = np.array(seen)
    assert seen.max() - seen.min() > 0.15  # it really drifts
    assert np.ptp(seen[:, 0] / seen[:, 2]) > 0.03  # and the channels drift apart (white balance)


def test_flicker_depends_on_the_exposure():
    """50 Hz mains: a 10 ms exposure integrates whole 100 Hz periods (no flicker); 16 ms does not."""
    ts = np.linspace(0.0, 1.0, 4001)
    for exposure, amplitude in ((0.010, 0.0), (0.016, 0.3 * abs(math.sin(math.pi * 1.6) / (math.pi * 1.6)))):
        f = WebcamFaults(flicker=0.3, mains_hz=50.0)
        g = np.array([f.channel_gains(t, exposure)[1] for t in ts])
        assert (g.max() - g.min()) / 2 == pytest.approx(amplitude, abs=0.002), exposure
    assert amplitude > 0.05  # ±6 %: visible


def test_duplicated_frames_repeat_pixels_with_a_new_timestamp(sw_config):
    cfg = with_webcam_faults(sw_config.with_(drop_probability=0.0), WebcamFaults(duplicate_probability=0.3))
    clock = VirtualClock()
    cam = SoftwareCamera(cfg, clock, lambda t: {"robot": Pose2D(-0.3 + 0.2 * t, 0.0, 0.0)}, seed=2)
    frames = []
    for ms in range(1, 3000, 33):
        clock.sleep_until(ms / 1000)
        f = cam.read()
        if f is not None:
            frames.append(f)
    dups = [(a, b) for a, b in zip(frames, frames[1:]) if b.truth.get("duplicate_of") is not None]
    assert cam.frames_duplicated > 5 and len(dups) >= 5
    for a, b in dups:
        if b.truth["duplicate_of"] == a.index or b.truth["duplicate_of"] == a.truth.get("duplicate_of"):
            assert np.array_equal(a.image, b.image) and b.capture_time_s > a.capture_time_s
    fresh = [(a, b) for a, b in zip(frames, frames[1:]) if b.truth.get("duplicate_of") is None]
    assert all(not np.array_equal(a.image, b.image) for a, b in fresh)


def test_rolling_shutter_delays_lower_rows(sw_config):
    """The marker is painted where it is ``row/height x readout`` after the timestamp."""
    rs = 0.03
    cfg = with_webcam_faults(sw_config, WebcamFaults(rolling_shutter_s=rs))
    r = MarkerRenderer(cfg, seed=1)
    loc = Localiser(cfg.camera, cfg.markers)
    vel = (0.5, 0.0, 0.0)
    for y in (0.5, -0.5):  # far (top rows) and near (bottom rows) of the image
        pose = Pose2D(0.0, y, 0.0)
        loc.reset()
        for k in range(2):
            f = r.render(k / 30, {"robot": pose}, k, {"robot": vel})
            (m,) = loc.measure(f)
        v_px = f.truth["marker_px"]["robot"][1]
        expected_dx = vel[0] * rs * v_px / cfg.camera.height_px
        # motion blur is symmetric about the (delayed) mid-exposure: the measured x is late by that
        assert m.pose.x_m - pose.x_m == pytest.approx(expected_dx, abs=0.001), y


def test_lens_distortion_from_a_calibration_and_clutter(sw_config):
    """Rendered through OpenCV's sample lens (k1 = -0.28), with look-alikes scattered: the
    tracker, given the same calibration, is as exact in the corners as before."""
    data = yaml.safe_load(REALISTIC.read_text())["sim"]["webcam"]
    faults = webcam_faults({"distortion": data["distortion"], "clutter": 8})
    cfg = with_webcam_faults(sw_config, faults)
    assert len(cfg.distractors) == len(sw_config.distractors) + 8
    assert cfg.camera.intrinsics.distortion[0] == pytest.approx(-0.28)
    r = MarkerRenderer(cfg, seed=9)
    loc = Localiser(cfg.camera, cfg.markers)
    errs = []
    for k, pose in enumerate([Pose2D(0.8, 0.55, 0.3), Pose2D(-0.8, -0.55, 2.0), Pose2D(0.85, -0.5, -1.0)]):
        loc.reset()
        f = r.render(0.0, {"robot": pose}, k)
        loc.measure(f)
        (m,) = loc.measure(f)
        assert m.confidence >= 0.5
        errs.append(math.hypot(m.pose.x_m - pose.x_m, m.pose.y_m - pose.y_m))
    assert max(errs) < 0.002


def test_unknown_webcam_key_is_named():
    with pytest.raises(ValueError, match="exposure"):
        webcam_faults({"exposure": 0.01})


@pytest.mark.slow
def test_bench_loop_holds_its_goal_with_every_fault_on(tmp_path):
    r = run_host("run", "--sim", "--scenario", str(REALISTIC), "--duration", "15", "--json", "-q",
                 "--log", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["rms_position_error_m"] < 0.02  # the bench goal (2 cm); measured ~2.5 mm
    assert s["frames_not_found"] <= 0.02 * s["frames"]

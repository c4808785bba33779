"""The software camera painting in a second process (sim/render_worker.py): the same frames as
painting in the loop's process, skipped and duplicated frames included; a failure is reported,
and the process ends with the camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.clock import VirtualClock
from host.interfaces import Pose2D
from sim.camera import SoftwareCamera, WebcamFaults, with_webcam_faults
from sim.render_worker import RenderWorkerError


def moving_truth(t: float) -> dict[str, Pose2D]:
    return {"robot": Pose2D(0.4 * math.cos(0.9 * t), 0.3 * math.sin(0.9 * t), 0.9 * t + math.pi / 2)}


def frames(cam: SoftwareCamera, clock: VirtualClock, until_s: float, read_every_s: float) -> list:
    out = []
    while clock.now_s() < until_s:
        clock.sleep_until(clock.now_s() + read_every_s)
        f = cam.read()
        if f is not None:
            out.append(f)
    return out


def test_the_render_process_paints_the_same_frames(sw_config):
    """Drops, webcam duplicates and frames skipped by a slow reader (one read per 50 ms at 30 fps)
    on both cameras; every frame read is the same, pixels and truth."""
    cfg = with_webcam_faults(sw_config.with_(drop_probability=0.1), WebcamFaults(duplicate_probability=0.2))
    got = {}
    for in_worker in (True, False):
        clock = VirtualClock()
        cam = SoftwareCamera(cfg, clock, moving_truth, seed=4, render_process=in_worker)
        try:
            got[in_worker] = (frames(cam, clock, 3.0, 0.05), cam.frames_skipped, cam.frames_duplicated)
        finally:
            cam.close()
    (a, skipped_a, dup_a), (b, skipped_b, dup_b) = got[True], got[False]
    assert len(a) == len(b) > 40 and skipped_a == skipped_b > 0 and dup_a == dup_b > 0
    for fa, fb in zip(a, b):
        assert (fa.index, fa.capture_time_s, fa.arrival_time_s) == (fb.index, fb.capture_time_s, fb.arrival_time_s)
        assert np.array_equal(fa.image, fb.image)
        assert fa.truth == fb.truth
    assert len({f.image.tobytes() for f in a}) > len(a) // 2  # the robot moved: not one frame again and again


def test_a_failing_render_process_is_reported_and_the_process_ends(sw_config):
    clock = VirtualClock()
    cam = SoftwareCamera(sw_config.with_(drop_probability=0.0, latency_s=0.0), clock,
                         lambda t: {"robot": Pose2D(float("nan"), 0.0, 0.0)} if t > 0.05 else moving_truth(t),
                         seed=1, render_process=True)
    worker = cam._worker
    try:
        clock.sleep_until(0.001)
        assert cam.read() is not None  # frame 0 painted in the worker
        with pytest.raises(RenderWorkerError, match="render process failed"):
            clock.sleep_until(0.2)
            while True:
                if cam.read() is None:
                    clock.sleep_until(clock.now_s() + 0.034)
    finally:
        cam.close()
    assert not worker._proc.is_alive()

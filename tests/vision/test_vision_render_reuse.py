"""The software camera paints into reused frame buffers (sim/camera.py MarkerRenderer._canvas):
a frame read and dropped leaves its buffer to be painted again, with only last time's ROIs
restored. Every frame must still be the frame a fresh buffer gives, and a frame someone still
holds must never change."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from host.interfaces import Pose2D
from sim.camera import MarkerRenderer


def _pose(k: int) -> tuple[Pose2D, tuple[float, float, float]]:
    """A robot crossing the table and turning: ROIs at ever other places."""
    return Pose2D(-0.6 + 0.04 * k, 0.3 * math.sin(0.3 * k), 0.2 * k), (1.2, 0.3, 6.0)


def _render(r: MarkerRenderer, k: int):
    pose, vel = _pose(k)
    return r.render(k / 30, {"robot": pose}, k, velocities={"robot": vel})


def test_frames_from_reused_buffers_are_the_frames_fresh_buffers_give(sw_config):
    held_renderer, dropping_renderer = MarkerRenderer(sw_config, seed=5), MarkerRenderer(sw_config, seed=5)
    held, digests = [], []
    for k in range(40):
        frame = _render(held_renderer, k)  # kept: every frame gets a buffer of its own
        held.append(frame)
        digests.append(hashlib.sha1(frame.image.tobytes()).hexdigest())
        again = _render(dropping_renderer, k).image  # dropped after the comparison: buffers reused
        assert np.array_equal(again, frame.image), k
        del again
    # the held frames were never painted over, though their renderer kept painting
    assert [hashlib.sha1(f.image.tobytes()).hexdigest() for f in held] == digests
    assert len(set(digests)) == len(digests)  # the robot moved in every frame


def test_a_view_or_a_copy_kept_by_a_consumer_stays_as_it_was(sw_config):
    r = MarkerRenderer(sw_config.with_(background_pool=1), seed=2)  # one buffer: every frame wants it
    first = _render(r, 0)
    window = first.image[100:300, 100:400]  # a tracker's window into the frame
    before = window.copy()
    del first
    for k in range(1, 10):
        _render(r, k)
        assert np.array_equal(window, before), k


def test_frames_are_read_only(renderer):
    frame = renderer.render(0.0, {"robot": Pose2D(0.1, 0.0, 0.3)}, index=1)
    with pytest.raises(ValueError):
        frame.image[0, 0] = 0  # a consumer that wants to draw copies first
    drawable = frame.image.copy()
    drawable[0, 0] = 0

"""Shared fixtures: the bench camera model, marker set and a software camera renderer."""

from __future__ import annotations

import pytest

from host.vision import BENCH_CAMERA_YAML, BENCH_FLOOR_YAML, BENCH_MARKER_YAML, SOFTWARE_CAMERA_YAML
from host.vision.geometry import load_camera_model
from host.vision.marker import MarkerSet



@pytest.fixture(scope="session")
def bench_model():
    return load_camera_model(BENCH_CAMERA_YAML, BENCH_FLOOR_YAML)


@pytest.fixture(scope="session")
def bench_markers():
    return MarkerSet.load(BENCH_MARKER_YAML)


@pytest.fixture(scope="session")
def sw_config():
    from sim.camera import load_software_camera_config

    return load_software_camera_config(SOFTWARE_CAMERA_YAML)


@pytest.fixture(scope="session")
def renderer(sw_config):
    from sim.camera import MarkerRenderer

    return MarkerRenderer(sw_config.with_(drop_probability=0.0), seed=7)

"""The bench path end to end, without hardware: `host run --camera VIDEO --port socket://…`.

A recorded video (rendered by the software camera: a robot driving a 0.3 m circle) is replayed
in real time as the camera; the real firmware runs free in simavr behind a TCP socket, as an
ESP-Link WiFi bridge would present it. Everything between the two is the bench code: camera
thread, tracker, localiser, estimator, controller, threaded serial link, arming, stop on exit.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from host.interfaces import FirmwareState, Pose2D

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "host" / "data"
RADIUS_M, FPS, SECONDS = 0.3, 30.0, 5.0


def _assert_firmware_stopped(fw) -> None:
    """Ask the firmware itself: DISARMED (a failsafe would say FAILSAFE) and both duties zero."""
    from host.clock import WallClock
    from host.link import LinkConfig, open_link

    link = open_link(fw.port_url, LinkConfig(), WallClock())
    try:
        tel = link.request_telemetry()
        assert tel is not None and tel.state == FirmwareState.DISARMED
        assert tel.duty.right == 0 and tel.duty.left == 0
    finally:
        link.close()


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    from sim.camera import MarkerRenderer, load_software_camera_config

    cfg = load_software_camera_config()
    renderer = MarkerRenderer(cfg, seed=3)
    out = tmp_path_factory.mktemp("replay") / "run.avi"
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"MJPG"), FPS,
                             (cfg.camera.width_px, cfg.camera.height_px))
    assert writer.isOpened()
    for k in range(int(SECONDS * FPS)):
        phase = 0.2 / RADIUS_M * k / FPS
        pose = Pose2D(RADIUS_M * math.cos(phase), RADIUS_M * math.sin(phase), phase + math.pi / 2)
        writer.write(renderer.render(k / FPS, {"robot": pose}, k).image)
    writer.release()
    return out


@pytest.mark.avr
def test_bench_run_on_a_replayed_video_and_the_real_firmware(built_firmware, recording, calibration_dir, tmp_path):
    from sim.avr import AvrFirmware

    fw = AvrFirmware(clock=None, realtime=True)
    try:
        run = tmp_path / "run"
        r = subprocess.run([sys.executable, "-m", "host.cli", "run", "--camera", str(recording), "--port", fw.port_url,
                            "--calibration", str(calibration_dir), "--yes", "--duration", "4", "--json",
                            "--record", "--view", "127.0.0.1:0", "--log", str(run)],
                           capture_output=True, text=True, timeout=120, cwd=REPO)
        assert r.returncode == 0, r.stderr
        assert "live view: http://127.0.0.1:" in r.stderr  # the bench path serves the view too
        assert "host run:" not in r.stderr  # no progress lines on the bench (prompts come first)
        s = json.loads(r.stdout.strip().splitlines()[-1])
        assert s["frames"] >= 90 and s["frames_not_found"] <= 2
        assert s["link"]["commands_sent"] >= 90 and s["link"]["telemetry_received"] > 20
        from host.runlog import read_steps

        cols = read_steps(run)
        ok = cols["tracking"] > 0
        # the tracker's raw poses lie on the recorded circle (through MJPG and the camera model);
        # the estimate is not checked here: the recording ignores the commands the EKF uses
        seen = ~np.isnan(cols["x_m"])
        assert seen.sum() >= 90
        radius = np.hypot(cols["x_m"][seen], cols["y_m"][seen])
        assert np.max(np.abs(radius - RADIUS_M)) < 0.005
        assert np.mean(cols["armed"][ok]) > 0.9  # the firmware said ARMED while we drove
        assert np.any(cols["duty_r"] != 0)
        # after the run: the host sent STOP, the firmware is disarmed with its motors off
        _assert_firmware_stopped(fw)
    finally:
        fw.close()
    _replay_elsewhere(run, tmp_path, calibration_dir)


def _replay_elsewhere(run: Path, tmp_path: Path, calibration_dir: Path) -> None:
    """The bench recording replays on another machine: the run folder alone, no calibration
    folder, no firmware; the vision finds the logged poses, the offline loop the logged duties."""
    moved = tmp_path / "elsewhere" / "run"
    shutil.copytree(run, moved)
    shutil.rmtree(calibration_dir)
    r = subprocess.run([sys.executable, "-m", "host.cli", "replay", str(moved), "--control", "--json", "-q"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["frames_replayed"] == s["frames_listed"] >= 90 and s["found_disagreements"] == 0
    assert s["pose_max_vs_log_m"] < 1e-6
    assert "pose_rms_vs_truth_m" not in s  # a bench recording has no truth
    assert s["steps_compared"] == s["steps_logged"] and s["moving_disagreements"] == 0
    assert s["duty_max_vs_log"] < 1e-6, s


def test_bench_without_calibration_files_is_one_line(tmp_path, recording):
    r = subprocess.run([sys.executable, "-m", "host.cli", "run", "--camera", str(recording), "--port", "loop://",
                        "--calibration", str(tmp_path)], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "camera.yaml" in r.stderr and "host calibrate intrinsics" in r.stderr


def test_bench_refuses_to_arm_without_a_terminal_or_yes(built_firmware, recording, calibration_dir):
    from sim.avr import AvrFirmware

    fw = AvrFirmware(clock=None, realtime=True)
    try:
        r = subprocess.run([sys.executable, "-m", "host.cli", "run", "--camera", str(recording), "--port", fw.port_url,
                            "--calibration", str(calibration_dir), "--duration", "2"],
                           capture_output=True, text=True, timeout=60, cwd=REPO, stdin=subprocess.DEVNULL)
        assert r.returncode == 2
        assert "not armed" in r.stderr.strip().splitlines()[-1]
    finally:
        fw.close()


@pytest.mark.avr
def test_sigterm_on_the_bench_stops_the_real_firmware_and_exits_0(built_firmware, recording, calibration_dir, tmp_path):
    import signal
    import time

    from sim.avr import AvrFirmware

    fw = AvrFirmware(clock=None, realtime=True)
    try:
        run = tmp_path / "run"
        proc = subprocess.Popen([sys.executable, "-m", "host.cli", "run", "--camera", str(recording), "--port",
                                 fw.port_url, "--calibration", str(calibration_dir), "--yes", "--duration", "60",
                                 "--log", str(run)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
        steps = run / "steps.csv"
        for _ in range(400):  # bounded wait until the robot is being driven
            if steps.is_file() and steps.read_text().count("\n") > 30:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        summary = json.loads((run / "summary.json").read_text())
        assert summary["stop_reason"] == "interrupted"
        assert steps.read_text().strip().count("\n") == summary["steps"]  # nothing lost from the log
        _assert_firmware_stopped(fw)
    finally:
        fw.close()

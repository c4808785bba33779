"""Record a sim run, replay it, and check the replay against the log and the sim's truth;
the committed fixture replays to its committed poses; damaged recordings are named and what
is intact is replayed."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from host.cli import main
from host.recording import open_recording
from host.replay import read_poses

FIXTURE = Path(__file__).parent / "data" / "replay_fixture"


def _json_out(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("rec") / "run"
    assert main(["run", "--sim", "--scenario", "bench", "--feedback", "vision", "--duration", "4",
                 "--record", "--log", str(folder), "-q", "--json"]) == 0
    return folder


def _copy(run: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(run, dst)
    return dst


def test_recording_holds_every_frame_the_run_took(recorded_run: Path) -> None:
    summary = json.loads((recorded_run / "summary.json").read_text())
    rec = open_recording(recorded_run)
    assert rec.meta["complete"] and rec.problems == []
    assert rec.frames_listed == summary["frames"] == rec.meta["frames"]
    # frames are taken after they are captured, in order, at the camera's 30 Hz
    c = rec.columns
    assert np.all(c["taken_time_s"] >= c["capture_time_s"]) and np.all(np.diff(c["capture_time_s"]) > 0)
    assert np.median(np.diff(c["capture_time_s"])) == pytest.approx(1 / 30, rel=1e-3)
    assert rec.has_truth


def test_replay_finds_the_logged_poses_and_agrees_with_the_truth(recorded_run: Path, tmp_path: Path, capsys) -> None:
    assert main(["replay", str(recorded_run), "--out", str(tmp_path), "--json", "-q"]) == 0
    s = _json_out(capsys)
    assert s["frames_replayed"] == s["frames_listed"] > 100 and s["found_disagreements"] == 0
    assert s["pose_max_vs_log_m"] < 1e-3  # the bound; lossless frames give ~1e-9
    assert s["pose_rms_vs_log_m"] < 1e-6
    # against the physics: the sim's true pose of each frame
    assert s["pose_rms_vs_truth_m"] < 2e-3 and s["heading_rms_vs_truth_rad"] < 0.02
    assert s["pose_rms_vs_truth_m"] == pytest.approx(s["logged_pose_rms_vs_truth_m"], abs=1e-6)
    poses = read_poses(tmp_path / "poses.csv")
    assert len(poses["x_m"]) == s["frames_replayed"]


def test_replay_notices_a_changed_calibration(recorded_run: Path, tmp_path: Path, capsys) -> None:
    """The comparison can fail: move the floor 5 mm and the replayed poses leave the log."""
    run = _copy(recorded_run, tmp_path)
    floor = run / "recording" / "floor.yaml"
    data = yaml.safe_load(floor.read_text())
    key = next(k for k in data if "translation" in k or k.startswith("t"))
    data[key] = [float(v) + (0.005 if i == 0 else 0.0) for i, v in enumerate(np.ravel(data[key]))]
    floor.write_text(yaml.safe_dump(data))
    assert main(["replay", str(run), "--json", "-q"]) == 0
    s = _json_out(capsys)
    assert s["pose_rms_vs_log_m"] > 1e-3


def test_control_replay_reproduces_the_estimator_and_the_commands(recorded_run: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "replay"
    assert main(["replay", str(recorded_run), "--control", "--out", str(out), "--json", "-q"]) == 0
    s = _json_out(capsys)
    assert s["steps_compared"] == s["steps_logged"] > 100
    assert s["estimate_max_vs_log_m"] < 1e-6 and s["duty_max_vs_log"] < 1e-6
    assert s["moving_disagreements"] == 0
    assert s["replay_rms_position_error_m"] == pytest.approx(s["logged_rms_position_error_m"], rel=1e-6)
    assert (out / "steps.csv").is_file() and (out / "summary.json").is_file()  # a run folder: host report reads it


def test_committed_fixture_replays_to_its_expected_poses(tmp_path: Path, capsys) -> None:
    assert main(["replay", str(FIXTURE), "--out", str(tmp_path), "--json", "-q"]) == 0
    s = _json_out(capsys)
    expected, got = read_poses(FIXTURE / "expected_poses.csv"), read_poses(tmp_path / "poses.csv")
    assert len(got["x_m"]) == len(expected["x_m"]) == s["frames_listed"] >= 10
    for col in ("x_m", "y_m"):
        np.testing.assert_allclose(got[col], expected[col], atol=1e-6)
    np.testing.assert_allclose(got["theta_rad"], expected["theta_rad"], atol=1e-5)
    np.testing.assert_allclose(got["u_px"], expected["u_px"], atol=1e-3)
    assert s["pose_rms_vs_truth_m"] < 2e-3


def test_truncated_recording_replays_what_is_intact(recorded_run: Path, tmp_path: Path, capsys) -> None:
    run = _copy(recorded_run, tmp_path)
    video = run / "recording" / "video.mkv"
    with open(video, "r+b") as fh:
        fh.truncate(int(video.stat().st_size * 0.5))
    assert main(["replay", str(run), "--json", "-q"]) == 1
    captured = capsys.readouterr()
    s = json.loads(captured.out.strip().splitlines()[-1])
    assert 0 < s["frames_replayed"] < s["frames_listed"]
    assert "truncated" in captured.err and "Traceback" not in captured.err
    assert s["pose_max_vs_log_m"] < 1e-3  # what was replayed is right


def test_damaged_frames_are_skipped_and_named(recorded_run: Path, tmp_path: Path, capsys) -> None:
    run = _copy(recorded_run, tmp_path)
    video = run / "recording" / "video.mkv"
    with open(video, "r+b") as fh:
        fh.seek(int(video.stat().st_size * 0.5))
        fh.write(os.urandom(20000))
    assert main(["replay", str(run), "--json", "-q"]) == 1
    captured = capsys.readouterr()
    s = json.loads(captured.out.strip().splitlines()[-1])
    assert "damaged frames" in captured.err
    assert 0 < s["frames_replayed"] < s["frames_listed"]
    assert s["pose_max_vs_log_m"] < 1e-3  # no damaged pixels reached the tracker


def test_a_killed_run_leaves_a_readable_recording(recorded_run: Path, tmp_path: Path, capsys) -> None:
    """A crash mid-run: the description was never closed and the frame table ends mid-line."""
    run = _copy(recorded_run, tmp_path)
    meta = run / "recording" / "recording.yaml"
    meta.write_text(meta.read_text().replace("complete: true", "complete: false"))
    table = run / "recording" / "frames.csv"
    text = table.read_text()
    table.write_text(text[: int(len(text) * 0.7)])  # cut inside a row
    assert main(["replay", str(run), "--json", "-q"]) == 1
    captured = capsys.readouterr()
    s = json.loads(captured.out.strip().splitlines()[-1])
    assert "not closed" in captured.err and "damaged" in captured.err
    assert s["frames_replayed"] == s["frames_listed"] > 0 and s["pose_max_vs_log_m"] < 1e-3


@pytest.mark.parametrize("damage, message", [
    ("no_recording", "holds no recording"),
    ("video_missing", "no video file"),
    ("not_a_video", "cannot be opened as a video"),
    ("bad_yaml", "not valid YAML"),
])
def test_unreadable_recordings_give_one_line(recorded_run: Path, tmp_path: Path, capsys, damage: str,
                                             message: str) -> None:
    run = _copy(recorded_run, tmp_path)
    rec = run / "recording"
    if damage == "no_recording":
        shutil.rmtree(rec)
    elif damage == "video_missing":
        (rec / "video.mkv").unlink()
    elif damage == "not_a_video":
        (rec / "video.mkv").write_bytes(b"not a video at all" * 100)
    else:
        (rec / "recording.yaml").write_text("format: [unclosed\n")
    assert main(["replay", str(run), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "Traceback" not in err[0]


def test_record_needs_camera_frames(tmp_path: Path, capsys) -> None:
    assert main(["run", "--sim", "--scenario", "paper", "--duration", "0.1", "--record",
                 "--log", str(tmp_path / "r")]) == 2
    assert "--feedback vision" in capsys.readouterr().err

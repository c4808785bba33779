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
    # frames are handed over after they are captured, in order, at the camera's 30 Hz
    c = rec.columns
    assert np.all(c["handed_time_s"] >= c["capture_time_s"]) and np.all(np.diff(c["capture_time_s"]) > 0)
    assert np.median(np.diff(c["capture_time_s"])) == pytest.approx(1 / 30, rel=1e-3)
    assert rec.has_truth


def test_replay_finds_the_logged_poses_and_agrees_with_the_truth(recorded_run: Path, tmp_path: Path, capsys) -> None:
    assert main(["replay", str(recorded_run), "-o", str(tmp_path), "--json", "-q"]) == 0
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
    assert main(["replay", str(recorded_run), "--control", "-o", str(out), "--json", "-q"]) == 0
    s = _json_out(capsys)
    assert s["steps_compared"] == s["steps_logged"] > 100
    assert s["estimate_max_vs_log_m"] < 1e-6 and s["duty_max_vs_log"] < 1e-6
    assert s["moving_disagreements"] == 0
    assert s["replay_rms_position_error_m"] == pytest.approx(s["logged_rms_position_error_m"], rel=1e-6)
    assert (out / "steps.csv").is_file() and (out / "summary.json").is_file()  # a run folder: host report reads it


def test_committed_fixture_replays_to_its_expected_poses(tmp_path: Path, capsys) -> None:
    assert main(["replay", str(FIXTURE), "-o", str(tmp_path), "--json", "-q"]) == 0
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
    assert main(["replay", str(run), "--json", "-q"]) == 2  # a damaged recording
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
    assert main(["replay", str(run), "--json", "-q"]) == 2  # a damaged recording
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
    assert main(["replay", str(run), "--json", "-q"]) == 2  # a damaged recording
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


def test_control_replay_is_exact_through_a_link_loss_and_re_arm(tmp_path: Path, capsys) -> None:
    """The firmware's failsafe, the host's link-lost hold and the re-arm: the replay's link
    answers with the logged state and telemetry age, so the offline loop holds where the run did."""
    run = tmp_path / "cut"
    assert main(["run", "--sim", "--duration", "5", "--firmware", "model", "--fault", "link_cut@1.5-2.5",
                 "--record", "--log", str(run), "-q", "--json"]) == 0
    events = _json_out(capsys)["safety_events"]
    assert events["link_lost"] == 1 and events["rearmed"] == 1
    assert main(["replay", str(run), "--control", "--json", "-q"]) == 0
    s = _json_out(capsys)
    assert s["moving_disagreements"] == 0 and s["duty_max_vs_log"] < 1e-6


def test_replay_never_writes_over_a_run(recorded_run: Path, tmp_path: Path, capsys) -> None:
    before = (recorded_run / "steps.csv").read_bytes()
    for out in (recorded_run, recorded_run / "recording"):
        assert main(["replay", str(recorded_run), "--control", "-o", str(out), "-q"]) == 2
        assert "the recorded run itself" in capsys.readouterr().err
    other = tmp_path / "other"
    assert main(["run", "--sim", "--duration", "0.2", "--feedback", "state", "--log", str(other), "-q"]) == 0
    assert main(["replay", str(recorded_run), "-o", str(other), "-q"]) == 2
    assert "holds another run" in capsys.readouterr().err
    assert (recorded_run / "steps.csv").read_bytes() == before
    # a previous replay's folder may be replayed into again
    again = tmp_path / "again"
    for _ in range(2):
        assert main(["replay", str(recorded_run), "--control", "-o", str(again), "-q"]) == 0


def test_a_problem_is_named_once_even_when_the_frames_are_read_twice(recorded_run: Path, tmp_path: Path,
                                                                     capsys) -> None:
    run = _copy(recorded_run, tmp_path)
    video = run / "recording" / "video.mkv"
    with open(video, "r+b") as fh:
        fh.truncate(int(video.stat().st_size * 0.8))
    assert main(["replay", str(run), "--control", "--json", "-q"]) == 2  # a damaged recording: input problem
    captured = capsys.readouterr()
    s = json.loads(captured.out.strip().splitlines()[-1])
    assert len(s["problems"]) == 1 and captured.err.count("truncated") == 1


def test_checksums_find_the_frames_again_in_a_still_scene(monkeypatch) -> None:
    """Identical frames share a checksum: after a lost frame the next one must get its own row,
    not the last row with the same pixels."""
    import zlib

    import host.recording as R

    still = np.zeros((4, 4, 3), np.uint8)
    moved = still.copy()
    moved[0, 0] = 1
    images = [still] * 5 + [moved] + [still] * 4
    n = len(images)
    cols = {c: np.zeros(n) for c in R.FRAME_COLUMNS}
    cols["crc32"] = np.array([zlib.crc32(i.tobytes()) for i in images], float)
    cols["capture_time_s"] = cols["handed_time_s"] = np.arange(n) / 30
    cols["index"] = np.arange(n, dtype=float)
    decoded = images[:5] + images[6:]  # the decoder lost frame 5

    class Capture:
        def __init__(self, *_):
            self.queue = list(decoded)

        def isOpened(self):
            return True

        def read(self):
            return (True, self.queue.pop(0)) if self.queue else (False, None)

        def release(self):
            pass

    monkeypatch.setattr(R.cv2, "VideoCapture", Capture)
    rec = R.Recording(Path("/nonexistent"), {"video": "v.mkv", "height_px": 4, "width_px": 4}, cols)
    assert [row for row, _ in rec.frames()] == [0, 1, 2, 3, 4, 6, 7, 8, 9]
    assert rec.problems == ["1 damaged frames (unreadable, or pixels that differ from what was recorded) were skipped"]


def test_the_frame_table_is_read_up_to_its_first_damaged_line(tmp_path: Path) -> None:
    """numpy reads a whole table at once; a damaged line (a byte gone bad, a row cut short by a
    crash) ends the table there, with the line named."""
    from host.recording import FRAME_COLUMNS, _read_frame_table

    rows = [",".join(str(float(k * len(FRAME_COLUMNS) + i)) for i in range(len(FRAME_COLUMNS))) for k in range(6)]
    path = tmp_path / "frames.csv"
    header = ",".join(FRAME_COLUMNS)
    path.write_text("\n".join([header, *rows]) + "\n")
    table, problems = _read_frame_table(path)
    assert problems == [] and len(table[FRAME_COLUMNS[0]]) == 6 and table[FRAME_COLUMNS[-1]][5] == 6 * len(FRAME_COLUMNS) - 1
    bad = rows[:3] + [rows[3].replace("1", "x", 1)] + rows[4:]
    path.write_text("\n".join([header, *bad]) + "\n")
    table, problems = _read_frame_table(path)
    assert len(table[FRAME_COLUMNS[0]]) == 3 and problems == ["frames.csv line 5 is damaged: the table is read up to line 4"]
    path.write_text("\n".join([header, *rows])[:-2])  # cut inside the last row: no newline after it
    table, problems = _read_frame_table(path)
    assert len(table[FRAME_COLUMNS[0]]) == 5 and "line 7 is damaged (cut short)" in problems[0]

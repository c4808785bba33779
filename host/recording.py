"""Recordings: a run's camera frames saved losslessly, with their timestamps, so that the
vision (and, offline, the estimator and controller) can be run again on exactly what the
robot saw — here, in CI, or on any other machine.

A recording is a folder (``RUN_DIR/recording/`` when made by ``host run --record``)::

    recording.yaml   format tde-robot-recording, version 1: video name, codec, size, the loop's
                     start time, the robot, frame count and ``complete`` (written at the end)
    video.mkv        FFV1, lossless: a replay sees the very pixels the tracker saw
    frames.csv       one row per video frame (FRAME_COLUMNS): capture and hand-over times on the
                     loop clock, the pose the run measured, and the ground truth in the sim
    camera.yaml, floor.yaml, markers.yaml   the calibration the run used (so it replays anywhere)

The recorder never slows the bench: frames go through a bounded queue to a writer thread,
and a frame that does not fit is left out of the recording (counted, not silently). In the
sim, whose clock waits for the host, the queue blocks instead, so nothing is left out.
"""

from __future__ import annotations

import bisect
import logging
import math
import queue
import threading
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import cv2
import numpy as np
import yaml

from host.config import parse_yaml
from host.interfaces import Clock, Frame, PoseMeasurement

log = logging.getLogger(__name__)

FORMAT = "tde-robot-recording"
VERSION = 1
VIDEO_NAME = "video.mkv"
CODEC = "FFV1"
MAX_READ_FAILURES = 50  # read errors in a row before the video is taken to end there
CALIBRATION_NAMES = ("camera.yaml", "floor.yaml", "markers.yaml")
FRAME_COLUMNS = (
    "video_frame",  # 0, 1, 2 … : position in the video
    "index",  # the camera's own frame counter (gaps = frames the camera dropped)
    "capture_time_s",  # loop clock, middle of the exposure
    "handed_time_s",  # loop clock when the frame went to the estimator (in the step starting at or before it)
    "x_m", "y_m", "theta_rad",  # the pose the run measured (NaN: marker not found)
    "u_px", "v_px", "confidence",
    "x_true_m", "y_true_m", "theta_true_rad",  # the sim's ground truth of this frame (else NaN)
    "crc32",  # of the frame's pixels: a replay tells a damaged frame from an intact one
)
_NAN3 = (math.nan, math.nan, math.nan)


class RecordingError(ValueError):
    """A recording that cannot be read; the message names the file and what to do."""


# ------------------------------------------------------------------------------ writing
class Recorder:
    """Saves every frame the loop takes (a :data:`host.vision_feed.FrameObserver`)."""

    def __init__(self, folder: Path, localiser: Any, clock: Clock, robot: str = "robot",
                 block_when_full: bool = False, queue_frames: int = 90, source: str = "") -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.clock = clock
        self.block_when_full = block_when_full
        self.frames_written = 0
        self.frames_left_out = 0  # the writer fell behind (bench only)
        self._meta: dict[str, Any] = {"format": FORMAT, "version": VERSION, "video": VIDEO_NAME,
                                      "codec": CODEC, "robot": robot, "source": source,
                                      "loop_t0_s": None, "frames": 0, "complete": False}
        save_calibration(localiser, self.folder)
        self._write_meta()
        self._csv = open(self.folder / "frames.csv", "w", encoding="utf-8")
        self._csv.write(",".join(FRAME_COLUMNS) + "\n")
        self._row_format = ",".join(["%d", "%d"] + ["%.9g"] * (len(FRAME_COLUMNS) - 3) + ["%d"]) + "\n"
        self._video: cv2.VideoWriter | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=queue_frames)
        self._error: str | None = None
        self._thread = threading.Thread(target=self._write_loop, name="recorder", daemon=True)
        self._thread.start()

    def on_frame(self, frame: Frame, measurement: PoseMeasurement) -> None:
        pose = measurement.pose
        uv = measurement.pixel_uv or (math.nan, math.nan)
        truth = _true_pose(frame, measurement.robot)
        values = (frame.index, frame.capture_time_s, self.clock.now_s(),
                  *((pose.x_m, pose.y_m, pose.theta_rad) if pose else _NAN3),
                  uv[0], uv[1], measurement.confidence, *truth)
        item = (frame.image, values)
        if self.block_when_full:
            self._queue.put(item)
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.frames_left_out += 1

    def set_loop_start(self, t0_s: float | None) -> None:
        """The loop's first step time: the run log's ``t_s`` is relative to it."""
        self._meta["loop_t0_s"] = t0_s

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join()
        if self._video is not None:
            self._video.release()
        self._csv.close()
        self._meta.update(frames=self.frames_written, frames_left_out=self.frames_left_out,
                          complete=self._error is None)
        self._write_meta()
        if self._error:
            log.error("recording stopped early: %s", self._error)
        if self.frames_left_out:
            log.warning("%d frames were left out of the recording (the disk or the encoder was too slow)",
                        self.frames_left_out)

    # -- writer thread
    def _write_loop(self) -> None:
        flushed_at = time.monotonic()
        while (item := self._queue.get()) is not None:
            if self._error:
                continue  # keep draining, so the loop never blocks on a dead writer
            image, values = item
            try:
                self._write(image, values)
            except (OSError, cv2.error, ValueError) as exc:
                self._error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                continue
            if time.monotonic() - flushed_at > 0.25:  # a crash loses at most 0.25 s of rows
                self._csv.flush()
                flushed_at = time.monotonic()

    def _write(self, image: np.ndarray, values: tuple) -> None:
        if self._video is None:
            h, w = image.shape[:2]
            self._video = cv2.VideoWriter(str(self.folder / VIDEO_NAME), cv2.VideoWriter_fourcc(*CODEC),
                                          30.0, (w, h))
            if not self._video.isOpened():
                raise OSError(f"cannot write an {CODEC} video in '{self.folder}': check the folder is writable")
            self._meta.update(width_px=w, height_px=h)
            self._write_meta()
        if image.shape[:2] != (self._meta["height_px"], self._meta["width_px"]):
            raise ValueError(f"frame size changed to {image.shape[1]}x{image.shape[0]} during the run")
        self._video.write(image)
        self._csv.write(self._row_format % (self.frames_written, *values, _crc32(image)))
        self.frames_written += 1

    def _write_meta(self) -> None:
        text = "# a recording of a run's camera frames (host/recording.py; replay: host replay)\n"
        (self.folder / "recording.yaml").write_text(text + yaml.safe_dump(self._meta, sort_keys=False))


def save_calibration(localiser: Any, folder: Path) -> bool:
    """The localiser's calibration as camera.yaml, floor.yaml, markers.yaml in ``folder``."""
    if localiser is None or getattr(localiser, "model", None) is None:
        return False
    folder.mkdir(parents=True, exist_ok=True)
    localiser.model.save(folder / "camera.yaml", folder / "floor.yaml")
    localiser.markers.save(folder / "markers.yaml")
    return True


class Snapshot:
    """The first frame in which the marker was found, saved once (``frame.jpg``) with the
    calibration beside it: ``host report`` draws the run's path over it."""

    def __init__(self, folder: Path, localiser: Any) -> None:
        self.folder = Path(folder)
        self._pending = save_calibration(localiser, self.folder / "calibration")

    def on_frame(self, frame: Frame, measurement: PoseMeasurement) -> None:
        if self._pending and measurement.pose is not None:
            self._pending = False  # once: a few ms, never again in the run
            cv2.imwrite(str(self.folder / "frame.jpg"), frame.image, [cv2.IMWRITE_JPEG_QUALITY, 90])


def _first_at_or_after(rows: list[int], row: int) -> int | None:
    k = bisect.bisect_left(rows, row)
    return rows[k] if k < len(rows) else None


def _crc32(image: np.ndarray) -> int:
    return zlib.crc32(np.ascontiguousarray(image).data)


def _true_pose(frame: Frame, robot: str) -> tuple[float, float, float]:
    poses = (frame.truth or {}).get("poses") or {}
    pose = poses.get(robot)
    return (pose.x_m, pose.y_m, pose.theta_rad) if pose is not None else _NAN3


# ------------------------------------------------------------------------------ reading
@dataclass
class Recording:
    """An opened recording: its description, its frame table, and what is wrong with it."""

    folder: Path
    meta: dict[str, Any]
    columns: dict[str, np.ndarray]  # FRAME_COLUMNS → one value per listed frame
    problems: list[str] = field(default_factory=list)  # truncation and corruption, in plain words

    @property
    def frames_listed(self) -> int:
        return len(self.columns["video_frame"])

    @property
    def has_truth(self) -> bool:
        return bool(np.isfinite(self.columns["x_true_m"]).any())

    def calibration_files(self) -> tuple[Path, Path, Path]:
        paths = tuple(self.folder / n for n in CALIBRATION_NAMES)
        for p in paths:
            if not p.is_file():
                raise RecordingError(f"recording '{self.folder}' has no {p.name}: it cannot be replayed "
                                     "without the calibration it was made with (copy it in beside frames.csv)")
        return paths  # type: ignore[return-value]

    def frames(self, on_problem: Callable[[str], None] | None = None) -> Iterator[tuple[int, Frame]]:
        """(row, frame) for every intact frame, in order; each problem goes to :attr:`problems`.

        The decoder conceals damage and may lose its place in a damaged file, so a frame is
        known by its checksum: a frame whose pixels differ from what was recorded is skipped,
        and after a read error the next intact frame is found again by its checksum."""
        cap = cv2.VideoCapture(str(self.folder / self.meta["video"]))
        if not cap.isOpened():
            raise RecordingError(f"'{self.folder / self.meta['video']}' cannot be opened as a video: "
                                 "the file is damaged or not a recording")
        cols = self.columns
        size = (int(self.meta.get("height_px", 0)), int(self.meta.get("width_px", 0)))
        rows_of: dict[int, list[int]] = {}  # checksum → its rows, in order (a still scene repeats one)
        for r, c in enumerate(cols["crc32"]):
            rows_of.setdefault(int(c), []).append(r)
        expected, yielded, failures = 0, 0, 0
        finished = False  # (not when the consumer stopped early)
        try:
            while expected < self.frames_listed:
                ok, image = cap.read()
                if not ok:
                    failures += 1
                    if failures > MAX_READ_FAILURES:
                        break  # the end of what the file holds
                    continue
                failures = 0
                crc = _crc32(image) if image is not None and image.shape[:2] == size else None
                row = _first_at_or_after(rows_of.get(crc, []), expected) if crc is not None else None
                if row is None:
                    expected += 1  # a damaged frame, in the place of the next one expected
                    continue
                yielded += 1
                expected = row + 1
                yield row, Frame(image, float(cols["capture_time_s"][row]), int(cols["index"][row]),
                                 float(cols["handed_time_s"][row]))
            finished = True
        finally:
            cap.release()
        if finished and expected < self.frames_listed:
            self._problem(f"the video ends after {expected} of {self.frames_listed} frames "
                          "(truncated): replayed the frames before the cut", on_problem)
        if finished and yielded < expected:
            self._problem(f"{expected - yielded} damaged frames (unreadable, or pixels that differ from "
                          "what was recorded) were skipped", on_problem)

    def _problem(self, message: str, on_problem: Callable[[str], None] | None) -> None:
        if message in self.problems:  # a second pass over the frames (replay --control) finds it again
            return
        self.problems.append(message)
        if on_problem:
            on_problem(message)


def open_recording(path: str | Path) -> Recording:
    """A recording folder, or a run folder that contains one (``RUN_DIR/recording``)."""
    folder = Path(path)
    if (folder / "recording").is_dir() and not (folder / "recording.yaml").is_file():
        folder = folder / "recording"
    meta_path = folder / "recording.yaml"
    if not meta_path.is_file():
        hint = ("this run was not recorded: run it again with --record" if (folder / "steps.csv").is_file()
                else "give a run folder made with 'host run --record', or its recording/ folder")
        raise RecordingError(f"'{path}' holds no recording ({hint})")
    try:
        meta = parse_yaml(meta_path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise RecordingError(f"'{meta_path}' is not valid YAML ({str(exc).splitlines()[0]}): "
                             "the recording's description is damaged") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise RecordingError(f"'{meta_path}' is not a recording description (format {FORMAT})")
    from host.schema import validate

    validate("recording", meta, str(meta_path), RecordingError)  # types and ranges of the known keys
    if int(meta.get("version", 0)) > VERSION:
        raise RecordingError(f"'{meta_path}' is recording format v{meta.get('version')}; this host reads up to "
                             f"v{VERSION}: update the host")
    if not (folder / str(meta.get("video", ""))).is_file():
        raise RecordingError(f"recording '{folder}' has no video file '{meta.get('video')}'")
    columns, problems = _read_frame_table(folder / "frames.csv")
    if int(meta.get("frames_left_out") or 0):
        problems.append(f"{meta['frames_left_out']} frames were left out while recording (the writer fell "
                        "behind): the replay has gaps, and --control differs from the run around them")
    if not meta.get("complete"):
        problems.insert(0, "the recording was not closed (the run was killed or crashed): "
                           "it replays up to where it stops")
    return Recording(folder, meta, columns, problems)


def _read_frame_table(path: Path) -> tuple[dict[str, np.ndarray], list[str]]:
    if not path.is_file():
        raise RecordingError(f"'{path}' is missing: the recording has no frame timestamps")
    problems: list[str] = []
    text = path.read_text(encoding="utf-8", errors="replace")
    lines = text.splitlines()
    if not lines or tuple(lines[0].split(",")) != FRAME_COLUMNS:
        raise RecordingError(f"'{path}' does not start with the frame table header (recording format v{VERSION})")
    body = lines[1:]
    if body and not text.endswith("\n"):  # the writer was stopped inside the last row
        problems.append(f"frames.csv line {len(lines)} is damaged (cut short): the table is read up to line {len(lines) - 1}")
        body = body[:-1]
    try:  # numpy's parser at once (an hour at 30 fps is 10^5 rows) ...
        table = np.loadtxt(body, delimiter=",", ndmin=2, dtype=float) if body else np.zeros((0, len(FRAME_COLUMNS)))
        if table.shape[1] != len(FRAME_COLUMNS):
            raise ValueError
    except ValueError:  # ... and row by row only to find where a damaged table stops being readable
        rows = []
        for n, line in enumerate(body, start=2):
            parts = line.split(",")
            try:
                if len(parts) != len(FRAME_COLUMNS):
                    raise ValueError
                rows.append([float(v) for v in parts])
            except ValueError:
                problems.append(f"frames.csv line {n} is damaged: the table is read up to line {n - 1}")
                break
        table = np.array(rows, dtype=float).reshape(-1, len(FRAME_COLUMNS))
    return {name: table[:, i] for i, name in enumerate(FRAME_COLUMNS)}, problems

"""A run folder as one MCAP file (``host export RUN --mcap``), for Foxglove and every MCAP tool.

Made after the run from what the run folder holds — steps.csv, events.log, config.yaml and,
when the run was recorded (``--record``), the lossless video with frames.csv — so the loop
pays nothing for it: not a byte written, not a thread, during the run. The channels are
those of the live server (:mod:`host.foxglove_bridge.channels`); every step row is one
``/step`` message stamped with its ``t_s``, every recorded frame one ``/camera/image`` and
one ``/camera/annotations`` stamped with the time the loop took it.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

import foxglove
from host.foxglove_bridge.channels import COL, RunChannels, SceneGeometry, event_level, ns
from host.runlog import STEP_COLUMNS, read_steps

log = logging.getLogger(__name__)
_EVENT = re.compile(r"^(-?\d+(?:\.\d+)?) (.*)$")


@dataclass
class ExportResult:
    path: Path
    steps: int
    frames: int
    events: int
    problems: list[str]


def export_mcap(run_dir: str | Path, out: str | Path, path_m: np.ndarray, arena_m: tuple[float, float, float] | None,
                jpeg_quality: int = 90, overwrite: bool = False) -> ExportResult:
    """Write ``out`` from the run folder ``run_dir``. ``path_m`` (N×2) and ``arena_m`` come from
    the run's config.yaml (the CLI resolves them, as ``host replay`` does)."""
    folder = Path(run_dir)
    steps = read_steps(folder)  # a one-line FileNotFoundError when it is not a run folder
    table = np.column_stack([steps[name] for name in STEP_COLUMNS]) if len(steps["t_s"]) else \
        np.zeros((0, len(STEP_COLUMNS)))
    recording, problems = _open_recording(folder)
    model, marker_h = _camera_of(recording, folder)
    out = Path(out)
    context = foxglove.Context()
    writer = foxglove.open_mcap(out, allow_overwrite=overwrite, context=context)
    frames = events = 0
    try:
        channels = RunChannels(context, SceneGeometry(path_m, arena_m, camera_model=model, marker_height_m=marker_h))
        writer.write_metadata("run", {"folder": str(folder.resolve()), "steps": str(len(table)),
                                      "time": "log_time = the run's t_s (steps.csv) in ns"})
        channels.log_scene(0)
        frame_iter = _frames(recording, model, jpeg_quality)
        pending = next(frame_iter, None)
        rows = table.tolist()
        t_rows = table[:, COL["t_s"]] if len(table) else np.zeros(0)
        for k, row in enumerate(rows):
            # the frames the loop took during this step go out in order with it (log times monotonic)
            while pending is not None and pending[0] <= ns(row[0]):
                channels.log_frame(*pending[1:], rows[k - 1] if k else None)
                frames += 1
                pending = next(frame_iter, None)
            channels.log_step(row)
        while pending is not None:
            channels.log_frame(*pending[1:], rows[-1] if rows else None)
            frames += 1
            pending = next(frame_iter, None)
        events = _log_events(channels, folder, float(t_rows[-1]) if len(t_rows) else 0.0)
    finally:
        writer.close()
    if recording is not None:
        problems.extend(recording.problems)
    return ExportResult(out, len(table), frames, events, problems)


def _open_recording(folder: Path):  # noqa: ANN202
    from host.recording import RecordingError, open_recording

    if not (folder / "recording").is_dir():
        return None, []
    try:
        return open_recording(folder), []
    except RecordingError as exc:
        return None, [f"camera frames left out: {exc}"]


def _camera_of(recording, folder: Path):  # noqa: ANN001, ANN202
    """The camera model and the marker's height, from the recording's (or the run's) calibration."""
    from host.vision.geometry import load_camera_model
    from host.vision.marker import MarkerSet

    for where in ([recording.folder] if recording is not None else []) + [folder / "calibration"]:
        if all((where / n).is_file() for n in ("camera.yaml", "floor.yaml", "markers.yaml")):
            markers = MarkerSet.load(where / "markers.yaml")
            return load_camera_model(where / "camera.yaml", where / "floor.yaml"), markers.robots[0].height_m
    return None, 0.0


def _frames(recording, model, jpeg_quality: int = 90):  # noqa: ANN001, ANN202
    """Per intact recorded frame: its log time, then the arguments of :meth:`RunChannels.log_frame`
    but the row (JPEG, log and capture times, marker pixel, pose, confidence, frame index)."""
    if recording is None or model is None:
        return
    t0 = float(recording.meta.get("loop_t0_s") or 0.0)
    cols = recording.columns
    for row, frame in recording.frames():
        ok, buf = cv2.imencode(".jpg", frame.image, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
        if not ok:
            continue
        uv = (float(cols["u_px"][row]), float(cols["v_px"][row]))
        pose = (float(cols["x_m"][row]), float(cols["y_m"][row]), float(cols["theta_rad"][row]))
        found = all(math.isfinite(v) for v in pose[:2])
        log_ns = ns(float(cols["handed_time_s"][row]) - t0)
        yield (log_ns, buf.tobytes(), log_ns, ns(float(cols["capture_time_s"][row]) - t0),
               uv if found else None, pose if found else None, float(cols["confidence"][row]), int(cols["index"][row]))


def _log_events(channels: RunChannels, folder: Path, t_end_s: float) -> int:
    path = folder / "events.log"
    if not path.is_file():
        return 0
    n = 0
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        m = _EVENT.match(line.strip())
        if not m:
            continue
        # events are logged by time (steps.csv and MCAP readers sort by it; the writer does not need order)
        channels.log_event(ns(float(m.group(1))), m.group(2), event_level(m.group(2)))
        n += 1
    return n

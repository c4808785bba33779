"""Camera sources behind :class:`host.interfaces.Camera`: devices, stream URLs, files, image sequences.

``open_camera(spec, config)`` picks the source from ``spec``:

* ``"0"``, ``"1"`` … — a capture device index (V4L2 / DirectShow / AVFoundation);
* anything with ``://`` (``http://…/video.mjpg``, ``rtsp://…``) — a network stream;
* a directory, or a pattern with ``*``/``?``/``[`` — an image sequence, sorted by name;
* any other path — a video file.

Live sources (devices, streams) run a reader thread that grabs continuously and keeps only
the newest frame, stamped on the loop clock when the grab returned (minus the configured
``capture_delay_s``), so the controller never works on a stale buffered frame.
Files and image sequences return every frame in order, timestamped from the file's own
clock (or ``index / sequence_fps``), and raise :class:`EndOfStream` at the end.
"""

from __future__ import annotations

import glob
import logging
import threading
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import cv2
import numpy as np

from host.clock import WallClock
from host.interfaces import Camera, Clock, EndOfStream, Frame

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp"}


class CameraSourceError(OSError):
    """A camera source cannot be opened or read (one-line message with the fix)."""


@dataclass(frozen=True)
class CameraSourceConfig:
    """Capture settings; ``None`` leaves the device's own setting alone."""

    width_px: int | None = None
    height_px: int | None = None
    fps: float | None = None
    fourcc: str | None = None  # e.g. "MJPG": most USB webcams need it for 30 fps above 640x480
    lock_exposure: bool = False  # turn auto-exposure off (colour thresholds need it)
    exposure: float | None = None  # device units (V4L2: 100 µs steps); implies lock_exposure
    lock_white_balance: bool = False
    white_balance_k: float | None = None  # implies lock_white_balance
    capture_delay_s: float = 0.0  # sensor exposure → grab return, subtracted from the stamp
    sequence_fps: float = 30.0  # timestamps of image sequences (and files without their own)
    buffer_size: int = 1  # driver-side queue; 1 where the backend honours it

    @staticmethod
    def from_mapping(data: Mapping[str, Any] | None) -> "CameraSourceConfig":
        """From a config file's ``camera:`` section; unknown keys are an error, not ignored."""
        if not data:
            return CameraSourceConfig()
        known = {f.name for f in fields(CameraSourceConfig)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown camera setting(s) {', '.join(unknown)}: known are {', '.join(sorted(known))}")
        return CameraSourceConfig(**dict(data))


# ------------------------------------------------------------------ finite sources
class ImageSequenceCamera:
    """Frames from image files in name order; ``capture_time_s = index / fps``."""

    def __init__(self, paths: list[Path], fps: float = 30.0) -> None:
        if not paths:
            raise CameraSourceError("the image sequence is empty: check the directory or the glob pattern")
        self.paths = paths
        self.fps = float(fps)
        self._next = 0

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        if self._next >= len(self.paths):
            raise EndOfStream(f"end of the image sequence ({len(self.paths)} images)")
        k = self._next
        self._next += 1
        path = self.paths[k]
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise CameraSourceError(f"image '{path}' cannot be read (corrupt or not an image): remove it from the sequence")
        return Frame(image=image, capture_time_s=k / self.fps, index=k)

    def close(self) -> None:
        self._next = len(self.paths)


class VideoFileCamera:
    """Frames of a video file in order, timestamped by the file's own clock."""

    def __init__(self, path: Path, fallback_fps: float = 30.0) -> None:
        if not Path(path).is_file():
            raise CameraSourceError(f"video file '{path}' not found")
        self.cap = cv2.VideoCapture(str(path))
        if not self.cap.isOpened():
            raise CameraSourceError(f"video file '{path}' cannot be opened: unsupported format or codec (try converting to MJPG .avi or an image sequence)")
        fps = self.cap.get(cv2.CAP_PROP_FPS)
        self.fps = fps if fps and fps > 0 else fallback_fps
        self.path = path
        self._index = 0

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        ok, image = self.cap.read()
        if not ok or image is None:
            if self._index == 0:
                raise CameraSourceError(f"video file '{self.path}' has no readable frames (corrupt or unsupported codec)")
            raise EndOfStream(f"end of '{self.path}' after {self._index} frames")
        k = self._index
        self._index += 1
        # CAP_PROP_POS_MSEC is the timestamp of the *next* frame for some backends: the
        # nominal frame period is the portable choice.
        return Frame(image=image, capture_time_s=k / self.fps, index=k)

    def close(self) -> None:
        self.cap.release()


# -------------------------------------------------------------------- live sources
def _apply_settings(cap: cv2.VideoCapture, cfg: CameraSourceConfig, name: str) -> list[str]:
    """Apply the configured settings; return one message per setting the device ignored."""
    unsupported: list[str] = []

    def setting(prop: int, value: float, label: str, check: bool = True) -> None:
        ok = cap.set(prop, value)
        got = cap.get(prop)
        if not ok or (check and got != 0 and abs(got - value) > max(1e-3, 0.02 * abs(value))):
            unsupported.append(f"{name}: {label}={value:g} not supported by this device/backend (it reports {got:g})")

    if cfg.fourcc:
        setting(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*cfg.fourcc), f"fourcc {cfg.fourcc}", check=False)
    if cfg.width_px:
        setting(cv2.CAP_PROP_FRAME_WIDTH, cfg.width_px, "width")
    if cfg.height_px:
        setting(cv2.CAP_PROP_FRAME_HEIGHT, cfg.height_px, "height")
    if cfg.fps:
        setting(cv2.CAP_PROP_FPS, cfg.fps, "fps")
    cap.set(cv2.CAP_PROP_BUFFERSIZE, cfg.buffer_size)
    if cfg.lock_exposure or cfg.exposure is not None:
        # V4L2 uses 1 = manual, 3 = aperture priority; DirectShow uses 0.25 = manual
        if not (cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1) or cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, 0.25)):
            unsupported.append(f"{name}: locking exposure is not supported: lock it with the camera's own tool (v4l2-ctl, guvcview)")
        if cfg.exposure is not None:
            setting(cv2.CAP_PROP_EXPOSURE, cfg.exposure, "exposure")
    if cfg.lock_white_balance or cfg.white_balance_k is not None:
        if not cap.set(cv2.CAP_PROP_AUTO_WB, 0):
            unsupported.append(f"{name}: locking white balance is not supported: lock it with the camera's own tool")
        if cfg.white_balance_k is not None:
            setting(cv2.CAP_PROP_WB_TEMPERATURE, cfg.white_balance_k, "white balance (K)")
    return unsupported


class LiveCamera:
    """A device or stream read by a thread that keeps only the newest frame."""

    def __init__(self, cap: cv2.VideoCapture, name: str, clock: Clock, config: CameraSourceConfig) -> None:
        self.cap = cap
        self.name = name
        self.clock = clock
        self.config = config
        self.unsupported = _apply_settings(cap, config, name)
        for msg in self.unsupported:
            log.warning("%s", msg)
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        self._returned = -1
        self._running = True
        self._error: str | None = None
        self.frames_grabbed = 0
        self._thread = threading.Thread(target=self._run, name=f"camera-{name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        index = 0
        failures = 0
        while self._running:
            ok = self.cap.grab()
            t = self.clock.now_s() - self.config.capture_delay_s
            if not ok:
                failures += 1
                if failures > 50:
                    with self._cond:
                        self._error = f"{self.name} stopped delivering frames (unplugged, or the stream ended)"
                        self._cond.notify_all()
                    return
                continue
            ok, image = self.cap.retrieve()
            if not ok or image is None:
                continue
            failures = 0
            frame = Frame(image=image, capture_time_s=t, index=index, arrival_time_s=self.clock.now_s())
            index += 1
            with self._cond:
                self._latest = frame
                self.frames_grabbed = index
                self._cond.notify_all()

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        with self._cond:
            ok = self._cond.wait_for(
                lambda: self._error is not None or (self._latest is not None and self._latest.index > self._returned),
                timeout=timeout_s,
            )
            if self._latest is not None and self._latest.index > self._returned:
                self._returned = self._latest.index
                return self._latest
            if self._error is not None:
                raise CameraSourceError(self._error)
            return None if not ok else None

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)
        self.cap.release()


# ---------------------------------------------------------------------- the factory
def _sequence_paths(spec: str) -> list[Path] | None:
    p = Path(spec)
    if p.is_dir():
        return sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES)
    if any(ch in spec for ch in "*?["):
        return sorted(Path(q) for q in glob.glob(spec) if Path(q).suffix.lower() in IMAGE_SUFFIXES)
    return None


def open_camera(spec: str, config: CameraSourceConfig | None = None, clock: Clock | None = None) -> Camera:
    """Open a device index, stream URL, image sequence (dir or glob) or video file."""
    cfg = config or CameraSourceConfig()
    spec = str(spec).strip()
    if spec.isdigit():
        cap = cv2.VideoCapture(int(spec))
        if not cap.isOpened():
            raise CameraSourceError(
                f"camera device {spec} cannot be opened: check it is plugged in, not used by another program, "
                "and that you may read /dev/video* (group 'video')"
            )
        return LiveCamera(cap, f"camera {spec}", clock or WallClock(), cfg)
    if "://" in spec:
        cap = cv2.VideoCapture(spec)
        if not cap.isOpened():
            raise CameraSourceError(f"stream '{spec}' cannot be opened: check the URL and that the stream is running")
        return LiveCamera(cap, spec, clock or WallClock(), cfg)
    paths = _sequence_paths(spec)
    if paths is not None:
        if not paths:
            raise CameraSourceError(f"no images match '{spec}' (looked for {', '.join(sorted(IMAGE_SUFFIXES))})")
        return ImageSequenceCamera(paths, cfg.sequence_fps)
    path = Path(spec)
    if path.suffix.lower() in IMAGE_SUFFIXES:
        return ImageSequenceCamera([path], cfg.sequence_fps) if path.is_file() else _missing(path)
    return VideoFileCamera(path, cfg.sequence_fps)


def _missing(path: Path) -> Camera:
    raise CameraSourceError(f"image '{path}' not found")


def read_image(path: str | Path, grey: bool = False) -> np.ndarray:
    """One BGR (or ``grey``) image, with a one-line error when it cannot be read."""
    p = Path(path)
    if not p.is_file():
        raise CameraSourceError(f"image '{p}' not found: check the path or the glob")
    img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR)
    if img is None:
        raise CameraSourceError(f"image '{p}' cannot be read (corrupt or not an image)")
    return img

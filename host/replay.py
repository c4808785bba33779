"""Replays of a recording: the vision again on the recorded frames, and (``--control``) the
estimator and controller again, offline, on the same measurements at the same instants.

Vision replay compares, frame by frame, the pose the tracker finds now with the pose the
run logged (``pose_rms_vs_log_m``) and, for a sim recording, with the ground truth of the
frame (``pose_rms_vs_truth_m``). With a lossless recording and the same calibration, the
replay must find the very poses the run found: a difference is a change in the vision.

The control replay runs the real :class:`host.loop.ControlLoop` on a virtual clock: the
steps come at the logged times, each frame is handed over in the step that used it in the run,
and the link answers with the logged firmware state and battery voltage. Its run log can
be compared with the original one (``host report RUN_DIR RUN_DIR/replay``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from host.interfaces import Clock, EndOfStream, FirmwareState, Frame, LinkInfo, Pose2D, Telemetry, WheelDuty
from host.recording import Recording

# the logs' times carry 9 digits (1 µs at 1000 s): a hand-over this close to the next step is
# taken as belonging to it (in the sim hand-overs fall exactly on the steps; steps are ≥ 1 ms apart)
TIME_TOLERANCE_S = 1e-4
POSE_COLUMNS = ("video_frame", "capture_time_s", "x_m", "y_m", "theta_rad", "u_px", "v_px", "confidence")


# ------------------------------------------------------------------------------ vision
@dataclass
class VisionReplay:
    poses: dict[str, np.ndarray]  # POSE_COLUMNS, one value per replayed frame
    summary: dict


def replay_vision(recording: Recording, measure: Callable[[Frame], list], robot: str,
                  on_frame: Callable[[int], None] | None = None) -> VisionReplay:
    """Run ``measure`` (a fresh localiser's) over every intact frame, in order."""
    out: list[list[float]] = []
    for row, frame in recording.frames():
        found = [m for m in measure(frame) if m.robot == robot]
        m = found[0] if found else None
        pose = m.pose if m is not None else None
        uv = (m.pixel_uv if m is not None and m.pixel_uv else (math.nan, math.nan))
        out.append([row, frame.capture_time_s, *((pose.x_m, pose.y_m, pose.theta_rad) if pose else (math.nan,) * 3),
                    uv[0], uv[1], m.confidence if m is not None else 0.0])
        if on_frame:
            on_frame(len(out))
    table = np.array(out, dtype=float).reshape(-1, len(POSE_COLUMNS))
    poses = {name: table[:, i] for i, name in enumerate(POSE_COLUMNS)}
    return VisionReplay(poses, compare_poses(recording, poses))


def compare_poses(recording: Recording, poses: dict[str, np.ndarray]) -> dict:
    rows = poses["video_frame"].astype(int)
    logged = recording.columns
    new_xy = np.column_stack([poses["x_m"], poses["y_m"]])
    log_xy = np.column_stack([logged["x_m"][rows], logged["y_m"][rows]])
    found_new, found_log = np.isfinite(new_xy[:, 0]), np.isfinite(log_xy[:, 0])
    both = found_new & found_log
    summary: dict = {"frames_listed": recording.frames_listed, "frames_replayed": int(len(rows)),
                     "frames_found": int(found_new.sum()),
                     "found_disagreements": int((found_new != found_log).sum())}
    summary.update(_rms_max("pose", "vs_log", new_xy[both] - log_xy[both]))
    summary["heading_rms_vs_log_rad"] = _angle_rms(poses["theta_rad"][both], logged["theta_rad"][rows][both])
    if recording.has_truth:
        true_xy = np.column_stack([logged["x_true_m"][rows], logged["y_true_m"][rows]])
        ok = found_new & np.isfinite(true_xy[:, 0])
        summary.update(_rms_max("pose", "vs_truth", new_xy[ok] - true_xy[ok]))
        summary["heading_rms_vs_truth_rad"] = _angle_rms(poses["theta_rad"][ok], logged["theta_true_rad"][rows][ok])
        ok_log = found_log & np.isfinite(true_xy[:, 0])
        summary["logged_pose_rms_vs_truth_m"] = _rms_max("pose", "", log_xy[ok_log] - true_xy[ok_log])["pose_rms_m"]
    return summary


def _rms_max(name: str, suffix: str, diff: np.ndarray) -> dict:
    tag = f"_{suffix}" if suffix else ""
    if len(diff) == 0:
        return {f"{name}_rms{tag}_m": None, f"{name}_max{tag}_m": None}
    dist = np.hypot(diff[:, 0], diff[:, 1])
    return {f"{name}_rms{tag}_m": float(np.sqrt(np.mean(dist**2))), f"{name}_max{tag}_m": float(dist.max())}


def _angle_rms(a: np.ndarray, b: np.ndarray) -> float | None:
    d = np.remainder(a - b + np.pi, 2 * np.pi) - np.pi
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d**2))) if len(d) else None


def write_poses(path: Path, poses: dict[str, np.ndarray]) -> None:
    table = np.column_stack([poses[c] for c in POSE_COLUMNS])
    np.savetxt(path, table, delimiter=",", header=",".join(POSE_COLUMNS), comments="", fmt="%.9g")


def read_poses(path: Path) -> dict[str, np.ndarray]:
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: table[:, i] for i, name in enumerate(POSE_COLUMNS)}


# ------------------------------------------------------------------------- the control
class RecordedCamera:
    """The recording as a camera: a frame becomes readable in the step that used it in the
    run, i.e. the last step starting at or before its hand-over time (``next_step_s()`` is the
    start of the step after the current one)."""

    def __init__(self, recording: Recording, next_step_s: Callable[[], float]) -> None:
        self.next_step_s = next_step_s
        self._frames = recording.frames()
        self._next: Frame | None = None
        self._ended = False

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        if self._next is None and not self._ended:
            try:
                _, self._next = next(self._frames)
            except StopIteration:
                self._ended = True
        if self._next is None:
            raise EndOfStream
        handed = self._next.arrival_time_s
        if handed is not None and handed >= self.next_step_s() - TIME_TOLERANCE_S:
            return None
        frame, self._next = self._next, None
        return frame

    def close(self) -> None:
        self._frames.close()


class LoggedPacer:
    """Ticks at the logged step times (clock time = loop start + ``t_s``), then once at
    ``end_s``, where the loop ends as the run did."""

    def __init__(self, clock: Clock, t0_s: float, step_times_s: np.ndarray, end_s: float) -> None:
        self.clock, self.t0_s = clock, t0_s
        # one float64 array (8 bytes a step), not a list of Python floats (32 a step)
        self.times = np.append(np.asarray(step_times_s, dtype=float), float(end_s))
        self._k = 0

    def wait(self) -> bool:
        if self._k >= len(self.times):
            return False
        self.clock.sleep_until(self.t0_s + float(self.times[self._k]))
        self._k += 1
        return True

    def next_step_s(self) -> float:
        """Clock time of the step after the current one."""
        return self.t0_s + float(self.times[self._k]) if self._k < len(self.times) else math.inf


class LoggedLink:
    """A link that answers as the run's firmware did at each step (state, battery voltage,
    age of the newest report), and keeps what the replayed controller sends."""

    def __init__(self, clock: Clock, t0_s: float, steps: dict[str, np.ndarray]) -> None:
        self.clock, self.t0_s = clock, t0_s
        self.times = steps["t_s"]
        self.armed = steps["armed"]
        nan = np.full(len(self.times), math.nan)
        self.battery_v = steps.get("battery_v", nan)
        self.age_s = steps.get("telemetry_age_ms", nan) / 1e3
        self.sent = 0

    def _row(self) -> int:
        k = int(np.searchsorted(self.times, self.clock.now_s() - self.t0_s + 1e-9)) - 1
        return min(max(k, 0), len(self.times) - 1)

    def connect(self) -> LinkInfo:
        return LinkInfo(1, "replay", "replay", 255, 0)

    def arm(self) -> None:
        pass

    def send_duty(self, duty: WheelDuty) -> int:
        self.sent += 1
        return self.sent

    def stop(self) -> None:
        pass

    def latest_telemetry(self) -> Telemetry | None:
        k = self._row()
        armed, battery = self.armed[k] == 1, float(self.battery_v[k])
        if armed and not math.isfinite(battery):
            return None  # the run had no telemetry (the ideal drive)
        state = FirmwareState.ARMED if armed else FirmwareState.DISARMED
        age = float(self.age_s[k]) if math.isfinite(self.age_s[k]) else 0.0  # the link-lost rule reads the age
        return Telemetry(self.clock.now_s() - age, 0, 0, WheelDuty.zero(),
                         battery if math.isfinite(battery) else 0.0, state)

    def close(self) -> None:
        pass


def logged_truth(t0_s: float, steps: dict[str, np.ndarray]) -> Callable[[float], Pose2D] | None:
    """The logged ground truth (sim runs) at the logged step times."""
    if not np.isfinite(steps["x_true_m"]).any():
        return None
    times = steps["t_s"]

    def truth(t_s: float) -> Pose2D:
        k = min(int(np.searchsorted(times, t_s - t0_s - 1e-9)), len(times) - 1)
        return Pose2D(float(steps["x_true_m"][k]), float(steps["y_true_m"][k]), float(steps["theta_true_rad"][k]))

    return truth


def compare_steps(replayed: dict[str, np.ndarray], logged: dict[str, np.ndarray]) -> dict:
    """How far the offline estimator and controller are from what the run did, step by step."""
    n = min(len(replayed["t_s"]), len(logged["t_s"]))
    r = {k: v[:n] for k, v in replayed.items()}
    g = {k: v[:n] for k, v in logged.items()}
    out: dict = {"steps_compared": n, "steps_logged": int(len(logged["t_s"]))}
    est = np.column_stack([r["x_est_m"] - g["x_est_m"], r["y_est_m"] - g["y_est_m"]])
    out.update(_rms_max("estimate", "vs_log", est[np.isfinite(est).all(axis=1)]))
    duty = np.concatenate([r["duty_r"] - g["duty_r"], r["duty_l"] - g["duty_l"]])
    duty = duty[np.isfinite(duty)]
    out["duty_rms_vs_log"] = float(np.sqrt(np.mean(duty**2))) if len(duty) else None
    out["duty_max_vs_log"] = float(np.abs(duty).max()) if len(duty) else None
    out["moving_disagreements"] = int((r["moving"] != g["moving"]).sum())
    return out

"""Reports of runs: a picture (PNG) and a single self-contained HTML page.

One column per run (one run, or two side by side for a comparison). The rows: the path
against the reference (the paper's Fig. 3), the path drawn over a camera frame (camera
runs), the position errors (Fig. 4), the estimator's error, the wheel torques, the sliding
variables (Fig. 5), the switching gains K̂(t), and the latency histograms.
"""

from __future__ import annotations

import base64
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from host.runlog import read_steps

# the summary keys a report shows first, with their units
HEADLINE = (
    ("rms_position_error_m", "RMS position error", 1e3, "mm"),
    ("max_position_error_m", "max position error", 1e3, "mm"),
    ("estimator_rms_m", "estimator error (RMS)", 1e3, "mm"),
    ("chattering_nm_per_s", "chattering", 1.0, "N·m/s"),
    ("chattering_duty_per_s", "PWM total variation", 1.0, "/s"),
    ("k_hat_max", "K̂ max", 1.0, ""),
    ("saturated_fraction", "saturated", 100.0, "%"),
    ("latency_ms_p50", "capture→command p50", 1.0, "ms"),
    ("latency_ms_p99", "capture→command p99", 1.0, "ms"),
    ("host_ms_p99", "host p99", 1.0, "ms"),
    ("frames_dropped", "frames dropped", 1.0, ""),
    ("realtime_factor", "real-time factor", 1.0, "×"),
    ("stop_reason", "stop", None, ""),
)


@dataclass
class RunRecord:
    """What a report reads from one run folder."""

    folder: Path
    steps: dict[str, np.ndarray]
    summary: dict[str, Any] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    frame: np.ndarray | None = None  # a camera frame (BGR) for the path overlay
    camera: Any = None  # its CameraModel
    marker_height_m: float = 0.0  # poses are measured on the marker's plane: drawn there too

    @property
    def has_truth(self) -> bool:
        return not np.all(np.isnan(self.steps["x_true_m"]))

    @property
    def title(self) -> str:
        s = self.summary
        if not s:
            return self.folder.name
        return f"{s.get('controller')} on {s.get('scenario')} ({s.get('feedback', '')}) — {self.folder.name}"


def load_run(folder: str | Path) -> RunRecord:
    folder = Path(folder)
    rec = RunRecord(folder, read_steps(folder))
    try:
        rec.summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        pass  # a run still going, or killed: the steps are there
    if (folder / "events.log").is_file():
        rec.events = (folder / "events.log").read_text(encoding="utf-8", errors="replace").splitlines()
    rec.frame, rec.camera, rec.marker_height_m = _camera_frame(folder)
    return rec


def _camera_frame(folder: Path) -> tuple[np.ndarray | None, Any, float]:
    """A frame, the calibration it was taken with and the marker's height: the run's
    snapshot, else its recording."""
    import cv2

    from host.vision.geometry import load_camera_model
    from host.vision.marker import MarkerSet

    for image, calib in ((folder / "frame.jpg", folder / "calibration"), (None, folder / "recording")):
        if not (calib / "camera.yaml").is_file() or not (calib / "floor.yaml").is_file():
            continue
        try:
            model = load_camera_model(calib / "camera.yaml", calib / "floor.yaml")
            height_m = MarkerSet.load(calib / "markers.yaml").robots[0].height_m
        except (ValueError, OSError, IndexError):
            continue
        frame = None
        if image is not None and image.is_file():
            frame = cv2.imread(str(image), cv2.IMREAD_COLOR)
        elif (calib / "video.mkv").is_file():
            cap = cv2.VideoCapture(str(calib / "video.mkv"))
            ok, frame = cap.read()
            cap.release()
            frame = frame if ok else None
        if frame is not None:
            return frame, model, height_m
    return None, None, 0.0


# ------------------------------------------------------------------------------ picture
def draw_runs(runs: Sequence[RunRecord], out_png: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [_path, _errors, _estimator_error, _torques, _sliding, _gains, _latency]
    if any(r.frame is not None for r in runs):
        panels.insert(1, _camera_path)
    fig, axes = plt.subplots(len(panels), len(runs), figsize=(6.5 * len(runs), 3.6 * len(panels)), squeeze=False)
    for col, run in enumerate(runs):
        held = run.steps["moving"] == 0 if "moving" in run.steps else np.zeros_like(run.steps["t_s"], dtype=bool)
        for row, panel in enumerate(panels):
            ax = axes[row, col]
            letter = "abcdefghij"[row]
            time_axis = panel(ax, run, f"({letter})")
            if time_axis and held.any():  # grey where the motors were held (tracking or link lost)
                ax.fill_between(run.steps["t_s"], 0, 1, where=held, transform=ax.get_xaxis_transform(),
                                color="0.88", lw=0, zorder=0)
        axes[0, col].set_title(f"{run.title}\n{axes[0, col].get_title()}", fontsize=10)
    fig.tight_layout()
    out = Path(out_png)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def _robot_xy(run: RunRecord) -> tuple[np.ndarray, np.ndarray, str]:
    c = run.steps
    if run.has_truth:
        return c["x_true_m"], c["y_true_m"], "robot (true)"
    return c["x_est_m"], c["y_est_m"], "robot (estimate)"


def _path(ax, run: RunRecord, tag: str) -> bool:  # noqa: ANN001
    c = run.steps
    x, y, label = _robot_xy(run)
    ax.plot(c["x_ref_m"], c["y_ref_m"], "k--", lw=1, label="reference")
    ax.plot(x, y, "C0", lw=1.2, label=label)
    ax.plot(x[:1], y[:1], "C0o")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{tag} path"), ax.set_xlabel("x [m]"), ax.set_ylabel("y [m]")
    ax.legend(loc="upper right", fontsize=8)
    return False


def _camera_path(ax, run: RunRecord, tag: str) -> bool:  # noqa: ANN001
    ax.set_title(f"{tag} path over the camera frame")
    ax.set_xticks([]), ax.set_yticks([])
    if run.frame is None:
        ax.text(0.5, 0.5, "no camera frame in this run", ha="center", va="center", transform=ax.transAxes)
        return False
    c = run.steps
    ax.imshow(run.frame[:, :, ::-1])
    x, y, label = _robot_xy(run)
    for xs, ys, style, name in ((c["x_ref_m"], c["y_ref_m"], "w--", "reference"), (x, y, "C1", label)):
        ok = np.isfinite(xs) & np.isfinite(ys)
        if ok.any():
            uv = run.camera.floor_to_pixel(np.column_stack([xs[ok], ys[ok], np.full(ok.sum(), run.marker_height_m)]))
            ax.plot(uv[:, 0], uv[:, 1], style, lw=1.2, label=name)
    h, w = run.frame.shape[:2]
    ax.set_xlim(0, w), ax.set_ylim(h, 0)
    ax.legend(loc="upper right", fontsize=8)
    return False


def _errors(ax, run: RunRecord, tag: str) -> bool:  # noqa: ANN001
    c = run.steps
    x, y, _ = _robot_xy(run)
    ax.plot(c["t_s"], c["x_ref_m"] - x, label="e_x")
    ax.plot(c["t_s"], c["y_ref_m"] - y, label="e_y")
    ax.set_title(f"{tag} position errors (grey: motion held)"), ax.set_ylabel("m")
    ax.set_yscale("symlog", linthresh=1e-3), ax.legend(fontsize=8)
    return True


def _estimator_error(ax, run: RunRecord, tag: str) -> bool:  # noqa: ANN001
    c = run.steps
    t = c["t_s"]
    ok = c["tracking"] > 0
    if run.has_truth:
        d = np.hypot(c["x_est_m"] - c["x_true_m"], c["y_est_m"] - c["y_true_m"])
        ax.plot(t[ok], 1e3 * d[ok], lw=0.8, label="estimate − truth (position)")
        ax.set_title(f"{tag} estimator error against the truth")
    else:
        d = np.hypot(c["x_est_m"] - c["x_m"], c["y_est_m"] - c["y_m"])
        ax.plot(t, 1e3 * d, lw=0.8, label="estimate − newest measurement")
        ax.set_title(f"{tag} estimator against the camera (no truth on the bench)")
    ax.set_ylabel("mm"), ax.set_yscale("symlog", linthresh=0.1), ax.legend(fontsize=8)
    return True


def _torques(ax, run: RunRecord, tag: str) -> bool:  # noqa: ANN001
    c = run.steps
    ax.plot(c["t_s"], c["tau_r_nm"], lw=0.6, label="τ_r")
    ax.plot(c["t_s"], c["tau_l_nm"], lw=0.6, label="τ_l")
    ax.set_title(f"{tag} wheel torques (applied)"), ax.set_ylabel("N·m"), ax.legend(fontsize=8)
    return True


def _sliding(ax, run: RunRecord, tag: str) -> bool:  # noqa: ANN001
    _plot_triple(ax, run, "s", "s_")
    ax.set_title(f"{tag} sliding variables (Fig. 5)"), ax.set_yscale("symlog", linthresh=1e-2)
    return True


def _gains(ax, run: RunRecord, tag: str) -> bool:  # noqa: ANN001
    _plot_triple(ax, run, "k_hat", "K̂_")
    ax.set_title(f"{tag} switching gains K̂(t)"), ax.set_xlabel("t [s]")
    return True


def _plot_triple(ax, run: RunRecord, column: str, label: str) -> None:  # noqa: ANN001
    drawn = False
    for i in (1, 2, 3):
        values = run.steps[f"{column}_{i}"]
        if not np.all(np.isnan(values)):
            ax.plot(run.steps["t_s"], values, lw=0.7, label=f"{label}{i}")
            drawn = True
    if drawn:
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "this controller has none", ha="center", va="center", transform=ax.transAxes)


def _latency(ax, run: RunRecord, tag: str) -> bool:  # noqa: ANN001
    c = run.steps
    series = [(label, v[np.isfinite(v)]) for column, label in
              (("latency_ms", "capture → command"), ("host_ms", "host: frame in → command out"))
              if len(v := c.get(column, np.array([]))) and np.isfinite(v).any()]
    drawn = bool(series)
    if drawn:
        top = max(float(np.max(v)) for _, v in series)
        bins = np.linspace(0.0, top * 1.02 + 1e-3, 80)  # shared bins: both series on one axis
        for label, values in series:
            p50, p99 = np.percentile(values, [50, 99])
            ax.hist(values, bins=bins, histtype="step", lw=1.5, label=f"{label}: p50 {p50:.2f}, p99 {p99:.2f} ms")
    ax.set_title(f"{tag} latency"), ax.set_xlabel("ms"), ax.set_ylabel("steps")
    if drawn:
        ax.set_yscale("log"), ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no latency recorded", ha="center", va="center", transform=ax.transAxes)
    return False


# --------------------------------------------------------------------------------- page
def write_html(runs: Sequence[RunRecord], png: Path, out_html: str | Path) -> Path:
    """One page, nothing outside it: the picture inlined, the headline figures side by side,
    the events and the full summaries."""
    image = base64.b64encode(Path(png).read_bytes()).decode("ascii")
    head = "".join(f"<th>{html.escape(r.folder.name)}</th>" for r in runs)
    rows = []
    for key, label, scale, unit in HEADLINE:
        cells = [_cell(r.summary.get(key), scale) for r in runs]
        if any(c != "—" for c in cells):
            rows.append(f"<tr><td>{html.escape(label)}{' [' + unit + ']' if unit else ''}</td>"
                        + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
    details = "".join(
        f"<details><summary>{html.escape(r.folder.name)}: events ({len(r.events)}) and summary</summary>"
        f"<pre>{html.escape(chr(10).join(r.events) or '(no events)')}</pre>"
        f"<pre>{html.escape(json.dumps(r.summary, indent=2))}</pre></details>" for r in runs)
    warnings = [w for r in runs for w in r.summary.get("timing_warnings", [])]
    warn_html = "".join(f"<p class=warn>⚠ {html.escape(w)}</p>" for w in warnings)
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>run report: {html.escape(', '.join(r.folder.name for r in runs))}</title>
<style>
body {{ font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; color: #222; }}
table {{ border-collapse: collapse; margin: 1em 0; }}
td, th {{ border: 1px solid #ccc; padding: 0.25em 0.8em; text-align: right; }}
td:first-child {{ text-align: left; }}
img {{ max-width: 100%; border: 1px solid #ddd; }}
pre {{ background: #f6f6f6; padding: 0.6em; overflow-x: auto; }}
.warn {{ color: #a40; }}
</style></head><body>
<h1>Run report</h1>
<p>{html.escape(' | '.join(r.title for r in runs))}</p>
{warn_html}
<table><tr><th></th>{head}</tr>{''.join(rows)}</table>
<img alt="report panels" src="data:image/png;base64,{image}">
{details}
</body></html>
"""
    out = Path(out_html)
    out.write_text(page, encoding="utf-8")
    return out


def _cell(value: Any, scale: float | None) -> str:
    if value is None:
        return "—"
    if scale is None or isinstance(value, (str, bool)):
        return str(value)
    v = float(value) * scale
    return "—" if not math.isfinite(v) else f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"

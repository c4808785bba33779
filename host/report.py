"""Reports of runs: a picture (PNG) and a single self-contained HTML page; and of sweeps.

One column of panels: one run, or any number overlaid (a colour each), with the headline
figures side by side in the page. The rows: the path against the reference (the paper's
Fig. 3), the path drawn over a camera frame (camera runs), the position errors (Fig. 4), the
estimator's error, the wheel torques, the sliding variables (Fig. 5), the switching gains
K̂(t), and the latency histograms. ``draw_sweep`` draws ``host sweep``'s ``sweep.csv``: each
headline figure against the swept value, one line per value of the other keys.

It scales: the columns are read by numpy's C reader (:mod:`host.steps_table`), line plots are
decimated to a min/max envelope of a few thousand points (what 80 dpi can show: spikes kept),
histograms take every step.
"""

from __future__ import annotations

import base64
import csv
import html
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from host.steps_table import StepsError, read_step_table

log = logging.getLogger(__name__)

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
# the columns a report draws (the others are not read)
REPORT_COLUMNS = ("t_s", "x_m", "y_m", "x_est_m", "y_est_m", "x_true_m", "y_true_m", "x_ref_m", "y_ref_m",
                  "s_1", "s_2", "s_3", "k_hat_1", "k_hat_2", "k_hat_3", "tau_r_nm", "tau_l_nm", "tracking",
                  "moving", "latency_ms", "host_ms")
MAX_POINTS = 4000  # per line: a panel is ~500 px wide at 80 dpi, a min/max pair per pixel and then some
_STYLES = ("-", "--", ":")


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
    problems: list[str] = field(default_factory=list)  # truncated, header only, no summary

    def col(self, name: str) -> np.ndarray:
        """A column, or NaN where the log has none (an older log)."""
        v = self.steps.get(name)
        return v if v is not None else np.full(len(self.steps["t_s"]), math.nan)

    @property
    def has_truth(self) -> bool:
        return bool(np.isfinite(self.col("x_true_m")).any())

    @property
    def title(self) -> str:
        s = self.summary
        if not s:
            return self.folder.name
        return f"{s.get('controller')} on {s.get('scenario')} ({s.get('feedback', '')}) — {self.folder.name}"


def load_run(folder: str | Path) -> RunRecord:
    """One run folder. Raises :class:`host.steps_table.StepsError` (a ValueError) when its
    steps.csv is empty; a cut, header-only or summary-less log loads with its problems listed."""
    folder = Path(folder)
    path = folder / "steps.csv"
    if not path.is_file():
        raise FileNotFoundError(f"'{folder}' is not a run folder (no steps.csv): give the folder a run wrote")
    table = read_step_table(path, REPORT_COLUMNS)
    if "t_s" not in table.columns:
        raise StepsError(f"'{path}' has no t_s column: it is not a run's step log")
    rec = RunRecord(folder, table.columns, problems=list(table.problems))
    if table.rows == 0:
        rec.problems.append(f"'{path}' has its header and no steps (the run ended before its first step): "
                            "the panels are empty")
    try:
        rec.summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        rec.problems.append(f"'{folder}' has no summary.json (the run was killed, or is still going): "
                            "no headline figures for it")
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
def decimate(x: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_points`` of (x, y) that draw like all of them: the min and the max of y in
    each of ``max_points / 2`` buckets, in time order (a spike survives, NaN gaps stay gaps)."""
    n = len(y)
    if n <= max_points:
        return x, y
    buckets = max_points // 2
    size = -(-n // buckets)  # ceil
    pad = buckets * size - n
    filled = np.concatenate([y, np.full(pad, np.nan)]).reshape(buckets, size)
    finite = np.isfinite(filled)
    lo = np.argmin(np.where(finite, filled, np.inf), axis=1)
    hi = np.argmax(np.where(finite, filled, -np.inf), axis=1)
    base = np.arange(buckets) * size
    idx = np.sort(np.concatenate([base + lo, base + hi]))
    idx = np.unique(idx[idx < n])
    return x[idx], y[idx]


def _plot(ax, x: np.ndarray, y: np.ndarray, *args, **kwargs) -> None:  # noqa: ANN001
    ax.plot(*decimate(x, y), *args, **kwargs)


def _path_points(x: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """A path (y against x, no time axis) thinned by a stride: it is smooth at 80 dpi."""
    step = max(1, -(-len(x) // max_points))
    return x[::step], y[::step]


def draw_runs(runs: Sequence[RunRecord], out_png: str | Path) -> Path:
    """One column of panels: the run, or all runs overlaid (a colour each)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [_path, _errors, _estimator_error, _torques, _sliding, _gains, _latency]
    if any(r.frame is not None for r in runs):
        panels.insert(1, _camera_path)
    width = 6.5 if len(runs) == 1 else 8.0
    fig, axes = plt.subplots(len(panels), 1, figsize=(width, 3.6 * len(panels)), squeeze=False)
    single = runs[0] if len(runs) == 1 else None
    for row, panel in enumerate(panels):
        ax = axes[row, 0]
        time_axis = panel(ax, runs, f"({'abcdefghij'[row]})")
        if time_axis and single is not None and len(single.steps["t_s"]):
            held = single.col("moving") == 0
            if held.any():  # grey where the motors were held (tracking or link lost)
                t, h = decimate(single.steps["t_s"], held.astype(float))
                ax.fill_between(t, 0, 1, where=h > 0, transform=ax.get_xaxis_transform(),
                                color="0.88", lw=0, zorder=0)
    heading = single.title if single is not None else f"{len(runs)} runs: " + ", ".join(r.folder.name for r in runs)
    axes[0, 0].set_title(f"{heading}\n{axes[0, 0].get_title()}", fontsize=10)
    _fixed_layout(fig, len(panels))
    out = Path(out_png)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def _fixed_layout(fig, rows: int, panel_in: float = 3.6) -> None:  # noqa: ANN001
    """Margins in inches, set once, and the titles at a fixed height: tight_layout and the
    automatic title placement measure every tick label first, which took two thirds of a long
    run's report (the panels' labels are alike, so fixed room fits them)."""
    for ax in fig.axes:
        ax.set_title(ax.get_title(), y=1.0, fontsize=ax.title.get_fontsize())
    height = rows * panel_in
    fig.subplots_adjust(left=0.85 / fig.get_figwidth(), right=1 - 0.15 / fig.get_figwidth(),
                        bottom=0.55 / height, top=1 - 0.55 / height, hspace=0.95 / (panel_in - 0.95))


def _log_scale(ax, scale: str, **kwargs) -> None:  # noqa: ANN001
    """A log axis with plain-text labels and no minor ticks: the default 10^k labels go
    through mathtext's parser, and minor ticks are hundreds of artists (a third of drawing)."""
    from matplotlib.ticker import FuncFormatter, NullLocator

    ax.set_yscale(scale, **kwargs)
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.yaxis.set_minor_locator(NullLocator())


def _colour(runs: Sequence[RunRecord], i: int, component: int = 0) -> str:
    """One run: a colour per component (as the paper's figures); several: a colour per run."""
    return f"C{component}" if len(runs) == 1 else f"C{i % 10}"


def _label(runs: Sequence[RunRecord], run: RunRecord, what: str) -> str:
    return what if len(runs) == 1 else f"{run.folder.name}: {what}"


def _robot_xy(run: RunRecord) -> tuple[np.ndarray, np.ndarray, str]:
    if run.has_truth:
        return run.col("x_true_m"), run.col("y_true_m"), "robot (true)"
    return run.col("x_est_m"), run.col("y_est_m"), "robot (estimate)"


def _path(ax, runs: Sequence[RunRecord], tag: str) -> bool:  # noqa: ANN001
    for i, run in enumerate(runs):
        x, y, label = _robot_xy(run)
        ax.plot(*_path_points(run.col("x_ref_m"), run.col("y_ref_m")), "k--", lw=1,
                label="reference" if i == 0 else None)
        ax.plot(*_path_points(x, y), color=_colour(runs, i), lw=1.2, label=_label(runs, run, label))
        ax.plot(x[:1], y[:1], "o", color=_colour(runs, i))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{tag} path"), ax.set_xlabel("x [m]"), ax.set_ylabel("y [m]")
    ax.legend(loc="upper right", fontsize=8)
    return False


def _camera_path(ax, runs: Sequence[RunRecord], tag: str) -> bool:  # noqa: ANN001
    ax.set_title(f"{tag} path over the camera frame")
    ax.set_xticks([]), ax.set_yticks([])
    base = next(r for r in runs if r.frame is not None)  # the first camera run's frame and camera
    ax.imshow(base.frame[:, :, ::-1])
    for i, run in enumerate(runs):
        x, y, label = _robot_xy(run)
        lines = [(x, y, {"color": "C1" if len(runs) == 1 else _colour(runs, i)}, _label(runs, run, label))]
        if i == 0:
            lines.insert(0, (run.col("x_ref_m"), run.col("y_ref_m"), {"color": "w", "ls": "--"}, "reference"))
        for xs, ys, style, name in lines:
            ok = np.isfinite(xs) & np.isfinite(ys)
            if ok.any():
                xs, ys = _path_points(xs[ok], ys[ok])
                uv = base.camera.floor_to_pixel(np.column_stack([xs, ys, np.full(len(xs), base.marker_height_m)]))
                ax.plot(uv[:, 0], uv[:, 1], lw=1.2, label=name, **style)
    h, w = base.frame.shape[:2]
    ax.set_xlim(0, w), ax.set_ylim(h, 0)
    ax.legend(loc="upper right", fontsize=8)
    return False


def _errors(ax, runs: Sequence[RunRecord], tag: str) -> bool:  # noqa: ANN001
    for i, run in enumerate(runs):
        t = run.steps["t_s"]
        x, y, _ = _robot_xy(run)
        if len(runs) == 1:
            _plot(ax, t, run.col("x_ref_m") - x, label="e_x")
            _plot(ax, t, run.col("y_ref_m") - y, label="e_y")
        else:
            _plot(ax, t, np.hypot(run.col("x_ref_m") - x, run.col("y_ref_m") - y), color=_colour(runs, i),
                  lw=0.9, label=_label(runs, run, "|e|"))
    what = "position errors" if len(runs) == 1 else "position error |e|"
    ax.set_title(f"{tag} {what}{' (grey: motion held)' if len(runs) == 1 else ''}"), ax.set_ylabel("m")
    _log_scale(ax, "symlog", linthresh=1e-3), ax.legend(fontsize=8)
    return True


def _estimator_error(ax, runs: Sequence[RunRecord], tag: str) -> bool:  # noqa: ANN001
    truth = all(r.has_truth for r in runs)
    for i, run in enumerate(runs):
        t = run.steps["t_s"]
        if run.has_truth:
            ok = run.col("tracking") > 0
            d = np.hypot(run.col("x_est_m") - run.col("x_true_m"), run.col("y_est_m") - run.col("y_true_m"))
            _plot(ax, t[ok], 1e3 * d[ok], color=_colour(runs, i), lw=0.8,
                  label=_label(runs, run, "estimate − truth (position)"))
        else:
            d = np.hypot(run.col("x_est_m") - run.col("x_m"), run.col("y_est_m") - run.col("y_m"))
            _plot(ax, t, 1e3 * d, color=_colour(runs, i), lw=0.8,
                  label=_label(runs, run, "estimate − newest measurement"))
    ax.set_title(f"{tag} estimator error against the truth" if truth
                 else f"{tag} estimator against the camera (no truth on the bench)")
    ax.set_ylabel("mm"), _log_scale(ax, "symlog", linthresh=0.1), ax.legend(fontsize=8)
    return True


def _torques(ax, runs: Sequence[RunRecord], tag: str) -> bool:  # noqa: ANN001
    for i, run in enumerate(runs):
        for k, (column, name) in enumerate((("tau_r_nm", "τ_r"), ("tau_l_nm", "τ_l"))):
            _plot(ax, run.steps["t_s"], run.col(column), color=_colour(runs, i, k),
                  ls="-" if len(runs) == 1 else _STYLES[k], lw=0.6, label=_label(runs, run, name))
    ax.set_title(f"{tag} wheel torques (applied)"), ax.set_ylabel("N·m"), ax.legend(fontsize=8)
    return True


def _sliding(ax, runs: Sequence[RunRecord], tag: str) -> bool:  # noqa: ANN001
    _plot_triple(ax, runs, "s", "s_")
    ax.set_title(f"{tag} sliding variables (Fig. 5)"), _log_scale(ax, "symlog", linthresh=1e-2)
    return True


def _gains(ax, runs: Sequence[RunRecord], tag: str) -> bool:  # noqa: ANN001
    _plot_triple(ax, runs, "k_hat", "K̂_")
    ax.set_title(f"{tag} switching gains K̂(t)"), ax.set_xlabel("t [s]")
    return True


def _plot_triple(ax, runs: Sequence[RunRecord], column: str, label: str) -> None:  # noqa: ANN001
    drawn = False
    for i, run in enumerate(runs):
        for k in (1, 2, 3):
            values = run.col(f"{column}_{k}")
            if np.isfinite(values).any():
                _plot(ax, run.steps["t_s"], values, color=_colour(runs, i, k - 1),
                      ls="-" if len(runs) == 1 else _STYLES[k - 1], lw=0.7, label=_label(runs, run, f"{label}{k}"))
                drawn = True
    if drawn:
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "this controller has none" if len(runs) == 1 else "these controllers have none",
                ha="center", va="center", transform=ax.transAxes)


def _latency(ax, runs: Sequence[RunRecord], tag: str) -> bool:  # noqa: ANN001
    sources = (("latency_ms", "capture → command"), ("host_ms", "host: frame in → command out"))
    series = []
    for i, run in enumerate(runs):
        for k, (column, name) in enumerate(sources):
            v = run.col(column)
            v = v[np.isfinite(v)]
            if len(v):
                series.append((_label(runs, run, name), v, _colour(runs, i, k), "-" if len(runs) == 1 else _STYLES[k]))
    drawn = bool(series)
    if drawn:
        top = max(float(np.max(v)) for _, v, _, _ in series)
        bins = np.linspace(0.0, top * 1.02 + 1e-3, 80)  # shared bins: every series on one axis
        for label, values, colour, style in series:
            p50, p99 = np.percentile(values, [50, 99])
            counts, _ = np.histogram(values, bins)  # every step counted (no decimation here)
            ax.stairs(counts, bins, color=colour, ls=style, lw=1.5, label=f"{label}: p50 {p50:.2f}, p99 {p99:.2f} ms")
    ax.set_title(f"{tag} latency"), ax.set_xlabel("ms"), ax.set_ylabel("steps")
    if drawn:
        _log_scale(ax, "log"), ax.legend(fontsize=8)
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
    warnings = [w for r in runs for w in r.problems + list(r.summary.get("timing_warnings", []))]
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


# -------------------------------------------------------------------------------- sweep
SWEEP_FILE = "sweep.csv"
# what a sweep's panels show, when sweep.csv has them
SWEEP_METRICS = ("rms_steady_m", "max_steady_m", "settling_time_s", "chattering_steady_nm_per_s",
                 "rms_position_error_m", "max_position_error_m", "chattering_nm_per_s", "k_hat_max",
                 "saturated_fraction", "estimator_rms_m", "latency_ms_p99")
SWEEP_LABELS = {"rms_steady_m": ("RMS error, steady", 1e3, "mm"), "max_steady_m": ("max error, steady", 1e3, "mm"),
                "settling_time_s": ("settling time", 1.0, "s"),
                "chattering_steady_nm_per_s": ("chattering, steady", 1.0, "N·m/s")}


@dataclass
class Sweep:
    """``host sweep``'s DIR/sweep.csv: one row per run — a column per override key (its dotted
    path, the value as given), ``seed``, every summary key, ``error`` (empty: completed)."""

    folder: Path
    keys: list[str]  # the override keys, in their column order
    rows: list[dict[str, str]]

    def failed(self, row: dict[str, str]) -> bool:
        return bool((row.get("error") or "").strip())

    @property
    def group_keys(self) -> list[str]:
        """What tells the lines apart: the other override keys, and the run's own choices that
        vary (``host sweep --controller a,b`` puts the controller among the summary keys)."""
        varying = [k for k in ("controller", "scenario", "feedback")
                   if k not in self.keys and len({r.get(k, "") for r in self.rows}) > 1]
        return self.keys[1:] + varying


def load_sweep(folder: str | Path) -> Sweep:
    folder = Path(folder)
    path = folder / SWEEP_FILE
    if not path.is_file():
        raise FileNotFoundError(f"'{folder}' holds no {SWEEP_FILE}: give the folder 'host sweep' wrote")
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        header = list(reader.fieldnames or [])
        rows = [r for r in reader]
    if not header:
        raise StepsError(f"'{path}' is empty: the sweep was killed before its first row (nothing to report)")
    if "seed" in header:
        keys = header[: header.index("seed")]
    else:
        keys = [h for h in header if "." in h]
    if not keys:
        raise StepsError(f"'{path}' names no swept key (the columns before 'seed'): is it host sweep's output?")
    if not rows:
        log.warning("'%s' has its header and no rows: the panels are empty", path)
    return Sweep(folder, keys, rows)


def _number(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else math.nan
    except ValueError:
        return math.nan


def _sweep_axis(values: list[str]) -> tuple[dict[str, float], list[str] | None]:
    """Position of each distinct value on the x axis; tick labels when they are not numbers."""
    distinct = list(dict.fromkeys(values))
    if all(math.isfinite(_number(v)) for v in distinct):
        return {v: _number(v) for v in distinct}, None
    return {v: float(i) for i, v in enumerate(distinct)}, distinct


def draw_sweep(sweep: Sweep, out_png: str | Path) -> Path:
    """A panel per headline figure, against the first swept key; a line per value of the other
    keys (medians over seeds, every seed a dot); failed runs as red crosses on the axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_key, group_keys = sweep.keys[0], sweep.group_keys
    ok = [r for r in sweep.rows if not sweep.failed(r)]
    metrics = [m for m in SWEEP_METRICS if any(math.isfinite(_number(r.get(m))) for r in ok)] or ["rms_position_error_m"]
    positions, ticks = _sweep_axis([r.get(x_key, "") for r in sweep.rows])
    groups = list(dict.fromkeys(tuple(r.get(k, "") for k in group_keys) for r in sweep.rows))
    fig, axes = plt.subplots(len(metrics), 1, figsize=(7.5, 3.0 * len(metrics)), squeeze=False)
    units = {**{key: (label, scale, unit) for key, label, scale, unit in HEADLINE}, **SWEEP_LABELS}
    for row, metric in enumerate(metrics):
        ax = axes[row, 0]
        label, scale, unit = units.get(metric, (metric, 1.0, ""))
        scale = scale or 1.0
        for g, group in enumerate(groups):
            mine = [r for r in ok if tuple(r.get(k, "") for k in group_keys) == group]
            xs = np.array([positions[r.get(x_key, "")] for r in mine])
            ys = np.array([_number(r.get(metric)) * scale for r in mine])
            name = ", ".join(f"{k}={v}" for k, v in zip(group_keys, group)) or None
            ax.plot(xs, ys, ".", color=f"C{g % 10}", alpha=0.5)
            med_x = sorted(set(xs.tolist()))
            med_y = [float(np.nanmedian(ys[xs == x])) if np.isfinite(ys[xs == x]).any() else math.nan for x in med_x]
            ax.plot(med_x, med_y, "-o", color=f"C{g % 10}", ms=4, lw=1.2, label=name)
        failed = [positions[r.get(x_key, "")] for r in sweep.rows if sweep.failed(r)]
        if failed:
            ax.plot(failed, np.zeros(len(failed)), "x", color="red", ms=8, mew=2, clip_on=False,
                    transform=ax.get_xaxis_transform(), label=f"failed ({len(failed)})")
        ax.set_ylabel(f"{label}{f' [{unit}]' if unit else ''}", fontsize=9)
        if ticks is not None:
            ax.set_xticks(range(len(ticks)), ticks, rotation=20, fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel(x_key)
    axes[0, 0].set_title(f"sweep {sweep.folder.name}: {len(sweep.rows)} runs over {', '.join(sweep.keys + group_keys[len(sweep.keys) - 1:])}"
                         + (f" ({sum(sweep.failed(r) for r in sweep.rows)} failed)" if len(ok) < len(sweep.rows) else ""),
                         fontsize=10)
    _fixed_layout(fig, len(metrics), 3.0)
    out = Path(out_png)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def write_sweep_html(sweep: Sweep, png: Path, out_html: str | Path) -> Path:
    """The picture inlined and every row: swept values, seed, headline figures, stop, error
    (the best of each figure in bold)."""
    image = base64.b64encode(Path(png).read_bytes()).decode("ascii")
    units = {**{key: (label, scale, unit) for key, label, scale, unit in HEADLINE}, **SWEEP_LABELS}
    figures = [m for m in SWEEP_METRICS if any(math.isfinite(_number(r.get(m))) for r in sweep.rows)]
    best = {m: np.nanmin([_number(r.get(m)) for r in sweep.rows if not sweep.failed(r)] or [math.nan])
            for m in figures}
    shown = sweep.keys + [k for k in sweep.group_keys if k not in sweep.keys]
    head = "".join(f"<th>{html.escape(k)}</th>" for k in shown) + "<th>seed</th>" + "".join(
        f"<th>{html.escape(units.get(m, (m,))[0])}{' [' + units[m][2] + ']' if m in units and units[m][2] else ''}</th>"
        for m in figures) + "<th>stop</th><th>error</th>"
    body = []
    for r in sweep.rows:
        cells = [html.escape(r.get(k, "")) for k in shown] + [html.escape(r.get("seed", ""))]
        for m in figures:
            v = _number(r.get(m))
            text = html.escape(_cell(v, units.get(m, (m, 1.0))[1] or 1.0)) if math.isfinite(v) else "—"
            cells.append(f"<b>{text}</b>" if math.isfinite(v) and v == best[m] else text)
        cells += [html.escape(r.get("stop_reason", "")), html.escape(r.get("error", ""))]
        cls = " class=failed" if sweep.failed(r) else ""
        body.append(f"<tr{cls}>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>sweep report: {html.escape(sweep.folder.name)}</title>
<style>
body {{ font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; color: #222; }}
table {{ border-collapse: collapse; margin: 1em 0; }}
td, th {{ border: 1px solid #ccc; padding: 0.25em 0.8em; text-align: right; }}
tr.failed td {{ color: #a40; }}
img {{ max-width: 100%; border: 1px solid #ddd; }}
</style></head><body>
<h1>Sweep report</h1>
<p>{html.escape(str(sweep.folder))}: {len(sweep.rows)} runs over {html.escape(', '.join(sweep.keys))}</p>
<img alt="sweep panels" src="data:image/png;base64,{image}">
<table><tr>{head}</tr>{''.join(body)}</table>
</body></html>
"""
    out = Path(out_html)
    out.write_text(page, encoding="utf-8")
    return out

"""Run metrics (the keys of ``summary.json``), from the step columns of a run.

Errors use ground truth when the run has it (the sim), else the estimate. All rates
are per second of run time after ``settle_s`` (the transient is excluded), except
``control_energy`` (∫τᵀτ dt over the whole run) and ``k_hat_max`` (whole run).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from host.model import wrap_angle


def summarise(cols: Mapping[str, np.ndarray], settle_s: float) -> dict[str, float]:
    t = cols["t_s"]
    if len(t) < 3:
        return {"steps": int(len(t))}
    have_truth = not np.all(np.isnan(cols["x_true_m"]))
    x = cols["x_true_m"] if have_truth else cols["x_est_m"]
    y = cols["y_true_m"] if have_truth else cols["y_est_m"]
    th = cols["theta_true_rad"] if have_truth else cols["theta_est_rad"]
    pos_err = np.hypot(cols["x_ref_m"] - x, cols["y_ref_m"] - y)
    head_err = np.abs(wrap_angle(cols["theta_ref_rad"] - th))
    after = t >= settle_s
    if after.sum() < 3:
        after = np.ones_like(t, dtype=bool)
    span = float(t[after][-1] - t[after][0]) or 1.0
    tau = np.stack([cols["tau_r_nm"], cols["tau_l_nm"]], axis=1)
    duty = np.stack([cols["duty_r"], cols["duty_l"]], axis=1)
    d_tau = np.diff(tau[after], axis=0)
    reversals = np.sum(np.diff(np.sign(d_tau), axis=0) != 0) if len(d_tau) > 1 else 0
    dt = np.diff(t, prepend=t[0])
    k_hat = np.stack([cols["k_hat_1"], cols["k_hat_2"], cols["k_hat_3"]], axis=1)
    k_hat = np.nan_to_num(k_hat, nan=0.0)
    summary = {
        "steps": int(len(t)),
        "settle_s": float(settle_s),
        "rms_position_error_m": float(np.sqrt(np.mean(pos_err[after] ** 2))),
        "max_position_error_m": float(np.max(pos_err[after])),
        "rms_heading_error_rad": float(np.sqrt(np.mean(head_err[after] ** 2))),
        "iae_position_m_s": float(np.sum(pos_err[after] * dt[after])),
        "chattering_nm_per_s": float(np.sum(np.abs(d_tau)) / span),
        "chattering_duty_per_s": float(np.sum(np.abs(np.diff(duty[after], axis=0))) / span),
        "sign_changes_per_s": float(reversals / span),
        "control_energy": float(np.sum(np.sum(tau**2, axis=1) * dt)),
        "k_hat_max": float(np.max(k_hat)),
        "k_hat_max_after_settle": float(np.max(k_hat[after])),
        "k_hat_mean_after_settle": float(np.mean(k_hat[after][:, :2])),
        "saturated_fraction": float(np.mean(cols["saturated"] > 0)),
        "ground_truth": bool(have_truth),
    }
    if have_truth:
        # the estimator against ground truth, wherever it claimed a valid pose
        ok = cols["tracking"] > 0
        if ok.sum() > 2:
            d_pos = np.hypot(cols["x_est_m"] - cols["x_true_m"], cols["y_est_m"] - cols["y_true_m"])[ok]
            d_th = wrap_angle(cols["theta_est_rad"] - cols["theta_true_rad"])[ok]
            summary["estimator_rms_m"] = float(np.sqrt(np.mean(d_pos**2)))
            summary["estimator_rms_rad"] = float(np.sqrt(np.mean(d_th**2)))
    return summary


def timing_summary(cols: Mapping[str, np.ndarray], host_ms: list[float], tick_times_s: list[float],
                   period_s: float) -> dict[str, float]:
    """Latency and timing: capture→command on the loop clock, host processing on the wall clock."""
    out: dict[str, float] = {}
    lat = cols["latency_ms"][~np.isnan(cols["latency_ms"])] if len(cols["latency_ms"]) else np.array([])
    if len(lat):
        out["latency_ms_p50"] = float(np.percentile(lat, 50))
        out["latency_ms_p99"] = float(np.percentile(lat, 99))
    if host_ms:
        h = np.asarray(host_ms)
        out["host_ms_p50"] = float(np.percentile(h, 50))
        out["host_ms_p99"] = float(np.percentile(h, 99))
        out["deadlines_missed"] = int(np.sum(h > period_s * 1e3))
    if len(tick_times_s) > 2:
        dt = np.diff(np.asarray(tick_times_s))
        out["period_jitter_ms"] = float(np.std(dt) * 1e3)
        out["period_ms_max"] = float(np.max(dt) * 1e3)
    return out


def timing_warnings(summary: Mapping[str, object], period_s: float) -> list[str]:
    """What a user should hear about timing after a run (docs/bench.md, 'What the warnings mean')."""
    out = []
    frames = int(summary.get("frames", 0) or 0)
    dropped = int(summary.get("frames_dropped", 0) or 0)
    if frames and dropped > 0.05 * (frames + dropped):
        out.append(f"{dropped} of {frames + dropped} camera frames were dropped (> 5 %): "
                   "lower the resolution or the host's load")
    steps = int(summary.get("steps", 0) or 0)
    missed = int(summary.get("deadlines_missed", 0) or 0)
    if steps and missed > 0.01 * steps:
        out.append(f"{missed} of {steps} control steps took longer than the {period_s * 1e3:.0f} ms period "
                   f"(host p99 {summary.get('host_ms_p99', float('nan')):.1f} ms)")
    duration = float(summary.get("duration_s", 0.0) or 0.0)
    if frames and duration > 0:
        fps = frames / duration
        if fps < 0.8 / period_s:
            out.append(f"the camera delivered {fps:.1f} frames/s, the controller was tuned for {1 / period_s:.0f}")
    return out

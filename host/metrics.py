"""Run metrics (the keys of ``summary.json``): one streaming accumulator, fed a step at a time.

:class:`RunMetrics` keeps fixed memory (running sums, maxima, and the same sums since the
last exceedance of the settling band), so a run of any length costs the same few floats.
The offline :func:`summarise` is that accumulator fed from a run's step columns: the loop
and a re-read log give the same numbers by construction.

Errors use ground truth when the run has it (the sim), else the estimate.

Two ways of leaving the start-up out (docs/controller.md, "Metrics"):

* **settle_s** (the scenario's fixed time): ``rms_position_error_m``, ``max_position_error_m``,
  ``rms_heading_error_rad``, ``iae_position_m_s``, ``chattering_nm_per_s``,
  ``chattering_duty_per_s``, ``sign_changes_per_s``, ``k_hat_*_after_settle`` are taken after it
  (all of the run when fewer than 3 steps follow it).
* **the settling band** (``settling_band_m``, the scenario's): ``settling_time_s`` is the time
  of the last step whose position error exceeds the band (the first time after which the error
  stays within it; the first step's time when it never leaves the band). The ``*_transient``
  keys cover the run up to it, the ``*_steady`` keys the run after it. A run that ends outside
  the band has ``settled`` false and its steady keys are None (JSON null, an empty CSV cell).

Whole run: ``control_energy`` (∫τᵀτ dt), ``k_hat_max``, ``saturated_fraction``.
Chattering is the total variation of the applied wheel torques per second of the window.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from host.model import wrap_angle

DEFAULT_SETTLING_BAND_M = 0.01

_TWO_PI = 2.0 * math.pi


class _Window:
    """Sums over a stretch of the run: plain floats, updated in place.

    A window opens at a time (``t_first``); each step added after that contributes its
    interval from the previous step (Δτ, Δduty) as well as its sample."""

    __slots__ = ("n", "n_pos", "intervals", "t_first", "t_last", "sq_pos", "max_pos", "sq_head", "iae",
                 "tv_tau", "tv_duty", "reversals", "k_max", "k_sum", "n_k", "n_sat")

    def __init__(self) -> None:
        self.reset(math.nan)

    def reset(self, t_open_s: float) -> None:
        self.n = 0  # samples
        self.n_pos = 0  # samples with a position (not NaN)
        self.intervals = 0  # step-to-step intervals inside the window
        self.t_first = t_open_s  # NaN: opens at its first sample
        self.t_last = t_open_s
        self.sq_pos = 0.0
        self.max_pos = 0.0
        self.sq_head = 0.0
        self.iae = 0.0
        self.tv_tau = 0.0  # Σ |Δτ_r| + |Δτ_l|
        self.tv_duty = 0.0
        self.reversals = 0  # Δτ changing sign, per wheel
        self.k_max = 0.0
        self.k_sum = 0.0  # K̂ of the two output axes
        self.n_k = 0
        self.n_sat = 0

    def add(self, t_s: float, pos: float, head: float, dt: float, d_tau: float, d_duty: float, reversals: int,
            k_max: float, k_sum: float, n_k: int, sat: int) -> None:
        if self.t_first != self.t_first:
            self.t_first = t_s
        elif dt > 0:
            self.intervals += 1
            self.tv_tau += d_tau
            self.tv_duty += d_duty
            if self.intervals >= 2:
                self.reversals += reversals
        self.n += 1
        self.t_last = t_s
        if pos == pos:
            self.n_pos += 1
            self.sq_pos += pos * pos
            self.iae += pos * dt
            if pos > self.max_pos:
                self.max_pos = pos
        self.sq_head += head * head
        if k_max > self.k_max:
            self.k_max = k_max
        self.k_sum += k_sum
        self.n_k += n_k
        self.n_sat += sat

    def span_s(self) -> float:
        span = self.t_last - self.t_first
        return span if span > 0 else 1.0

    def rms_pos(self) -> float:
        return math.sqrt(self.sq_pos / self.n_pos) if self.n_pos else math.nan


def _sign(v: float) -> int:
    return 1 if v > 0 else (-1 if v < 0 else 0)


class RunMetrics:
    """The summary of a run, one step at a time (fixed memory, plain floats).

    ``add`` takes the step's time, the reference, the pose the errors use (truth in the sim,
    else the estimate), the applied torques and duties, K̂ (NaN when the controller has none),
    and the saturation flag; ``add_estimate`` (optional) the estimate against the truth.
    """

    def __init__(self, settle_s: float, settling_band_m: float = DEFAULT_SETTLING_BAND_M,
                 ground_truth: bool = False) -> None:
        if settling_band_m <= 0:
            raise ValueError("settling_band_m must be positive")
        self.settle_s = float(settle_s)
        self.band_m = float(settling_band_m)
        self.ground_truth = bool(ground_truth)
        self.whole = _Window()  # every step
        self.after = _Window()  # steps at t ≥ settle_s
        self.steady = _Window()  # steps after the last band exceedance
        self._exceeded_at = math.nan  # time of the last step outside the band
        self._n_exceeded = 0  # steps up to and including it
        self._n_pos_exceeded = 0
        self._t_first = math.nan
        # the previous step: t, τ_r, τ_l, duty_r, duty_l, sgn Δτ_r, sgn Δτ_l
        self._prev: tuple[float, float, float, float, float, int, int] | None = None
        self._energy = 0.0
        self._est_n = 0
        self._est_sq_pos = 0.0
        self._est_sq_head = 0.0

    # ----------------------------------------------------------------- feed
    def add(self, t_s: float, x_ref_m: float, y_ref_m: float, theta_ref_rad: float, x_m: float, y_m: float,
            theta_rad: float, tau_r_nm: float, tau_l_nm: float, duty_r: float, duty_l: float,
            k_hat: Sequence[float], saturated: bool) -> None:
        pos = math.hypot(x_ref_m - x_m, y_ref_m - y_m)  # NaN when there is no pose
        head = abs(math.remainder(theta_ref_rad - theta_rad, _TWO_PI)) if theta_rad == theta_rad else 0.0
        prev = self._prev
        if prev is None:
            self._t_first = t_s
            dt = d_tau = d_duty = 0.0
            sr = sl = 0
            reversals = 0
        else:
            dt = t_s - prev[0]
            a, b = tau_r_nm - prev[1], tau_l_nm - prev[2]
            d_tau = abs(a) + abs(b)
            d_duty = abs(duty_r - prev[3]) + abs(duty_l - prev[4])
            sr, sl = _sign(a), _sign(b)
            reversals = (sr != prev[5]) + (sl != prev[6])
        self._energy += (tau_r_nm * tau_r_nm + tau_l_nm * tau_l_nm) * dt
        k_max, k_sum, n_k = 0.0, 0.0, 0
        if len(k_hat) == 3:  # what the loop gives, every step: unrolled (the same arithmetic)
            ka, kb, kc = k_hat
            if ka == ka:
                k_max, k_sum, n_k = (ka if ka > 0.0 else 0.0), k_sum + ka, 1
            if kb == kb:
                if kb > k_max:
                    k_max = kb
                k_sum += kb
                n_k += 1
            if kc == kc and kc > k_max:
                k_max = kc
        else:
            for i, k in enumerate(k_hat):
                if k == k:
                    if k > k_max:
                        k_max = k
                    if i < 2:
                        k_sum += k
                        n_k += 1
        sat = 1 if saturated else 0
        args = (t_s, pos, head, dt, d_tau, d_duty, reversals, k_max, k_sum, n_k, sat)
        self.whole.add(*args)
        if t_s >= self.settle_s:
            self.after.add(*args)
        if pos <= self.band_m:  # (False for NaN: no pose is outside the band)
            self.steady.add(*args)
        else:
            self._exceeded_at = t_s
            self._n_exceeded = self.whole.n
            self._n_pos_exceeded = self.whole.n_pos
            self.steady.reset(t_s)  # the steady window opens here: the next interval is in it
        self._prev = (t_s, tau_r_nm, tau_l_nm, duty_r, duty_l, sr, sl)

    def add_estimate(self, x_est_m: float, y_est_m: float, theta_est_rad: float, x_true_m: float,
                     y_true_m: float, theta_true_rad: float) -> None:
        """The estimator against ground truth, at a step where it claimed a valid pose."""
        d = math.hypot(x_est_m - x_true_m, y_est_m - y_true_m)
        if d != d:
            return
        self._est_n += 1
        self._est_sq_pos += d * d
        h = math.remainder(theta_est_rad - theta_true_rad, _TWO_PI)
        self._est_sq_head += h * h

    # -------------------------------------------------------------- results
    def summary(self) -> dict[str, object]:
        whole = self.whole
        if whole.n < 3:
            return {"steps": int(whole.n)}
        after = self.after if self.after.n >= 3 else whole
        steady = self.steady
        settled = steady.n > 0
        never_left = self._exceeded_at != self._exceeded_at
        settling_time = self._t_first if never_left else self._exceeded_at
        out: dict[str, object] = {
            "steps": int(whole.n),
            "settle_s": self.settle_s,
            "rms_position_error_m": after.rms_pos(),
            "max_position_error_m": after.max_pos,
            "rms_heading_error_rad": math.sqrt(after.sq_head / after.n),
            "iae_position_m_s": after.iae,
            "chattering_nm_per_s": after.tv_tau / after.span_s(),
            "chattering_duty_per_s": after.tv_duty / after.span_s(),
            "sign_changes_per_s": after.reversals / after.span_s(),
            "control_energy": self._energy,
            "k_hat_max": whole.k_max,
            "k_hat_max_after_settle": after.k_max,
            "k_hat_mean_after_settle": after.k_sum / after.n_k if after.n_k else 0.0,
            "saturated_fraction": whole.n_sat / whole.n,
            "ground_truth": self.ground_truth,
            "settling_band_m": self.band_m,
            "settled": settled,
            "settling_time_s": settling_time,
        }
        # the transient: every step up to the last exceedance (the whole run's sums minus the steady ones)
        if never_left:
            out["rms_transient_m"] = 0.0
            out["chattering_transient_nm_per_s"] = 0.0
        else:
            n_pos = self._n_pos_exceeded
            sq = whole.sq_pos - steady.sq_pos
            tv = whole.tv_tau - steady.tv_tau
            span = settling_time - self._t_first
            out["rms_transient_m"] = math.sqrt(max(sq, 0.0) / n_pos) if n_pos else None
            out["chattering_transient_nm_per_s"] = tv / span if span > 0 else 0.0
        steady_keys = ("steady_s", "rms_steady_m", "max_steady_m", "rms_heading_steady_rad",
                       "chattering_steady_nm_per_s", "chattering_duty_steady_per_s", "sign_changes_steady_per_s",
                       "k_hat_max_steady", "k_hat_mean_steady", "saturated_steady_fraction")
        if settled:
            span = steady.span_s()
            values = (steady.t_last - steady.t_first, steady.rms_pos(), steady.max_pos,
                      math.sqrt(steady.sq_head / steady.n), steady.tv_tau / span, steady.tv_duty / span,
                      steady.reversals / span, steady.k_max, steady.k_sum / steady.n_k if steady.n_k else 0.0,
                      steady.n_sat / steady.n)
            out.update(zip(steady_keys, values))
        else:
            out.update((key, None) for key in steady_keys)
        if self._est_n > 2:
            out["estimator_rms_m"] = math.sqrt(self._est_sq_pos / self._est_n)
            out["estimator_rms_rad"] = math.sqrt(self._est_sq_head / self._est_n)
        return out


def summarise(cols: Mapping[str, np.ndarray], settle_s: float,
              settling_band_m: float = DEFAULT_SETTLING_BAND_M) -> dict[str, object]:
    """The summary of a run's step columns (``host.runlog.STEP_COLUMNS``): :class:`RunMetrics` fed row by row."""
    t = np.asarray(cols["t_s"], float)
    have_truth = bool(len(t)) and not np.all(np.isnan(cols["x_true_m"]))
    m = RunMetrics(settle_s, settling_band_m, have_truth)
    src = "true" if have_truth else "est"
    x, y, th = (np.asarray(cols[f"{a}_{src}_{u}"], float).tolist()
                for a, u in (("x", "m"), ("y", "m"), ("theta", "rad")))
    k1, k2, k3 = (np.asarray(cols[f"k_hat_{i}"], float).tolist() for i in (1, 2, 3))
    cols_list = [np.asarray(cols[k], float).tolist() for k in
                 ("x_ref_m", "y_ref_m", "theta_ref_rad", "tau_r_nm", "tau_l_nm", "duty_r", "duty_l", "saturated")]
    xr, yr, thr, tr, tl, dr, dl, sat = cols_list
    for i, ti in enumerate(t.tolist()):
        m.add(ti, xr[i], yr[i], thr[i], x[i], y[i], th[i], tr[i], tl[i], dr[i], dl[i], (k1[i], k2[i], k3[i]),
              sat[i] > 0)
    if have_truth:
        ok = np.asarray(cols["tracking"], float) > 0
        xe, ye, the = (np.asarray(cols[k], float)[ok].tolist() for k in ("x_est_m", "y_est_m", "theta_est_rad"))
        xt, yt, tht = (np.asarray(cols[k], float)[ok].tolist() for k in ("x_true_m", "y_true_m", "theta_true_rad"))
        for i in range(len(xe)):
            m.add_estimate(xe[i], ye[i], the[i], xt[i], yt[i], tht[i])
    return m.summary()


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

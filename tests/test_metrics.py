"""host.metrics on hand-made signals whose summary is known in closed form."""

import math

import numpy as np
import pytest

from host.metrics import RunMetrics, summarise
from host.runlog import STEP_COLUMNS

DT = 0.01


def _cols(t, e_x, tau_r=None, k_hat=None, saturated=None, truth=True):
    """Step columns of a run whose reference sits at the origin and whose robot is at (−e_x, 0)."""
    n = len(t)
    cols = {name: np.full(n, np.nan) for name in STEP_COLUMNS}
    cols["t_s"] = np.asarray(t, float)
    for k in ("x_ref_m", "y_ref_m", "theta_ref_rad", "tau_l_nm", "duty_l", "y_true_m", "theta_true_rad",
              "y_est_m", "theta_est_rad"):
        cols[k] = np.zeros(n)
    x = -np.asarray(e_x, float)
    cols["x_true_m" if truth else "x_est_m"] = x
    if truth:
        cols["x_est_m"] = x + 0.001  # a 1 mm estimator offset
    cols["tau_r_nm"] = np.zeros(n) if tau_r is None else np.asarray(tau_r, float)
    cols["duty_r"] = cols["tau_r_nm"] / 20.0
    cols["k_hat_1"] = np.full(n, np.nan) if k_hat is None else np.asarray(k_hat, float)
    cols["k_hat_2"] = cols["k_hat_1"]
    cols["saturated"] = np.zeros(n) if saturated is None else np.asarray(saturated, float)
    cols["tracking"] = np.ones(n)
    return cols


def _step_signal():
    """0.1 m for t < 2 s, then 5 mm, with one 50 mm spike at t = 4 s; 1001 steps of 10 ms."""
    t = np.arange(1001) * DT
    e = np.where(t < 2.0 - 1e-9, 0.1, 0.005)
    e[400] = 0.05
    return t, e


def test_settling_time_is_the_last_exceedance_and_the_phases_split_there():
    t, e = _step_signal()
    s = summarise(_cols(t, e), settle_s=5.0, settling_band_m=0.02)
    assert s["settled"] is True
    assert s["settling_time_s"] == pytest.approx(4.0)
    # transient: samples 0..400 (200 at 0.1 m, 200 at 5 mm, the 50 mm spike)
    assert s["rms_transient_m"] == pytest.approx(math.sqrt((200 * 0.1**2 + 200 * 0.005**2 + 0.05**2) / 401))
    assert s["rms_steady_m"] == pytest.approx(0.005)
    assert s["max_steady_m"] == pytest.approx(0.005)
    assert s["steady_s"] == pytest.approx(6.0)
    # the fixed-time keys keep their meaning: after settle_s = 5 s
    assert s["rms_position_error_m"] == pytest.approx(0.005)
    assert s["max_position_error_m"] == pytest.approx(0.005)
    assert s["iae_position_m_s"] == pytest.approx(0.005 * 501 * DT)  # Σ e·Δt over the 501 steps at t ≥ 5 s
    assert s["ground_truth"] is True
    assert s["estimator_rms_m"] == pytest.approx(0.001)


def test_chattering_is_split_at_the_settling_time():
    """τ_r = 0 before t = 6 s, then ±1 N·m alternating every step: 2 N·m per 10 ms in the steady phase."""
    t, e = _step_signal()
    k = np.arange(len(t))
    tau = np.where(t >= 6.0 - 1e-9, np.where(k % 2 == 0, 1.0, -1.0), 0.0)
    s = summarise(_cols(t, e, tau_r=tau), settle_s=5.0, settling_band_m=0.02)
    # steady window 4..10 s: one 1 N·m step onto the square wave, then 400 steps of 2 N·m
    assert s["chattering_steady_nm_per_s"] == pytest.approx((1 + 400 * 2) / 6.0)
    assert s["chattering_transient_nm_per_s"] == 0.0
    # after settle_s (5..10 s): the same total variation over 5 s
    assert s["chattering_nm_per_s"] == pytest.approx((1 + 400 * 2) / 5.0)
    # sgn Δτ_r: 100 zeros, then 401 alternating signs (0 → ± counts): 401 changes in 5 s
    assert s["sign_changes_per_s"] == pytest.approx(401 / 5.0)
    assert s["control_energy"] == pytest.approx(401 * DT, rel=1e-9)  # ∫τ² dt with τ² = 1 from t = 6 s


def test_a_run_that_ends_outside_the_band_has_no_steady_figures():
    t = np.arange(300) * DT
    e = 0.01 + 0.1 * t  # diverging
    s = summarise(_cols(t, e), settle_s=1.0, settling_band_m=0.02)
    assert s["settled"] is False
    assert s["settling_time_s"] == pytest.approx(t[-1])
    assert s["rms_steady_m"] is None and s["chattering_steady_nm_per_s"] is None
    assert s["rms_transient_m"] == pytest.approx(float(np.sqrt(np.mean(e**2))))


def test_a_run_that_never_leaves_the_band_settles_at_its_first_step():
    t = np.arange(500) * DT
    e = 0.003 * np.sin(t)
    s = summarise(_cols(t, e), settle_s=1.0, settling_band_m=0.02)
    assert s["settled"] is True and s["settling_time_s"] == 0.0
    assert s["rms_transient_m"] == 0.0
    assert s["rms_steady_m"] == pytest.approx(float(np.sqrt(np.mean(e**2))))


def test_gain_and_saturation_figures_per_phase():
    t, e = _step_signal()
    k_hat = np.where(t <= 4.0 + 1e-9, 7.5, 0.05)
    k_hat[700] = 0.3
    sat = (t < 1.0).astype(float)
    sat[900:] = 1.0  # the last 101 steps saturate again
    s = summarise(_cols(t, e, k_hat=k_hat, saturated=sat), settle_s=5.0, settling_band_m=0.02)
    assert s["k_hat_max"] == 7.5
    assert s["k_hat_max_steady"] == pytest.approx(0.3)
    assert s["k_hat_mean_steady"] == pytest.approx((599 * 0.05 + 0.3) / 600)
    assert s["saturated_fraction"] == pytest.approx((100 + 101) / 1001)
    assert s["saturated_steady_fraction"] == pytest.approx(101 / 600)


def test_without_truth_the_estimate_is_used():
    t, e = _step_signal()
    s = summarise(_cols(t, e, truth=False), settle_s=5.0, settling_band_m=0.02)
    assert s["ground_truth"] is False and "estimator_rms_m" not in s
    assert s["rms_steady_m"] == pytest.approx(0.005)


def test_streaming_keeps_fixed_memory():
    """A 10x longer run leaves the accumulator the same size: no per-step history."""
    def size(m: RunMetrics) -> int:
        return sum(len(v) if hasattr(v, "__len__") else 1 for v in vars(m).values())

    sizes = []
    for n in (1000, 10000):
        m = RunMetrics(1.0, 0.02, True)
        for i in range(n):
            m.add(i * DT, 0.0, 0.0, 0.0, 0.001 * math.sin(i), 0.0, 0.0, math.sin(i), 0.0, 0.0, 0.0,
                  (0.1, 0.1, math.nan), False)
        sizes.append(size(m))
        assert m.summary()["steps"] == n
    assert sizes[0] == sizes[1]


def test_a_band_must_be_positive():
    with pytest.raises(ValueError):
        RunMetrics(1.0, 0.0)

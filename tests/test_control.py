"""Controllers: the TDE estimate, the adaptive law, and closed-loop behaviour on the paper scenario."""

import json

import numpy as np
import pytest

from host.control import load_gains, make_controller
from host.control.adaptive_gain import AdaptiveGainConfig, AdaptiveSwitchingGain
from host.control.base import ControlInput
from host.model import load_profile, point_jacobian, velocity_map
from host.trajectory import Trajectory, TrajectoryConfig
from sim.plant import Plant


def _gain(**kw):
    cfg = dict(adapt_rate=np.array([600.0, 600.0]), adapt_offset=np.array([10.0, 1.57]), band=0.015,
               gain_min=0.05, gain_max=7.5, initial=np.array([1.0, 1.0]))
    cfg.update(kw)
    return AdaptiveSwitchingGain(AdaptiveGainConfig(**cfg))


def test_adaptive_gain_grows_outside_the_band_as_a_times_b_plus_s():
    g = _gain()
    s = np.array([0.5, -0.02])
    rate = g.rate(s)
    np.testing.assert_allclose(rate, 600.0 * (np.array([10.0, 1.57]) + np.abs(s)))
    before = g.gain.copy()
    g.update(s, 1e-3)
    assert np.all(g.gain > before)


def test_adaptive_gain_shrinks_inside_the_band_as_a_over_b_plus_s():
    g = _gain(initial=np.array([5.0, 5.0]))
    s = np.array([0.01, -0.005])
    np.testing.assert_allclose(g.rate(s), -600.0 / (np.array([10.0, 1.57]) + np.abs(s)))
    before = g.gain.copy()
    g.update(s, 1e-3)
    assert np.all(g.gain < before)


def test_adaptive_gain_stays_within_floor_and_ceiling():
    g = _gain()
    for _ in range(5000):
        g.update(np.array([100.0, 100.0]), 1e-3)
    assert np.all(g.gain == 7.5)
    for _ in range(50000):
        g.update(np.array([0.0, 0.0]), 1e-3)
    assert np.all(g.gain == 0.05)
    g.update(np.array([100.0, 100.0]), 1e-3, hold_growth=True)  # saturated: no growth
    assert np.all(g.gain == 0.05)


def test_tde_estimate_equals_the_true_lumped_term():
    """ĥ(t) = ÿ(t−L) − Ḡ u(t−L) (eq. (11)) against h(t−L) = p̈ − Ḡ u from the plant's true dynamics.

    The plant has friction, a 25 % inertia error (Lemma 1) and the J̇ν term; the estimate
    uses only measured velocities, so it differs from the instantaneous h by O(L).
    """
    prof, gains = load_profile("paper"), load_gains("paper")
    g = prof.geometry
    period = 1e-3
    ctrl = make_controller("tde-asmc", g, gains, period)
    traj = Trajectory(TrajectoryConfig("circle", 2.0, 2.0))
    plant = Plant(prof, np.array([2.0, 0.0, np.pi / 2]), nu0=np.array([1.9, 1.0]), max_step_s=period / 4)
    prev_q_dot, true_h_prev = None, None
    errors, scales = [], []
    for k in range(400):
        t = k * period
        q, nu = plant.q.copy(), plant.nu.copy()
        q_dot = velocity_map(q[2], g.com_offset_m) @ nu
        q_ddot = np.zeros(3) if prev_q_dot is None else (q_dot - prev_q_dot) / period
        out = ctrl.step(ControlInput(t, q, nu, q_dot, q_ddot, traj.sample(t)))
        if true_h_prev is not None:
            errors.append(np.linalg.norm(ctrl.tde_estimate - true_h_prev))
            scales.append(np.linalg.norm(true_h_prev))
        torque = np.clip(out.torque_nm, -20, 20)
        ctrl.applied(torque, False)
        duty = torque / prof.actuator.torque_limit_nm
        # the true instantaneous p̈ = J ν̇ + J̇ ν from the plant's own equations
        _, nu_dot, _ = plant.derivatives(t, q, nu, duty)
        c, s_, d, w = np.cos(q[2]), np.sin(q[2]), g.com_offset_m, nu[1]
        j_dot = np.array([[-s_ * w, -d * c * w], [c * w, -d * s_ * w]])
        p_ddot = point_jacobian(q[2], d) @ nu_dot + j_dot @ nu
        nominal = point_jacobian(q[2], d) @ np.linalg.solve(ctrl.m_bar_nu, ctrl.b_nu @ torque)
        true_h_prev = p_ddot - nominal
        prev_q_dot = q_dot
        plant.advance(t + period, duty)
    errors, scales = np.array(errors[3:]), np.array(scales[3:])
    assert np.median(scales) > 0.5  # the lumped term is far from zero
    assert np.median(errors) < 0.02 * np.median(scales)
    assert np.max(errors) < 0.05 * np.max(scales)


def _run(host_cli, controller, duration="8", *extra):
    r = host_cli("run", "--sim", "--scenario", "paper", "--feedback", "state", "--controller", controller,
                 "--duration", duration, "--json", "--log", f"/tmp/pytest-paper-{controller}-{'-'.join(extra)}", *extra,
                 "--force")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_paper_headline_adaptive_chatters_far_less_at_the_same_steady_error(host_cli):
    """The paper's claim, measured after settling into the 2 cm band (8 s runs, Table 1, 1 kHz):
    tde-asmc 1.33 mm steady RMS at 1213 N·m/s, tde-smc K = 7.5 1.34 mm at 35010 N·m/s (docs/controller.md)."""
    asmc = _run(host_cli, "tde-asmc")
    smc = _run(host_cli, "tde-smc")
    for s in (asmc, smc):
        assert s["settled"] and s["settling_time_s"] < 1.0  # 1 m start error, into 2 cm within a second
        assert s["rms_steady_m"] == pytest.approx(1.33e-3, rel=0.15)
    assert asmc["chattering_steady_nm_per_s"] < 0.1 * smc["chattering_steady_nm_per_s"]
    # the adaptive gain rose to reach (outside the band) and fell back once inside it
    assert asmc["k_hat_max"] > 5.0 and asmc["k_hat_mean_steady"] < 0.5


@pytest.mark.slow
def test_paper_gains_break_at_a_20_ms_period(host_cli):
    """Where the paper's law broke (issue 10): from q(0) = [1, 0, 0] at 50 Hz it saturates for good."""
    s = _run(host_cli, "tde-asmc", "10", "--period", "0.02")
    assert not s["settled"] and s["rms_position_error_m"] > 0.5 and s["saturated_fraction"] > 0.9


@pytest.mark.slow
@pytest.mark.parametrize("extra", [("--gains", "paper-robust", "--period", "0.02"),
                                   ("--scenario", "paper-noise")])
def test_the_robust_gains_hold_at_20_ms_and_under_state_noise(host_cli, extra):
    """The goals of issue 10 item 5 (steady RMS <= 10 mm at 20 ms, <= 3 mm under 1 mm / 1 cm/s noise;
    saturated <= 20 % after settling; K̂ off its ceiling). Measured: 1.12 mm, 0 %, K̂ mean 0.14 of
    ceiling 0.375 (20 ms); 1.13 mm, 0.6 %, K̂ mean 0.09 of 7.5 (noise)."""
    s = _run(host_cli, "tde-asmc", "10", *extra)
    assert s["settled"] and s["settling_time_s"] < 2.5  # the 2 s join, then inside 2 cm
    assert s["rms_steady_m"] < 2.5e-3
    assert s["saturated_steady_fraction"] < 0.05
    ceiling = 0.5 * 0.015 / s["period_s"]
    assert s["k_hat_mean_steady"] < 0.5 * ceiling


@pytest.mark.slow
def test_literal_law_cannot_follow_the_infeasible_paper_heading(host_cli):
    """The ablation: the 3-D law chases θ_d = t, which no robot with d ≠ 2 m can follow."""
    lit = _run(host_cli, "literal", duration="6")
    asmc = _run(host_cli, "tde-asmc", duration="6")
    assert lit["rms_position_error_m"] > 10 * asmc["rms_position_error_m"]


def test_kinematic_law_with_its_tuned_speed_loop_settles_on_the_paper_circle(host_cli):
    """The baseline with the PI speed loop of the tuning rule (measured: 1.0 mm steady RMS in 6 s;
    with the old fixed 0.5 N·m·s/rad proportional loop it lagged by 42 mm)."""
    s = _run(host_cli, "kinematic", duration="6")
    assert s["settled"] and s["rms_steady_m"] < 3e-3


@pytest.mark.slow
def test_paper_80_s_steady_state_against_the_frontier_as_documented(host_cli):
    """docs/controller.md, 'The paper scenario against the frontier' (80 s, after 62.5 s): tde-asmc
    0.88 µm at 289 N·m/s; tde-smc K = 7.5 10.5 µm at 35 370 N·m/s; K = 0.05 2.06 µm at 287 N·m/s.
    Tolerances: ±20 % on the µm errors, ±10 % on the chattering."""
    def run(controller, *extra):
        r = host_cli("run", "--sim", "--scenario", "paper", "--controller", controller, "--json",
                     "--log", f"/tmp/pytest-paper80-{controller}-{'-'.join(extra)}", *extra, "--force")
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout.strip().splitlines()[-1])

    asmc, smc = run("tde-asmc"), run("tde-smc")
    assert asmc["duration_s"] == pytest.approx(80.0) and asmc["settle_s"] == 62.5
    assert asmc["rms_position_error_m"] == pytest.approx(0.88e-6, rel=0.2)
    assert asmc["chattering_nm_per_s"] == pytest.approx(289, rel=0.1)
    assert smc["rms_position_error_m"] == pytest.approx(10.5e-6, rel=0.2)
    assert smc["chattering_nm_per_s"] == pytest.approx(35370, rel=0.1)
    assert asmc["k_hat_mean_after_settle"] == pytest.approx(0.05, abs=1e-3)  # at its floor: a constant-gain law there


def test_unrolled_two_axis_law_equals_the_n_axis_one():
    """The output form's unrolled 2-axis path (every 1 kHz step) against the generic law it was
    unrolled from: identical a, s, K̂ and state, bit for bit, through saturation, both sides of
    the band, the noise-adapted band and a boundary layer."""
    import dataclasses
    import random

    from host.control import load_gains
    from host.control.tde import TdeSlidingLaw

    rng = random.Random(7)
    base = load_gains("paper").tde
    # distinct per axis, so that an axis's gain used for the other one shows
    base = dataclasses.replace(base, k_p=(8.0, 9.5, 11.0), k_d=(100.0, 90.0, 80.0),
                               adapt_rate=(1.0, 1.7, 2.0), adapt_offset=(0.2, 0.35, 0.5))
    for changes in ({}, {"noise_band_factor": 3.0}, {"boundary_layer": 0.05}, {"reaching_rate_per_s": 0.0}):
        gains = dataclasses.replace(base, **changes)
        for adaptive in (True, False):
            fast, ref = TdeSlidingLaw(gains, [0, 1], 1e-3, adaptive), TdeSlidingLaw(gains, [0, 1], 1e-3, adaptive)
            above = 0
            for k in range(3000):
                scale = rng.choice([1e-6, 1e-6, 1e-4, 1e-3, 0.05, 1.0])
                args = [[rng.gauss(0, scale), rng.gauss(0, scale)] for _ in range(4)]
                fast.saturated = ref.saturated = rng.random() < 0.1
                if k % 50 == 0:  # a fresh integral now and then, so s also comes inside the band
                    fast.error_integral, ref.error_integral = [0.0, 0.0], [0.0, 0.0]
                out_fast = fast.acceleration_command(*[list(a) for a in args])
                out_ref = ref.acceleration_command_n(*[list(a) for a in args])
                assert out_fast == out_ref, (changes, adaptive, k)
                assert fast.error_integral == ref.error_integral and fast.effective_band == ref.effective_band
                above += max(abs(v) for v in out_fast[1]) >= fast.effective_band
            assert above > 100 and 3000 - above >= 5  # both sides of the band (γ = ±1) were seen


def test_unrolled_two_axis_gain_update_equals_the_n_axis_one():
    """eq. (16) unrolled for two axes against the n-axis update, from gains inside their range
    (neither clip active), s on both sides of the band, growth held or not."""
    import random

    import numpy as np

    from host.control.adaptive_gain import AdaptiveGainConfig, AdaptiveSwitchingGain

    rng = random.Random(11)
    for _ in range(200):
        cfg = AdaptiveGainConfig(np.array([rng.uniform(0.1, 5), rng.uniform(0.1, 5)]),
                                 np.array([rng.uniform(0.01, 1), rng.uniform(0.01, 1)]), 0.02, 0.05, 50.0,
                                 np.array([rng.uniform(1, 40), rng.uniform(1, 40)]))
        fast, ref = AdaptiveSwitchingGain(cfg), AdaptiveSwitchingGain(cfg)
        for _ in range(20):
            s = [rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04)]
            hold, band = rng.random() < 0.3, rng.choice([None, 0.01, 0.03])
            assert fast.update(s, 1e-3, hold, band) == ref.update_n(s, 1e-3, hold, band)

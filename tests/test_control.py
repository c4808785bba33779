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


def _run(host_cli, controller, duration="8"):
    r = host_cli("run", "--sim", "--scenario", "paper", "--feedback", "state", "--controller", controller,
                 "--duration", duration, "--json", "--log", f"/tmp/pytest-paper-{controller}", "--force")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_paper_scenario_both_tde_controllers_bounded_and_adaptive_chatters_less(host_cli):
    asmc = _run(host_cli, "tde-asmc")
    smc = _run(host_cli, "tde-smc")
    for s in (asmc, smc):
        assert s["max_position_error_m"] < 0.01  # bounded after the transient (1 m initial error)
        assert s["k_hat_max"] <= 7.5 + 1e-9
    assert asmc["chattering_nm_per_s"] < 0.5 * smc["chattering_nm_per_s"]
    assert asmc["rms_position_error_m"] <= smc["rms_position_error_m"]


@pytest.mark.slow
def test_literal_law_cannot_follow_the_infeasible_paper_heading(host_cli):
    """The ablation: the 3-D law chases θ_d = t, which no robot with d ≠ 2 m can follow."""
    lit = _run(host_cli, "literal", duration="6")
    asmc = _run(host_cli, "tde-asmc", duration="6")
    assert lit["rms_position_error_m"] > 10 * asmc["rms_position_error_m"]


def test_kinematic_law_makes_the_point_error_decay(host_cli):
    s = _run(host_cli, "kinematic", duration="6")
    assert s["max_position_error_m"] < 0.2

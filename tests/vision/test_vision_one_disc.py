"""One-disc fallback in the EKF: a position-only measurement (theta NaN) with its own, raised σ.

The plant is the truth: the bench robot driven open loop, seen 60 ms late; for a stretch only
one disc is visible, so the localiser reports positions with theta NaN and a larger σ.
"""

from __future__ import annotations

import math

import numpy as np

from host.control import load_gains
from host.estimator import EstimatorConfig, LinearInputModel, VisionEstimator
from host.interfaces import Pose2D, PoseMeasurement
from host.model import load_profile
from sim.plant import Plant

FRAME_S, LATENCY_S, SIGMA_M, SIGMA_RAD, ONE_DISC_SIGMA_M = 1 / 30, 0.060, 0.0015, 0.01, 0.004


def _estimator(measurements):
    prof, gains = load_profile("bench"), load_gains("bench")
    g = prof.geometry
    mb = gains.tde.nominal_inertia
    model = LinearInputModel(prof.actuator, g, np.diag([mb[0], mb[2] + mb[0] * g.com_offset_m**2]))
    cfg = EstimatorConfig(position_noise_m=SIGMA_M, heading_noise_rad=SIGMA_RAD)
    return prof, g, VisionEstimator(model, g.com_offset_m, cfg, measurements), cfg


def test_position_only_measurements_keep_the_estimate_and_its_heading():
    queue: list[tuple[float, PoseMeasurement]] = []
    now = [0.0]

    def arrived():
        out = []
        while queue and queue[0][0] <= now[0] + 1e-9:
            out.append(queue.pop(0)[1])
        return out

    prof, _g, est, cfg = _estimator(arrived)
    plant = Plant(prof, np.array([0.0, 0.0, 0.3]), max_step_s=0.002)
    rng = np.random.default_rng(1)
    duty = np.zeros(2)
    errs = []
    for k in range(300):
        t = now[0] = k * FRAME_S
        p = plant.pose_at(t)
        one_disc = 120 <= k < 270  # five seconds with one disc hidden
        if one_disc:
            seen = Pose2D(p.x_m + rng.normal(0, ONE_DISC_SIGMA_M), p.y_m + rng.normal(0, ONE_DISC_SIGMA_M), float("nan"))
            m = PoseMeasurement(t, seen, 0.75, position_noise_m=ONE_DISC_SIGMA_M)
        else:
            seen = Pose2D(p.x_m + rng.normal(0, SIGMA_M), p.y_m + rng.normal(0, SIGMA_M), p.theta_rad + rng.normal(0, SIGMA_RAD))
            m = PoseMeasurement(t, seen, 1.0)
        queue.append((t + LATENCY_S, m))
        e = est.estimate(t)
        plant.advance(t + cfg.command_delay_s, duty)
        truth = plant.pose()
        duty = np.array([0.6 + 0.3 * math.sin(0.5 * t), 0.6 + 0.3 * math.cos(0.7 * t)])
        est.command_sent(t, duty)
        plant.advance(t + FRAME_S, duty)
        if one_disc and k >= 130:
            assert e.valid, k  # position-only frames keep the estimate alive
            errs.append((math.hypot(e.q[0] - truth.x_m, e.q[1] - truth.y_m),
                         abs(math.remainder(e.q[2] - truth.theta_rad, 2 * math.pi))))
    errs = np.array(errs)
    # the heading comes from the model and the positions' motion: it stays close without being measured
    assert np.sqrt(np.mean(errs[:, 0] ** 2)) < 0.006  # measured 3.9 mm (σ 4 mm per frame)
    assert np.sqrt(np.mean(errs[:, 1] ** 2)) < 0.08 and errs[:, 1].max() < 0.2  # measured 0.046, 0.13 rad
    assert est.stats["ignored"] <= 2 and est.stats["rejected"] == 0


def test_raised_sigma_moves_the_estimate_less():
    """The same 1 cm position offset pulls the estimate ~10x less at σ 2 cm than at σ 2 mm."""
    shifts = []
    for sigma in (0.002, 0.02):
        queue: list[PoseMeasurement] = []
        _prof, _g, est, _cfg = _estimator(lambda: [queue.pop(0)] if queue else [])
        for k in range(10):  # standing still, well measured
            queue.append(PoseMeasurement(k * FRAME_S, Pose2D(0.0, 0.0, 0.0), 1.0))
            est.estimate(k * FRAME_S)
        before = est.estimate(10 * FRAME_S).q[0]
        queue.append(PoseMeasurement(10 * FRAME_S, Pose2D(0.01, 0.0, float("nan")), 0.75, position_noise_m=sigma))
        after = est.estimate(10 * FRAME_S).q[0]
        shifts.append(after - before)
    assert shifts[0] > 0.001 and 0 < shifts[1] < 0.2 * shifts[0]


def test_a_position_alone_never_starts_the_estimate():
    queue = [PoseMeasurement(0.0, Pose2D(0.1, 0.2, float("nan")), 0.75, position_noise_m=0.004)]
    _prof, _g, est, _cfg = _estimator(lambda: [queue.pop(0)] if queue else [])
    assert not est.estimate(0.0).valid and est.stats["ignored"] == 1

"""The vision estimator against the plant's ground truth, with camera latency and noise."""

import math

import numpy as np

from host.control import load_gains
from host.estimator import EstimatorConfig, LinearInputModel, VisionEstimator
from host.interfaces import Pose2D, PoseMeasurement
from host.model import load_profile
from sim.plant import Plant

FRAME_S, LATENCY_S, SIGMA_M, SIGMA_RAD = 1 / 30, 0.060, 0.0015, 0.01


def _run(estimator_cfg=EstimatorConfig(position_noise_m=SIGMA_M, heading_noise_rad=SIGMA_RAD),
         frames=450, outlier_every=0, blackout=None, seed=0, estimator_cls=VisionEstimator, one_disc_every=0):
    """Drive the bench plant open loop with varying duties; a camera sees it 60 ms late."""
    prof, gains = load_profile("bench"), load_gains("bench")
    g = prof.geometry
    mb = gains.tde.nominal_inertia
    model = LinearInputModel(prof.actuator, g, np.diag([mb[0], mb[2] + mb[0] * g.com_offset_m**2]))
    plant = Plant(prof, np.array([0.0, 0.0, 0.3]), max_step_s=0.002)
    rng = np.random.default_rng(seed)
    queue: list[tuple[float, PoseMeasurement]] = []
    now = [0.0]

    def arrived():
        out = []
        while queue and queue[0][0] <= now[0] + 1e-9:
            out.append(queue.pop(0)[1])
        return out

    est = estimator_cls(model, g.com_offset_m, estimator_cfg, arrived)
    duty = np.zeros(2)
    rows = []
    for k in range(frames):
        t = now[0] = k * FRAME_S
        p = plant.pose_at(t)
        seen = Pose2D(p.x_m + rng.normal(0, SIGMA_M), p.y_m + rng.normal(0, SIGMA_M),
                      p.theta_rad + rng.normal(0, SIGMA_RAD))
        if outlier_every and k % outlier_every == 0:
            seen = Pose2D(seen.x_m + 0.3, seen.y_m - 0.2, seen.theta_rad)  # a similar-coloured object
        noise_m = None
        if one_disc_every and k % one_disc_every == 3:  # one disc hidden: position only, its own σ
            seen, noise_m = Pose2D(seen.x_m, seen.y_m, float("nan")), 2 * SIGMA_M
        if blackout and blackout[0] <= k < blackout[1]:
            seen = None
        queue.append((t + LATENCY_S, PoseMeasurement(t, seen, 1.0 if seen else 0.0, position_noise_m=noise_m)))
        e = est.estimate(t)
        plant.advance(t + estimator_cfg.command_delay_s, duty)  # the previous command still acts
        truth, truth_nu = plant.pose(), plant.nu.copy()
        delayed = plant.pose_at(t - LATENCY_S)
        duty = np.array([0.6 + 0.3 * math.sin(0.5 * t), 0.6 + 0.3 * math.cos(0.7 * t)])
        est.command_sent(t, duty)
        plant.advance(t + FRAME_S, duty)
        if hasattr(est, "seen"):  # the scalar-vs-numpy test records every estimate
            est.seen.append([*e.q, *e.nu, *e.q_dot, *e.q_ddot_prev, float(e.valid)])
        rows.append((k, e.valid, math.hypot(e.q[0] - truth.x_m, e.q[1] - truth.y_m),
                     abs(math.remainder(e.q[2] - truth.theta_rad, 2 * math.pi)), abs(e.nu[0] - truth_nu[0]),
                     math.hypot(delayed.x_m - truth.x_m, delayed.y_m - truth.y_m)))
    return est, np.array(rows, dtype=float)


def test_latency_is_compensated_and_noise_filtered():
    est, r = _run()
    settled = r[30:]
    rms_pos = np.sqrt(np.mean(settled[:, 2] ** 2))
    rms_stale = np.sqrt(np.mean(settled[:, 5] ** 2))  # using the newest frame as if it were now
    assert rms_pos < 0.004
    assert rms_pos < 0.25 * rms_stale
    assert np.sqrt(np.mean(settled[:, 3] ** 2)) < 0.02  # heading [rad]
    assert np.sqrt(np.mean(settled[:, 4] ** 2)) < 0.03  # speed [m/s]
    assert est.stats["rejected"] == 0


def test_outliers_are_rejected_not_followed():
    est, r = _run(outlier_every=15)
    assert est.stats["rejected"] >= 25
    assert np.max(r[30:, 2]) < 0.02  # never jumps towards the 0.36 m outliers


def test_blackout_invalidates_then_reacquires():
    est, r = _run(blackout=(200, 240))
    valid = r[:, 1].astype(bool)
    assert valid[190] and not valid[235]  # stale after max_age_s
    assert valid[260] and r[270, 2] < 0.005  # back and accurate


class _NumpyPrediction(VisionEstimator):
    """The prediction as it was on numpy 7-vectors (the reference for the scalar one)."""

    def _f(self, X, b_input):
        _, _, th, v, w, b_v, b_w = [float(x) for x in X]
        c, s = math.cos(th), math.sin(th)
        a = self.model.a_matrix
        d = self.d_m
        return np.array([v * c - d * s * w, v * s + d * c * w, w, a[0, 0] * v + a[0, 1] * w + b_input[0] + b_v,
                         a[1, 0] * v + a[1, 1] * w + b_input[1] + b_w, 0.0, 0.0])

    def _propagate(self, t0, X, P, t1):
        t, X = t0, np.array(X, float)
        inputs = self._inputs
        i = max(0, len([u for u in inputs if u[0] <= t0]) - 1)
        while t < t1 - 1e-12:
            b_input = self.model.b_vector(inputs[i][1])
            seg_end = inputs[i + 1][0] if i + 1 < len(inputs) else math.inf
            t_stop = min(t1, seg_end)
            while t < t_stop - 1e-12:
                h = min(self.config.max_step_s, t_stop - t)
                k1 = self._f(X, b_input)
                k2 = self._f(X + h * k1, b_input)
                if P is not None:
                    F = self._transition(tuple(X.tolist()), h)
                    P = F @ P @ F.T + self._q_mat * h
                X = X + 0.5 * h * (k1 + k2)
                t += h
            if t_stop == seg_end:
                i += 1
        return tuple(X.tolist()), P


class _NumpyUpdate(VisionEstimator):
    """The update as it was in numpy: S inverted by np.linalg.inv, P by (I - K H) P."""

    @staticmethod
    def _correct(X, P, innovation, r_diag, gate_d2):
        rows = len(innovation)
        nu = np.array(innovation)
        S_inv = np.linalg.inv(P[:rows, :rows] + np.diag(r_diag))
        if float(nu @ S_inv @ nu) > gate_d2:
            return None
        K = P[:, :rows] @ S_inv
        return tuple((np.array(X) + K @ nu).tolist()), (np.eye(7) - K @ np.eye(rows, 7)) @ P


def test_the_update_on_floats_equals_the_numpy_one():
    """The measurement update with S⁻¹ on plain floats against np.linalg.inv, with the one-disc
    fallback's position-only measurements (2 rows, their own σ), outliers and a blackout."""

    class Floats(VisionEstimator):
        seen: list

    class Numpy(_NumpyUpdate):
        seen: list

    Floats.seen, Numpy.seen = [], []
    stats = []
    for cls in (Floats, Numpy):
        est, _ = _run(outlier_every=40, blackout=(200, 230), frames=300, estimator_cls=cls, one_disc_every=7)
        stats.append(dict(est.stats))
    a, b = np.array(Floats.seen), np.array(Numpy.seen)
    assert stats[0] == stats[1] and stats[0]["rejected"] >= 5
    assert a.shape == b.shape == (300, 12) and np.isfinite(a[50:]).all()
    np.testing.assert_allclose(a[:, :9], b[:, :9], rtol=0, atol=1e-12)  # pose, speeds, pose rates
    # q̈ is a backward difference of q̇ between frames: it magnifies the last bits by 1 / dt ≈ 30
    # per difference (1e-12 after the blackout's restart)
    np.testing.assert_allclose(a[:, 9:], b[:, 9:], rtol=0, atol=1e-10)


def test_scalar_prediction_equals_the_numpy_one():
    """The EKF's prediction on plain floats against the same equations on numpy arrays: every
    estimate of an open-loop run with outliers and a blackout agrees within 1e-12."""

    class Scalar(VisionEstimator):
        seen: list

    class Numpy(_NumpyPrediction):
        seen: list

    Scalar.seen, Numpy.seen = [], []
    for cls in (Scalar, Numpy):
        _run(outlier_every=40, blackout=(200, 230), frames=300, estimator_cls=cls)
    a, b = np.array(Scalar.seen), np.array(Numpy.seen)
    assert a.shape == b.shape == (300, 12) and np.isfinite(a[50:]).all()
    assert a[:, 11].min() == 0 and a[:, 11].max() == 1  # the blackout invalidated, then it came back
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_input_term_on_floats_equals_the_numpy_one():
    """b(duty) on plain floats against the matrix form, both drives, duties past the limits and
    inside the DC motor's dead band."""
    import random

    rng = random.Random(2)
    for name in ("paper", "bench"):
        prof, gains = load_profile(name), load_gains(name)
        g, mb = prof.geometry, gains.tde.nominal_inertia
        model = LinearInputModel(prof.actuator, g, np.diag([mb[0], mb[2] + mb[0] * g.com_offset_m**2]))
        model.supply_v = 7.1  # as telemetry sets it
        for _ in range(500):
            d = (rng.uniform(-1.4, 1.4), rng.choice([0.0, rng.uniform(-0.2, 0.2), rng.uniform(-1.4, 1.4)]))
            np.testing.assert_allclose(model.b_floats(*d), model.b_vector(np.array(d)), rtol=0, atol=1e-12)


def test_the_filter_keeps_fixed_memory_over_a_long_run():
    """A run of any length costs the filter the same memory: none of its containers grows with
    the number of frames (frame and command times make ever-new step lengths, so a cache keyed
    by the step would grow without bound: 11.6 MB an hour in `host bench memory`)."""

    def sizes(est):
        return {k: len(v) for k, v in vars(est).items() if isinstance(v, (dict, list, tuple, set))}

    short, _ = _run(frames=150)
    long, _ = _run(frames=1200)
    assert sizes(long) == sizes(short)


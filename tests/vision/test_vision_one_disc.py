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


class _RearDiscHidden:
    """The loop's camera with the rear disc covered (a hand over it) for capture times in
    [t0, t1): the tracker then sees the front disc only."""

    def __init__(self, camera, t0: float, t1: float) -> None:
        self.camera, self.t0, self.t1 = camera, t0, t1

    def read(self, timeout_s: float = 1.0):
        import cv2

        from host.interfaces import Frame

        frame = self.camera.read(timeout_s=timeout_s)
        if frame is None or not self.t0 <= frame.capture_time_s < self.t1:
            return frame
        image = frame.image.copy()
        u, v = frame.truth["patch_px"]["robot"]["rear"]
        cv2.circle(image, (int(round(u)), int(round(v))), 14, (120, 150, 200), -1, lineType=cv2.LINE_AA)
        return Frame(image, frame.capture_time_s, frame.index, frame.arrival_time_s, frame.truth)

    def __getattr__(self, name):  # frames_dropped, close, ...
        return getattr(self.camera, name)


def test_one_disc_hidden_in_the_loop_uses_the_estimators_heading(tmp_path, monkeypatch):
    """The sim's bench run (vision in the loop, the robot on its circle, turning all the time)
    with the rear disc covered for 2.5 s: the pose is still reported from the front disc,
    flagged (theta NaN, raised σ), placed with the estimator's heading — beyond the 1 s the
    localiser's own last-measured heading would last — and it is where the robot really is;
    uncovered, both discs are tracked again."""
    from host.cli import parse_args
    from host.cli.compose import compose_sim
    from host.cli.run import drive, resolve_spec

    monkeypatch.setenv("SIM_RENDER_PROCESS", "0")  # frames painted in this process (the same pixels)
    args = parse_args(["run", "--sim", "--scenario", "bench", "--duration", "6"])
    spec = resolve_spec(args)
    ends = compose_sim(spec.scenario, spec.profile, spec.gains, spec.period_s, spec.feedback, args.seed)
    hidden = (2.5, 5.0)
    ends.feed.camera = _RearDiscHidden(ends.feed.camera, *hidden)
    loc = ends.localiser
    assert loc.heading_fn is not None  # compose wired the estimator's heading in
    truth_fn = ends.truth_fn
    seen = []  # (capture time, measurement, true pose of C, heading the fallback used)

    def observe(frame, m):  # noqa: ANN001
        heading = loc.heading_fn("robot", frame.capture_time_s)
        seen.append((frame.capture_time_s, m, truth_fn(frame.capture_time_s), heading))

    ends.feed.frame_observers.append(observe)
    try:
        summary, _ = drive(spec, ends, tmp_path / "run")
    finally:
        ends.close()
    assert summary["stop_reason"] == "completed"
    inside = [s for s in seen if hidden[0] + 0.1 <= s[0] < hidden[1]]
    late = [s for s in inside if s[0] >= hidden[0] + 1.3]  # past the localiser's own 1 s
    assert len(inside) >= 60 and len(late) >= 30
    errs, heading_errs = [], []
    for t, m, truth, heading in inside:
        assert m.pose is not None, t  # still reported
        assert math.isnan(m.pose.theta_rad) and m.position_noise_m is not None, t  # flagged: position only
        errs.append(math.hypot(m.pose.x_m - truth.x_m, m.pose.y_m - truth.y_m))
        heading_errs.append(abs(math.remainder(heading - truth.theta_rad, 2 * math.pi)))
    assert max(errs) < 0.004, max(errs)
    assert max(heading_errs) < 0.03, max(heading_errs)
    # uncovered, the rear disc is found again at once, although the plate turned 1.2 rad about
    # the front one meanwhile (the hidden disc's search grew to the circle around it)
    after = [s for s in seen if s[0] >= hidden[1] + 0.1]
    assert len(after) >= 20
    assert all(s[1].pose is not None and math.isfinite(s[1].pose.theta_rad) for s in after)
    assert max(abs(math.remainder(s[1].pose.theta_rad - s[2].theta_rad, 2 * math.pi)) for s in after) < 0.02

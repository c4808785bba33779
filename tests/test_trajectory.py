"""Reference trajectories: derivatives, heading, feasibility, arena scaling."""

import numpy as np
import pytest

from host.trajectory import Trajectory, TrajectoryConfig, scaled_to_arena


@pytest.mark.parametrize("kind", ["paper_circle", "circle", "figure_eight"])
def test_derivatives_match_finite_differences(kind):
    traj = Trajectory(TrajectoryConfig(kind, 0.5, 0.3, (0.1, -0.2)))
    h = 1e-5
    for t in np.linspace(0.1, 10.0, 17):
        a, b, c = traj.sample(t - h), traj.sample(t), traj.sample(t + h)
        np.testing.assert_allclose(b.velocity_m_s, (np.subtract(c.position_m, a.position_m)) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(b.acceleration_m_s2, (np.subtract(c.velocity_m_s, a.velocity_m_s)) / (2 * h), atol=1e-5)
        dth = np.angle(np.exp(1j * (c.heading_rad - a.heading_rad))) / (2 * h)
        assert b.heading_rate_rad_s == pytest.approx(dth, abs=1e-5)


def test_papers_circle_is_as_printed_and_flagged_infeasible():
    traj = Trajectory(TrajectoryConfig("paper_circle", 2.0, 2.0))
    s = traj.sample(0.7)
    np.testing.assert_allclose(s.position_m, [2 * np.cos(0.7), 2 * np.sin(0.7)])
    assert s.heading_rad == pytest.approx(0.7)  # θ_d = t
    assert not traj.feasible


@pytest.mark.parametrize("kind", ["circle", "figure_eight"])
def test_feasible_references_head_along_the_path(kind):
    traj = Trajectory(TrajectoryConfig(kind, 0.4, 0.2))
    assert traj.feasible
    for t in np.linspace(0, 12, 25):
        s = traj.sample(t)
        direction = np.asarray(s.velocity_m_s) / np.linalg.norm(s.velocity_m_s)
        np.testing.assert_allclose(direction, [np.cos(s.heading_rad), np.sin(s.heading_rad)], atol=1e-9)


def test_scaling_to_the_arena_shrinks_but_never_grows():
    big = TrajectoryConfig("figure_eight", 1.5, 0.3)
    fitted = scaled_to_arena(big, 2.0, 1.5, 0.1)
    assert Trajectory(fitted).fits_in(0.9, 0.65)
    assert fitted.speed_m_s == big.speed_m_s
    small = TrajectoryConfig("circle", 0.3, 0.2)
    assert scaled_to_arena(small, 2.0, 1.5, 0.1).radius_m == 0.3
    with pytest.raises(ValueError, match="margin"):
        scaled_to_arena(small, 0.1, 0.1, 0.1)


def _numpy_reference(traj, t):
    """The formulas on numpy 2-vectors, as the sampler had them before it went to scalars."""
    cfg = traj.config
    R, w = cfg.radius_m, traj.rate_rad_s * (-1.0 if cfg.clockwise else 1.0)
    ph = w * t
    if cfg.kind in ("paper_circle", "circle"):
        p, dp = R * np.array([np.cos(ph), np.sin(ph)]), R * w * np.array([-np.sin(ph), np.cos(ph)])
        ddp = -R * w * w * np.array([np.cos(ph), np.sin(ph)])
    else:
        p = R * np.array([np.sin(ph), 0.5 * np.sin(2 * ph)])
        dp = R * w * np.array([np.cos(ph), np.cos(2 * ph)])
        ddp = -R * w * w * np.array([np.sin(ph), 2.0 * np.sin(2 * ph)])
    if cfg.kind == "paper_circle":
        return traj.centre + p, dp, ddp, ph, w
    return traj.centre + p, dp, ddp, float(np.arctan2(dp[1], dp[0])), float((dp[0] * ddp[1] - dp[1] * ddp[0]) / (dp @ dp))


@pytest.mark.parametrize("kind", ["paper_circle", "circle", "figure_eight"])
@pytest.mark.parametrize("clockwise", [False, True])
def test_scalar_sampler_equals_the_numpy_formulas(kind, clockwise):
    traj = Trajectory(TrajectoryConfig(kind, 0.7, 0.4, (0.3, -0.2), clockwise))
    for t in np.linspace(0.0, 40.0, 401):
        s = traj.sample(t)
        p, dp, ddp, heading, rate = _numpy_reference(traj, t)
        np.testing.assert_allclose(s.position_m, p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s.velocity_m_s, dp, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s.acceleration_m_s2, ddp, rtol=0, atol=1e-12)
        assert s.heading_rad == pytest.approx(heading, abs=1e-12)
        assert s.heading_rate_rad_s == pytest.approx(rate, abs=1e-12)

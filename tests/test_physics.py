"""The plant's physics, checked against what must hold whatever the code looks like:
the integrator's order, the no-side-slip constraint on integrated positions, the energy
balance, the disturbance of eq. (4) with its sign and size, and rest as the only
equilibrium of an unpowered robot."""

import dataclasses
import math

import numpy as np
import pytest

from host.model import WheelFriction, load_profile, reduced_inertia, wheel_speeds
from sim.plant import PaperDisturbance, Plant, no_disturbance, stable_step_s


def _frictionless(name="paper"):
    prof = load_profile(name)
    return dataclasses.replace(prof, friction=WheelFriction(0.0, 0.0))


DUTY = (0.30, -0.10)  # a turning, accelerating robot

# every integration test runs on both RK4 steps: the compiled one (sim/native, what runs by
# default once built) and the Python reference (a mutation in either must be caught)
STEPS = pytest.mark.parametrize("native", [True, False], ids=["compiled", "python"])


def _end_state(prof, h, native, duration=1.0, disturbance=PaperDisturbance()):
    plant = Plant(prof, np.array([0.5, -0.2, 0.3]), nu0=np.array([0.4, 0.8]), disturbance=disturbance, max_step_s=h,
                  native=native)
    # the disturbance is evaluated at the pose where advance() starts: advance step by step
    t = 0.0
    while t < duration - 1e-12:
        t = min(duration, t + h)
        plant.advance(t, DUTY)
    return np.concatenate([plant.q, plant.nu])


@STEPS
def test_the_integrator_is_fourth_order(native):
    """Halving h divides the error by 2⁴ = 16 (forward Euler: 2)."""
    prof = _frictionless()
    assert stable_step_s(prof) == math.inf  # no friction: no sub-steps, h is the step
    states = [_end_state(prof, h, native) for h in (0.04, 0.02, 0.01, 0.005)]
    d = [np.linalg.norm(states[i] - states[i + 1]) for i in range(3)]
    ratios = [d[0] / d[1], d[1] / d[2]]
    assert all(12.0 < r < 20.0 for r in ratios), ratios


@STEPS
def test_no_lateral_drift_in_the_integrated_positions(native):
    """The axle's centre P₀ = C − d (cos θ, sin θ) moves only along the heading: the sideways part
    of its integrated displacement stays at rounding level over 5 m of turning motion."""
    prof = load_profile("paper")
    d = prof.geometry.com_offset_m
    plant = Plant(prof, np.array([0.0, 0.0, 0.0]), nu0=np.array([1.0, 0.0]), max_step_s=1e-3, native=native)
    h = 1e-3
    lateral, travelled = 0.0, 0.0
    x, y, th = plant.q.tolist()
    p0 = (x - d * math.cos(th), y - d * math.sin(th))
    for k in range(5000):
        duty = (0.4 + 0.3 * math.sin(3 * k * h), 0.1 + 0.3 * math.cos(2 * k * h))
        plant.advance((k + 1) * h, duty)
        x, y, th2 = plant.q.tolist()
        p1 = (x - d * math.cos(th2), y - d * math.sin(th2))
        mid = 0.5 * (th + th2)
        dx, dy = p1[0] - p0[0], p1[1] - p0[1]
        lateral += -math.sin(mid) * dx + math.cos(mid) * dy
        travelled += math.hypot(dx, dy)
        p0, th = p1, th2
    assert travelled > 3.0
    assert abs(plant.q[2]) > 1.0  # it turned
    assert abs(lateral) < 1e-6 * travelled


@STEPS
@pytest.mark.parametrize("disturbance", [no_disturbance, PaperDisturbance()])
def test_energy_balance_with_friction_off(disturbance, native):
    """ΔT = ∫ (τᵀ ω_wheels − τ_dᵀ q̇) dt, T = ½ νᵀ M_ν ν: the work of the wheel torques minus the
    disturbance's (eq. (4) puts τ_d on the side of M q̈)."""
    prof = _frictionless()
    g = prof.geometry
    m_nu = reduced_inertia(g.mass_kg, g.inertia_kg_m2, g.com_offset_m)
    plant = Plant(prof, np.array([0.0, 0.0, 0.4]), nu0=np.array([0.5, -0.3]), disturbance=disturbance, max_step_s=1e-4,
                  native=native)
    h, work = 1e-4, 0.0

    def power(t, q, nu):
        tau = plant.wheel_torque_nm(np.array(DUTY), nu)
        q_dot = plant.q_dot if q is plant.q else None
        fx, fy, mz = disturbance(t, q)
        c, s, d = math.cos(q[2]), math.sin(q[2]), g.com_offset_m
        v, w = nu
        xd, yd = v * c - d * s * w, v * s + d * c * w
        del q_dot
        return float(tau @ wheel_speeds(nu, g)) - (fx * xd + fy * yd + mz * w)

    energy0 = 0.5 * plant.nu @ m_nu @ plant.nu
    p_prev = power(0.0, plant.q.copy(), plant.nu.copy())
    for k in range(20000):  # 2 s, trapezoidal work
        plant.advance((k + 1) * h, DUTY)
        p = power((k + 1) * h, plant.q.copy(), plant.nu.copy())
        work += 0.5 * h * (p + p_prev)
        p_prev = p
    energy1 = 0.5 * plant.nu @ m_nu @ plant.nu
    assert energy1 - energy0 > 1.0  # the torques did real work
    assert energy1 - energy0 == pytest.approx(work, rel=1e-5)


@STEPS
def test_the_disturbance_enters_with_eq_4s_sign_and_size(native):
    """At rest, no torque, no friction, θ = 0, t = π/2: τ_d = (6, 6, 0) N. Eq. (4) gives
    m v̇ = −(cos θ f_x + sin θ f_y) = −6 N and (I − m d²) ω̇ = −d (cos θ f_y − sin θ f_x) = −0.6 N·m."""
    prof = _frictionless()
    g = prof.geometry
    plant = Plant(prof, np.zeros(3), disturbance=PaperDisturbance(), max_step_s=1e-3, native=native)
    _, nu_dot, _ = plant.derivatives(math.pi / 2, np.zeros(3), np.zeros(2), np.zeros(2))
    assert nu_dot[0] == pytest.approx(-6.0 / g.mass_kg, rel=1e-12)
    assert nu_dot[1] == pytest.approx(-g.com_offset_m * 6.0 / (g.inertia_kg_m2 - g.mass_kg * g.com_offset_m**2),
                                      rel=1e-12)
    # and the plant moves that way: 10 ms later v ≈ v̇ · 10 ms
    plant.t_s = math.pi / 2
    plant.advance(math.pi / 2 + 0.01, (0.0, 0.0))
    assert plant.nu[0] == pytest.approx(-0.6 * 0.01, rel=1e-3)


@STEPS
@pytest.mark.parametrize("plant_step_s", [0.001, 0.01, 0.0333])
def test_an_unpowered_bench_robot_comes_to_rest(plant_step_s, native):
    """The bench scenario's plant step (10 ms) once left ω at −0.044 rad/s for ever with zero duty:
    RK4 on the stiff smoothed Coulomb term (h λ ≈ 8.5) had a false equilibrium. Sub-steps fix it."""
    prof = load_profile("bench")
    plant = Plant(prof, np.zeros(3), nu0=np.array([0.2, 2.0]), max_step_s=plant_step_s, native=native)
    t = 0.0
    while t < 3.0:
        t += plant_step_s
        plant.advance(t, (0.0, 0.0))
    theta_then = plant.q[2]
    plant.advance(t + 1.0, (0.0, 0.0))
    assert abs(plant.nu[0]) < 1e-4 and abs(plant.nu[1]) < 1e-3
    assert abs(plant.q[2] - theta_then) < 1e-3  # no creeping heading


@STEPS
def test_sub_steps_match_a_fine_integration(native):
    """The bench plant at its 10 ms step agrees with a 0.1 ms integration under a changing duty."""
    prof = load_profile("bench")

    def run(h):
        plant = Plant(prof, np.zeros(3), max_step_s=h, native=native)
        for k in range(200):  # 2 s at 100 Hz duty updates
            plant.advance((k + 1) * 0.01, (0.6 * math.sin(0.05 * k) + 0.3, 0.5 * math.cos(0.07 * k)))
        return np.concatenate([plant.q, plant.nu])

    assert np.allclose(run(0.01), run(1e-4), atol=1e-4)


@pytest.mark.parametrize("robot,gains", [("paper", "paper"), ("bench", "bench")])
def test_lemma_1_holds_for_the_shipped_nominal_inertia(robot, gains):
    """‖I − M_ν⁻¹ M̄_ν‖ < 1 (Lemma 1) in ν coordinates, M̄_ν = diag(m̄, Ī + m̄ d²)."""
    from host.control import load_gains

    g = load_profile(robot).geometry
    m_bar = load_gains(gains).tde.nominal_inertia
    m_nu = reduced_inertia(g.mass_kg, g.inertia_kg_m2, g.com_offset_m)
    m_bar_nu = np.diag([m_bar[0], m_bar[2] + m_bar[0] * g.com_offset_m**2])
    assert np.linalg.norm(np.eye(2) - np.linalg.solve(m_nu, m_bar_nu), 2) < 1.0


def test_state_noise_has_the_stated_sigmas_and_is_seeded():
    """sim.state_noise: σ on C's x, y, on θ, and on C's velocity (ẋ, ẏ), fresh at every call."""
    from host.clock import VirtualClock
    from sim.world import SimWorld, StateNoise, WorldConfig

    prof = load_profile("paper")
    d = prof.geometry.com_offset_m

    class Still:
        def motor_duty(self):
            return (0.0, 0.0)

    def samples(seed):
        cfg = WorldConfig(start_pose=(1.0, 2.0, 0.7), seed=seed,
                          state_noise=StateNoise(position_m=0.001, heading_rad=0.01, velocity_m_s=0.02))
        world = SimWorld(prof, cfg, VirtualClock(max_step_s=1e-3), Still())
        out = []
        for _ in range(4000):
            x, y, th, v, w = world.measured_state()
            out.append([x, y, th, v * math.cos(th) - d * math.sin(th) * w, v * math.sin(th) + d * math.cos(th) * w])
        return np.array(out)

    a = samples(3)
    np.testing.assert_allclose(a.mean(axis=0), [1.0, 2.0, 0.7, 0.0, 0.0], atol=0.002)
    np.testing.assert_allclose(a.std(axis=0), [0.001, 0.001, 0.01, 0.02, 0.02], rtol=0.08)
    assert np.array_equal(a, samples(3)) and not np.array_equal(a, samples(4))

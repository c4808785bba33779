"""The plant against the paper's equations (1)–(4) and the project's sign convention."""

import numpy as np
import pytest

from host.model import (coriolis_matrix, constraint_row, inertia_matrix, input_matrix, load_profile,
                        reduced_inertia, velocity_map, wheel_speeds)
from sim.plant import PaperDisturbance, Plant


@pytest.fixture(params=["paper", "bench"])
def profile(request):
    return load_profile(request.param)


def test_constraint_residual_stays_at_rounding_level(profile):
    rng = np.random.default_rng(1)
    plant = Plant(profile, np.array([0.3, -0.2, 0.7]), disturbance=PaperDisturbance())
    worst = 0.0
    for k in range(2000):
        duty = rng.uniform(-1, 1, 2)
        plant.advance(plant.t_s + 0.005, duty)
        a_qdot = constraint_row(plant.q[2], profile.geometry.com_offset_m) @ plant.q_dot
        worst = max(worst, abs(a_qdot))
    assert plant.nu[0] != 0.0
    assert worst < 1e-12


@pytest.mark.parametrize("disturbed", [False, True])
def test_full_form_of_eq_4_holds_with_the_papers_multiplier(disturbed):
    """M q̈ + C q̇ + τ_d = B (τ − τ_f) − Aᵀ λ with λ = −m (ẋ cos θ + ẏ sin θ) θ̇.

    The paper's λ is the constraint force without disturbance; a disturbance with a
    sideways component is also held by the wheels, subtracting (−sin θ, cos θ)·τ_d from λ.
    """
    prof = load_profile("paper")
    g = prof.geometry
    dist = PaperDisturbance() if disturbed else (lambda t, q: (0.0, 0.0, 0.0))
    plant = Plant(prof, np.array([0.5, 1.0, 0.4]), nu0=np.array([0.8, -0.6]), disturbance=dist)
    q, nu, t = plant.q, plant.nu, 0.7
    duty = np.array([0.3, -0.2])
    q_dot, nu_dot, torque = plant.derivatives(t, q, nu, duty)
    th, w = q[2], nu[1]
    s_dot = np.array([[-np.sin(th) * w, -g.com_offset_m * np.cos(th) * w],
                      [np.cos(th) * w, -g.com_offset_m * np.sin(th) * w], [0.0, 0.0]])
    q_ddot = velocity_map(th, g.com_offset_m) @ nu_dot + s_dot @ nu
    f = prof.friction
    ws = wheel_speeds(nu, g)
    tau_f = f.viscous_nm_s_per_rad * ws + f.coulomb_nm * np.tanh(ws / 0.05)
    lam = -g.mass_kg * (q_dot[0] * np.cos(th) + q_dot[1] * np.sin(th)) * q_dot[2]
    tau_d = np.array(dist(t, q))
    lam -= -np.sin(th) * tau_d[0] + np.cos(th) * tau_d[1]
    residual = (inertia_matrix(q, g) @ q_ddot + coriolis_matrix(q, q_dot, g) @ q_dot + tau_d
                - input_matrix(th, g) @ (torque - tau_f) + constraint_row(th, g.com_offset_m) * lam)
    assert np.max(np.abs(residual)) < 1e-9


def test_positive_right_torque_turns_counter_clockwise(profile):
    plant = Plant(profile, np.zeros(3))
    plant.advance(0.2, np.array([0.8, 0.0]))
    assert plant.nu[1] > 0 and plant.q[2] > 0
    plant = Plant(profile, np.zeros(3))
    plant.advance(0.2, np.array([0.0, 0.8]))
    assert plant.nu[1] < 0 and plant.q[2] < 0


def test_equal_duty_drives_straight_along_the_heading(profile):
    plant = Plant(profile, np.array([0.0, 0.0, np.pi / 2]))
    plant.advance(0.3, np.array([0.9, 0.9]))
    assert plant.q[1] > 0.01
    assert abs(plant.q[0]) < 1e-9 and abs(plant.q[2] - np.pi / 2) < 1e-9


def test_dc_motor_has_a_dead_band_and_back_emf():
    prof = load_profile("bench")
    plant = Plant(prof, np.zeros(3))
    plant.advance(1.0, np.array([0.2, 0.2]))  # below the L298N drop + friction: no motion
    assert abs(plant.nu[0]) < 0.005
    plant = Plant(prof, np.zeros(3))
    plant.advance(1.0, np.array([1.0, 1.0]))
    m = prof.actuator.motor
    # steady state: back-EMF limits the speed below (V − drop)/k_e
    no_load_wheel = (m.supply_v - m.driver_drop_v) / m.back_emf_v_s_per_rad
    assert 0.5 * no_load_wheel < wheel_speeds(plant.nu, prof.geometry)[0] < no_load_wheel


def test_paper_profile_satisfies_lemma_1_with_table_1():
    from host.control import load_gains

    prof, gains = load_profile("paper"), load_gains("paper")
    g = prof.geometry
    m_bar = np.asarray(gains.tde.nominal_inertia)
    for theta in np.linspace(0, 2 * np.pi, 13):
        q = np.array([0, 0, theta])
        norm = np.linalg.norm(np.eye(3) - np.linalg.solve(inertia_matrix(q, g), np.diag(m_bar)), 2)
        assert norm < 1.0
    m_nu = reduced_inertia(g.mass_kg, g.inertia_kg_m2, g.com_offset_m)
    m_bar_nu = np.diag([m_bar[0], m_bar[2] + m_bar[0] * g.com_offset_m**2])
    assert np.linalg.norm(np.eye(2) - np.linalg.solve(m_nu, m_bar_nu), 2) < 1.0

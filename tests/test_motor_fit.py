"""`host calibrate motor`'s fit, run against the simulated bench robot: it must recover the plant.

The plant's motor has viscous friction b and Coulomb friction τ_c besides k_e, R, η and the
bridge drop; a straight-line step test sees them combined, exactly as (derivation in
calibration/motor.py):  k_eff = k_e + b R/(η k_e),  (R/η)_eff = k_eff R/(η k_e),
V_0 = drop + (R/η) τ_c / k_e.  Those are the values the inversion needs.
"""

import numpy as np
import pytest

from calibration.motor import fit_motor, run_step_tests, write_motor_file
from host.clock import VirtualClock
from host.interfaces import Pose2D
from host.model import load_profile
from sim.direct_drive import DirectDrive
from sim.world import SimWorld, WorldConfig


def _camera_like_poses(world, clock, rng, sigma_m=0.0015, frame_s=1 / 30, stamp_late_s=0.0):
    last = [0.0]

    def poses():
        out, t = [], last[0]
        while t + frame_s <= clock.now_s():
            t += frame_s
            p = world.plant.pose_at(t)
            out.append((t + stamp_late_s, Pose2D(p.x_m + rng.normal(0, sigma_m), p.y_m + rng.normal(0, sigma_m),
                                  p.theta_rad + rng.normal(0, 0.005))))
        last[0] = t
        return out

    return poses


@pytest.mark.parametrize("seed", [0, 1])
def test_step_tests_recover_the_plants_motor(seed, tmp_path):
    prof = load_profile("bench")
    m, f, g = prof.actuator.motor, prof.friction, prof.geometry
    clock, drive = VirtualClock(), DirectDrive()
    world = SimWorld(prof, WorldConfig(start_pose=(0.0, 0.0, 0.4)), clock, drive)
    drive.arm()
    records = run_step_tests(clock, drive, _camera_like_poses(world, clock, np.random.default_rng(seed)))
    fit = fit_motor(records, g.mass_kg, g.wheel_radius_m, m.supply_v)

    r_over_eta = m.resistance_ohm / m.gear_efficiency
    k_eff = m.back_emf_v_s_per_rad + f.viscous_nm_s_per_rad * r_over_eta / m.back_emf_v_s_per_rad
    assert fit.back_emf_v_s_per_rad == pytest.approx(k_eff, rel=0.02)
    assert fit.resistance_over_efficiency_ohm == pytest.approx(k_eff * r_over_eta / m.back_emf_v_s_per_rad, rel=0.15)
    assert fit.dead_band_v == pytest.approx(m.driver_drop_v + r_over_eta * f.coulomb_nm / m.back_emf_v_s_per_rad,
                                            rel=0.05)
    assert fit.speed_line_r2 > 0.999
    assert fit.position_rms_m < 0.003  # about the camera noise: the model explains the data
    # alternating directions: the robot ends near where it started
    assert np.hypot(*world.plant.q[:2]) < 0.5
    out = tmp_path / "motor.yaml"
    write_motor_file(out, fit, "bench")
    assert "back_emf_v_s_per_rad" in out.read_text()


def test_too_few_steps_is_a_clear_error():
    with pytest.raises(ValueError, match="usable steps"):
        fit_motor([], 0.5, 0.03, 7.4)


def test_calibrate_motor_cli_through_the_tracker_then_run_with_the_fit(host_cli, tmp_path):
    """The whole procedure as a user runs it in the sim: camera → tracker → fit → file → host run."""
    import json

    out = tmp_path / "motor.yaml"
    r = host_cli("calibrate", "motor", "--sim", "-o", str(out), "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("back_emf_v_s_per_rad", "dead_band_v", "resistance_over_efficiency_ohm"):
        assert s[key] == pytest.approx(s["plant"][key], rel=0.05), key
    r = host_cli("run", "--sim", "--duration", "15", "--motor", str(out), "--json", "--log", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["rms_position_error_m"] < 0.02


def test_a_file_that_is_not_a_motor_fit_is_refused(host_cli, tmp_path):
    bad = tmp_path / "m.yaml"
    bad.write_text("kind: something\n")
    r = host_cli("run", "--sim", "--motor", str(bad))
    assert r.returncode == 2 and "not a motor file" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_an_unconfigured_camera_latency_shows_up_as_response_delay():
    """Frames stamped on arrival (latency not subtracted) look 60 ms late: the fit says so."""
    prof = load_profile("bench")
    clock, drive = VirtualClock(), DirectDrive()
    world = SimWorld(prof, WorldConfig(start_pose=(0.0, 0.0, 0.4)), clock, drive)
    drive.arm()
    fit = fit_motor(run_step_tests(clock, drive, _camera_like_poses(world, clock, np.random.default_rng(0),
                                                                   stamp_late_s=0.06)),
                    prof.geometry.mass_kg, prof.geometry.wheel_radius_m, prof.actuator.motor.supply_v)
    assert fit.response_delay_s == pytest.approx(0.06, abs=0.01)

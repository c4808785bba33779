"""Fit the drive model from step tests: ``host calibrate motor``.

The robot drives straight at a series of duties, alternately forward and back so it stays
where it started; the camera (or, in the sim, the same camera or the plant) gives the
pose with capture times. Per step, the distance along the start heading is fitted with
the first-order response of a DC motor with back-EMF,

    s(t) = v_ss (t − τ (1 − e^(−t/τ))),

then across steps v_ss = α·duty − β (the straight line above the dead band). With the
supply voltage V_s, the wheel radius r and the robot's mass m (weigh it):

    k_e = r V_s / α            back-EMF constant at the wheel [V·s/rad]
    V_0 = β k_e / r            dead band: bridge drop + friction, as a voltage [V]
    R/η = 2 τ k_e² / (m r²)    winding resistance over gearbox efficiency [Ω]

These are exactly what the torque→PWM inversion needs (host/actuation.py): the fitted
file stores R/η as ``resistance_ohm`` with ``gear_efficiency: 1``, which is the same model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from host.interfaces import Clock, Link, Pose2D, WheelDuty

FORMAT_VERSION = 1


@dataclass(frozen=True)
class StepTestConfig:
    duties: tuple[float, ...] = (0.45, 0.55, 0.65, 0.75, 0.85, 1.0)
    step_s: float = 1.0  # each step lasts this long
    rest_s: float = 0.6  # motors off between steps (the robot stops)
    command_period_s: float = 1 / 30  # keep the firmware's failsafe fed


@dataclass
class StepRecord:
    duty: float  # signed: negative steps drive backwards
    times_s: np.ndarray  # capture times from the step's start
    poses: np.ndarray  # N×3 [x, y, θ]


@dataclass(frozen=True)
class MotorFit:
    back_emf_v_s_per_rad: float
    dead_band_v: float
    resistance_over_efficiency_ohm: float
    supply_v: float
    time_constant_s: float  # one for all steps
    response_delay_s: float  # command → motion seen on camera time stamps: if the camera's latency
    #                          (capture_delay_s) is set right, only the link and the motor's start
    speed_line_r2: float  # R² of v_ss against duty
    position_rms_m: float  # RMS residual of the step-response fits
    steps_used: int
    per_step: list[dict] = field(default_factory=list)

    def to_motor_section(self) -> dict:
        """The ``motor`` section of a robot profile (host.model.DcMotor)."""
        return {
            "supply_v": round(self.supply_v, 4),
            "driver_drop_v": round(self.dead_band_v, 4),
            "resistance_ohm": round(self.resistance_over_efficiency_ohm, 4),
            "back_emf_v_s_per_rad": round(self.back_emf_v_s_per_rad, 5),
            "gear_efficiency": 1.0,
            "pwm_bits": 8,
        }


PoseSource = Callable[[], list[tuple[float, Pose2D]]]  # new (capture_time_s, pose) since last call


def run_step_tests(clock: Clock, link: Link, poses: PoseSource, config: StepTestConfig = StepTestConfig()
                   ) -> list[StepRecord]:
    """Drive the steps (the link must be armed) and collect the poses seen during each."""
    records: list[StepRecord] = []
    sign = 1.0
    for duty in config.duties:
        poses()  # discard what arrived while resting
        t_start = clock.now_s()
        seen: list[tuple[float, Pose2D]] = []
        n = int(round(config.step_s / config.command_period_s))
        for k in range(n):
            link.send_duty(WheelDuty(sign * duty, sign * duty))
            clock.sleep_until(t_start + (k + 1) * config.command_period_s)
            seen.extend(poses())
        t_rest = clock.now_s()
        link.send_duty(WheelDuty.zero())
        m = int(round(config.rest_s / config.command_period_s))
        for k in range(m):
            clock.sleep_until(t_rest + (k + 1) * config.command_period_s)
            link.send_duty(WheelDuty.zero())
        seen.extend(poses())
        seen = [(t, p) for t, p in seen if t_start <= t <= t_start + config.step_s]
        if len(seen) >= 8:
            records.append(StepRecord(sign * duty, np.array([t - t_start for t, _ in seen]),
                                      np.array([[p.x_m, p.y_m, p.theta_rad] for _, p in seen])))
        sign = -sign
    link.stop()
    return records


def _step_fit(times: np.ndarray, dist: np.ndarray, tau: float, t_offset: float) -> tuple[float, float]:
    """(sum of squared residuals, v_ss) of s(t) = v (t' − τ(1 − e^(−t'/τ))) + c, t' = t − t₀."""
    tp = np.maximum(times - t_offset, 0.0)
    basis = np.column_stack([tp - tau * (1.0 - np.exp(-tp / tau)), np.ones_like(tp)])
    coef, *_ = np.linalg.lstsq(basis, dist, rcond=None)
    return float(np.sum((basis @ coef - dist) ** 2)), float(coef[0])


def _fit_steps(steps: list[tuple[np.ndarray, np.ndarray]]) -> tuple[float, float]:
    """One τ and one start offset for all steps (same motors, same command path): (τ, t₀).

    Joint, because a single 1 s step at 30 frames/s and millimetre noise pins τ down poorly.
    Coarse grid (the bench's command delay is unknown), then a fine grid around the best.
    """
    def sse(tau: float, off: float) -> float:
        return sum(_step_fit(t, d, tau, off)[0] for t, d in steps)

    coarse = min((sse(tau, off), tau, off) for off in np.linspace(-0.02, 0.08, 11)
                 for tau in np.geomspace(0.005, 1.0, 40))
    _, tau0, off0 = coarse
    _, tau, off = min((sse(tau, off), tau, off) for off in np.linspace(off0 - 0.01, off0 + 0.01, 11)
                      for tau in np.linspace(tau0 * 0.85, tau0 * 1.15, 31))
    return float(tau), float(off)


def fit_motor(records: list[StepRecord], mass_kg: float, wheel_radius_m: float, supply_v: float) -> MotorFit:
    if len(records) < 3:
        raise ValueError(f"only {len(records)} usable steps (need 3): is the marker visible during the steps?")
    steps = []
    for rec in records:
        p0 = rec.poses[0]
        heading = np.array([math.cos(p0[2]), math.sin(p0[2])])
        steps.append((rec.times_s, (rec.poses[:, :2] - p0[:2]) @ heading * math.copysign(1.0, rec.duty)))
    tau, t_off = _fit_steps([s for s in steps if s[1][-1] > 0.01] or steps)
    per_step = []
    for rec, (times, dist) in zip(records, steps):
        sse, v = _step_fit(times, dist, tau, t_off)
        per_step.append({"duty": abs(rec.duty), "speed_m_s": v, "rms_m": math.sqrt(sse / len(times))})
    duty = np.array([s["duty"] for s in per_step])
    speed = np.array([s["speed_m_s"] for s in per_step])
    moving = speed > 0.01  # steps inside the dead band do not belong to the line
    if moving.sum() < 3:
        raise ValueError("fewer than 3 steps moved the robot: raise the duties or check the battery")
    alpha, minus_beta = np.polyfit(duty[moving], speed[moving], 1)
    pred = alpha * duty[moving] + minus_beta
    ss_res = float(np.sum((speed[moving] - pred) ** 2))
    ss_tot = float(np.sum((speed[moving] - speed[moving].mean()) ** 2)) or 1e-12
    k_e = wheel_radius_m * supply_v / alpha
    return MotorFit(
        back_emf_v_s_per_rad=float(k_e),
        dead_band_v=float(-minus_beta * k_e / wheel_radius_m),
        resistance_over_efficiency_ohm=float(2.0 * tau * k_e**2 / (mass_kg * wheel_radius_m**2)),
        supply_v=float(supply_v),
        time_constant_s=tau,
        response_delay_s=t_off,
        speed_line_r2=1.0 - ss_res / ss_tot,
        position_rms_m=float(np.sqrt(np.mean([s["rms_m"] ** 2 for s in per_step]))),
        steps_used=int(moving.sum()),
        per_step=per_step,
    )


def write_motor_file(path: str | Path, fit: MotorFit, robot: str) -> None:
    doc = {
        "format_version": FORMAT_VERSION,
        "kind": "motor_fit",
        "robot": robot,
        "motor": fit.to_motor_section(),
        "quality": {"speed_line_r2": round(fit.speed_line_r2, 5), "position_rms_m": fit.position_rms_m,
                    "time_constant_s": fit.time_constant_s, "response_delay_s": fit.response_delay_s,
                    "steps_used": fit.steps_used},
        "steps": fit.per_step,
    }
    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)

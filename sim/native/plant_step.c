/* plant_step.c -- one classic RK4 step of sim/plant.py's reduced model, in C.
 *
 * The same arithmetic as Plant._rk4_step in the same order (sim/plant.py is the reference;
 * tests/test_native.py requires agreement within 1e-12, bit-identical in practice):
 * compiled with -ffp-contract=off so no multiply-add is fused, and the same libm sin, cos,
 * tanh as Python's math module. No allocation, no globals. */
#include <math.h>
#include "plant_step.h"

static double clamp1(double v) { return v > 1.0 ? 1.0 : (v < -1.0 ? -1.0 : v); }
static double pos(double v) { return v > 0.0 ? v : 0.0; }

static void wheel_torque(const plant_params_t *p, double duty_r, double duty_l, double v, double w,
                         double *tau_r, double *tau_l)
{
    duty_r = clamp1(duty_r);
    duty_l = clamp1(duty_l);
    if (!p->dc_motor) {
        *tau_r = duty_r * p->torque_limit_nm;
        *tau_l = duty_l * p->torque_limit_nm;
        return;
    }
    {
        double speed_r = (v + p->motor_half_track_m * w) / p->motor_wheel_radius_m;
        double speed_l = (v - p->motor_half_track_m * w) / p->motor_wheel_radius_m;
        /* Python's round() is round-half-even, as nearbyint in the default rounding mode */
        double dr = nearbyint(duty_r * p->pwm_levels) / p->pwm_levels;
        double dl = nearbyint(duty_l * p->pwm_levels) / p->pwm_levels;
        double volts_r = copysign(pos(fabs(dr) * p->supply_v - p->driver_drop_v), dr);
        double volts_l = copysign(pos(fabs(dl) * p->supply_v - p->driver_drop_v), dl);
        *tau_r = p->gain * (volts_r - p->k_e * speed_r);
        *tau_l = p->gain * (volts_l - p->k_e * speed_l);
    }
}

static void rates(const plant_params_t *p, double theta, double v, double w, double tau_r, double tau_l,
                  const double dist[3], double out[5])
{
    double r = p->wheel_radius_m, half_track = p->half_track_m, d = p->com_offset_m;
    double wr = (v + half_track * w) / r;
    double wl = (v - half_track * w) / r;
    double net_r = tau_r - p->viscous * wr - p->coulomb * tanh(wr * 20.0);
    double net_l = tau_l - p->viscous * wl - p->coulomb * tanh(wl * 20.0);
    double c = cos(theta), s = sin(theta);
    double fx = dist[0], fy = dist[1], mz = dist[2];
    double force = (net_r + net_l) / r - (c * fx + s * fy);
    double moment = half_track * (net_r - net_l) / r - (d * (c * fy - s * fx) + mz);
    out[0] = v * c - d * s * w;
    out[1] = v * s + d * c * w;
    out[2] = w;
    out[3] = force * p->inv_m;
    out[4] = moment * p->inv_j;
}

static void disturbance(const plant_params_t *p, double t, double out[3])
{
    if (p->paper_disturbance) {
        double f = p->dist_amplitude_n * sin(p->dist_rate_rad_s * t);
        out[0] = f;
        out[1] = f;
        out[2] = 0.0;
    } else {
        out[0] = out[1] = out[2] = 0.0;
    }
}

void plant_rk4_step(const plant_params_t *p, double *state, double t, double h, double duty_r, double duty_l,
                    double *tau_out)
{
    double x = state[0], y = state[1], th = state[2], v = state[3], w = state[4];
    double d0[3], d_mid[3], d1[3], k1[5], k2[5], k3[5], k4[5], tr, tl;
    double v2, w2, v3, w3, v4, w4;
    disturbance(p, t, d0);
    disturbance(p, t + h / 2, d_mid);
    disturbance(p, t + h, d1);
    wheel_torque(p, duty_r, duty_l, v, w, &tau_out[0], &tau_out[1]);
    rates(p, th, v, w, tau_out[0], tau_out[1], d0, k1);
    v2 = v + h / 2 * k1[3];
    w2 = w + h / 2 * k1[4];
    wheel_torque(p, duty_r, duty_l, v2, w2, &tr, &tl);
    rates(p, th + h / 2 * k1[2], v2, w2, tr, tl, d_mid, k2);
    v3 = v + h / 2 * k2[3];
    w3 = w + h / 2 * k2[4];
    wheel_torque(p, duty_r, duty_l, v3, w3, &tr, &tl);
    rates(p, th + h / 2 * k2[2], v3, w3, tr, tl, d_mid, k3);
    v4 = v + h * k3[3];
    w4 = w + h * k3[4];
    wheel_torque(p, duty_r, duty_l, v4, w4, &tr, &tl);
    rates(p, th + h * k3[2], v4, w4, tr, tl, d1, k4);
    state[0] = x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]);
    state[1] = y + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]);
    state[2] = th + h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]);
    state[3] = v + h / 6 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]);
    state[4] = w + h / 6 * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4]);
}

int plant_advance(const plant_params_t *p, double *state, double *t_io, double t_to, double max_step_s,
                  double stable_step_s, double duty_r, double duty_l, double *tau_out, double *poses, int max_poses)
{
    double t = *t_io, h, hs, sub_steps, tau[2];
    int k = 0, n, i;
    while (t < t_to - 1e-12 && k < max_poses) {
        h = t_to - t < max_step_s ? t_to - t : max_step_s;
        sub_steps = ceil(h / stable_step_s - 1e-9);
        n = sub_steps > 1.0 ? (int)sub_steps : 1;
        hs = h / n;
        plant_rk4_step(p, state, t, hs, duty_r, duty_l, tau_out); /* the torques at the step's start */
        for (i = 1; i < n; i++) plant_rk4_step(p, state, t + i * hs, hs, duty_r, duty_l, tau);
        t += h;
        poses[4 * k] = t;
        poses[4 * k + 1] = state[0];
        poses[4 * k + 2] = state[1];
        poses[4 * k + 3] = state[2];
        k++;
    }
    *t_io = t;
    return k;
}

/* plant_step.h -- see plant_step.c. */
#ifndef PLANT_STEP_H
#define PLANT_STEP_H

typedef struct {
    double wheel_radius_m, half_track_m, com_offset_m, viscous, coulomb, inv_m, inv_j;
    int dc_motor;            /* 0: ideal torque drive (torque_limit_nm), 1: DC motor below */
    double torque_limit_nm;
    double pwm_levels, supply_v, driver_drop_v, k_e, gain, motor_wheel_radius_m, motor_half_track_m;
    int paper_disturbance;   /* 0: none, 1: f = amplitude sin(rate t) on x and y */
    double dist_amplitude_n, dist_rate_rad_s;
} plant_params_t;

/* state = [x, y, theta, v, w] advanced by h from time t with the duty held; tau_out gets
 * the wheel torques at the start of the step. */
void plant_rk4_step(const plant_params_t *p, double *state, double t, double h, double duty_r, double duty_l,
                    double *tau_out);

/* Plant.advance of sim/plant.py (the same arithmetic): from *t_io towards t_to with the duty held,
 * steps of at most max_step_s [s], each cut into max(1, ceil(h / stable_step_s - 1e-9)) RK4 sub-steps.
 * After each step (t, x, y, theta) goes to poses (4 doubles a step, at most max_poses steps); tau_out
 * gets the torques at the start of the last step [N m]. Returns the steps taken and leaves *t_io at
 * the time reached (before t_to only when poses is full: call again). */
int plant_advance(const plant_params_t *p, double *state, double *t_io, double t_to, double max_step_s,
                  double stable_step_s, double duty_r, double duty_l, double *tau_out, double *poses, int max_poses);
#endif

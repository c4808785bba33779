# Table 1 of the paper, and the discrete-time additions of docs/controller.md.
source: "Table 1 (Mbar, K_P, K_D, a, b, delta); floor, ceiling and tde-smc gain: docs/controller.md"
tde:
  nominal_inertia: [8.0, 8.0, 2.5]
  k_p: [8.0, 8.0, 8.0]
  k_d: [100.0, 105.0, 110.0]
  adapt_rate: [600.0, 600.0, 800.0]
  adapt_offset: [10.0, 1.57, 0.15]
  band: 0.015
  gain_min: 0.05
  gain_max: null          # 0.5 * delta / T_s = 7.5 m/s^2 at 1 kHz
  initial_gain: [0.0, 0.0, 0.0]
  switching_gain: [7.5, 7.5, 7.5]
  boundary_layer: 0.0
  integral_limit: 1.0
  reaching_rate_per_s: 10
kinematic:
  k_position: [10.0, 10.0]
  max_speed_m_s: 3.0
  max_yaw_rate_rad_s: 6.0
  speed_loop_gain_nm_s: 5.0             # PI speed loop, tuned by the rule of docs/controller.md
  speed_loop_integral_nm_per_rad: 200.0

# Table 1 of the paper with the deviations that make TDE-ASMC hold at control periods up to
# 20 ms and under state noise (docs/controller.md, "Deviations from the paper"). Each is one
# key; every other number is paper.yaml's.
source: "Table 1 + docs/controller.md deviations (join_s, noise_band_factor, tde_filter_s); kinematic tuned by the rule of docs/controller.md"
join_s: 2.0               # the reference joins the path from the robot over 2 s (no saturated start)
tde:
  nominal_inertia: [8.0, 8.0, 2.5]
  k_p: [8.0, 8.0, 8.0]
  k_d: [100.0, 105.0, 110.0]
  adapt_rate: [600.0, 600.0, 800.0]
  adapt_offset: [10.0, 1.57, 0.15]
  band: 0.015
  gain_min: 0.05
  gain_max: null          # 0.5 * delta / T_s
  initial_gain: [0.0, 0.0, 0.0]
  switching_gain: [7.5, 7.5, 7.5]
  boundary_layer: 0.0
  integral_limit: 1.0
  reaching_rate_per_s: 10
  noise_band_factor: 3.0  # the band is max(delta, 3 x the measured noise of s)
  noise_window_s: 0.5
  tde_filter_s: 0.01      # h-hat of eq. (11) through a 10 ms low-pass
kinematic:
  k_position: [10.0, 10.0]
  max_speed_m_s: 3.0
  max_yaw_rate_rad_s: 6.0
  speed_loop_gain_nm_s: 5.0             # PI speed loop, tuned by the rule of docs/controller.md
  speed_loop_integral_nm_per_rad: 200.0

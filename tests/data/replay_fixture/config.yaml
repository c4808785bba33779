scenario:
  name: bench
  description: The bench robot on a 0.4 m radius circle at 0.2 m/s on a 2 m x 1.5
    m table, 30 Hz control
  robot: bench
  gains: bench
  controller: tde-asmc
  feedback: vision
  control_period_s: 0.0333333333333
  duration_s: 30.0
  settle_s: 8.0
  trajectory:
    kind: circle
    radius_m: 0.4
    speed_m_s: 0.2
    centre_m:
    - 0.0
    - 0.0
    clockwise: false
  arena:
    width_m: 2.0
    height_m: 1.5
    margin_m: 0.08
  estimator:
    command_delay_s: 0.0
  latency_budget_ms: 100.0
  max_speed_m_s: 0.5
  sim:
    start_pose:
    - 0.3
    - -0.1
    - 1.5708
    disturbance: none
    plant_step_s: 0.01
    firmware: model
controller: tde-asmc
feedback: vision
period_s: 0.0333333333333
duration_s: 0.5
seed: 3
robot:
  name: bench
  geometry:
    mass_kg: 0.5
    inertia_kg_m2: 0.00195
    wheel_radius_m: 0.0325
    half_track_m: 0.065
    com_offset_m: 0.03
  actuator:
    kind: dc_motor
    torque_limit_nm: 0.073
    motor:
      supply_v: 7.4
      driver_drop_v: 1.8
      resistance_ohm: 5.0
      back_emf_v_s_per_rad: 0.251
      gear_efficiency: 0.26
      pwm_bits: 8
  friction:
    viscous_nm_s_per_rad: 0.0002
    coulomb_nm: 0.008
  marker: default
  source: TT 1:48 motor datasheet figures, L298N datasheet, 2WD kit dimensions (see
    comments)
gains:
  tde:
    nominal_inertia:
    - 0.4
    - 0.4
    - 0.0015
    k_p:
    - 6.0
    - 6.0
    - 6.0
    k_d:
    - 6.0
    - 6.0
    - 6.0
    adapt_rate:
    - 2.0
    - 2.0
    - 2.0
    adapt_offset:
    - 0.5
    - 0.5
    - 0.5
    band: 0.02
    switching_gain:
    - 0.2
    - 0.2
    - 0.2
    initial_gain:
    - 0.0
    - 0.0
    - 0.0
    gain_min: 0.005
    gain_max: 0.3
    boundary_layer: 0.0
    integral_limit: 0.2
    reaching_rate_per_s: 0.0
  kinematic:
    k_position:
    - 12.0
    - 12.0
    max_speed_m_s: 0.4
    max_yaw_rate_rad_s: 4.0
  source: tuned for 30 Hz vision feedback, docs/controller.md
trajectory:
  kind: circle
  radius_m: 0.4
  speed_m_s: 0.2
  centre_m:
  - 0.0
  - 0.0
  clockwise: false
host_motor: profile
host_actuator:
  kind: dc_motor
  torque_limit_nm: 0.073
  motor:
    supply_v: 7.4
    driver_drop_v: 1.8
    resistance_ohm: 5.0
    back_emf_v_s_per_rad: 0.251
    gear_efficiency: 0.26
    pwm_bits: 8
world:
  start_pose:
  - 0.3
  - -0.1
  - 1.5708
  disturbance: none
  plant_step_s: 0.01
  seed: 3
link: in-process firmware model over protocol v1
faults: {}
estimator:
  position_noise_m: 0.002
  heading_noise_rad: 0.02
  accel_noise_m_s2: 0.2
  yaw_accel_noise_rad_s2: 2.0
  bias_walk_m_s3: 0.5
  bias_walk_rad_s3: 2.0
  command_delay_s: 0.0
  max_step_s: 0.02
  gate_sigma: 6.0
  reacquire_after_rejects: 5
  max_age_s: 0.25
  min_confidence: 0.3
camera:
  fps: 30.0
  latency_s: 0.06
  noise_sigma_dn: 2.5
  jpeg_quality: 80
  drop_probability: 0.01
  distractors: 4

name: bench
description: "The bench robot on a 0.4 m radius circle at 0.2 m/s on a 2 m x 1.5 m table, 30 Hz control"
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
arena:
  width_m: 2.0
  height_m: 1.5
  margin_m: 0.08
estimator:
  command_delay_s: 0.0   # the simulated link applies a command at once (a real USB link: ~0.004)
max_speed_m_s: 0.5      # a TT-motor robot tops out near 0.6 m/s: faster means a runaway
latency_budget_ms: 100   # the gains were tuned for 60 ms camera latency + one frame
sim:
  start_pose: [0.3, -0.1, 1.5708]
  disturbance: none
  plant_step_s: 0.01
  firmware: model          # the in-process firmware: real protocol bytes, failsafe, 8-bit PWM

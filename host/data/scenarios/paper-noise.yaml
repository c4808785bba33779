name: paper-noise
description: "The paper scenario measured by a noisy state sensor: sigma 1 mm on x, y of C and 1 cm/s on its velocity (issue 10); the paper-robust gains"
robot: paper
gains: paper-robust
controller: tde-asmc
feedback: state
control_period_s: 0.001
duration_s: 20.0
settle_s: 5.0
settling_band_m: 0.02
trajectory:
  kind: paper_circle
  radius_m: 2.0
  speed_m_s: 2.0
sim:
  start_pose: [1.0, 0.0, 0.0]
  disturbance: paper
  plant_step_s: 0.001
  state_noise: {position_m: 0.001, heading_rad: 0.0, velocity_m_s: 0.01}

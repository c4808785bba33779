name: paper
description: "Section 4 of the paper: circle x=2cos t, y=2sin t, theta=t (as printed), q(0)=[1,0,0], disturbance 6 sin t, Table 1 gains, 1 kHz"
robot: paper
gains: paper
controller: tde-asmc
feedback: state
control_period_s: 0.001
duration_s: 80.0          # >= 5 slow time constants of the sliding surface (K_D/K_P = 12.5 s)
settle_s: 62.5            # the *_after_settle figures: after 5 of them (docs/controller.md)
settling_band_m: 0.02     # settling_time_s and the transient/steady split
trajectory:
  kind: paper_circle
  radius_m: 2.0
  speed_m_s: 2.0
sim:
  start_pose: [1.0, 0.0, 0.0]
  disturbance: paper
  plant_step_s: 0.001

name: paper
description: "Section 4 of the paper: circle x=2cos t, y=2sin t, theta=t (as printed), q(0)=[1,0,0], disturbance 6 sin t, Table 1 gains, 1 kHz"
robot: paper
gains: paper
controller: tde-asmc
feedback: state
control_period_s: 0.001
duration_s: 20.0
settle_s: 5.0
trajectory:
  kind: paper_circle
  radius_m: 2.0
  speed_m_s: 2.0
sim:
  start_pose: [1.0, 0.0, 0.0]
  disturbance: paper
  plant_step_s: 0.001

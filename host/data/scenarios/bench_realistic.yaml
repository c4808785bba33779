name: bench_realistic
description: "The bench scenario through a software camera with every fault of a real webcam on (sim/camera.py WebcamFaults)"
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
  # A real webcam's faults, each on (docs/vision.md "The software camera's webcam faults"):
  webcam:
    auto_exposure: 0.2          # gain hunting ±20 % over 5 s
    white_balance: 0.05         # per-channel gains ±5 %, out of phase, over 13 s
    flicker: 0.3                # 50 Hz mains light, 30 % modulation at 100 Hz ...
    mains_hz: 50.0
    exposure_s: 0.016           # ... seen through a 16 ms exposure (±6 %); and motion blur over 16 ms
    drop_probability: 0.03      # frames lost in the driver
    duplicate_probability: 0.03 # the last buffer handed out again, stamped now
    rolling_shutter_s: 0.025    # a row is exposed up to 25 ms after the timestamp
    clutter: 8                  # same-colour look-alikes scattered over the table
    distortion: [-0.28, 0.03, 0.001, -0.0001, 0.15]  # the lens of OpenCV's sample calibration (tests/data)

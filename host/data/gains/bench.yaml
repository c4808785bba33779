# The bench robot at the camera's 30 Hz: a much slower error dynamics than Table 1's
# (K_D = 100 needs a 1 kHz loop), and a nominal inertia for a 0.5 kg robot that satisfies
# Lemma 1 (Mbar below the true m; docs/controller.md).
source: "tuned for 30 Hz vision feedback, docs/controller.md"
tde:
  nominal_inertia: [0.4, 0.4, 0.0015]
  k_p: [6.0, 6.0, 6.0]
  k_d: [6.0, 6.0, 6.0]
  adapt_rate: [2.0, 2.0, 2.0]
  adapt_offset: [0.5, 0.5, 0.5]
  band: 0.02
  gain_min: 0.005
  gain_max: 0.3
  initial_gain: [0.0, 0.0, 0.0]
  switching_gain: [0.2, 0.2, 0.2]
  boundary_layer: 0.0
  integral_limit: 0.2
kinematic:
  k_position: [12.0, 12.0]   # the tuning rule's pick (docs/controller.md): 16 is over the PWM-activity cap
  max_speed_m_s: 0.4
  max_yaw_rate_rad_s: 4.0
  speed_loop_gain_nm_s: 0.005  # its own wheel-speed loop, torque through the motor model (0: steady-state PWM)

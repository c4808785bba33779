format_version: 1
kind: motor_fit
robot: bench
motor:
  supply_v: 7.4
  driver_drop_v: 2.4076
  resistance_ohm: 20.3833
  back_emf_v_s_per_rad: 0.26668
  gear_efficiency: 1.0
  pwm_bits: 8
quality:
  speed_line_r2: 0.99997
  position_rms_m: 0.00010382401333593194
  time_constant_s: 0.0756807429307057
  response_delay_s: 0.0
  steps_used: 6
steps:
- duty: 0.45
  speed_m_s: 0.11335318979551738
  rms_m: 0.00021870547470822398
- duty: 0.55
  speed_m_s: 0.20133847114041825
  rms_m: 6.146420927153857e-05
- duty: 0.65
  speed_m_s: 0.2933967735714536
  rms_m: 5.7775409105449544e-05
- duty: 0.75
  speed_m_s: 0.381813478877385
  rms_m: 3.745535811147618e-05
- duty: 0.85
  speed_m_s: 0.47388018594981574
  rms_m: 5.863697150758662e-05
- duty: 1.0
  speed_m_s: 0.6084898472641639
  rms_m: 6.991011805319066e-05

# A ~0.5 kg two-wheel Arduino robot (2WD acrylic "smart car" chassis, like the paper's
# Makerfire robot) with 1:48 TT gear motors, 65 mm wheels, an L298N driver and 2x18650 cells.
# Sources:
#  - TT motor 1:48 published figures (Adafruit product 3777 / DFRobot FIT0450 class):
#    200 RPM no-load and 0.8 kg*cm (0.078 N*m) stall torque at 6 V, ~0.15 A no-load;
#    stall current ~1.2 A at 6 V as commonly measured for these motors -> R = 5 ohm.
#    k_e = (6 V - 5 ohm * 0.15 A) / 20.9 rad/s = 0.251 V*s/rad at the wheel;
#    efficiency so the stall torque matches: 0.078 / (0.251 * 1.2) = 0.26.
#  - L298N saturation drop ~1.8 V at these currents (ST datasheet V_CEsat, source + sink).
#  - mass/size: kit chassis 0.5 kg with batteries, track 130 mm; yaw inertia of a
#    0.15 x 0.12 m box, 0.0015 kg*m^2, plus m d^2 for the paper's I.
name: bench
source: "TT 1:48 motor datasheet figures, L298N datasheet, 2WD kit dimensions (see comments)"
geometry:
  mass_kg: 0.5
  inertia_kg_m2: 0.00195
  wheel_radius_m: 0.0325
  half_track_m: 0.065
  com_offset_m: 0.03
actuator:
  kind: dc_motor
  torque_limit_nm: 0.073   # stall torque at 7.4 V through the L298N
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

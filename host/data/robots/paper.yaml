# The paper gives no m, I, d, r, L. These assumed values (in the style of Fierro & Lewis 1997)
# satisfy Lemma 1, ||I - M^-1 Mbar|| < 1, with Table 1's Mbar = diag(8, 8, 2.5):
# in nu coordinates diag(1 - 8/10, 1 - 2.58/4.9) = diag(0.20, 0.47)
# (tests/test_physics.py::test_lemma_1_holds_for_the_shipped_nominal_inertia checks it).
name: paper
source: "assumed, DESIGN.md section 2 (Fierro & Lewis 1997 style); torque limit assumed"
geometry:
  mass_kg: 10.0
  inertia_kg_m2: 5.0
  wheel_radius_m: 0.05
  half_track_m: 0.25
  com_offset_m: 0.1
actuator:
  kind: torque          # ideal torque drives, as in the paper's simulation
  torque_limit_nm: 20.0 # saturation per wheel (assumed; the paper states none)
friction:               # F(qdot), unknown to the controllers
  viscous_nm_s_per_rad: 0.05
  coulomb_nm: 0.2
marker: default

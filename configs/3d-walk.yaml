# Walking at 0.3 m/s on the DC motor (docs/findings/3d-hopping.md, "Walking at 0.3 m/s on the DC motor"):
# the lightest design, and the one with the lowest cost of transport, that runs at 0.3 m/s within 10 %
# under the raibert controller, released 5 degrees off vertical, with each tripod screw on its own DC motor
# (actuator_model: dc_motor) inside its catalogue duty cycle and below its winding's insulation limit, and
# that stays feasible over drop-height, tilt, ground and part-tolerance scenarios (a row is its worst
# case). A Latin hypercube over the screw lead, the supply voltage (the motor's speed, V / K_e), body mass,
# spring, base radius and the two raibert gains, crossed with the three CARE33 motors (their own
# resistance, torque constant, efficiency, duty cycle and thermal data; lead and voltage replaced), on MJX.
# The thesis robot's foot (0.3 kg) and leg; actuators and leg lumped into the body, as in 3d-run-0.3.
#
#   hopsweep run configs/3d-walk.yaml
name: 3d-walk
mode: 3d
actuator_model: dc_motor
engine: mjx
duration_s: 6.0               # velocity_error_m_per_s is over the second half (the last 3 s)
timestep_s: 0.0005
seed: 0
samples: 96
sampling: lhs
chunk_size: 480               # 96 designs x 5 scenarios: one compiled batch per motor
design:
  actuator: {values: [CARE33A, CARE33M, CARE33H]}
  lead_m: {lhs: [0.03, 0.06]}                     # as sold 1.25 / 2.5 / 5 mm
  supply_voltage_v: {lhs: [24.0, 48.0]}           # as sold 24 V
  body_mass_kg: {lhs: [1.5, 4.5]}
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  foot_mass_kg: 0.3
  spring_k_n_per_m: {lhs: [2500.0, 5000.0]}
  base_radius_m: {lhs: [0.12, 0.28]}
  leg_rest_length_m: 0.30
  drop_height_m: 0.05
  initial_tilt_deg: 5.0                           # the nominal scenario recovers from 5 degrees
controller:
  kind: raibert
  target_velocity_m_per_s: [0.3, 0.0]
  foot_placement_gain_s: {lhs: [0.05, 0.12]}
  attitude_kp_n_m_per_rad: {lhs: [25.0, 70.0]}
scenarios:
  drop_height_m: {uniform: [0.03, 0.10]}
  initial_tilt_deg: {uniform: [-5.0, 5.0]}
  ground_k_n_per_m: {loguniform: [3.0e4, 3.0e5]}
  foot_friction: {uniform: [0.6, 1.0]}
  tolerance: {spring_k_n_per_m: 0.05, body_mass_kg: 0.03}
  count: 4
constraints:
  velocity_error_m_per_s: {max: 0.03}             # within 10 % of 0.3 m/s
  max_tilt_deg: {max: 30.0}
  n_hops: {min: 10}
  duty_cycle_used: {max: rated}                   # the most loaded motor's, against its catalogue duty cycle
  winding_temperature_c: {max: rated}             # and its insulation limit (class B, 130 C)
objectives:
  - minimise: total_mass_kg
  - minimise: cost_of_transport
output: runs/3d-walk

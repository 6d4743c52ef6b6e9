# Issue 11: is there a design in reach that runs at 0.3 m/s within 10%? A Latin-hypercube search around
# the thesis robot (configs/thesis-design.yaml's masses, k = 3500 N/m), commanded 0.3 m/s along x from a
# 1-degree release, over the screw lead and motor speed (the actuator's speed: the limit that binds the
# thesis robot's swing and attitude), base radius, base mass, leg length and the raibert gains, within
# the bounds below. velocity_error_m_per_s is over the second half of the run (the last 3 s).
name: 3d-run-0.3
mode: 3d
actuator_model: ideal       # the documented answer (docs/findings/3d-hopping.md) is the ideal servo's; the DC motor is the default
engine: mjx
duration_s: 6.0
timestep_s: 0.0005
seed: 0
samples: 64
chunk_size: 64
design:
  actuator: CARE33H
  body_mass_kg: {lhs: [3.0, 8.0]}               # base mass (the thesis's M = 5.1066 kg)
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  foot_mass_kg: 0.3
  spring_k_n_per_m: 3500.0
  drop_height_m: 0.05
  initial_tilt_deg: 1.0
  lead_m: {lhs: [0.01, 0.04]}                   # 10 to 40 mm per turn (CARE33H: 5 mm)
  motor_speed_rev_per_s: {lhs: [8.33, 16.7]}    # 500 to 1000 rpm
  base_radius_m: {lhs: [0.08, 0.30]}
  leg_rest_length_m: {lhs: [0.30, 0.50]}
controller:
  kind: raibert
  target_velocity_m_per_s: [0.3, 0.0]
  foot_placement_gain_s: {lhs: [0.02, 0.15]}
  attitude_kp_n_m_per_rad: {lhs: [10.0, 60.0]}
constraints:
  velocity_error_m_per_s: {max: 0.03}           # within 10% of 0.3 m/s
  max_tilt_deg: {max: 20.0}
  n_hops: {min: 10}
objectives:
  - minimise: velocity_error_m_per_s
output: runs/3d-run-0.3

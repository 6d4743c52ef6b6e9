# 10,000 variants (5 x 10 x 4 x 5 x 10 grid) over body mass, spring stiffness, ball-screw lead (pitch),
# motor speed and base radius, 2 s each: a few minutes on a 2-core CPU (`hopsweep check` estimates it).
name: sweep-10k
mode: vertical
engine: mjx
duration_s: 2.0
timestep_s: 0.0005
seed: 0
chunk_size: 1000
design:
  actuator: CARE33H                                   # torque, push load, stroke, mass; lead and speed varied
  body_mass_kg: {values: [2.0, 3.5, 5.1066, 7.0, 9.0]}
  spring_k_n_per_m: {logspace: [1000, 20000, 10]}
  lead_m: {values: [0.005, 0.01, 0.02, 0.04]}
  motor_speed_rev_per_s: {linspace: [8.3333, 50.0, 5]}
  base_radius_m: {linspace: [0.04, 0.20, 10]}
  drop_height_m: 0.05
controller:
  kind: ramp
constraints:
  stance_time_s: {min: 0.10}
  energy_margin_j: {min: 0.0}
  peak_actuator_force_n: {max: rated}
  stroke_used_m: {max: rated}
  total_mass_kg: {max: 16.0}
objectives:
  - minimise: total_mass_kg
  - maximise: energy_margin_j
output: runs/sweep-10k

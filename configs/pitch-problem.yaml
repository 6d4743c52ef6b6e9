# The pitch problem (thesis 6.3): issue 3's example config. M about 5.1 kg, CARE33H (5 mm lead),
# k swept over a grid and the base radius drawn at random, with issue 5's constraints and objectives.
name: pitch-problem
mode: vertical              # vertical | 3d
engine: mjx                 # mjx | native | thesis
duration_s: 3.0
timestep_s: 0.0005
seed: 0
samples: 2000               # draws for the sampled parameters (here base_radius_m)
chunk_size: 1024            # variants per compiled batch and per parquet file
design:                     # each parameter: a value, a grid, or a distribution
  body_mass_kg: 5.1
  foot_mass_kg: 0.3
  spring_k_n_per_m: {linspace: [1000, 8000, 15]}
  leg_damping_n_s_per_m: 5.0
  actuator: CARE33H         # a catalogue name, or lead_m / motor_speed_rev_per_s / motor_torque_n_m
  base_radius_m: {uniform: [0.05, 0.20]}
  drop_height_m: 0.10       # foot clearance above the ground at release
controller:
  kind: ramp                # none (passive drop) | ramp | energy
  target_apex_m: 0.10       # for kind: energy
constraints:
  stance_time_s: {min: 0.10}
  energy_margin_j: {min: 0.0}          # actuator work per stance minus energy lost per hop
  apex_ratio: {min: 0.95, max: 1.05}   # apex_last_m / apex_first_m
  peak_actuator_force_n: {max: rated}
  total_mass_kg: {max: 12.0}
objectives:
  - minimise: total_mass_kg
  - maximise: energy_margin_j
optimise:                              # for hopsweep optimise
  parameters: [spring_k_n_per_m, lead_m, body_mass_kg]
  bounds: {spring_k_n_per_m: [500, 20000], lead_m: [0.002, 0.05], body_mass_kg: [2, 15]}
  starts: 16
  steps: 200
output: runs/pitch-problem

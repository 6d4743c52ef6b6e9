# The pitch problem (thesis 6.3). The thesis's robot: M = 5.1066 kg on a k = 3500 N/m spring, CARE33H
# actuators (5 mm lead at 500 rpm = 41.7 mm/s), so a stance of pi sqrt(M / k) = 0.120 s gives 5 mm of
# stroke and the thesis's estimate 1/2 k x^2 = 0.0437 J of work per hop (column thesis_energy_estimate_j).
# Does that design sustain hopping, and by how much does it miss or clear the energy balance? Which
# designs do, and what binds?
#
#   hopsweep run configs/pitch-problem.yaml       grid search: the thesis design is one row (below);
#                                                 the summary names the binding constraint, and
#                                                 runs/pitch-problem/_search/ holds the feasible set,
#                                                 the Pareto front and the best designs
#   hopsweep optimise configs/pitch-problem.yaml  gradient search from the thesis design and 7 more
#                                                 starts; reports the thesis design first (`reference`)
#                                                 with its margins, then the re-checked optima
#
# As in configs/thesis-design.yaml, the thesis's M is everything the spring carries, so it all goes in
# body_mass_kg with actuator_mass_kg and leg_mass_kg at 0 (total_mass_kg is then M + the foot).
# Unlike thesis-design.yaml (no leg damping, a 5 cm drop: it clears the balance by about +0.42 J per
# hop), this config damps the leg at 5 N s/m and drops it from 10 cm: the thesis design then misses the
# balance by 0.197 J per hop (variant 127 here; the report marks it as the reference design).
#
# With the DC motor (actuator_model: dc_motor, the default since issue 12; the numbers above are the ideal
# servo's, actuator_model: ideal): the thesis design misses by 0.181 J per hop and draws 2.31 J per hop
# from the battery (motor efficiency 0.41). 39 of the 360 grid designs are feasible (ideal: 68), on 5, 10
# and 20 mm leads (9 / 18 / 12), drawing 3.2-12.8 J per hop; optimise finds 6 of 8 starts feasible on
# 11-20 mm leads (lightest 2.3 kg, 15.7 mm, +0.115 J, 3.93 J per hop). No CARE33A/M/H as sold closes the
# balance; a CARE33H motor on a 7.5 mm or faster screw does (docs/findings/pitch-problem.md).
#
# Size: issue 3's example (2000 base-radius draws x 15 k values = 30,000 variants x 3 s) takes about
# 35 min on this 2-core machine. In the vertical model the base radius acts only through the actuators'
# angle (actuator_cosine), so 3 radii resolve it; a grid over the four searched parameters,
# 4 x 6 x 5 x 3 = 360 variants, takes about 20 s on 2 cores (3 s once compiled), and contains the thesis design exactly
# (body_mass_kg 5.1066, k 3500, lead 0.005, radius 0.10).
name: pitch-problem
mode: vertical              # vertical | 3d
engine: mjx                 # mjx | native | thesis
duration_s: 3.0
timestep_s: 0.0005
seed: 0
chunk_size: 360             # variants per compiled batch and per parquet file (the whole grid)
design:
  body_mass_kg: {values: [3.0, 5.1066, 8.0, 12.0]}
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  foot_mass_kg: 0.3
  spring_k_n_per_m: {values: [1000, 2000, 3500, 6000, 10000, 20000]}
  leg_damping_n_s_per_m: 5.0
  actuator: CARE33H         # 24 V motor fitted to figure 6.5, 800 N push load; the lead below replaces its 5 mm
  lead_m: {values: [0.00125, 0.0025, 0.005, 0.01, 0.02]}   # CARE33A/M/H leads, and two faster screws
  base_radius_m: {values: [0.05, 0.10, 0.20]}
  drop_height_m: 0.10       # foot clearance above the ground at release
controller:
  kind: ramp                # extend at rated speed through each stance (thesis 7.5)
constraints:
  stance_time_s: {min: 0.10}           # the actuator must have time to act (the thesis's 0.12 s)
  energy_margin_j: {min: 0.0}          # actuator work per stance minus energy lost per hop
  apex_ratio: {min: 0.95}              # apex_last_m / apex_first_m: the hops do not die away (a ramp
                                       # controller with margin to spare climbs, so no upper bound)
  peak_actuator_force_n: {max: rated}
  total_mass_kg: {max: 12.0}
objectives:
  - minimise: total_mass_kg
  - maximise: energy_margin_j
optimise:                              # for hopsweep optimise (searches on the thesis model)
  parameters: [body_mass_kg, spring_k_n_per_m, lead_m, base_radius_m]
  bounds:
    body_mass_kg: [2.0, 15.0]
    spring_k_n_per_m: [500, 20000]
    lead_m: [0.00125, 0.02]
    base_radius_m: [0.05, 0.20]
  reference: {body_mass_kg: 5.1066, spring_k_n_per_m: 3500, lead_m: 0.005, base_radius_m: 0.10}
  starts: 8
  steps: 60
output: runs/pitch-problem

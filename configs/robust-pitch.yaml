# The pitch problem under the conditions a built robot meets (issue 14): every design of a small grid
# around the thesis robot on faster screws is judged over 1 + 8 scenarios: the nominal drop, and drops
# from 5 to 15 cm with its spring and body made 5% and 3% off their nominal values (Latin-hypercube
# draws, seeded). A row is the design's worst case; `hopsweep analyse RUN --scenarios` names the
# scenarios that break each design, and the report shows every scenario's margins for the top designs.
#
#   hopsweep run configs/robust-pitch.yaml
#   hopsweep analyse runs/robust-pitch --scenarios --where "lead_m == 0.015"
#   hopsweep report runs/robust-pitch
name: robust-pitch
mode: vertical
engine: mjx
duration_s: 3.0
seed: 0
chunk_size: 243              # 27 designs x 9 scenarios: one compiled batch
design:
  body_mass_kg: {values: [3.0, 5.1066, 8.0]}
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  foot_mass_kg: 0.3
  spring_k_n_per_m: {values: [2000, 3500, 6000]}
  leg_damping_n_s_per_m: 5.0
  actuator: CARE33H          # its 24 V motor; the lead below replaces its 5 mm screw
  lead_m: {values: [0.0075, 0.01, 0.015]}
  base_radius_m: 0.10
  drop_height_m: 0.10        # the nominal scenario's drop
controller:
  kind: ramp
scenarios:
  drop_height_m: {uniform: [0.05, 0.15]}
  tolerance: {spring_k_n_per_m: 0.05, body_mass_kg: 0.03}
  count: 8
constraints:
  stance_time_s: {min: 0.10}
  energy_margin_j: {min: 0.0}
  apex_ratio: {min: 0.95}
  peak_actuator_force_n: {max: rated}
objectives:
  - minimise: total_mass_kg
  - maximise: energy_margin_j
output: runs/robust-pitch

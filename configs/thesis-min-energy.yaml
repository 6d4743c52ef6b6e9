# The thesis's minimum-energy stance control (chapter 4.1) on the thesis robot (configs/thesis-design.yaml's
# design, DC motor), over three springs. Each stance the screws play the profile that takes the linear
# stance model from the touchdown (fallen from the last apex) to the lift-off of target_apex_m with the
# least 1/2 int u^2 dt, clipped to the stroke and limited to the rated speed. `hopsweep report` adds a
# section that re-runs the top design under ramp, energy and min_energy for their battery energy per hop
# at the same apex (docs/guide/control-3d.md has the thesis robot's numbers).
name: thesis-min-energy
mode: vertical
engine: mjx
duration_s: 3.0
timestep_s: 0.0005
seed: 0
chunk_size: 3
design:
  actuator: CARE33H
  body_mass_kg: 5.1066        # the thesis's M (everything on the spring)
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  foot_mass_kg: 0.3
  spring_k_n_per_m: {values: [3000.0, 3500.0, 4500.0]}
  drop_height_m: 0.05
controller:
  kind: min_energy
  target_apex_m: 0.10
constraints:
  peak_motor_current_a: {max: 3.5}
objectives:
  - minimise: electrical_energy_per_hop_j
output: runs/thesis-min-energy

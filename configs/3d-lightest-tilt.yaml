# Issue 14: the lightest hopper that hops in place in 3D when released 5 degrees off vertical either way.
# The thesis robot (k = 3500 N/m, 0.3 kg foot, everything else on the spring) on a 20 mm lead (the CARE33H's
# 5 mm does not recover from 5 degrees, docs/findings/3d-hopping.md), under the raibert
# controller for 3 s (about 8 hops). `hopsweep optimise` searches body mass, base radius, foot-placement
# gain and attitude stiffness together on MJX (TPE, 16 trials x 12 batches); every design runs under
# three scenarios (the nominal 1-degree release and -5 / +5 degrees), and its constraints are judged by
# the worst of them.
name: 3d-lightest-tilt
mode: 3d
actuator_model: ideal       # the documented answer (docs/findings/3d-hopping.md) is the ideal servo's; the DC motor is the default
engine: mjx
duration_s: 3.0
timestep_s: 0.00025          # 0.5 ms does not resolve the lightest designs (docs/model/timestep.md: ratio 0.83)
seed: 0
chunk_size: 64
design:
  actuator: CARE33H
  lead_m: 0.02                # 20 mm: 0.167 m/s at 500 rpm, 200 N push
  body_mass_kg: 5.1066
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  foot_mass_kg: 0.3
  spring_k_n_per_m: 3500.0
  drop_height_m: 0.05
  initial_tilt_deg: 1.0
  base_radius_m: 0.10
controller:
  kind: raibert
scenarios:
  initial_tilt_deg: {values: [-5.0, 5.0]}
constraints:
  max_tilt_deg: {max: 15.0}   # above the 12.2 deg release-flight peak of the 20 mm robot from 5 deg
  drift_m: {max: 0.2}
  n_hops: {min: 6}
objectives:
  - minimise: total_mass_kg
optimise:
  method: tpe
  parameters: [body_mass_kg, base_radius_m, foot_placement_gain_s, attitude_kp_n_m_per_rad]
  bounds:
    body_mass_kg: [0.2, 8.0]
    base_radius_m: [0.05, 0.40]
    foot_placement_gain_s: [0.01, 0.15]
    attitude_kp_n_m_per_rad: [5.0, 80.0]
  starts: 16
  steps: 12
output: runs/3d-lightest-tilt

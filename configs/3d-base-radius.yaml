# Issue 11: which base radii can hop in 3D, and with which gains. The thesis robot (configs/thesis-design.yaml's
# values: CARE33H, M = 5.1066 kg on the spring, k = 3500 N/m) released 1 degree off vertical, hopping in
# place under the raibert controller for 4 s (about 11 hops of 0.35 s), over base radius x foot-placement
# gain x attitude stiffness. The gains are per-variant design fields (one compiled function serves the
# whole sweep); they come back as columns of the same names. tip_angle_deg (where the ring meets the
# ground) and hip_torque_limit_n_m (what the three actuators' force can turn the leg with) are there to
# explain the ends of the radius range.
name: 3d-base-radius
mode: 3d
actuator_model: ideal       # the documented answer (docs/findings/3d-hopping.md) is the ideal servo's; the DC motor is the default
engine: mjx
duration_s: 4.0
timestep_s: 0.0005
seed: 0
chunk_size: 64
design:
  actuator: CARE33H           # 5 mm lead at 500 rpm: 41.7 mm/s, 800 N push load
  body_mass_kg: 5.1066        # the thesis's M (everything on the spring)
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  foot_mass_kg: 0.3
  spring_k_n_per_m: 3500.0
  drop_height_m: 0.05
  initial_tilt_deg: 1.0
  base_radius_m: {values: [0.01, 0.03, 0.06, 0.10, 0.15, 0.25, 0.40]}
controller:
  kind: raibert               # hop height 0.05 m by default (target_apex_m)
  foot_placement_gain_s: {values: [0.02, 0.05, 0.10]}
  attitude_kp_n_m_per_rad: {values: [10.0, 20.0, 40.0]}
constraints:
  max_tilt_deg: {max: 10.0}
  drift_m: {max: 0.2}
  n_hops: {min: 10}
objectives:
  - minimise: max_tilt_deg
output: runs/3d-base-radius

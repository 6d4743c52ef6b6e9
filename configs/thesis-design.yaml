# The thesis's robot (chapter 6) as a single run: CARE33H actuators, k = 3500 N/m, ramp height control.
#
# Not the same run as configs/pitch-problem.yaml's thesis design, and it does not give the same answer:
# here the leg has no damping (leg_damping_n_s_per_m left at its default, 0) and the drop is 5 cm, so the
# only losses are the ground contact and the stops, and the design clears the energy balance (about
# +0.42 J per hop, the apex climbing from 0.058 to 0.110 m in 3 s). pitch-problem.yaml puts the same M, k and actuator on a leg with
# 5 N s/m of damping and drops it from 10 cm: there it misses by 0.197 J per hop and the apex decays
# (0.093 -> 0.068 m in 3 s), docs/findings/pitch-problem.md's servo numbers. Damping is what the thesis leaves
# open; this file is the lossless bound, pitch-problem.yaml the damped case the findings report.
#
# Those are the ideal servo's numbers (actuator_model: ideal; tests/test_same_numbers.py pins them). With
# the DC motor (actuator_model: dc_motor, the default since issue 12) the design clears the balance by
# +0.45 J per hop (apex 0.059 -> 0.115 m), drawing 2.37 J per hop from the battery (motor efficiency 0.41).
#
# The thesis's M = 5.1066 kg is everything the spring carries (body, battery, electronics, the three
# actuators and the upper leg): pi sqrt(M / k) = 0.1200 s (6.1). Here that whole mass is put in
# body_mass_kg, with actuator_mass_kg and leg_mass_kg set to 0, so that sprung_mass_kg is exactly the
# thesis's M. (The catalogue's CARE33H would otherwise add 3 x 1.75 kg of actuator mass on the base.)
name: thesis-design
mode: vertical
engine: mjx
duration_s: 3.0
timestep_s: 0.0005
seed: 0
chunk_size: 1
design:
  actuator: CARE33H           # 5 mm lead at 500 rpm: 41.7 mm/s, 800 N push load
  body_mass_kg: 5.1066        # the thesis's M (everything on the spring, see above)
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  foot_mass_kg: 0.3           # unsprung, below the spring
  spring_k_n_per_m: 3500.0
  drop_height_m: 0.05
controller:
  kind: ramp
constraints:
  stance_time_s: {min: 0.10}
  energy_margin_j: {min: 0.0}
  peak_actuator_force_n: {max: rated}
  stroke_used_m: {max: rated}
objectives:
  - maximise: energy_margin_j
output: runs/thesis-design

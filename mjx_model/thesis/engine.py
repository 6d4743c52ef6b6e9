"""`engine: thesis`: the chapter-4 vertical model with the chapter-3 actuator, same inputs and metrics as MJX.

Each variant is three coordinates (hip height z, leg displacement p below home, foot clearance y) with
the forces of models.ch4_forces: leg spring and damper, the stop K_L2 / B_L2 at both ends of travel,
the ground K_G / B_G. The three actuators act through their real geometry (length sqrt(dx^2 + (depth +
p)^2)) with MJX's servo law per actuator, force-limited to params.actuator_force_n, and the rotor
inertia reflected along the leg. The hop logic and metrics are mjx_model.hopstate and
mjx_model.metrics, fed an Obs built exactly as mjx_model.engine.observe builds it.

Integration is semi-implicit Euler at options.timestep_s, the integrator MJX runs: it is symplectic
(bounded energy error with the conservative springs, no drift), needs one force evaluation per step
(a quarter of RK4's, which matters for the FLOP floor), and has the same stability limit as MJX at the
same timestep (omega dt < 2 for the ground and stop modes), so the two engines compare step for step.
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_model import controller as ctl
from mjx_model import hopstate, metrics, mjcf, motor, params, sharded, timestep
from mjx_model.contract import EngineOptions, SimResult
from mjx_model.mjcf import friction_key, servo_gains
from mjx_model.params import N_ACTUATORS, Design
from mjx_model.runtime import compile_counter, float64
from mjx_model.thesis import models
from mjx_model.thesis.integrate import semi_implicit_euler


def model_params(d: Design) -> models.Ch4Params:
    """Map a (scalar, traced) design onto the chapter-4 model: sprung mass split into body and upper leg."""
    return models.Ch4Params(
        body_mass_kg=d.body_mass_kg + N_ACTUATORS * d.actuator_mass_kg,
        slide_mass_kg=d.leg_mass_kg,
        foot_mass_kg=d.foot_mass_kg,
        armature_kg=params.reflected_inertia_kg(d),
        n_actuators=float(N_ACTUATORS),
        attach_dx_m=d.base_radius_m - d.leg_attach_radius_m,
        attach_depth_m=d.actuator_attach_depth_m,
        spring_k_n_per_m=d.spring_k_n_per_m,
        damping_n_s_per_m=d.leg_damping_n_s_per_m,
        leg_length_m=d.leg_rest_length_m,
        spring_travel_m=d.spring_travel_m,
        stop_k_n_per_m=d.stop_k_n_per_m,
        stop_damping_n_s_per_m=d.stop_damping_n_s_per_m,
        ground_k_n_per_m=d.ground_k_n_per_m,
        ground_damping_n_s_per_m=d.ground_damping_n_s_per_m,
        planariser_friction_n=d.planariser_friction_n,
        leg_friction_n=d.leg_friction_n,
    )


def step(q, v, extension_cmd_m, d: Design, dt: float, friction: bool = True, dc: bool = False):
    """One step of one variant: the actuator force, semi-implicit Euler, and the step's Obs (without t).

    `friction` (static): apply the slides' dry friction (models.ch4_friction_impulse); a batch without
    any skips its cost (with zero friction it adds exact zeros). `dc`: the actuators are DC motors
    (mjx_model.motor), stepped as MJX's implicitfast steps them.

    Returns:
      (q1, v1, obs fields as a dict), the powers over the step taken at its mean velocity as MJX does.
    """
    par = model_params(d)
    length0 = models.ch4_actuator_length_m(0.0, par)
    length = models.ch4_actuator_length_m(q[1], par)
    cos = models.ch4_actuator_cosine(q[1], par)
    length_dot = cos * v[1]
    if dc:
        f_one, f_axial, a, motor_obs = _dc_motor(q, v, length0 + extension_cmd_m, length, cos, d, par, dt)
    else:
        kp, kv, f_max = servo_gains(d, dt)  # the numbers mjcf.layout gives MJX, timestep cap included
        f_one = jnp.clip(kp * (length0 + extension_cmd_m - length) - kv * length_dot, -f_max, f_max)
        f_axial = N_ACTUATORS * cos * f_one
        a = models.ch4_accel(q, v, f_axial, par)
        motor_obs = {}
    _, v1 = semi_implicit_euler(q, v, a, dt)
    vm = 0.5 * (v + v1)
    p_friction = jnp.zeros_like(q[0])
    if friction:  # dry friction, implicit
        q_fr, _ = models.ch4_friction_impulse(q, v1, dt, par)
        v1 = v1 + dt * jnp.linalg.solve(models.ch4_mass_matrix(q, par), q_fr)
        vm = 0.5 * (v + v1)
        p_friction = -jnp.sum(q_fr * vm)
    q1 = q + dt * v1
    f = models.ch4_forces(q, v, f_axial, par)
    d_dot0 = v[2] + v[1] - v[0]
    d_dotm = vm[2] + vm[1] - vm[0]
    obs = dict(
        foot_clearance_m=q[2],
        base_vz_m_per_s=v[0],
        energy_j=models.ch4_kinetic_j(q, v, par) + models.ch4_potential_j(q, par),
        p_actuator_w=f_axial * vm[1],
        p_damping_w=par.damping_n_s_per_m * d_dot0 * d_dotm,
        p_contact_w=-f.ground_n * vm[2],
        p_stop_w=-f.stop_n * d_dotm,
        actuator_force_n=jnp.abs(f_one),
        actuator_speed_m_per_s=jnp.abs(length_dot),
        extension_m=length - length0,
        tilt_deg=jnp.zeros_like(q[0]),
        rim_clearance_m=jnp.ones_like(q[0]),
        # Written per coordinate, not as reductions over the 3: elementwise, they fuse with the step.
        finite=functools.reduce(jnp.logical_and, [jnp.isfinite(x[i]) for x in (q1, v1) for i in range(3)]),
        max_speed_m_per_s=functools.reduce(jnp.maximum, [jnp.abs(v1[i]) for i in range(3)]),
        p_friction_w=p_friction,
    )
    if dc:
        el = motor.electrics(d, motor_obs["u"], cos * v1[1], cos * vm[1], jnp)
        n = float(N_ACTUATORS)  # the three actuators move alike: one actuator's books, three times
        obs.update(
            p_electrical_w=n * el.p_electrical_w,
            p_copper_w=n * el.p_copper_w,
            p_transmission_w=n * el.p_transmission_w,
            current_sq_a2=n * el.current_sq_a2,
            motor_current_a=el.peak_current_a,
        )
    return q1, v1, obs


def _dc_motor(q, v, length_cmd, length, cos, d: Design, par: models.Ch4Params, dt: float):
    """The DC motors' force and the accelerations, with the back-EMF taken at the step's end velocity.

    As MuJoCo's implicitfast: the axial force N cos (G u - B cos p'_1) with p'_1 = p' + dt p''. The
    accelerations are affine in the axial force F (ch4_accel), a = a_0 + a_1 F, so F solves one linear
    equation: F (1 + N cos^2 B dt a_1p) = N cos (G u - B cos (p' + dt a_0p)). (The leg damping stays
    explicit here; MJX steps it implicitly too, a difference of c dt / m, 1e-4 of it.)

    Returns:
      (one actuator's force, axial force, accelerations, {"u": the duty, shape (1,)}).
    """
    gain, damping = mjcf.dc_motor_gains(d)
    u = motor.duty(d, length_cmd, length, cos * v[1], dt, jnp)
    a0 = models.ch4_accel(q, v, 0.0, par)
    a1 = models.ch4_accel(q, v, 1.0, par) - a0
    n_cos = N_ACTUATORS * cos
    stiff = 1.0 + n_cos * cos * damping * dt * a1[1]
    f_axial = n_cos * (gain * u - damping * cos * (v[1] + dt * a0[1])) / stiff
    return f_axial / n_cos, f_axial, a0 + a1 * f_axial, {"u": jnp.reshape(u, (1,))}


def initial_state(d: Design):
    """Released at rest with the foot drop_height_m above the ground, spring at rest, actuators home."""
    q0 = jnp.stack([d.drop_height_m + d.leg_rest_length_m, 0.0 * d.drop_height_m, d.drop_height_m])
    return q0, jnp.zeros_like(q0)


def _rollout(
    c: ctl.Controller, n_steps: int, dt: float, friction: bool, dc: bool, d: Design
) -> hopstate.HopState:
    """One variant's final hop carry (vmapped over the batch); `dc`: DC-motor actuators."""
    c = (
        ctl.Controller(kind=c.pump, target_apex_m=c.target_apex_m, gain_m_per_m=c.gain_m_per_m)
        if (c.kind == "raibert")
        else c
    )  # vertical: raibert's height law alone
    speed = motor.no_load_speed_m_per_s(d) if dc else params.actuator_speed_m_per_s(d)
    stroke = d.actuator_stroke_m
    q0, v0 = initial_state(d)
    hs0 = hopstate.init(jnp, (), d.drop_height_m)  # the release height counts as the last apex
    carry0 = (jnp.zeros_like(q0[0]), q0, v0, ctl.init(c, stroke, jnp, d), hs0)

    def body(carry, _):
        t, q, v, cs, hs = carry
        q1, v1, obs = step(q, v, cs.extension_m, d, dt, friction, dc)
        hs, touchdown, on_ground = hopstate.update(hs, hopstate.Obs(t=t, **obs), dt, False, jnp)
        cs = ctl.command(c, cs, on_ground, touchdown, hs.last_apex_m, speed, stroke, dt, jnp)
        park = hs.status != hopstate.STATUS_OK  # diverged: parked at rest, no NaN arithmetic
        return (t + dt, jnp.where(park, q0, q1), jnp.where(park, v0, v1), cs, hs), None

    *_, hs = hopstate.scan(body, carry0, n_steps, dt, at=4)
    return hs


@functools.lru_cache(maxsize=16)
def compiled(
    c: ctl.Controller, n_steps: int, timestep_s: float, friction: bool = False, actuator_model: str = "ideal"
):
    """The jitted, vmapped batch function (jit's own cache keys it further by batch shape), traceable
    inside another jit (design.search.problem); `friction` applies the slides' dry friction (simulate and
    design.search.problem pass it: a step 5x dearer, so it is left out where no design has any;
    benchmarks/bench_timestep.py); `actuator_model`: ideal or dc_motor."""
    return jax.jit(_batch_fn(c, n_steps, timestep_s, friction, actuator_model))


def _batch_fn(c: ctl.Controller, n_steps: int, timestep_s: float, friction: bool, actuator_model: str):
    """`_rollout` vmapped over the batch, unjitted."""
    dc = actuator_model == "dc_motor"
    return jax.vmap(functools.partial(_rollout, c, n_steps, timestep_s, friction, dc))


SUB_BATCH = 1024
"""The most variants one device steps at once (sharded.in_sub_batches): at 8192 variants, sub-batches of
1024 step about 1.3x faster than the whole batch at once."""


@functools.lru_cache(maxsize=16)
def _sharded(c: ctl.Controller, n_steps: int, timestep_s: float, friction: bool, actuator_model: str):
    """`compiled`'s function with the batch split over the XLA host devices (`sharded.batch_jit`), saved
    and reloaded through the compile cache (mjx_model.aot) as MJX's is."""
    fn = _batch_fn(c, n_steps, timestep_s, friction, actuator_model)
    n_dev = jax.device_count()
    block = hopstate.block_steps(timestep_s, n_steps)
    key = repr(("thesis", c, n_steps, timestep_s, friction, actuator_model, n_dev, SUB_BATCH, block))
    return sharded.batch_jit(fn, (0,), n_dev, cache_key=key, sub_batch=SUB_BATCH)


def designs_jax(designs: Design, precision: str = "float64") -> Design:
    """A batch as jax arrays in the engine's precision ("float64" or "float32", EngineOptions.precision)."""
    dtype = jnp.float32 if precision == "float32" else jnp.float64
    return jax.tree.map(lambda a: jnp.asarray(a, dtype=dtype), designs)


@float64
def simulate(designs: Design, controller: ctl.Controller, options: EngineOptions) -> SimResult:
    """Run every variant of `designs` on the thesis model for options.duration_s and return its metrics.

    Args:
      designs: a batch (arrays of shape (n,)); validated before it is simulated.
      controller: the control law, shared by the batch.
      options: mode (vertical only), duration, timestep and precision; MJX's solver settings are unused.

    Returns:
      SimResult with METRIC_NAMES metrics and hop records, as mjx_model.engine.simulate.

    Raises:
      ValueError: options.mode is not "vertical" (the thesis's models are vertical only).
    """
    if options.mode != "vertical":
        raise ValueError(
            f"mode = {options.mode!r} is not allowed for engine 'thesis': only 'vertical' "
            "(the thesis's chapter 3-4 models move along the vertical only)"
        )
    designs = designs.validated()
    if timestep.split_needed(designs, options):  # one call per step and friction structure
        return timestep.simulate_split(simulate, designs, controller, options)
    counter = compile_counter()
    t0 = time.perf_counter()
    fn = _sharded(
        controller, options.n_steps, options.timestep_s, any(friction_key(designs)), options.actuator_model
    )
    compiles_before = counter.seconds
    dz = designs_jax(designs, options.precision)
    out = jax.tree.map(np.asarray, jax.block_until_ready(fn(dz)))
    compile_s = counter.seconds - compiles_before
    return SimResult(
        metrics=metrics.summarise(out, designs),
        hops=metrics.hop_table(out),
        timings_s={"build_s": 0.0, "compile_s": compile_s, "run_s": time.perf_counter() - t0 - compile_s},
    )

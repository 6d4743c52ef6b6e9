"""The MJX engine: a batch of designs + a controller + a duration -> per-variant hop metrics.

One jitted, vmapped `lax.scan` per (mode, timestep, steps, controller, solver options, batch size);
designs enter only as batched mjx.Model fields, so a whole sweep reuses one compiled function. On a
multi-core CPU the batch is split over the XLA host devices that `mjx_model.runtime.configure` makes.
Everything runs under float64 (`runtime.float64`) whatever the process-wide setting. The engine knows
nothing of files or configs.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from mjx_model import controller as ctl
from mjx_model import (
    hopstate,
    metrics,
    motor,
    newton,
    params,
    raibert,
    sharded,
    small_linalg,
    timestep,
    travel,
)
from mjx_model.contract import EngineOptions, SimResult
from mjx_model.mjcf import FOOT_RADIUS_M, Mode, friction_key, friction_template
from mjx_model.mjx_import import mjx, support
from mjx_model.params import Design
from mjx_model.runtime import compile_counter, float64
from mjx_model.tripod import matvec
from mjx_model.variants import batch_model, template


@dataclass(frozen=True)
class ModelIndices:
    """Indices into the model that the observation needs, fixed by the structure."""

    foot_geom: int
    base_body: int
    spring_dof: int
    spring_jnt: int
    spring_qpos: int
    axial_dof: int
    axial_jnt: int
    base_z_dof: int
    n_limit_start: int
    n_contact_start: int
    is_3d: bool
    n_friction_start: int = 0  # the dry-friction rows run from here to n_limit_start
    friction: tuple[bool, bool] = (False, False)  # mjcf.friction_key of the structure
    copies: int = 1  # actuators each modelled actuator stands for (3 in the reduced vertical model)


REDUCED_VERTICAL = True
"""Vertical mode steps mjcf.build_xml's reduced model: the three actuators, alike without hip joints, as
one of three times the force, which steps faster than the three-tendon model (docs/performance.md);
tests/test_reduced_model.py holds it to the full model."""


UNROLL_LINALG = True
"""MJX's step runs with its small Cholesky factorisations and triangular solves written out
(mjx_model.small_linalg) instead of one LAPACK call per variant: about 1.6x the engine's rate with
LAPACK's (benchmarks/bench_peer.py's mjx_lapack)."""


XLA_OPTIONS: dict[str, bool | str] = {
    "xla_cpu_use_fusion_emitters": False,
    "xla_cpu_experimental_ynn_fusion_type": "",
}
"""XLA options of the engine's compile (jax.jit's compiler_options; part of the compile-cache key). XLA's
CPU backend emits each fusion through its MLIR fusion emitters by default; its older emitters, which write
LLVM IR directly, compile this program in about two thirds of the time, step it no slower and take half
the peak memory, with the same metrics to round-off (benchmarks/bench_peer.py's mjx_mlir). No YNNPACK
fusions: XLA would hand the written-out products (small_linalg) to YNNPACK as one kernel each, which
runs them at under half the rate of its own fused loops."""


LOWRANK_NEWTON = True
"""MJX's step with its Newton solver's Hessian applied through the mass matrix's factor (mjx_model.newton)
where the Hessian is too large to write out (3D): the same step to round-off, faster
(benchmarks/bench_peer.py's mjx_solver)."""


def _mjx_step(m, d):
    """mjx.step, its Newton solve by mjx_model.newton when LOWRANK_NEWTON, its small dense factorisations
    written out when UNROLL_LINALG (both read at trace time)."""
    step = newton.step if LOWRANK_NEWTON else mjx.step
    return small_linalg.unrolled(step)(m, d) if UNROLL_LINALG else step(m, d)


def reduced(mode: Mode) -> bool:
    """Whether the engine steps the reduced model in `mode` (REDUCED_VERTICAL, vertical mode only)."""
    return REDUCED_VERTICAL and mode == "vertical"


@functools.lru_cache(maxsize=8)
def model_indices(
    mode: Mode, timestep_s: float, friction: tuple[bool, bool] = (False, False), reduce: bool = False
) -> ModelIndices:
    """Indices of the bodies, joints and constraint rows that observations read (fixed by the structure);
    `reduce`: of the reduced vertical model."""
    m = template(mode, timestep_s, friction, reduced=reduce)
    d = jax.eval_shape(mjx.make_data, mjx.put_model(m))  # the row counts are static: nothing computed
    ne, nf, nl = d._impl.ne, d._impl.nf, d._impl.nl
    base_z = 0 if mode == "vertical" else m.joint("base_free").dofadr[0] + 2
    return ModelIndices(
        foot_geom=m.geom("foot").id,
        base_body=m.body("base").id,
        spring_dof=int(m.joint("spring").dofadr[0]),
        spring_jnt=int(m.joint("spring").id),
        spring_qpos=int(m.joint("spring").qposadr[0]),
        axial_dof=int(m.joint("leg_axial").dofadr[0]),
        axial_jnt=int(m.joint("leg_axial").id),
        base_z_dof=int(base_z),
        n_limit_start=int(ne + nf),
        n_contact_start=int(ne + nf + nl),
        is_3d=mode == "3d",
        n_friction_start=int(ne),
        friction=friction,
        copies=params.N_ACTUATORS // m.nu,
    )


def observe(st: ModelIndices, m, d0, d1, radius_m, damping) -> hopstate.Obs:
    """Observation of state t (d1's forward quantities, d0's velocity) and powers over the step.

    Powers use the step's mean velocity: with M constant over a step, the kinetic energy change of
    semi-implicit Euler is then exactly the sum of force x mean velocity x dt, so the balance closes
    to the (bounded, oscillating) error of the conservative springs instead of drifting with every
    stiff contact.
    """
    v0, v1 = d0.qvel, d1.qvel
    vm = 0.5 * (v0 + v1)
    ke = 0.5 * jnp.dot(v0, support.mul_m(m, d1, v0))
    pe = -jnp.sum(m.body_mass * (d1.xipos @ m.opt.gravity))
    q_spring = d0.qpos[st.spring_qpos] - m.qpos_spring[st.spring_qpos]
    pe_spring = 0.5 * m.jnt_stiffness[st.spring_jnt] * q_spring**2
    row_power = -d1._impl.efc_force * (d1._impl.efc_J @ vm)
    zz = d1.xmat[st.base_body, 2, 2]
    tilt = jnp.degrees(jnp.arccos(jnp.clip(zz, -1.0, 1.0)))
    rim = d1.xpos[st.base_body, 2] - radius_m * jnp.sqrt(jnp.maximum(1.0 - zz**2, 0.0))
    ten_v = d1._impl.ten_velocity
    return hopstate.Obs(
        t=d0.time,
        foot_clearance_m=d1.geom_xpos[st.foot_geom, 2] - FOOT_RADIUS_M,
        base_vz_m_per_s=v0[st.base_z_dof],
        energy_j=ke + pe + pe_spring,
        p_actuator_w=jnp.dot(d1.qfrc_actuator, vm),
        p_damping_w=damping * v0[st.spring_dof] * vm[st.spring_dof],
        p_contact_w=jnp.sum(row_power[st.n_contact_start :]),
        p_stop_w=jnp.sum(row_power[st.n_limit_start : st.n_contact_start]),
        actuator_force_n=jnp.max(jnp.abs(d1.actuator_force)) / st.copies,
        actuator_speed_m_per_s=jnp.max(jnp.abs(ten_v)),
        extension_m=jnp.mean(d1.ten_length - m.tendon_length0),
        tilt_deg=tilt,
        rim_clearance_m=rim,
        finite=jnp.all(jnp.isfinite(d1.qpos)) & jnp.all(jnp.isfinite(v1)),
        max_speed_m_per_s=jnp.max(jnp.abs(v1)),
        p_friction_w=jnp.sum(row_power[st.n_friction_start : st.n_limit_start]),
    )


SUB_BATCH = 512
"""The most variants one device steps at once (sharded.in_sub_batches): a little faster than 256 (and 1024
variants on two devices run whole, without the sub-batch loop), level with 1024; a large batch stepped
all at once runs far slower (8192 at about 0.6x the rate of 1024)."""

_STATE_FIELDS = ("time", "qpos", "qvel", "act", "qacc_warmstart")
"""The fields of mjx.Data that one step integrates from the last."""


def _setup(st: ModelIndices, c: ctl.Controller, dc: bool, m, dz: Design):
    """One variant's constants of the step (rated speed, raibert geometry, release state) and initial
    carry (data, controller, hop, travel and motor-sense states; None where they do not apply)."""
    d = mjx.make_data(m)
    speed = motor.no_load_speed_m_per_s(dz) if dc else params.actuator_speed_m_per_s(dz)
    geo = None
    if c.kind == "raibert" and st.is_3d:
        servo = (m.actuator_gainprm[0, 0], -m.actuator_biasprm[0, 2], params.actuator_force_n(dz))
        if dc:  # the duty loop as a servo (its gain and the back-EMF), forced up to the current limit
            servo = motor.servo_equivalent(dz, m.opt.timestep, jnp)
        geo = raibert.geometry(dz, m.tendon_length0, *servo[:2], speed, servo[2], jnp)
        cs = raibert.init(c, geo, params.stance_time_gravity_s(dz), jnp)
    else:
        cs = ctl.init(_law(st, c), dz.actuator_stroke_m, jnp, dz)
    tr = travel.init(jnp) if st.is_3d else None
    # The motor's measurement of each actuator's length and speed at the state it acts from.
    sense0 = (m.tendon_length0, jnp.zeros_like(m.tendon_length0)) if dc else None
    release = {f: getattr(d, f) for f in _STATE_FIELDS}
    return (speed, geo, release), (d, cs, hopstate.init(jnp, (), dz.drop_height_m), tr, sense0)


@functools.cache
def _raibert_indices() -> raibert.Indices:
    """The 3D model's raibert.Indices (structural: any timestep)."""
    return raibert.indices(template("3d", 0.0005))


def _take(x, index: tuple[int, ...]):
    """x[index] for a tuple of static indices: a slice where they are consecutive (an XLA gather
    otherwise, a kernel of its own in every step)."""
    if index == tuple(range(index[0], index[0] + len(index))):
        return x[index[0] : index[-1] + 1]
    return x[jnp.array(index)]


def _law(st: ModelIndices, c: ctl.Controller) -> ctl.Controller:
    """The vertical law the controller runs: raibert's height law alone in vertical mode."""
    return raibert.pump_law(c) if c.kind == "raibert" and not st.is_3d else c


def _step(st: ModelIndices, c: ctl.Controller, dc: bool, half_time_s: float, m, dz: Design, consts, carry):
    """One variant's step: control, mjx.step, observation, hop logic, travel and parking."""
    speed, geo, release = consts
    d, cs, hs, tr, sense = carry
    dt = m.opt.timestep
    three = geo is not None  # three lengths; in vertical mode its height law alone
    length_cmd = cs.ctrl_m if three else m.tendon_length0 + cs.extension_m
    # the duty in the data's dtype: MJX writes its own float64 into ctrl's
    u = motor.duty(dz, length_cmd, sense[0], sense[1], dt, jnp).astype(d.ctrl.dtype) if dc else None
    d = d.replace(ctrl=u if dc else length_cmd)
    d1 = _mjx_step(m, d)
    obs = observe(st, m, d, d1, dz.base_radius_m, dz.leg_damping_n_s_per_m)
    el = None
    if dc:
        obs, sense, el = _motor_obs(st, obs, dz, u, d, d1, dt)
    hs, touchdown, in_stance = hopstate.update(hs, obs, dt, st.is_3d, jnp)
    if st.is_3d:
        com = d1.subtree_com[st.base_body]
        base_pos = d1.xpos[st.base_body]
        live = hs.status == hopstate.STATUS_OK
        foot = d1.geom_xpos[st.foot_geom]
        flows = travel.step_flows(obs.p_actuator_w, obs.p_electrical_w, el, touchdown, jnp)
        tr = travel.update(tr, live, d.time, com, base_pos, foot, half_time_s, flows, dt, jnp)
    if three:
        ri = _raibert_indices()
        rot = d1.xmat[st.base_body]
        ro = raibert.Obs(
            base_xmat=rot,
            base_omega=matvec(rot, _take(d.qvel, ri.omega_dof)),
            hip_pos=base_pos,
            com=com,
            hip_q=_take(d.qpos, ri.hip_qpos),
            hip_qd=_take(d.qvel, ri.hip_dof),
            axial_m=d.qpos[ri.axial_qpos],
        )
        cs = raibert.command(c, cs, ro, geo, in_stance, touchdown, hs, dt, jnp)
    else:
        law = _law(st, c)
        cs = ctl.command(law, cs, in_stance, touchdown, hs.last_apex_m, speed, dz.actuator_stroke_m, dt, jnp)
    # A variant that has diverged or fallen is parked at its release state, so it costs no NaN
    # arithmetic; only the integrated state needs resetting (the rest is recomputed from it).
    park = hs.status != hopstate.STATUS_OK
    # the carry keeps its types: MJX returns some int64, and its data is float64 under x64 whatever the
    # model's precision, which promotes the states of float32 designs
    d1, cs, hs, tr, sense = jax.tree.map(lambda a, b: b.astype(a.dtype), carry, (d1, cs, hs, tr, sense))
    d1 = d1.replace(**{f: jnp.where(park, release[f], getattr(d1, f)) for f in _STATE_FIELDS})
    return d1, cs, hs, tr, sense


def _rollout(st: ModelIndices, c: ctl.Controller, n_steps: int, timestep_s: float, dc: bool, in_axes):
    """The batch function (m, dz) -> (final hop carry, travel carry, raibert state; None where they do
    not apply) for a batched model with vmap axes `in_axes`. `dc`: the actuators are DC motors
    (mjx_model.motor), their duty set each step from the commanded lengths; `timestep_s`: the step as a
    Python number (hopstate.scan's blocks are part of the program's shape).

    The scan runs over the vmapped step, not vmap over the scan: vmapping a scan re-traces its body
    until the carry's batching settles, at every level of the nested block loop (tracing at 1024
    variants: 4.9 s that way, 2.4 s this way; the same numbers bit for bit)."""
    three = c.kind == "raibert" and st.is_3d
    setup = jax.vmap(functools.partial(_setup, st, c, dc), in_axes=(in_axes, 0))
    step = jax.vmap(
        functools.partial(_step, st, c, dc, 0.5 * n_steps * timestep_s), in_axes=(in_axes, 0, 0, 0)
    )

    def run(m, dz):
        consts, carry0 = setup(m, dz)
        body = lambda carry, _: (step(m, dz, consts, carry), None)  # noqa: E731
        _, cs, hs, tr, _ = hopstate.scan(body, carry0, n_steps, timestep_s, at=2, batched=True)
        return hs, tr, (cs if three else None)

    return run


def _motor_obs(st: ModelIndices, obs: hopstate.Obs, dz: Design, u, d0, d1, dt):
    """The step's observation under dc_motor, the motor's measurement for the next step, and its electrics.

    implicitfast applies the actuator force and the leg damping at the step's end velocity v1, so the
    books take them there: F = G u - B J v1 per actuator (J the tendon Jacobian of state t), damping c v1.
    The next length is measured as l(t) + dt J v1 (exact to O(dt^2) for semi-implicit position updates).
    """
    v_end = d1._impl.ten_J @ d1.qvel
    v_mean = 0.5 * (d1._impl.ten_velocity + v_end)
    el = motor.electrics(dz, u, v_end, v_mean, jnp)  # per modelled actuator, each st.copies alike
    vm = 0.5 * (d0.qvel + d1.qvel)
    n = st.copies
    obs = obs._replace(
        p_actuator_w=n * jnp.sum(el.force_n * v_mean),
        p_damping_w=dz.leg_damping_n_s_per_m * d1.qvel[st.spring_dof] * vm[st.spring_dof],
        actuator_force_n=jnp.max(jnp.abs(el.force_n)),
        p_electrical_w=n * el.p_electrical_w,
        p_copper_w=n * el.p_copper_w,
        p_transmission_w=n * el.p_transmission_w,
        current_sq_a2=n * el.current_sq_a2,
        motor_current_a=el.peak_current_a,
        current_sq_each_a2=el.current_sq_each_a2 if n == 1 else None,  # 3D: each screw its own motor
    )
    return obs, (d1.ten_length + dt * v_end, v_end), el


def _extra(c: ctl.Controller, out, designs: Design, is_3d: bool):
    """The 3D metrics from the rollout's travel carry and raibert state (numpy), or None in vertical mode."""
    _, tr, cs = out
    if not is_3d:
        return None
    target = c.target_velocity_m_per_s if c.kind == "raibert" else (0.0, 0.0)
    mass = params.total_mass_kg(designs)
    return travel.summarise(tr, target, None if cs is None else cs._asdict(), mass, np)


@functools.lru_cache(maxsize=16)
def _compiled(
    st: ModelIndices,
    c: ctl.Controller,
    n_steps: int,
    options: EngineOptions,
    n_dev: int,
    unroll: tuple[bool, int, int, bool],
    xla: tuple[tuple[str, bool | str], ...],
):
    """The jitted batch function, one slice per device (`sharded.batch_jit`); jit's own cache keys it
    further by batch shape. `unroll`: UNROLL_LINALG, small_linalg's sizes and LOWRANK_NEWTON when it is
    traced (a key here, read by _mjx_step); `xla`: XLA_OPTIONS' items."""
    like = Design.stack([friction_template(st.friction)])  # in_axes of the batch's structure
    _, in_axes = batch_model(
        like,
        options.mode,
        options.timestep_s,
        options.iterations,
        options.ls_iterations,
        options.actuator_model,
        st.copies > 1,
    )
    dc = options.actuator_model == "dc_motor"
    fn = _rollout(st, c, n_steps, options.timestep_s, dc, in_axes)
    blocks = hopstate.block_steps(options.timestep_s, n_steps)
    key = repr((st, c, n_steps, options, n_dev, SUB_BATCH, blocks, unroll, xla))
    return sharded.batch_jit(
        fn, (in_axes, 0), n_dev, cache_key=key, sub_batch=SUB_BATCH, compiler_options=dict(xla) or None
    )


def _cast(tree, precision: str):
    """Floating leaves of a pytree in the chosen precision (integer and static fields untouched). A leaf
    to convert becomes numpy: sharded.batch_jit places numpy on the devices without the XLA compile per
    array shape that a conversion by jnp.asarray costs (44 of them, 0.8 s, in a 2048-variant run)."""
    dtype = np.float32 if precision == "float32" else np.float64

    def cast(x):
        if isinstance(x, np.ndarray | jax.Array) and np.issubdtype(x.dtype, np.floating) and x.dtype != dtype:
            return np.asarray(x, dtype=dtype)
        return x

    return jax.tree.map(cast, tree)


def _call(designs: Design, controller: ctl.Controller, options: EngineOptions, dz: Design | None):
    """The compiled batch function and its arguments; `dz` replaces the (sharded) designs when given."""
    ctl.check_mode(controller, options.mode)
    st = model_indices(options.mode, options.timestep_s, friction_key(designs), reduced(options.mode))
    mx, in_axes = batch_model(
        designs,
        options.mode,
        options.timestep_s,
        options.iterations,
        options.ls_iterations,
        options.actuator_model,
        st.copies > 1,
    )
    n_dev = jax.local_device_count() if dz is None else 1  # traced values stay on one device
    xla = tuple(sorted(XLA_OPTIONS.items()))
    unroll = (UNROLL_LINALG, small_linalg.MAX_N, small_linalg.MAX_DOT_K, LOWRANK_NEWTON)
    fn = _compiled(st, controller, options.n_steps, options, n_dev, unroll, xla)
    mx = _cast(mx, options.precision)
    dz = _cast(jax.tree.map(np.asarray, designs) if dz is None else dz, options.precision)
    return fn, (mx, dz)


@float64
def final_hopstate(
    designs: Design, controller: ctl.Controller, options: EngineOptions, traced: Design | None = None
) -> hopstate.HopState:
    """The final hop carry of every variant as jax arrays, differentiable in forward mode (jax.jvp).

    The mjx.Model is built from the concrete `designs` (mj_setConst runs natively, so model fields are
    not traceable); `traced` (jax arrays of the same batch, default `designs`) is what the step reads
    directly: the controller's rated speed (lead_m x motor_speed_rev_per_s) and stroke, and the
    release height, base radius and damping of the bookkeeping. So jax.jvp through `traced` gives exact
    derivatives w.r.t. parameters that enter only there (motor_speed_rev_per_s, actuator_stroke_m).

    Args:
      designs: a batch (numpy arrays of shape (n,)); validated.
      controller: the control law.
      options: mode, duration, timestep and solver settings.
      traced: the same batch as jax arrays (possibly traced), or None.

    Returns:
      hopstate.HopState with leading axis n (see mjx_model.metrics.summarise for the metrics).
    """
    fn, args = _call(designs.validated(), controller, options, traced)
    return fn(*args)[0]


@float64
def simulate(designs: Design, controller: ctl.Controller, options: EngineOptions) -> SimResult:
    """Run every variant of `designs` for options.duration_s and return its metrics.

    Args:
      designs: a batch (arrays of shape (n,)); validated before it is simulated.
      controller: the control law, shared by the batch.
      options: mode, duration, timestep and solver settings.

    Returns:
      SimResult with METRIC_NAMES metrics and hop records; timings_s splits model building,
      compilation (first call of a shape) and simulation.
    """
    designs = designs.validated()
    if timestep.split_needed(designs, options):  # one call per step and friction structure
        return timestep.simulate_split(simulate, designs, controller, options)
    counter = compile_counter()
    t0 = time.perf_counter()
    fn, args = _call(designs, controller, options, None)
    t1 = time.perf_counter()
    compiles_before = counter.seconds
    out = fn(*args)
    out = jax.tree.map(np.asarray, jax.block_until_ready(out))
    t2 = time.perf_counter()
    compile_s = counter.seconds - compiles_before
    extra = _extra(controller, out, designs, options.mode == "3d")
    return SimResult(
        metrics=metrics.summarise(out[0], designs, extra),
        hops=metrics.hop_table(out[0]),
        timings_s={"build_s": t1 - t0, "compile_s": compile_s, "run_s": t2 - t1 - compile_s},
    )

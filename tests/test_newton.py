"""mjx_model.newton: MJX's Newton solve with its Hessian applied by Woodbury's identity, held to MJX's own.

The states are the 3D thesis robot's (both actuator models) from a native drop: in flight, at touchdown
and through stance, each also with its body's velocities perturbed so that the foot slides, sticks or
lifts, which puts the contact in every zone of the elliptic cone (the test asserts that it does).

How the tolerances are chosen. Two exact methods solve H x = g in floating point: MJX factors H, newton
applies M^-1 and a small system. Each is backward stable, so each lands within a few units of round-off
of the true x relative to its condition: |x - x*| <= k eps cond(H) |x|. The tolerance is ULPS eps
cond(H) max|x|, with cond(H) computed per state from MJX's own Hessian (about 360 here: 5e-12 relative).
The bound is a worst case; measured, the two agree to 1.2e-15 relative, well inside it on any CPU's
vector code. The curvature's square root B B' is a few products of the
same numbers as MJX's cone Hessian, so it is held to ULPS eps max|C|. A change in the method moves the
results by far more: `test_a_wrong_curvature_is_seen` drops the sliding cone's second column and fails.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_model import engine, newton, runtime, small_linalg, variants
from mjx_model.draws import THESIS_ROBOT
from mjx_model.mjx_import import mjx, mjx_solver
from mjx_model.params import Design

ULPS = 64
"""Units of round-off allowed, relative to cond(H) |x| (see above)."""
EPS = np.finfo(np.float64).eps


def _states(m: mujoco.MjModel, home: np.ndarray, n_steps: int = 900, every: int = 30) -> list[mujoco.MjData]:
    """Native states of a drop under the `home` command, each also with perturbed body velocities."""
    rng = np.random.default_rng(0)
    d = mujoco.MjData(m)
    d.ctrl[:] = home
    mujoco.mj_forward(m, d)
    out = []
    for k in range(n_steps):
        mujoco.mj_step(m, d)
        if k % every == 0:
            out.append(_copy(m, d))
            for scale in (0.05, 0.5):
                p = _copy(m, d)
                p.qvel[:6] += scale * rng.standard_normal(6)
                out.append(p)
    return out


def _copy(m: mujoco.MjModel, d: mujoco.MjData) -> mujoco.MjData:
    c = mujoco.MjData(m)
    c.qpos[:], c.qvel[:], c.act[:], c.ctrl[:] = d.qpos, d.qvel, d.act, d.ctrl
    c.qacc_warmstart[:], c.time = d.qacc_warmstart, d.time
    return c


def _smooth(m, d):
    """MJX's stages before its constraint solve."""
    d = mjx.fwd_position(m, d)
    d = mjx.fwd_velocity(m, d)
    d = mjx.fwd_actuation(m, d)
    return mjx.fwd_acceleration(m, d)


def _both_gradients(m, d):
    """From MJX's first solver context: its Mgrad and Hessian, newton's Mgrad, and C both ways."""
    d = _smooth(m, d)
    ctx = mjx_solver.Context.create(m, d, grad=True)
    ours = newton._Inverse(m, d).gradient(m, d, ctx)
    b = newton._columns(m, d, ctx)
    c_mjx = jnp.diag(d._impl.efc_D * ctx.active)
    dim = d._impl.contact.dim
    for i, adr in enumerate(d._impl.contact.efc_address[dim > 1]):
        c_mjx = c_mjx.at[adr : adr + 3, adr : adr + 3].add(ctx.h[i, :3, :3])
    j = d._impl.efc_J
    hessian = d._impl.M + j.T @ c_mjx @ j
    u = ctx.u[:, :3]
    t = jnp.sqrt(u[:, 1] ** 2 + u[:, 2] ** 2)
    mu, n = ctx.fri[:, 0], u[:, 0]
    zone = jnp.where((t <= 0) & (n < 0) | (t > 0) & (mu * n + t <= 0), 0, jnp.where(n < mu * t, 1, 2))
    return dict(mjx=ctx.Mgrad, ours=ours.Mgrad, hessian=hessian, c_mjx=c_mjx, c_ours=b @ b.T, zone=zone[0])


@functools.cache
def _case(actuator_model: str):
    """The 3D model on the MJX side and its states, stacked, and both solves' results on them."""
    runtime.configure(quiet=True)
    robot = Design.from_catalogue("CARE33H", **THESIS_ROBOT)
    (m,) = variants.native_models(Design.stack([robot]), "3d", 0.0005, actuator_model, False)
    variants.put_options(m, 2, 1)
    home = m.tendon_length0[: m.nu].copy() if actuator_model == "ideal" else np.zeros(m.nu)  # or no duty
    states = _states(m, home)
    with jax.enable_x64(True):
        mx = mjx.put_model(m)
        dx = jax.tree.map(lambda *xs: jnp.stack(xs), *[mjx.put_data(m, s) for s in states])
        grads = jax.jit(jax.vmap(_both_gradients, in_axes=(None, 0)))(mx, dx)
        steps = {
            "newton": jax.jit(jax.vmap(small_linalg.unrolled(newton.step), in_axes=(None, 0)))(mx, dx),
            "mjx": jax.jit(jax.vmap(small_linalg.unrolled(mjx.step), in_axes=(None, 0)))(mx, dx),
        }
    return mx, dx, jax.tree.map(np.asarray, grads), jax.tree.map(np.asarray, steps)


MODELS = ("ideal", "dc_motor")


@pytest.mark.parametrize("actuator_model", MODELS)
def test_the_engine_steps_newton_in_3d_and_mjx_in_vertical_mode(actuator_model):
    mx, dx, _, _ = _case(actuator_model)
    assert newton.applies(mx, dx)
    robot = Design.from_catalogue("CARE33H", **THESIS_ROBOT)
    (m,) = variants.native_models(Design.stack([robot]), "vertical", 0.0005, actuator_model, True)
    with jax.enable_x64(True):
        assert not newton.applies(mjx.put_model(m), mjx.make_data(m))  # its 3x3 Hessian is written out
    assert engine.LOWRANK_NEWTON


@pytest.mark.parametrize("actuator_model", MODELS)
def test_the_states_visit_every_zone_of_the_cone(actuator_model):
    _, _, g, _ = _case(actuator_model)
    assert set(np.unique(g["zone"])) == {0, 1, 2}  # bottom (sticking), middle (sliding), top (lifting)


@pytest.mark.parametrize("actuator_model", MODELS)
def test_the_curvature_is_mjx_cone_hessian(actuator_model):
    _, _, g, _ = _case(actuator_model)
    scale = np.abs(g["c_mjx"]).max(axis=(1, 2), keepdims=True)
    assert np.all(np.abs(g["c_ours"] - g["c_mjx"]) <= ULPS * EPS * scale)


@pytest.mark.parametrize("actuator_model", MODELS)
def test_the_newton_direction_is_mjx(actuator_model):
    _, _, g, _ = _case(actuator_model)
    cond = np.linalg.cond(g["hessian"])
    scale = np.abs(g["mjx"]).max(axis=1)
    err = np.abs(g["ours"] - g["mjx"]).max(axis=1)
    assert np.all(err <= ULPS * EPS * cond * scale)


@pytest.mark.parametrize("actuator_model", MODELS)
def test_the_solve_is_mjx_solve(actuator_model):
    # qacc is the warm start plus at most `iterations` line-search steps along directions that each agree
    # to the bound above, so its difference is within (iterations + 1) times that bound.
    # (A step's qacc is its forward pass's, the solver's result; the integrator keeps its own.)
    mx, _, g, steps = _case(actuator_model)
    bound = (mx.opt.iterations + 1) * ULPS * EPS * np.linalg.cond(g["hessian"])
    ours, theirs = steps["newton"].qacc, steps["mjx"].qacc
    assert np.all(np.abs(ours - theirs).max(axis=1) <= bound * np.abs(theirs).max(axis=1))


def test_the_step_is_mjx_step():
    # The ideal servo's Euler step: qvel + dt qacc, then qpos + dt qvel (the free joint's quaternion by
    # MJX's own integration): each adds dt times the difference before it and a few units of round-off
    # of its own numbers.
    mx, _, g, steps = _case("ideal")
    dt = float(mx.opt.timestep)
    bound = (mx.opt.iterations + 1) * ULPS * EPS * np.linalg.cond(g["hessian"])
    dv = dt * bound * np.abs(steps["mjx"].qacc).max(axis=1) + 4 * EPS * np.abs(steps["mjx"].qvel).max(axis=1)
    dq = dt * dv + 4 * EPS * np.abs(steps["mjx"].qpos).max(axis=1)
    assert np.all(np.abs(steps["newton"].qvel - steps["mjx"].qvel).max(axis=1) <= dv)
    assert np.all(np.abs(steps["newton"].qpos - steps["mjx"].qpos).max(axis=1) <= dq)


def test_a_wrong_curvature_is_seen(monkeypatch):
    mx, dx, g, _ = _case("ideal")
    full = newton._columns
    across = int(dx._impl.contact.efc_address[0]) + 1  # the sliding cone's column across its tangent
    monkeypatch.setattr(newton, "_columns", lambda m, d, ctx: full(m, d, ctx).at[:, across].set(0.0))
    with jax.enable_x64(True):
        wrong = jax.tree.map(np.asarray, jax.jit(jax.vmap(_both_gradients, in_axes=(None, 0)))(mx, dx))
    cond = np.linalg.cond(g["hessian"])
    err = np.abs(wrong["ours"] - g["mjx"]).max(axis=1)
    assert np.any(err > 1e6 * ULPS * EPS * cond * np.abs(g["mjx"]).max(axis=1))

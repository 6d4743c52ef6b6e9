"""`mjx.step` with its Newton solver's Hessian applied through the mass matrix's factor and a small system.

MJX's Newton solver (`mujoco.mjx._src.solver`) forms the Hessian H = M + J' C J (M the mass matrix, J the
constraint rows' Jacobian, C their cost's curvature) and factors it at the start and after every
iteration: for the 3D hopper a 10x10 Cholesky factorisation and two triangular solves, each one LAPACK
call per variant, three a step at two iterations. With C = B B' (B square, a column per row), Woodbury's
identity solves H x = g as x = y - M^-1 J' B z, y = M^-1 g, (I + B' A B) z = B' J y, A = J M^-1 J':
M^-1 and A once a step from the factor of M that MJX already has, then per iteration a factorisation of
the rows' size (5x5 for the 3D hopper) that `mjx_model.small_linalg` writes out. Everything else is MJX's
own solver: the warm start, the line search, the constraint update, the loop and its stopping test. The
direction is the same to round-off (tests/test_newton.py).

B: each active quadratic row's sqrt(D), and for an elliptic condim-3 contact in the cone's middle zone
two rank-one columns, the curvature of (Dm / 2)(n - mu t)^2 along the cone's gradient and across its
tangent (Dm g g' + Dm mu (mu t - n) / t w w' in the cone's scaled coordinates): MJX's cone Hessian as a
sum of squares. Other contact dimensions keep MJX's own solver.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco

from mjx_model import small_linalg
from mjx_model.mjx_import import mjx, mjx_math, mjx_solver

_INTEGRATORS = {
    mjx.IntegratorType.EULER: mjx.euler,
    mjx.IntegratorType.IMPLICITFAST: mjx.implicit,
}
"""The integrators that run after `forward` (RK4 runs MJX's own forward inside its stages)."""


def applies(m, d) -> bool:
    """Whether `step` takes this module's solve: a Newton solver whose Hessian is too large for
    small_linalg to write out (a smaller one gains nothing), pyramidal or condim-1/3 elliptic contacts,
    constraint rows, and an integrator that calls forward once."""
    if m.opt.solver != mjx.SolverType.NEWTON or m.opt.integrator not in _INTEGRATORS:
        return False
    if m.nv <= small_linalg.MAX_N or d._impl.efc_J.size == 0:
        return False
    dims = d._impl.contact.dim
    return m.opt.cone == mjx.ConeType.PYRAMIDAL or all(int(k) in (1, 3) for k in dims)


def _columns(m, d, ctx) -> jax.Array:
    """B of the constraint rows' curvature C = B B' (nefc x nefc), at the context's constraint state: a
    contact's own three columns hold its rows' sqrt(D) when it sticks (the cone's bottom zone) and its
    two rank-one columns when it slides (the middle zone, where MJX leaves its rows inactive)."""
    efc_d = d._impl.efc_D
    b = jnp.diag(jnp.sqrt(efc_d * ctx.active))
    if m.opt.cone == mjx.ConeType.ELLIPTIC:
        dim = d._impl.contact.dim
        for i, adr in enumerate(d._impl.contact.efc_address[dim > 1]):
            fri, u = ctx.fri[i, :3], ctx.u[i, :3]
            mu, n = fri[0], u[0]
            t = mjx_math.norm(u[1:])
            middle = (t > 0) & (n < mu * t) & (mu * n + t > 0)
            t = jnp.maximum(t, mujoco.mjMINVAL)
            along = jnp.stack([1.0, -mu * u[1] / t, -mu * u[2] / t])
            across = jnp.stack([0.0, -u[2] / t, u[1] / t])
            scale = jnp.sqrt(jnp.maximum(ctx.dm[i] * jnp.stack([1.0, mu * (mu * t - n) / t]), 0.0))
            cone = fri[:, None] * jnp.stack([along, across, jnp.zeros(3)], axis=1) * jnp.append(scale, 0.0)
            rows = slice(adr, adr + 3)
            b = b.at[rows, rows].set(jnp.where(middle, cone, b[rows, rows]))
    return b


class _Inverse:
    """M^-1, M^-1 J' and A = J M^-1 J' of one step (the constraint rows do not change within a solve).
    M^-1 = U^-1 U^-T from MJX's factor M = U'U, U^-1 by back substitution written out: as a LAPACK
    triangular solve with a matrix right-hand side, two host devices of 256 variants each hung in
    XLA's CPU thread pool (jaxlib 0.10), and as ten solves of one column each it costs more than it
    saves."""

    def __init__(self, m, d) -> None:
        upper = d._impl.qLD
        eye = jnp.eye(m.nv, dtype=upper.dtype)
        uinv = small_linalg.triangular_solve(
            upper, eye, left_side=True, lower=False, transpose_a=False, unit_diagonal=False
        )
        self.minv = uinv @ uinv.T
        self.minv_jt = self.minv @ d._impl.efc_J.T
        self.a = d._impl.efc_J @ self.minv_jt

    def gradient(self, m, d, ctx):
        """MJX's `_update_gradient` for Newton: the gradient and H^-1 times it, by Woodbury's identity."""
        grad = ctx.Ma - d.qfrc_smooth - ctx.qfrc_constraint
        b = _columns(m, d, ctx)
        y = self.minv @ grad
        g = jnp.eye(b.shape[1], dtype=b.dtype) + b.T @ self.a @ b
        z = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(g, lower=True), b.T @ (d._impl.efc_J @ y))
        return ctx.replace(grad=grad, Mgrad=y - self.minv_jt @ (b @ z))


def solve(m, d):
    """`mujoco.mjx._src.solver.solve` for Newton, its Hessian solves by `_Inverse.gradient`."""
    inverse = _Inverse(m, d)

    def cond(ctx) -> jax.Array:
        improvement = mjx_solver._rescale(m, d, ctx.prev_cost - ctx.cost)
        gradient = mjx_solver._rescale(m, d, mjx_math.norm(ctx.grad))
        done = ctx.solver_niter >= m.opt.iterations
        done |= improvement < m.opt.tolerance
        done |= gradient < m.opt.tolerance
        return ~done

    def body(ctx):
        ctx = mjx_solver._linesearch(m, d, ctx)
        ctx = mjx_solver._update_constraint(m, d, ctx)
        ctx = inverse.gradient(m, d, ctx)
        return ctx.replace(search=-ctx.Mgrad, solver_niter=ctx.solver_niter + 1)

    qacc = d.qacc_smooth
    if not m.opt.disableflags & mjx.DisableBit.WARMSTART:
        warm = mjx_solver.Context.create(m, d.replace(qacc=d.qacc_warmstart), grad=False)
        smooth = mjx_solver.Context.create(m, d.replace(qacc=d.qacc_smooth), grad=False)
        qacc = jnp.where(warm.cost < smooth.cost, d.qacc_warmstart, d.qacc_smooth)
    d = d.replace(qacc=qacc)
    ctx = inverse.gradient(m, d, mjx_solver.Context.create(m, d, grad=False))
    ctx = ctx.replace(search=-ctx.Mgrad)
    ctx = body(ctx) if m.opt.iterations == 1 else jax.lax.while_loop(cond, body, ctx)
    return d.tree_replace(
        {"qfrc_constraint": ctx.qfrc_constraint, "qacc": ctx.qacc, "_impl.efc_force": ctx.efc_force}
    )


def step(m, d):
    """`mjx.step`, its constraint solve by this module's `solve` where it `applies`."""
    if not applies(m, d):
        return mjx.step(m, d)
    d = mjx.fwd_position(m, d)
    d = mjx.sensor_pos(m, d)
    d = mjx.fwd_velocity(m, d)
    d = mjx.sensor_vel(m, d)
    d = mjx.fwd_actuation(m, d)
    d = mjx.fwd_acceleration(m, d)
    d = mjx.sensor_acc(m, solve(m, d))  # applies: there are constraint rows
    return _INTEGRATORS[m.opt.integrator](m, d)

"""Chapter 4.1: fixed-final-state minimum-energy stance control (Q = 0, S = 0, T = T_stance) by the Gramian.

Linear stance model (4.31)-(4.35), derived from L = 1/2 M1 y1'^2 + 1/2 M2 y2'^2 - g (M1 y1 + M2 y2)
- 1/2 K_G y1^2 - 1/2 K_L d^2 with d = k0 + u - (y2 - y1) the spring compression (the actuator's
displacement u in series lengthens the leg) and Q_1 = -B_G y1':
  M1 y1'' = -M1 g - K_G y1 - B_G y1' - K_L d,      M2 y2'' = -M2 g + K_L d,
so x' = A x + B u + c with x = (y1, y1', y2, y2'), B = (0, -K_L / M1, 0, K_L / M2) as printed, and
c = (0, -g - K_L k0 / M1, 0, -g + K_L k0 / M2) (the printed affine term drops the foot's -g, and the
printed transformation writes x1 = y2 for y1). The foot stays on the (linear) ground throughout.

For J = 1/2 int u^2 dt (R = 1) and x(T) fixed, (4.16)-(4.23) give u*(t) = B^T e^{A^T (T - t)} W^-1 e,
e = x_T - x_free(T), W = int_0^T e^{A s} B B^T e^{A^T s} ds the controllability Gramian, and the least
cost J* = 1/2 e^T W^-1 e. All in float64 (W is badly conditioned: the foot's ground mode is fast).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.linalg import expm

from mjx_model import params
from mjx_model.params import GRAVITY_M_PER_S2 as G
from mjx_model.params import Design


class StanceModel(NamedTuple):
    """x' = A x + B u + c over one stance, with its boundary states and duration."""

    a: jax.Array
    b: jax.Array
    c: jax.Array
    x0: jax.Array
    x_target: jax.Array
    duration_s: jax.Array


def stance_model(d: Design, h_prev_m: float, h_next_m: float, duration_s: float | None = None) -> StanceModel:
    """The linear stance model of a design and the boundary states for a hop from H_{i-1} to H_i.

    M1 = foot, M2 = sprung mass, K_L, K_G, B_G from the design; k0 = leg rest length. At touchdown the
    foot has just stopped (perfectly inelastic, (3.22)) on the unloaded ground, the body falls at
    sqrt(2 g H_{i-1}); at lift-off the foot is again at rest on the unloaded ground and the body rises
    at (M1 + M2) / M2 sqrt(2 g H_i), so that after the pick-up (3.39) the hopper reaches H_i. The spring
    is at rest length at both ends. (The printed boundary states give the foot the body's speed at both
    ends, which a foot standing on the ground cannot have.)

    Args:
      d: a scalar design.
      h_prev_m: previous hop height H_{i-1} (foot clearance at apex).
      h_next_m: desired hop height H_i.
      duration_s: the stance T; the thesis's pi sqrt(M2 / K_L) (2.20) by default. That drops gravity, so
        the input must also shorten the stance to it, which is most of the cost of a small change.
    """
    with jax.enable_x64(True):
        m1 = jnp.asarray(d.foot_mass_kg, jnp.float64)
        m2 = jnp.asarray(params.sprung_mass_kg(d), jnp.float64)
        kl, kg, bg = (
            jnp.asarray(x, jnp.float64)
            for x in (d.spring_k_n_per_m, d.ground_k_n_per_m, d.ground_damping_n_s_per_m)
        )
        k0 = jnp.asarray(d.leg_rest_length_m, jnp.float64)
        a = jnp.array(
            [
                [0.0, 1.0, 0.0, 0.0],
                [-(kg + kl) / m1, -bg / m1, kl / m1, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [kl / m2, 0.0, -kl / m2, 0.0],
            ]
        )
        b = jnp.array([0.0, -kl / m1, 0.0, kl / m2])
        c = jnp.array([0.0, -G - kl * k0 / m1, 0.0, -G + kl * k0 / m2])
        v_td = jnp.sqrt(2.0 * G * h_prev_m)
        v_lo = (m1 + m2) / m2 * jnp.sqrt(2.0 * G * h_next_m)
        x0 = jnp.array([0.0, 0.0, k0, -v_td])
        xt = jnp.array([0.0, 0.0, k0, v_lo])
        t = jnp.pi * jnp.sqrt(m2 / kl) if duration_s is None else jnp.asarray(duration_s, jnp.float64)
        return StanceModel(a, b, c, x0, xt, t)


def _free_response(a, c, x0, t):
    """x(t) with u = 0: e^{At} x0 + int_0^t e^{As} ds c (augmented exponential)."""
    n = a.shape[0]
    aug = jnp.zeros((n + 1, n + 1)).at[:n, :n].set(a).at[:n, n].set(c)
    e = expm(aug * t)
    return e[:n, :n] @ x0 + e[:n, n]


def gramian(a, b, t, doublings: int = 16):
    """W(t) = int_0^t e^{As} B B^T e^{A^T s} ds by doubling: W(2h) = W(h) + e^{Ah} W(h) e^{A^T h}.

    The start W(t / 2^doublings) comes from Van Loan's block exponential, whose entries e^{-At} would
    overflow over a whole stance (the ground mode decays at B_G / 2 M1, some 300 /s); each doubling is
    exact, so the only error is the start's, at machine precision.
    """
    n = a.shape[0]
    h = t / 2.0**doublings
    blk = jnp.zeros((2 * n, 2 * n)).at[:n, :n].set(-a).at[:n, n:].set(jnp.outer(b, b)).at[n:, n:].set(a.T)
    e = expm(blk * h)
    w = e[n:, n:].T @ e[:n, n:]
    phi = expm(a * h)
    for _ in range(doublings):
        w = w + phi @ w @ phi.T
        phi = phi @ phi
    return w


class MinEnergyInput(NamedTuple):
    """The optimal open-loop input u*(t) = B^T e^{A^T (T - t)} nu and its least cost 1/2 int u^2 dt."""

    nu: jax.Array  # W^-1 e, so u*(t) = B^T e^{A^T (T - t)} nu = -B^T lambda(t)
    cost_m2_s: jax.Array
    gramian_condition: jax.Array


def min_energy_input(m: StanceModel) -> MinEnergyInput:
    """Solve (4.18)-(4.23) for the stance model m (R = 1: the cost is in m^2 s of actuator displacement)."""
    with jax.enable_x64(True):
        t = m.duration_s
        w = gramian(m.a, m.b, t)
        e = m.x_target - _free_response(m.a, m.c, m.x0, t)
        # W is symmetric positive definite but spans many decades: scale it to unit diagonal first.
        s = 1.0 / jnp.sqrt(jnp.diag(w))
        ws = w * s[:, None] * s[None, :]
        nu = s * jnp.linalg.solve(ws, s * e)
        return MinEnergyInput(nu, 0.5 * e @ nu, jnp.linalg.cond(ws))


def input_at(m: StanceModel, sol: MinEnergyInput, t_s):
    """u*(t) at times t_s (any shape)."""
    with jax.enable_x64(True):

        def one(t):
            return m.b @ (expm(m.a.T * (m.duration_s - t)) @ sol.nu)

        t_s = jnp.asarray(t_s, jnp.float64)
        return jax.vmap(one)(t_s.ravel()).reshape(t_s.shape)


def discretised(m: StanceModel, n_segments: int):
    """Exact zero-order-hold map of n piecewise-constant inputs to x(T): x(T) = x_free(T) + Gamma u.

    Returns:
      (Gamma (4, n), x_free(T), segment length): the constraint any generic optimiser must meet.
    """
    with jax.enable_x64(True):
        h = m.duration_s / n_segments
        n = m.a.shape[0]
        aug = jnp.zeros((n + 1, n + 1)).at[:n, :n].set(m.a).at[:n, n].set(m.b)
        e = expm(aug * h)
        phi, gam = e[:n, :n], e[:n, n]
        cols = [gam]
        for _ in range(n_segments - 1):
            cols.append(phi @ cols[-1])
        big = jnp.stack(cols[::-1], axis=1)  # segment k acts through phi^(n-1-k)
        return big, _free_response(m.a, m.c, m.x0, m.duration_s), h

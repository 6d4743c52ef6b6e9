"""Chapter 7's Simulink cases (7.1 spring-mass, 7.2 damper, 7.3 force, 7.5 ramp) by RK4, with energy books."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_model.params import GRAVITY_M_PER_S2 as G
from mjx_model.thesis.integrate import rk4_step
from mjx_model.thesis.models import Ch7Params, ch7_accel, ch7_potential_j


class Ch7Run(NamedTuple):
    """Time series (n_steps,) of one run; works are cumulative from release."""

    t_s: jax.Array
    x_m: jax.Array  # clearance of the leg's end at spring rest
    v_m_per_s: jax.Array
    u_m: jax.Array  # actuator displacement
    energy_j: jax.Array  # 1/2 M v^2 + M g x + 1/2 k max(u - x, 0)^2
    actuator_work_j: jax.Array  # int k (u - x) u' dt
    force_work_j: jax.Array  # int F x' dt
    damper_loss_j: jax.Array  # int c (u' - x')^2 dt


def simulate(p: Ch7Params, drop_m: float, duration_s: float, dt_s: float = 1e-5) -> Ch7Run:
    """Drop the chapter-7 hopper from drop_m and integrate by RK4; the ramp is held at 0 in flight (7.5).

    The ramp u' = ramp_speed_m_per_s runs from touchdown until u reaches ramp_stroke_m; u returns to 0
    as soon as the leg leaves the ground. The works are integrated with the state, so the energy
    balance E(t) - E(0) = W_actuator + W_force - loss_damper checks the dynamics independently.
    """
    n = int(round(duration_s / dt_s))

    def f(_, y):
        x, v, u, wa, wf, ld = y
        contact = u - x > 0.0
        udot = jnp.where(contact & (u < p.ramp_stroke_m), p.ramp_speed_m_per_s, 0.0)
        a = ch7_accel(x, v, u, udot, p)
        spring = jnp.where(contact, p.spring_k_n_per_m * (u - x), 0.0)
        push = jnp.where(contact & (v > 0.0), p.force_n, 0.0)
        damp = jnp.where(contact, p.damping_n_s_per_m * (udot - v) ** 2, 0.0)
        return (
            v,
            a,
            udot,
            (spring + p.damping_n_s_per_m * jnp.where(contact, udot - v, 0.0)) * udot,
            push * v,
            damp,
        )

    def step(carry, _):
        t, y = carry
        x, v, u, *rest = rk4_step(f, t, y, dt_s)
        u = jnp.where(u - x > 0.0, u, 0.0)  # held at 0 in flight
        y1 = (x, v, u, *rest)
        return (t + dt_s, y1), (t + dt_s, *y1)

    z = jnp.zeros(())
    y0 = (jnp.asarray(drop_m, float), z, z, z, z, z)
    _, (t, x, v, u, wa, wf, ld) = jax.lax.scan(step, (0.0, y0), None, length=n)
    energy = 0.5 * p.mass_kg * v**2 + ch7_potential_j(x, u, p)
    return Ch7Run(t, x, v, u, energy, wa, wf, ld)


def apexes_m(run: Ch7Run) -> jax.Array:
    """Clearances at each apex (v turning from + to - in flight), in order; NaN-padded to the run length."""
    top = (run.v_m_per_s[:-1] > 0.0) & (run.v_m_per_s[1:] <= 0.0) & (run.x_m[1:] > 0.0)
    idx = jnp.nonzero(top, size=top.shape[0], fill_value=-1)[0]
    return jnp.where(idx >= 0, run.x_m[idx + 1], jnp.nan)


def static_deflection_m(p: Ch7Params):
    """Where the damped hopper settles (7.2): x = -M g / k."""
    return -p.mass_kg * G / p.spring_k_n_per_m

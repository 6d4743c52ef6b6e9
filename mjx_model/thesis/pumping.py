"""Chapter 7.4: the apex recursion (7.14) and the hop-by-hop simulation with perfectly inelastic foot impacts.

The hopper is the chapter-3 model with the screw held (its actuator is position-servoed): the sprung mass
M on the spring, the foot m_u hanging on the stop in flight. Touchdown stops the foot dead (3.22). At
lift-off the foot must be picked up; two rules:
  - "momentum": the stop jerks it up plastically, z'+ = mu z'- (3.39)-(3.41), mu = M / (M + m_u);
  - "energy": the whole hopper leaves together with the stance's energy, z'+ = sqrt(mu) z'-: the
    assumption behind (7.10)-(7.14) ("no further energy loss occurs till the next touchdown").
In clearance terms (e = h - l0) (7.14) reads e_n = mu e_{n-1}; with the momentum rule the same
derivation gives e_n = mu^2 e_{n-1}. Momentum is what a stop can do (it cannot add the lost energy back),
so (7.14) over-estimates the apex by a factor 1/mu per hop.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp

from mjx_model.params import GRAVITY_M_PER_S2 as G
from mjx_model.thesis.integrate import rk4_step
from mjx_model.thesis.models import Ch7Params, ch7_stance_accel

LiftoffRule = Literal["momentum", "energy"]
LIFTOFF_RULES: tuple[str, ...] = ("momentum", "energy")
_UP, _DOWN, _STANCE = 0, 1, 2


def recursion_7_14(h_prev_m, body_kg, leg_kg, rest_length_m):
    """(7.14) h_n = (M h_{n-1} + m l0) / (M + m): body height at apex after one passive hop."""
    return (body_kg * h_prev_m + leg_kg * rest_length_m) / (body_kg + leg_kg)


def recursion_momentum(h_prev_m, body_kg, leg_kg, rest_length_m):
    """The same hop with lift-off by momentum (3.39): h_n - l0 = mu^2 (h_{n-1} - l0), mu = M / (M + m)."""
    mu = body_kg / (body_kg + leg_kg)
    return rest_length_m + mu**2 * (h_prev_m - rest_length_m)


class Hops(NamedTuple):
    """Per-hop records of simulate_hops, each (n_hops,): NaN where not reached."""

    apex_m: jax.Array  # foot clearance at apex after lift-off i
    stance_s: jax.Array
    touchdown_speed_m_per_s: jax.Array
    liftoff_speed_m_per_s: jax.Array  # sprung mass at the end of stance, before the pick-up
    impact_loss_j: jax.Array  # (3.22)
    liftoff_loss_j: jax.Array


def simulate_hops(
    sprung_kg: float,
    foot_kg: float,
    spring_k_n_per_m: float,
    drop_m: float,
    n_hops: int,
    rule: LiftoffRule = "momentum",
    dt_s: float = 1e-4,
    damping_n_s_per_m: float = 0.0,
) -> Hops:
    """Drop the hopper from a foot clearance drop_m and record n_hops hops (RK4 with located events).

    Each step integrates the current phase (stance: spring + damper, flight: free fall) by RK4; a step
    that crosses an event (touchdown x = 0 down, lift-off x = 0 up, apex x' = 0) is shortened to end on
    it by Newton iterations on the step length, and the event's jump is applied there.

    Args:
      sprung_kg: mass on the spring (thesis M).
      foot_kg: unsprung mass (thesis m, m_u).
      spring_k_n_per_m: leg spring.
      drop_m: foot clearance at release.
      n_hops: hops to record.
      rule: lift-off rule, "momentum" (3.39) or "energy" (7.14's assumption).
      dt_s: step.
      damping_n_s_per_m: viscous damping across the spring (7.2).

    Returns:
      Hops records.
    """
    if rule not in LIFTOFF_RULES:
        raise ValueError(f"rule = {rule!r} is not allowed: one of {', '.join(LIFTOFF_RULES)}")
    p = Ch7Params(sprung_kg, spring_k_n_per_m, damping_n_s_per_m)
    mu = sprung_kg / (sprung_kg + foot_kg)
    keep = mu if rule == "momentum" else jnp.sqrt(mu)
    w = jnp.sqrt(spring_k_n_per_m / sprung_kg)
    t_hop = 2.0 * jnp.pi / w + 2.0 * jnp.sqrt(2.0 * drop_m / G)  # bounds one stance plus one flight
    n_steps = int(float(n_hops * t_hop / dt_s)) + 10

    def rhs(phase):
        def f(_, y):
            x, v = y
            a = jnp.where(phase == _STANCE, ch7_stance_accel(x, v, 0.0, 0.0, p), -G)
            return (v, a)

        return f

    def event(phase, y):
        x, v = y
        g = jnp.where(phase == _UP, v, x)
        gdot = jnp.where(phase == _UP, -G, v)
        return g, gdot

    nan = jnp.full((n_hops,), jnp.nan)
    rec0 = Hops(nan, nan, nan, nan, nan, nan)

    def body(carry, _):
        t, x, v, phase, t_td, i_td, i_lo, rec = carry
        f = rhs(phase)
        y1 = rk4_step(f, t, (x, v), dt_s)
        g0, _ = event(phase, (x, v))
        g1, _ = event(phase, y1)
        crossed = jnp.where(phase == _STANCE, (g0 < 0.0) & (g1 >= 0.0), (g0 > 0.0) & (g1 <= 0.0))
        h = jnp.clip(dt_s * g0 / jnp.where(g0 != g1, g0 - g1, 1.0), 0.0, dt_s)
        for _ in range(3):
            gh, gdh = event(phase, rk4_step(f, t, (x, v), h))
            h = jnp.clip(h - gh / jnp.where(gdh != 0.0, gdh, 1.0), 0.0, dt_s)
        h = jnp.where(crossed, h, dt_s)
        x1, v1 = rk4_step(f, t, (x, v), h)
        t1 = t + h
        apex = crossed & (phase == _UP)
        td = crossed & (phase == _DOWN)
        lo = crossed & (phase == _STANCE)

        def put(arr, i, val, when):
            return jnp.where((jnp.arange(n_hops) == i) & when, val, arr)

        rec = Hops(
            apex_m=put(rec.apex_m, i_lo - 1, x1, apex),
            stance_s=put(rec.stance_s, i_lo, t1 - t_td, lo),
            touchdown_speed_m_per_s=put(rec.touchdown_speed_m_per_s, i_td, -v1, td),
            liftoff_speed_m_per_s=put(rec.liftoff_speed_m_per_s, i_lo, v1, lo),
            impact_loss_j=put(rec.impact_loss_j, i_td, 0.5 * foot_kg * v1**2, td),
            liftoff_loss_j=put(
                rec.liftoff_loss_j, i_lo, 0.5 * (sprung_kg - (sprung_kg + foot_kg) * keep**2) * v1**2, lo
            ),
        )
        v1 = jnp.where(lo, keep * v1, v1)
        x1 = jnp.where(td | lo, 0.0, x1)
        phase = jnp.where(apex, _DOWN, jnp.where(td, _STANCE, jnp.where(lo, _UP, phase)))
        carry = (t1, x1, v1, phase, jnp.where(td, t1, t_td), i_td + td, i_lo + lo, rec)
        return carry, None

    carry0 = (0.0, jnp.asarray(drop_m, float), 0.0 * jnp.asarray(drop_m, float), _DOWN, 0.0, 0, 0, rec0)
    (*_, rec), _ = jax.lax.scan(body, carry0, None, length=n_steps)
    return rec

"""The thesis's hopper models (chapters 3, 4, 7) derived again from their Lagrangians, as pure JAX functions.

Each model states its kinetic energy T, potential energy V and generalised non-conservative forces Q
(virtual work), and gives hand-derived accelerations from d/dt(dL/dq') - dL/dq = Q. The tests check
those accelerations against Euler-Lagrange by automatic differentiation of the same T and V, so a sign
slip like the thesis's (3.34) or the stray row in (3.36) cannot hide. Dry friction uses
tanh(v / FRICTION_SPEED_M_PER_S) for sign(v) so that grad exists everywhere.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from mjx_model.params import GRAVITY_M_PER_S2 as G

FRICTION_SPEED_M_PER_S = 1e-3
"""Speed below which dry friction is ramped (tanh) instead of switched: smooth for grad, 1 mm/s."""


def _sign(v):
    return jnp.tanh(v / FRICTION_SPEED_M_PER_S)


# ---- chapter 3: DC motor + ball screw in series with the spring -------------------------------------


class Ch3Params(NamedTuple):
    """Chapter-3 hopper: body M, actuator (rotor J, screw r = lead / 2 pi, slide m_s), spring, foot m_u."""

    body_mass_kg: Any
    slide_mass_kg: Any
    foot_mass_kg: Any
    rotor_inertia_kg_m2: Any
    screw_ratio_m_per_rad: Any
    efficiency: Any
    spring_k_n_per_m: Any
    damping_n_s_per_m: Any
    rest_length_m: Any
    planariser_friction_n: Any = 0.0
    leg_friction_n: Any = 0.0


def ch3_alpha_kg(p: Ch3Params):
    """(3.7) alpha = J / r^2 + m_s: the slide's mass plus the rotor's inertia reflected through the screw."""
    return p.rotor_inertia_kg_m2 / p.screw_ratio_m_per_rad**2 + p.slide_mass_kg


def ch3_total_mass_kg(p: Ch3Params):
    """(3.6) m_t = M + m_s + m_u."""
    return p.body_mass_kg + p.slide_mass_kg + p.foot_mass_kg


def ch3_compression_m(q, p: Ch3Params):
    """Spring compression in stance, l0 - (z - p): z is the body, the slide sits at z - p, the foot at 0."""
    return p.rest_length_m - q[0] + q[1]


def ch3_stance_kinetic_j(q, v, p: Ch3Params):
    """(3.23) T = 1/2 M z'^2 + 1/2 m_s (z' - p')^2 + 1/2 J (p' / r)^2 (the foot rests on the ground)."""
    return (
        0.5 * p.body_mass_kg * v[0] ** 2
        + 0.5 * p.slide_mass_kg * (v[0] - v[1]) ** 2
        + 0.5 * p.rotor_inertia_kg_m2 * (v[1] / p.screw_ratio_m_per_rad) ** 2
    )


def ch3_stance_potential_j(q, p: Ch3Params):
    """(3.24) V = M g z + m_s g (z - p) + 1/2 k (l0 - z + p)^2."""
    d = ch3_compression_m(q, p)
    return G * (p.body_mass_kg * q[0] + p.slide_mass_kg * (q[0] - q[1])) + 0.5 * p.spring_k_n_per_m * d**2


def ch3_stance_accel(q, v, tau_n_m, p: Ch3Params):
    """Stance accelerations (z'', p'') of the chapter-3 model under motor torque tau.

    Euler-Lagrange on (3.23)-(3.24) with s = z - p the spring length (ds = dz - dp):
      [[M + m_s, -m_s], [-m_s, alpha]] [z'', p'']
        = [-(M + m_s) g + k d + Q_z,  m_s g - k d + Q_p],   d = l0 - z + p,
      Q_z = -c s' - F_p sign(z') - F_s sign(s'),   Q_p = +c s' + F_s sign(s') + eta tau / r.
    The determinant is beta = (M + J/r^2) m_s + M J/r^2 (3.37). The thesis's (3.34) writes Q_p with a
    wrong sign and an "=" for "+", (3.36) has a stray row, and its E uses 1/gamma where 1/beta belongs;
    the leg friction F_s acts on the sliding s' (the thesis puts it on z').
    """
    m, ms, a = p.body_mass_kg, p.slide_mass_kg, ch3_alpha_kg(p)
    d = ch3_compression_m(q, p)
    sdot = v[0] - v[1]
    f_leg = p.leg_friction_n * _sign(sdot)
    qz = -p.damping_n_s_per_m * sdot - p.planariser_friction_n * _sign(v[0]) - f_leg
    qp = p.damping_n_s_per_m * sdot + f_leg + p.efficiency * tau_n_m / p.screw_ratio_m_per_rad
    rz = -(m + ms) * G + p.spring_k_n_per_m * d + qz
    rp = ms * G - p.spring_k_n_per_m * d + qp
    beta = (m + a - ms) * ms + m * (a - ms)
    return jnp.stack([(a * rz + ms * rp) / beta, (ms * rz + (m + ms) * rp) / beta])


def ch3_flight_kinetic_j(q, v, p: Ch3Params):
    """Flight T: the foot hangs on the stop under the slide, so it moves with it at z' - p'.

    The stop limits the spring (chapter 2, (4.5)-(4.6), and the MJX model), so in flight the spring is at
    rest: T = 1/2 M z'^2 + 1/2 (m_s + m_u)(z' - p')^2 + 1/2 J (p'/r)^2. The printed (3.2)-(3.3) instead
    fix the foot to the body and keep a spring term 1/2 k (s0 - l0 + p)^2 in flight (a stop on the leg).
    """
    mlow = p.slide_mass_kg + p.foot_mass_kg
    return (
        0.5 * p.body_mass_kg * v[0] ** 2
        + 0.5 * mlow * (v[0] - v[1]) ** 2
        + 0.5 * p.rotor_inertia_kg_m2 * (v[1] / p.screw_ratio_m_per_rad) ** 2
    )


def ch3_flight_potential_j(q, p: Ch3Params):
    """Flight V = M g z + (m_s + m_u) g (z - p) (the spring at its rest length stores nothing)."""
    return G * (p.body_mass_kg * q[0] + (p.slide_mass_kg + p.foot_mass_kg) * (q[0] - q[1]))


def ch3_flight_accel(q, v, tau_n_m, p: Ch3Params):
    """Flight accelerations (z'', p''): [[m_t, -m_l], [-m_l, J/r^2 + m_l]] a = [-m_t g + Q_z, m_l g + Q_p].

    m_l = m_s + m_u moves with the slide; Q_z = -F_p sign(z'), Q_p = eta tau / r (no spring motion, so
    no damping).
    """
    m, ml = p.body_mass_kg, p.slide_mass_kg + p.foot_mass_kg
    jr = p.rotor_inertia_kg_m2 / p.screw_ratio_m_per_rad**2
    mt = m + ml
    rz = -mt * G - p.planariser_friction_n * _sign(v[0])
    rp = ml * G + p.efficiency * tau_n_m / p.screw_ratio_m_per_rad
    det = mt * (jr + ml) - ml**2
    return jnp.stack([((jr + ml) * rz + ml * rp) / det, (ml * rz + mt * rp) / det])


def ch3_touchdown(v, p: Ch3Params):
    """(3.22) touchdown: the foot (m_u; the thesis prints m_t) stops dead, z' and p' carry on.

    Returns:
      (velocities after, kinetic energy lost 1/2 m_u (z' - p')^2).
    """
    return v, 0.5 * p.foot_mass_kg * (v[0] - v[1]) ** 2


def ch3_liftoff(v, p: Ch3Params):
    """(3.39) lift-off: the stop jerks the resting foot up to the slide's speed (perfectly plastic).

    In coordinates (z, p, y_foot) with mass matrix M3 = [[M + m_s, -m_s, 0], [-m_s, alpha, 0],
    [0, 0, m_u]] the constraint after is G q' = 0, G = [1, -1, -1]; the plastic impact is
    q'+ = q'- - M3^-1 G^T (G M3^-1 G^T)^-1 G q'-, which conserves linear momentum (3.39). With the
    screw locked (p' = 0, J -> inf) it reduces to z'+ = mu z'-, mu = (m_t - m_u) / m_t (3.40)-(3.41).

    Returns:
      (flight velocities (z', p'), kinetic energy lost).
    """
    m, ms, mu, a = p.body_mass_kg, p.slide_mass_kg, p.foot_mass_kg, ch3_alpha_kg(p)
    m3 = jnp.array([[m + ms, -ms, 0.0], [-ms, a, 0.0], [0.0, 0.0, mu]])
    gvec = jnp.array([1.0, -1.0, -1.0])
    qd = jnp.stack([v[0], v[1], jnp.zeros_like(v[0])])
    minv_g = jnp.linalg.solve(m3, gvec)
    qd1 = qd - minv_g * (gvec @ qd) / (gvec @ minv_g)
    lost = 0.5 * qd @ m3 @ qd - 0.5 * qd1 @ m3 @ qd1
    return qd1[:2], lost


# ---- chapter 4: vertical two-mass model with ground, stop and the actuator in series -----------------


class Ch4Params(NamedTuple):
    """Chapter-4 vertical hopper with the chapter-3 actuator: body, upper leg (slide), foot; see ch4_accel."""

    body_mass_kg: Any  # M_2 less the upper leg: body and actuators
    slide_mass_kg: Any  # upper leg, moved by the actuators relative to the body
    foot_mass_kg: Any  # M_1, below the spring
    armature_kg: Any  # J (2 pi / lead)^2 of one actuator, along its own axis
    n_actuators: Any
    attach_dx_m: Any  # radial offset base site -> leg site
    attach_depth_m: Any  # hip -> leg site along the leg, at home
    spring_k_n_per_m: Any  # K_L
    damping_n_s_per_m: Any  # c across the spring
    leg_length_m: Any  # hip to foot bottom at spring rest, actuators home
    spring_travel_m: Any
    stop_k_n_per_m: Any  # K_L2
    stop_damping_n_s_per_m: Any  # B_L2
    ground_k_n_per_m: Any  # K_G
    ground_damping_n_s_per_m: Any  # B_G
    planariser_friction_n: Any = 0.0  # F_fr,p on z' (3.30)
    leg_friction_n: Any = 0.0  # F_fr,s on the compression rate d' (the leg sliding)


def ch4_actuator_length_m(p_m, par: Ch4Params):
    """Length of one actuator when the leg is pushed p below home: sqrt(dx^2 + (depth + p)^2)."""
    return jnp.sqrt(par.attach_dx_m**2 + (par.attach_depth_m + p_m) ** 2)


def ch4_actuator_cosine(p_m, par: Ch4Params):
    """Share of one actuator's force along the leg, (depth + p) / length."""
    return (par.attach_depth_m + p_m) / ch4_actuator_length_m(p_m, par)


def ch4_axial_for_extension_m(ext_m, par: Ch4Params):
    """Leg displacement p at which every actuator is ext longer than at home (inverse of the geometry)."""
    l0 = ch4_actuator_length_m(0.0, par)
    return jnp.sqrt(jnp.maximum((l0 + ext_m) ** 2 - par.attach_dx_m**2, 0.0)) - par.attach_depth_m


def ch4_reflected_kg(p_m, par: Ch4Params):
    """Rotor inertia seen along the leg: n J (2 pi / lead)^2 cos^2 (the actuator speed is cos p')."""
    return par.n_actuators * par.armature_kg * ch4_actuator_cosine(p_m, par) ** 2


def ch4_compression_m(q, par: Ch4Params):
    """Spring compression: q = (z hip height, p leg displacement down, y foot clearance); L + y + p - z."""
    return par.leg_length_m + q[2] + q[1] - q[0]


def ch4_kinetic_j(q, v, par: Ch4Params):
    """T = 1/2 M z'^2 + 1/2 m_s (z' - p')^2 + 1/2 I(p) p'^2 + 1/2 m_u y'^2, I(p) = n J (2pi/lead)^2 cos^2."""
    return (
        0.5 * par.body_mass_kg * v[0] ** 2
        + 0.5 * par.slide_mass_kg * (v[0] - v[1]) ** 2
        + 0.5 * ch4_reflected_kg(q[1], par) * v[1] ** 2
        + 0.5 * par.foot_mass_kg * v[2] ** 2
    )


def ch4_potential_j(q, par: Ch4Params):
    """V = g (M z + m_s (z - p) + m_u y) + 1/2 K_L max(d, 0)^2: the spring only pushes, as (4.5)."""
    d = ch4_compression_m(q, par)
    grav = G * (par.body_mass_kg * q[0] + par.slide_mass_kg * (q[0] - q[1]) + par.foot_mass_kg * q[2])
    return grav + 0.5 * par.spring_k_n_per_m * jnp.maximum(d, 0.0) ** 2


class Ch4Forces(NamedTuple):
    """Forces of one state: on the spring coordinate d (spring, damper, stop), the foot (ground), the leg."""

    spring_n: Any
    damping_n: Any
    stop_n: Any
    ground_n: Any
    actuator_n: Any


def ch4_forces(q, v, actuator_n, par: Ch4Params) -> Ch4Forces:
    """Forces at a state: along the compression d = L + y + p - z (positive compresses), on y, and on p.

    (4.5)-(4.8) with the penalty forces made one-sided, as real contacts and stops are: the stop
    K_L2, B_L2 acts when d < 0 (leg past rest) or d > travel, the ground K_G, B_G when y < 0.
    """
    d = ch4_compression_m(q, par)
    ddot = v[2] + v[1] - v[0]
    spring = -par.spring_k_n_per_m * jnp.maximum(d, 0.0)
    damping = -par.damping_n_s_per_m * ddot
    k2, b2 = par.stop_k_n_per_m, par.stop_damping_n_s_per_m
    low = jnp.where(d < 0.0, jnp.maximum(-k2 * d - b2 * ddot, 0.0), 0.0)
    over = d - par.spring_travel_m
    high = jnp.where(over > 0.0, jnp.minimum(-k2 * over - b2 * ddot, 0.0), 0.0)
    y = q[2]
    ground = jnp.where(
        y < 0.0, jnp.maximum(-par.ground_k_n_per_m * y - par.ground_damping_n_s_per_m * v[2], 0.0), 0.0
    )
    return Ch4Forces(spring, damping, low + high, ground, actuator_n)


def ch4_accel(q, v, actuator_n, par: Ch4Params):
    """Accelerations (z'', p'', y'') from Euler-Lagrange on ch4_kinetic_j and ch4_potential_j.

    With I(p) depending on p, the p row gains 1/2 I'(p) p'^2:
      (M + m_s) z'' - m_s p''            = -(M + m_s) g - f_d
      -m_s z'' + (m_s + I) p'' + I'/2 p'^2 = m_s g + f_d + F_a
      m_u y''                             = -m_u g + f_d + F_ground
    where f_d (spring + damper + stop) acts on d, whose gradient is (-1, +1, +1), and F_a is the
    actuators' axial force.
    """
    f = ch4_forces(q, v, actuator_n, par)
    fd = f.spring_n + f.damping_n + f.stop_n
    m, ms, mu = par.body_mass_kg, par.slide_mass_kg, par.foot_mass_kg
    inertia = ch4_reflected_kg(q[1], par)
    # dI/dp = n J' d(cos^2)/dp, d(cos^2)/dp = 2 (depth + p) dx^2 / length^4.
    length = ch4_actuator_length_m(q[1], par)
    di = (
        par.n_actuators * par.armature_kg * 2.0 * (par.attach_depth_m + q[1]) * par.attach_dx_m**2 / length**4
    )
    rz = -(m + ms) * G - fd
    rp = ms * G + fd + actuator_n - 0.5 * di * v[1] ** 2
    a11, a12, a22 = m + ms, -ms, ms + inertia
    det = a11 * a22 - a12**2
    return jnp.stack(
        [(a22 * rz - a12 * rp) / det, (a11 * rp - a12 * rz) / det, (-mu * G + fd + f.ground_n) / mu]
    )


def ch4_mass_matrix(q, par: Ch4Params):
    """Mass matrix of ch4_kinetic_j in (z, p, y): [[M + m_s, -m_s, 0], [-m_s, m_s + I(p), 0], [0, 0, m_u]]."""
    m, ms, mu = par.body_mass_kg, par.slide_mass_kg, par.foot_mass_kg
    i = ch4_reflected_kg(q[1], par)
    z = jnp.zeros_like(m + ms + mu + i)
    return jnp.stack(
        [jnp.stack([m + ms, -ms + z, z]), jnp.stack([-ms + z, ms + i, z]), jnp.stack([z, z, mu + z])]
    )


CH4_FRICTION_JACOBIAN = ((1.0, 0.0, 0.0), (-1.0, 1.0, 1.0))
"""Rows of the dry frictions in (z, p, y): the planariser on z', the leg slide on d' = y' + p' - z'."""
FRICTION_SWEEPS = 4
"""Projected Gauss-Seidel sweeps over the two friction rows (they couple only through the mass matrix)."""


def ch4_friction_impulse(q, v1_free, dt, par: Ch4Params):
    """Coulomb friction of the planariser and the leg slide, implicit (backward Euler) over one step.

    Each row's force f_r in [-F_r, F_r] is the one that stops its sliding within the step if it can, else
    it is F_r against the sliding: the exact Coulomb law at the end-of-step velocity, so friction cannot
    overshoot or ring whatever the step (the tanh of _sign would be a stiff damper F / v0 near rest).

    Returns:
      (generalised friction force J^T f in (z, p, y), the row forces f).
    """
    jac = jnp.asarray(CH4_FRICTION_JACOBIAN)
    bound = jnp.stack([par.planariser_friction_n, par.leg_friction_n])
    minv_jt = jnp.linalg.solve(ch4_mass_matrix(q, par), jac.T)  # (3, 2)
    a = jac @ minv_jt  # rows' inverse effective masses
    f = jnp.zeros(2)
    for _ in range(FRICTION_SWEEPS):
        for r in range(2):
            slip = jac[r] @ (v1_free + dt * minv_jt @ f)
            f = f.at[r].set(jnp.clip(f[r] - slip / (dt * a[r, r]), -bound[r], bound[r]))
    return jac.T @ f, f


# ---- chapter 7: one mass on a spring (Simulink cases 7.1, 7.2, 7.3, 7.5) -----------------------------


class Ch7Params(NamedTuple):
    """Chapter-7 hopper: one mass M on a massless spring leg; case options as zero or not."""

    mass_kg: Any
    spring_k_n_per_m: Any
    damping_n_s_per_m: Any = 0.0  # 7.2
    force_n: Any = 0.0  # 7.3: pushes while the leg extends in stance
    ramp_speed_m_per_s: Any = 0.0  # 7.5: actuator displacement ramp in stance
    ramp_stroke_m: Any = 0.0


def ch7_potential_j(x, u, p: Ch7Params):
    """V = M g x + 1/2 k max(u - x, 0)^2: x is the foot's clearance at spring rest, u the actuator's push."""
    return p.mass_kg * G * x + 0.5 * p.spring_k_n_per_m * jnp.maximum(u - x, 0.0) ** 2


def ch7_stance_accel(x, v, u, udot, p: Ch7Params):
    """x'' in contact, from L = 1/2 M x'^2 - V with Q = c (u' - x') + F.

    M x'' = -M g + k (u - x) + c (u' - x') + F (F only while extending, x' > 0). That is (7.3), (7.6)
    and (7.9) with x up (the thesis measures x down) and the 1/M on F that (7.9) drops.
    """
    spring = p.spring_k_n_per_m * (u - x) + p.damping_n_s_per_m * (udot - v)
    push = jnp.where(v > 0.0, p.force_n, 0.0)
    return -G + (spring + push) / p.mass_kg


def ch7_accel(x, v, u, udot, p: Ch7Params):
    """x'' in either phase: ch7_stance_accel while the spring is loaded (u - x > 0), free fall otherwise."""
    return jnp.where(u - x > 0.0, ch7_stance_accel(x, v, u, udot, p), -G)


def ch7_damping_ratio(p: Ch7Params):
    """zeta = c / (2 sqrt(k M)): above 1 the stance has no oscillation at all."""
    return p.damping_n_s_per_m / (2.0 * jnp.sqrt(p.spring_k_n_per_m * p.mass_kg))

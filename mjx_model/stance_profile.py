"""The thesis's minimum-energy stance profile (chapter 4.1) in the form a controller plays step by step.

`mjx_model.thesis.min_energy` gives u*(t) = B^T e^{A^T (T - t)} W^-1 e with e = x_T - x_free(T). The
touchdown state enters e only through the body's fall speed v_td = sqrt(2 g H_prev), linearly, so
W^-1 e = nu_0 + v_td nu_1 with two vectors fixed per design and target apex. With A = V diag(lambda) V^-1,
    u*(t) = Re sum_i alpha_i e^{lambda_i (T - t)},   alpha_i = (V^T nu)_i (V^-1 B)_i,
four exponentials, exact at any t and stable (Re lambda < 0 and T - t >= 0, so no term grows; stepping the
costate e^{-A^T dt} per step instead would grow the foot's ground mode by e^{B_G T / 2 M1}, some e^12).

The profile is u, the displacement the thesis puts in series with the spring (the leg pushed below home);
`extension_m` turns it into each inclined screw's extension through the tripod's geometry, as
`mjx_model.thesis.models.ch4_actuator_length_m` does.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_model import params
from mjx_model.params import GRAVITY_M_PER_S2 as G
from mjx_model.params import Design
from mjx_model.thesis import min_energy


class Profile(NamedTuple):
    """One design's profile for one target apex (arrays; a batch has a leading axis)."""

    rate_per_s: Any  # (4,) complex: the eigenvalues lambda_i of the stance model's A
    alpha_still: Any  # (4,) complex: alpha for v_td = 0
    alpha_per_m_per_s: Any  # (4,) complex: alpha's change per m/s of touchdown speed
    duration_s: Any  # T, the stance the profile spans
    attach_dx_m: Any  # base radius - leg attach radius: the screws' horizontal offset
    attach_depth_m: Any  # hip -> leg site along the leg, at home


def stance_duration_s(d: Design, target_apex_m: Any) -> Any:
    """T: the gravity-corrected stance (params.stance_time_gravity_s) of a hop that lands from the target
    apex. The thesis's pi sqrt(M / K_L) (2.20) is shorter by 10-40 %; forcing the stance to end there is
    most of the effort of the thesis's own profile (mjx_model.thesis.checks.min_energy_check)."""
    xp = jnp if isinstance(d.spring_k_n_per_m, jax.Array) else np
    return params.stance_time_gravity_s(d, xp.sqrt(2.0 * G * target_apex_m))


def _one(d: Design, target_apex_m: Any) -> Profile:
    """The profile of one (scalar, possibly traced) design, in float64."""
    t = stance_duration_s(d, target_apex_m)
    still = min_energy.stance_model(d, 0.0, target_apex_m, t)
    moving = min_energy.stance_model(d, 1.0 / (2.0 * G), target_apex_m, t)  # v_td = 1 m/s
    nu0 = min_energy.min_energy_input(still).nu
    nu1 = min_energy.min_energy_input(moving).nu - nu0
    # The profile does not depend on the eigenvectors' scaling (alpha_i scales with V's column i, beta_i
    # inversely), so their derivatives are valid for distinct eigenvalues: forward-mode gradients work.
    lam, v = jax.lax.linalg.eig(still.a, compute_left_eigenvectors=False, enable_eigvec_derivs=True)
    beta = jnp.linalg.solve(v, still.b.astype(v.dtype))
    return Profile(
        rate_per_s=lam,
        alpha_still=(v.T @ nu0.astype(v.dtype)) * beta,
        alpha_per_m_per_s=(v.T @ nu1.astype(v.dtype)) * beta,
        duration_s=jnp.asarray(t, jnp.float64),
        attach_dx_m=jnp.asarray(d.base_radius_m - d.leg_attach_radius_m, jnp.float64),
        attach_depth_m=jnp.asarray(d.actuator_attach_depth_m, jnp.float64),
    )


@jax.jit
def _batch(d: Design, target_apex_m: jax.Array) -> Profile:
    """`_one` over a batch, compiled once per batch size (the native engine's; op by op it takes seconds)."""
    return jax.vmap(lambda one: _one(one, target_apex_m))(d)


def profile(d: Design, target_apex_m: float, like: Any, xp: Any) -> Profile:
    """Each design's profile, its reals in `like`'s dtype (complex to match).

    Args:
      d: one design (jax scalars, the MJX and thesis engines' vmapped setup) or a batch (numpy, the
        native engine).
      target_apex_m: the apex the profile lifts off for.
      like: an array of the engine's working dtype (float64, or float32 under precision float32).
      xp: numpy (a batch, vmapped here through jax) or jax.numpy (one design).
    """
    with jax.enable_x64(True):
        if xp is np:
            batch = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), d)
            p = jax.tree.map(np.asarray, _batch(batch, jnp.asarray(target_apex_m, jnp.float64)))
        else:
            p = _one(d, target_apex_m)
    real = xp.asarray(like).dtype
    cplx = xp.result_type(real, xp.complex64)
    return Profile(*(xp.asarray(x, dtype=cplx if i < 3 else real) for i, x in enumerate(p)))


def displacement_m(p: Profile, alpha: Any, since_touchdown_s: Any, xp: Any) -> Any:
    """u*(t) at t = since_touchdown_s (held at u*(T) beyond T) for the touchdown's alpha."""
    s = xp.maximum(p.duration_s - since_touchdown_s, 0.0)
    return xp.real(xp.sum(alpha * xp.exp(p.rate_per_s * s[..., None]), axis=-1))


def alpha(p: Profile, last_apex_m: Any, xp: Any) -> Any:
    """The touchdown's alpha from the apex it fell from (a negative record reads as a standstill)."""
    v_td = xp.sqrt(2.0 * G * xp.maximum(last_apex_m, 0.0))
    return p.alpha_still + v_td[..., None] * p.alpha_per_m_per_s


def extension_m(p: Profile, displacement: Any, xp: Any) -> Any:
    """Each screw's extension beyond home that pushes the leg `displacement` below home (negative: above),
    sqrt(dx^2 + (depth + u)^2) - sqrt(dx^2 + depth^2)."""
    home = xp.sqrt(p.attach_dx_m**2 + p.attach_depth_m**2)
    depth = xp.maximum(p.attach_depth_m + displacement, 0.0)
    return xp.sqrt(p.attach_dx_m**2 + depth**2) - home


def speed_needed_m_per_s(d: Design, target_apex_m: float, n: int = 400) -> np.ndarray:
    """The largest screw speed the profile asks for in the steady hop (landing from the target apex), per
    design (numpy, for reports and tests): the speed limit's share of the profile."""
    p = profile(d, target_apex_m, np.zeros(()), np)
    a = alpha(p, np.full(p.duration_s.shape, target_apex_m), np)
    frac = np.linspace(0.0, 1.0, n + 1)
    t = p.duration_s[..., None] * frac
    u = np.stack([displacement_m(p, a, t[..., k], np) for k in range(n + 1)], axis=-1)
    ext = np.stack([extension_m(p, u[..., k], np) for k in range(n + 1)], axis=-1)
    return np.max(np.abs(np.diff(ext, axis=-1)), axis=-1) / (p.duration_s / n)

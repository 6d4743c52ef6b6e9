"""Hop metrics in jax.numpy from the final carry, inside jit: the same numbers as mjx_model.metrics.summarise.

The optimiser needs the metrics as traced functions of the design, so this mirrors the numpy summary
with NaN-safe masking (every NaN is selected away by `where`, never multiplied, so tangents stay finite).
tests/test_optimise.py checks it against metrics.summarise on the same carry.
"""

from __future__ import annotations

import jax.numpy as jnp

from mjx_model import hopstate, params
from mjx_model.params import Design


def _diff(x):
    """Per-hop increments of a cumulative record (NaN appended, as np.diff(..., append=nan))."""
    return jnp.concatenate([x[..., 1:] - x[..., :-1], jnp.full(x.shape[:-1] + (1,), jnp.nan)], axis=-1)


def _nanmean(x):
    ok = jnp.isfinite(x)
    n = jnp.sum(ok, axis=-1)
    s = jnp.sum(jnp.where(ok, x, 0.0), axis=-1)
    return jnp.where(n > 0, s / jnp.maximum(n, 1), jnp.nan)


def _nanmax(x):
    ok = jnp.isfinite(x)
    m = jnp.max(jnp.where(ok, x, -jnp.inf), axis=-1)
    return jnp.where(jnp.any(ok, axis=-1), m, jnp.nan)


def steady_mean(x):
    """Mean over complete hops after the first (the drop's transient); the first alone if that is all."""
    later = x[..., 1:]
    has_later = jnp.any(jnp.isfinite(later), axis=-1, keepdims=True)
    return _nanmean(jnp.where(has_later, later, x[..., :1]))


def last_finite(x):
    """The last finite entry along the hop axis (NaN if none)."""
    ok = jnp.isfinite(x)
    h = x.shape[-1]
    idx = h - 1 - jnp.argmax(ok[..., ::-1], axis=-1)
    v = jnp.take_along_axis(x, idx[..., None], axis=-1)[..., 0]
    return jnp.where(jnp.any(ok, axis=-1), v, jnp.nan)


def hop_table(s: hopstate.HopState) -> dict:
    """Per-hop records as metrics.hop_table computes them, in jax.numpy."""
    h = s.hops
    out = {k: h[k] for k in ("stance_s", "flight_s", "apex_m", "peak_force_n", "stroke_m")}
    for key in ("work_j", "damping_j", "contact_j", "stop_j"):
        out[key] = _diff(h[key])
    out["delta_energy_j"] = _diff(h["energy_td_j"])
    out["loss_j"] = out["damping_j"] + out["contact_j"] + out["stop_j"]
    out["residual_j"] = out["delta_energy_j"] - (out["work_j"] - out["loss_j"])
    return out


def summarise(s: hopstate.HopState, d: Design) -> dict:
    """metrics.METRIC_NAMES -> traced arrays (status and n_hops as floats), NaN where unreached.

    Args:
      s: the final hop carry (leading batch axes allowed; the hop axis last).
      d: the designs it came from (same leading axes, jax arrays).

    Returns:
      Metric name -> array of the batch's shape.
    """
    hops = hop_table(s)
    apex = hops["apex_m"]
    total = params.total_mass_kg(d)
    apex_or_one = jnp.where(jnp.isfinite(apex), apex, 1.0)  # NaN entries are selected away below
    hop_energy = total[..., None] * params.GRAVITY_M_PER_S2 * jnp.maximum(apex_or_one, 1e-9)
    residual = jnp.abs(hops["residual_j"])
    work = steady_mean(hops["work_j"])
    loss = steady_mean(hops["loss_j"])
    out = {
        "status": s.status.astype(work.dtype),
        "n_hops": s.n_liftoffs.astype(work.dtype),
        "stance_time_s": steady_mean(hops["stance_s"]),
        "flight_time_s": steady_mean(hops["flight_s"]),
        "apex_first_m": apex[..., 0],
        "apex_last_m": last_finite(apex),
        "actuator_work_per_stance_j": work,
        "energy_loss_per_hop_j": loss,
        "energy_loss_damping_j": steady_mean(hops["damping_j"]),
        "energy_loss_contact_j": steady_mean(hops["contact_j"]),
        "energy_loss_stop_j": steady_mean(hops["stop_j"]),
        "energy_margin_j": work - loss,
        "energy_residual_j": _nanmax(residual),
        "energy_residual_ratio": _nanmax(jnp.where(jnp.isfinite(apex), residual / hop_energy, jnp.nan)),
        "peak_actuator_force_n": s.peak_force_n,
        "peak_actuator_speed_m_per_s": s.peak_speed_m_per_s,
        "stroke_used_m": s.max_stroke_m,
        "max_tilt_deg": s.max_tilt_deg,
        "end_time_s": s.end_time_s,
    }
    out["apex_ratio"] = out["apex_last_m"] / out["apex_first_m"]
    return out


def columns(s: hopstate.HopState, d: Design) -> dict:
    """Every column a constraint or objective may name (design fields, derived, metrics), traced."""
    return {**{k: getattr(d, k) for k in Design.field_names()}, **params.derived(d), **summarise(s, d)}

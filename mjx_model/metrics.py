"""Per-variant hop metrics from the final carry, the same for every engine.

Written over numpy or jax.numpy (chosen by the carry's arrays): engines summarise on the host in numpy,
the optimiser inside jit in jax.numpy. NaN marks what a hop did not reach; every NaN is selected away by
`where`, never multiplied, so forward-mode tangents stay finite.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mjx_model import hopstate, params, thermal
from mjx_model.params import Design
from mjx_model.travel import METRIC_NAMES_3D

METRIC_NAMES_MOTOR: tuple[str, ...] = (
    "electrical_energy_per_hop_j",
    "copper_loss_per_hop_j",
    "transmission_loss_per_hop_j",
    "electrical_residual_j",
    "peak_motor_current_a",
    "rms_motor_current_a",
    "motor_efficiency",
    "electrical_margin_j",
)
"""The DC motor's books (actuator_model dc_motor; NaN under the ideal servo): battery energy in per hop,
its copper and transmission losses, the largest |electrical - (work + copper + transmission)| of a hop,
peak current of one actuator and the three's rms current together, mechanical work over electrical energy,
and the energy margin as battery energy (energy_margin_j / motor_efficiency). The heat columns
(thermal.METRIC_NAMES_HEAT) follow from the most loaded motor's rms current over the same hops (the three
alike in vertical mode)."""
METRIC_NAMES: tuple[str, ...] = (
    "status",
    "n_hops",
    "stance_time_s",
    "flight_time_s",
    "apex_first_m",
    "apex_last_m",
    "apex_ratio",
    "actuator_work_per_stance_j",
    "energy_loss_per_hop_j",
    "energy_loss_damping_j",
    "energy_loss_contact_j",
    "energy_loss_stop_j",
    "energy_loss_friction_j",
    "energy_margin_j",
    "energy_residual_j",
    "energy_residual_ratio",
    "peak_actuator_force_n",
    "peak_actuator_speed_m_per_s",
    "stroke_used_m",
    "max_tilt_deg",
    "end_time_s",
    *METRIC_NAMES_3D,
    *METRIC_NAMES_MOTOR,
    *thermal.METRIC_NAMES_HEAT,
)
"""Every metric an engine returns, one value per variant (`status` as 0 ok, 1 diverged, 2 fell;
`end_time_s` when it diverged or fell, NaN if it ran to the end). The 3D ones (`travel.METRIC_NAMES_3D`)
are NaN unless an engine passes them to `summarise` (3D runs)."""


def _xp(x: Any):
    return jnp if isinstance(x, jax.Array) else np


def _diff(xp, x):
    """Per-hop increments of a cumulative record, NaN appended (np.diff(..., append=nan))."""
    return xp.concatenate([x[..., 1:] - x[..., :-1], xp.full(x.shape[:-1] + (1,), xp.nan)], axis=-1)


def _nanmean(xp, x):
    ok = xp.isfinite(x)
    n = xp.sum(ok, axis=-1)
    return xp.where(n > 0, xp.sum(xp.where(ok, x, 0.0), axis=-1) / xp.maximum(n, 1), xp.nan)


def _nanmax(xp, x):
    ok = xp.isfinite(x)
    return xp.where(xp.any(ok, axis=-1), xp.max(xp.where(ok, x, -xp.inf), axis=-1), xp.nan)


def _steady_mean(xp, x):
    """Mean over complete hops after the first (the drop's transient); the first alone if that is all."""
    later = x[..., 1:]
    has_later = xp.any(xp.isfinite(later), axis=-1, keepdims=True)
    return _nanmean(xp, xp.where(has_later, later, x[..., :1]))


def _last_finite(xp, x):
    """The last finite entry along the hop axis (NaN if none)."""
    ok = xp.isfinite(x)
    idx = x.shape[-1] - 1 - xp.argmax(ok[..., ::-1], axis=-1)
    last = xp.take_along_axis(x, idx[..., None], axis=-1)[..., 0]
    return xp.where(xp.any(ok, axis=-1), last, xp.nan)


def _motor(xp, s: hopstate.HopState, designs: Design, hops: dict, out: dict) -> dict[str, Any]:
    """The METRIC_NAMES_MOTOR and heat columns: steady-hop means of the motor's books (NaN under the ideal
    servo)."""
    electrical = _steady_mean(xp, hops["electrical_j"])
    motor_residual = hops["electrical_j"] - (hops["work_j"] + hops["copper_j"] + hops["transmission_j"])
    hop_s = out["stance_time_s"] + out["flight_time_s"]
    current_sq = _steady_mean(xp, hops["current_sq_a2_s"]) / (params.N_ACTUATORS * hop_s)
    # The heat follows the most loaded motor: in 3D the screws share the load unequally, and the hottest
    # motor is the one that overheats.
    each_sq = [_steady_mean(xp, hops[key]) / hop_s for key in hopstate.MOTOR_CURRENT_FIELDS]
    hottest_sq = functools.reduce(xp.maximum, each_sq)
    efficiency = out["actuator_work_per_stance_j"] / electrical
    return {
        "electrical_energy_per_hop_j": electrical,
        "copper_loss_per_hop_j": _steady_mean(xp, hops["copper_j"]),
        "transmission_loss_per_hop_j": _steady_mean(xp, hops["transmission_j"]),
        "electrical_residual_j": _nanmax(xp, xp.abs(motor_residual)),
        "peak_motor_current_a": xp.asarray(s.peak_current_a, dtype=electrical.dtype),
        "rms_motor_current_a": xp.sqrt(xp.maximum(current_sq, 0.0)),
        "motor_efficiency": efficiency,
        "electrical_margin_j": out["energy_margin_j"] / efficiency,
        **thermal.columns(designs, hottest_sq, xp),
    }


def hop_table(s: hopstate.HopState) -> dict[str, Any]:
    """Per-hop records (n, MAX_HOPS), NaN where a hop did not complete; energies per hop, not cumulative."""
    xp = _xp(s.hops["apex_m"])
    h = s.hops if xp is jnp else {k: np.asarray(v, dtype=np.float64) for k, v in s.hops.items()}
    out = {k: h[k] for k in ("stance_s", "flight_s", "apex_m", "peak_force_n", "stroke_m")}
    for key in ("work_j", "damping_j", "contact_j", "stop_j", "friction_j"):
        out[key] = _diff(xp, h[key])
    motor_books = ("electrical_j", "copper_j", "transmission_j", "current_sq_a2_s")  # the DC motor's books
    for key in (*motor_books, *hopstate.MOTOR_CURRENT_FIELDS):
        out[key] = _diff(xp, h[key])
    out["delta_energy_j"] = _diff(xp, h["energy_td_j"])
    out["loss_j"] = out["damping_j"] + out["contact_j"] + out["stop_j"] + out["friction_j"]
    # The powers recorded at a touchdown include that step, which its state-t energy does not: the
    # residual pairs each energy with the powers before it (hops whose touchdowns differ, as a decaying
    # one's impacts do, otherwise show the difference of two impact steps, up to 0.06 J at 0.5 ms).
    step_shift = _diff(xp, h["td_step_j"])
    out["residual_j"] = out["delta_energy_j"] - (out["work_j"] - out["loss_j"] - step_shift)
    return out


def summarise(s: hopstate.HopState, designs: Design, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """METRIC_NAMES -> arrays of the batch's shape. Unreached quantities are NaN (no hop, no stance time).

    Args:
      s: the final hop carry (leading batch axes; the hop axis last), numpy or jax arrays.
      designs: the designs it came from (same leading axes).
      extra: the 3D metrics (`travel.summarise`), where the engine tracked them; NaN otherwise.

    Returns:
      Metric name -> array; in numpy `status` and `n_hops` are int64, in jax.numpy floats (traceable).
    """
    hops = hop_table(s)
    xp = _xp(hops["apex_m"])
    apex = hops["apex_m"]
    total = xp.asarray(params.total_mass_kg(designs))
    apex_or_one = xp.where(xp.isfinite(apex), apex, 1.0)  # NaN entries are selected away below
    hop_energy = total[..., None] * params.GRAVITY_M_PER_S2 * xp.maximum(apex_or_one, 1e-9)
    residual = xp.abs(hops["residual_j"])
    work = _steady_mean(xp, hops["work_j"])
    loss = _steady_mean(xp, hops["loss_j"])
    count = np.int64 if xp is np else work.dtype
    as_float = (lambda a: np.asarray(a, dtype=np.float64)) if xp is np else (lambda a: a)
    out = {
        "status": s.status.astype(count),
        "n_hops": s.n_liftoffs.astype(count),
        "stance_time_s": _steady_mean(xp, hops["stance_s"]),
        "flight_time_s": _steady_mean(xp, hops["flight_s"]),
        "apex_first_m": apex[..., 0],
        "apex_last_m": _last_finite(xp, apex),
        "actuator_work_per_stance_j": work,
        "energy_loss_per_hop_j": loss,
        "energy_loss_damping_j": _steady_mean(xp, hops["damping_j"]),
        "energy_loss_contact_j": _steady_mean(xp, hops["contact_j"]),
        "energy_loss_stop_j": _steady_mean(xp, hops["stop_j"]),
        "energy_loss_friction_j": _steady_mean(xp, hops["friction_j"]),
        "energy_margin_j": work - loss,
        "energy_residual_j": _nanmax(xp, residual),
        "energy_residual_ratio": _nanmax(xp, xp.where(xp.isfinite(apex), residual / hop_energy, xp.nan)),
        "peak_actuator_force_n": as_float(s.peak_force_n),
        "peak_actuator_speed_m_per_s": as_float(s.peak_speed_m_per_s),
        "stroke_used_m": as_float(s.max_stroke_m),
        "max_tilt_deg": as_float(s.max_tilt_deg),
        "end_time_s": as_float(s.end_time_s),
    }
    with np.errstate(divide="ignore", invalid="ignore"):  # numpy: a hop never reached gives NaN, quietly
        out["apex_ratio"] = out["apex_last_m"] / out["apex_first_m"]
    nan = xp.full(xp.shape(out["stance_time_s"]), xp.nan)
    out.update({k: nan for k in METRIC_NAMES_3D})
    out.update(_motor(xp, s, designs, hops, out))
    out.update({k: as_float(v) for k, v in (extra or {}).items()})
    return {k: out[k] for k in METRIC_NAMES}

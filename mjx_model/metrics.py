"""Per-variant hop metrics from the final carry (numpy, on the host), the same for every engine."""

from __future__ import annotations

import warnings

import numpy as np

from mjx_model import hopstate, params
from mjx_model.params import Design

METRIC_NAMES: tuple[str, ...] = (
    "status", "n_hops", "stance_time_s", "flight_time_s", "apex_first_m", "apex_last_m", "apex_ratio",
    "actuator_work_per_stance_j", "energy_loss_per_hop_j", "energy_loss_damping_j",
    "energy_loss_contact_j", "energy_loss_stop_j", "energy_margin_j", "energy_residual_j",
    "energy_residual_ratio", "peak_actuator_force_n", "peak_actuator_speed_m_per_s", "stroke_used_m",
    "max_tilt_deg", "end_time_s",
)
"""Every metric an engine returns, one value per variant (`status` as 0 ok, 1 diverged, 2 fell;
`end_time_s` when it diverged or fell, NaN if it ran to the end)."""


def hop_table(s: hopstate.HopState) -> dict[str, np.ndarray]:
    """Per-hop records (n, MAX_HOPS), NaN where a hop did not complete; energies per hop, not cumulative."""
    h = {k: np.asarray(v, dtype=np.float64) for k, v in s.hops.items()}
    out = {k: h[k] for k in ("stance_s", "flight_s", "apex_m", "peak_force_n", "stroke_m")}
    for key in ("work_j", "damping_j", "contact_j", "stop_j", "energy_td_j"):
        out["delta_" + key if key == "energy_td_j" else key] = np.diff(h[key], axis=-1, append=np.nan)
    out["delta_energy_j"] = out.pop("delta_energy_td_j")
    out["loss_j"] = out["damping_j"] + out["contact_j"] + out["stop_j"]
    out["residual_j"] = out["delta_energy_j"] - (out["work_j"] - out["loss_j"])
    return out


def _steady_mean(x: np.ndarray) -> np.ndarray:
    """Mean over complete hops after the first (the drop's transient); the first alone if that is all."""
    later = np.where(np.isfinite(x[:, 1:]).any(axis=1)[:, None], x[:, 1:], x[:, :1])
    with np.errstate(all="ignore"):
        return np.nanmean(np.where(np.isfinite(later), later, np.nan), axis=1)


def _last_finite(x: np.ndarray) -> np.ndarray:
    ok = np.isfinite(x)
    idx = np.where(ok.any(axis=1), x.shape[1] - 1 - np.argmax(ok[:, ::-1], axis=1), 0)
    return np.where(ok.any(axis=1), x[np.arange(len(x)), idx], np.nan)


def summarise(s: hopstate.HopState, designs: Design) -> dict[str, np.ndarray]:
    """METRIC_NAMES -> (n,) arrays. Unreached quantities are NaN (zero hops has no stance time)."""
    hops = hop_table(s)
    total = np.asarray(params.total_mass_kg(designs), dtype=np.float64)
    apex = hops["apex_m"]
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        hop_energy = total[:, None] * params.GRAVITY_M_PER_S2 * np.maximum(apex, 1e-9)
        residual = np.abs(hops["residual_j"])
        res_max = np.where(np.isfinite(residual).any(axis=1), np.nanmax(residual, axis=1), np.nan)
        ratio = residual / hop_energy
        ratio_max = np.where(np.isfinite(ratio).any(axis=1), np.nanmax(ratio, axis=1), np.nan)
        work = _steady_mean(hops["work_j"])
        loss = _steady_mean(hops["loss_j"])
        out = {
            "status": np.asarray(s.status, dtype=np.int64),
            "n_hops": np.asarray(s.n_liftoffs, dtype=np.int64),
            "stance_time_s": _steady_mean(hops["stance_s"]),
            "flight_time_s": _steady_mean(hops["flight_s"]),
            "apex_first_m": apex[:, 0],
            "apex_last_m": _last_finite(apex),
            "actuator_work_per_stance_j": work,
            "energy_loss_per_hop_j": loss,
            "energy_loss_damping_j": _steady_mean(hops["damping_j"]),
            "energy_loss_contact_j": _steady_mean(hops["contact_j"]),
            "energy_loss_stop_j": _steady_mean(hops["stop_j"]),
            "energy_margin_j": work - loss,
            "energy_residual_j": res_max,
            "energy_residual_ratio": ratio_max,
            "peak_actuator_force_n": np.asarray(s.peak_force_n, dtype=np.float64),
            "peak_actuator_speed_m_per_s": np.asarray(s.peak_speed_m_per_s, dtype=np.float64),
            "stroke_used_m": np.asarray(s.max_stroke_m, dtype=np.float64),
            "max_tilt_deg": np.asarray(s.max_tilt_deg, dtype=np.float64),
            "end_time_s": np.asarray(s.end_time_s, dtype=np.float64),
        }
        out["apex_ratio"] = out["apex_last_m"] / out["apex_first_m"]
    return {k: out[k] for k in METRIC_NAMES}

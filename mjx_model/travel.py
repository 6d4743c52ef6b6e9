"""Horizontal travel in 3D: where the centre of mass went, how fast, and how far the leg swung.

A few numbers per variant carried step by step (never a trajectory), over `xp` like `hopstate`; both
engines update it in 3D whatever the controller, and `metrics` turns it into the 3D columns.
"""

from __future__ import annotations

from typing import Any, NamedTuple

METRIC_NAMES_3D: tuple[str, ...] = (
    "mean_velocity_x_m_per_s",
    "mean_velocity_y_m_per_s",
    "velocity_error_m_per_s",
    "drift_m",
    "max_leg_angle_deg",
    "swing_speed_limited_share",
    "attitude_speed_limited_share",
    "attitude_force_limited_share",
    "stroke_limited_share",
    "pump_starved_share",
)
"""3D metrics (NaN in vertical mode; the `*_share` ones NaN unless the controller is raibert):
mean CoM velocity over the second half of the run (or of the part before a fall), its distance from
the commanded velocity, the CoM's horizontal displacement from release to the end (or the fall), the
largest leg angle from the vertical, and the share of live steps on which each of the raibert
controller's limits bound (flight swing speed, stance attitude speed and force, stroke, pumping
starved of speed by the attitude)."""


class Track(NamedTuple):
    """Per-variant carry."""

    started: Any
    com_start: Any  # (..., 2)
    half_set: Any
    com_half: Any  # (..., 2)
    t_half: Any
    com_end: Any  # (..., 2)
    t_end: Any
    max_leg_angle_deg: Any
    live_steps: Any


def init(xp: Any, shape: tuple = ()) -> Track:
    z = xp.zeros(shape)
    z2 = xp.zeros(shape + (2,))
    f = xp.zeros(shape, dtype=bool)
    return Track(
        started=f,
        com_start=z2,
        half_set=f,
        com_half=z2,
        t_half=z,
        com_end=z2,
        t_end=z,
        max_leg_angle_deg=z,
        live_steps=xp.zeros(shape, dtype=xp.int32),
    )


def update(s: Track, live: Any, t: Any, com: Any, hip: Any, foot: Any, half_time_s: float, xp: Any) -> Track:
    """Advance by one step of state t (CoM, hip and foot positions in the world) while `live`."""
    xy = com[..., :2]
    leg = hip - foot
    cos = leg[..., 2] / xp.maximum(xp.sqrt(xp.sum(leg**2, axis=-1)), 1e-12)
    angle = xp.degrees(xp.arccos(xp.clip(cos, -1.0, 1.0)))
    first = live & ~s.started
    half = live & ~s.half_set & (t >= half_time_s)
    return Track(
        started=s.started | live,
        com_start=xp.where(first[..., None], xy, s.com_start),
        half_set=s.half_set | half,
        com_half=xp.where(half[..., None], xy, s.com_half),
        t_half=xp.where(half, t, s.t_half),
        com_end=xp.where(live[..., None], xy, s.com_end),
        t_end=xp.where(live, t, s.t_end),
        max_leg_angle_deg=xp.where(live, xp.maximum(s.max_leg_angle_deg, angle), s.max_leg_angle_deg),
        live_steps=s.live_steps + live.astype(s.live_steps.dtype),
    )


def summarise(s: Track, target_velocity: tuple[float, float], limits: dict[str, Any] | None, xp: Any):
    """The METRIC_NAMES_3D columns from the final carry (numpy); `limits`: raibert's step counters."""
    span = s.t_end - s.t_half
    ok = s.half_set & (span > 0)
    # A fall before half time: the mean over the whole live part instead.
    start = xp.where(ok[..., None], s.com_half, s.com_start)
    span = xp.where(ok, span, s.t_end)
    good = s.started & (span > 0)
    vel = (s.com_end - start) / xp.where(good, span, 1.0)[..., None]
    vel = xp.where(good[..., None], vel, xp.nan)
    err = vel - xp.asarray(target_velocity)
    nan = xp.full(s.t_end.shape, xp.nan)
    out = {
        "mean_velocity_x_m_per_s": vel[..., 0],
        "mean_velocity_y_m_per_s": vel[..., 1],
        "velocity_error_m_per_s": xp.sqrt(xp.sum(err**2, axis=-1)),
        "drift_m": xp.where(s.started, xp.sqrt(xp.sum((s.com_end - s.com_start) ** 2, axis=-1)), xp.nan),
        "max_leg_angle_deg": xp.where(s.started, s.max_leg_angle_deg, xp.nan),
    }
    steps = xp.maximum(s.live_steps, 1)
    for key, name in (
        ("swing_limited", "swing_speed_limited_share"),
        ("attitude_limited", "attitude_speed_limited_share"),
        ("force_limited", "attitude_force_limited_share"),
        ("stroke_limited", "stroke_limited_share"),
        ("pump_starved", "pump_starved_share"),
    ):
        out[name] = nan if limits is None else limits[key] / steps
    return out

"""Horizontal travel in 3D: where the centre of mass went, how fast, how far the leg swung, what it cost.

A few numbers per variant carried step by step (never a trajectory), over `xp` like `hopstate`; both
engines update it in 3D whatever the controller, and `metrics` turns it into the 3D columns. The energy
of the judged window (the second half of the run, or the live part before a fall) is kept per motor too
(`Flows`), so that the most loaded of the three motors has its own columns and books.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from mjx_model.params import GRAVITY_M_PER_S2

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
    "distance_m",
    "cost_of_transport",
    "mechanical_cost_of_transport",
    "max_motor_electrical_energy_per_hop_j",
    "max_motor_rms_current_a",
    "motor_electrical_residual_j",
)
"""3D metrics (NaN in vertical mode; the `*_share` ones NaN unless the controller is raibert):
mean CoM velocity over the second half of the run (or of the part before a fall), its distance from
the commanded velocity, the CoM's horizontal displacement from release to the end (or the fall), the
largest leg angle from the vertical, and the share of live steps on which each of the raibert
controller's limits bound (flight swing speed, stance attitude speed and force, stroke, pumping
starved of speed by the attitude). Over the same window: the base's ground distance (net horizontal
displacement), electrical and mechanical (net actuator work) cost of transport, energy / (total mass x g x
distance), NaN where the base covers less than MIN_TRAVEL_SPEED_M_PER_S x the window; and the most loaded
motor's battery energy per hop and rms current, and the largest per-motor |electrical - (work + copper +
transmission)| per hop (the motor columns NaN under the ideal servo)."""
MIN_TRAVEL_SPEED_M_PER_S = 0.02
"""Below this mean ground speed over the judged window the robot does not travel, and its cost of transport
is NaN: a fifth of the slowest commanded speed the tests run (0.1 m/s), and the speed of the in-place
floor's 0.2 m drift over 10 s."""


class Flows(NamedTuple):
    """One step's power flows for the books of the judged window (per motor: trailing axis of 3)."""

    work_w: Any  # net actuator power, all actuators
    electrical_w: Any  # battery power, all motors (NaN under the ideal servo)
    motor_w: Any  # (..., 4, 3): electrical, mechanical, copper, transmission per motor (NaN: ideal)
    current_sq_a2: Any  # (..., 3) I^2 per motor
    touchdown: Any  # whether this step is a touchdown


def step_flows(work_w: Any, electrical_w: Any, electrics: Any, touchdown: Any, xp: Any) -> Flows:
    """A step's Flows from its net actuator and battery power and `electrics` (motor.Electrics; None under
    the ideal servo: the motor books NaN)."""
    if electrics is not None:
        return Flows(work_w, electrical_w, electrics.each_w, electrics.current_sq_each_a2, touchdown)
    nan = xp.full(xp.shape(work_w), xp.nan)
    each = nan[..., None, None] + xp.zeros((4, 3))
    return Flows(work_w, nan, each, nan[..., None] + xp.zeros(3), touchdown)


class Books(NamedTuple):
    """Cumulative books (from release) of the live steps."""

    work_j: Any
    electrical_j: Any
    motor_j: Any  # (..., 4, 3)
    current_sq_a2_s: Any  # (..., 3)
    touchdowns: Any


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
    base_start: Any  # (..., 2) the base's horizontal position at release
    base_half: Any  # (..., 2) at half time
    base_end: Any  # (..., 2) at the last live step
    books: Books  # cumulative to the last live step
    books_half: Books  # at half time


def _books0(xp: Any, shape: tuple) -> Books:
    z = xp.zeros(shape)
    return Books(z, z, xp.zeros(shape + (4, 3)), xp.zeros(shape + (3,)), xp.zeros(shape, dtype=xp.int32))


def init(xp: Any, shape: tuple = ()) -> Track:
    z = xp.zeros(shape)
    z2 = xp.zeros(shape + (2,))
    f = xp.zeros(shape, dtype=bool)
    return Track(
        base_start=z2,
        base_half=z2,
        base_end=z2,
        books=_books0(xp, shape),
        books_half=_books0(xp, shape),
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


def update(
    s: Track,
    live: Any,
    t: Any,
    com: Any,
    hip: Any,
    foot: Any,
    half_time_s: float,
    flows: Flows,
    dt: float,
    xp: Any,
) -> Track:
    """Advance by one step of state t (CoM, hip (the base's origin) and foot positions in the world, the
    step's power flows) while `live`."""
    xy = com[..., :2]
    b = s.books
    books = Books(
        work_j=b.work_j + xp.where(live, flows.work_w * dt, 0.0),
        electrical_j=b.electrical_j + xp.where(live, flows.electrical_w * dt, 0.0),
        motor_j=b.motor_j + xp.where(live[..., None, None], flows.motor_w * dt, 0.0),
        current_sq_a2_s=b.current_sq_a2_s + xp.where(live[..., None], flows.current_sq_a2 * dt, 0.0),
        touchdowns=b.touchdowns + (live & flows.touchdown).astype(b.touchdowns.dtype),
    )
    leg = hip - foot
    cos = leg[..., 2] / xp.maximum(xp.sqrt(xp.sum(leg**2, axis=-1)), 1e-12)
    angle = xp.degrees(xp.arccos(xp.clip(cos, -1.0, 1.0)))
    first = live & ~s.started
    half = live & ~s.half_set & (t >= half_time_s)
    at_half = lambda new, old: xp.where(half.reshape(half.shape + (1,) * (new.ndim - half.ndim)), new, old)  # noqa: E731
    return Track(
        base_start=xp.where(first[..., None], hip[..., :2], s.base_start),
        base_half=xp.where(half[..., None], hip[..., :2], s.base_half),
        base_end=xp.where(live[..., None], hip[..., :2], s.base_end),
        books=books,
        books_half=Books(*(at_half(n, o) for n, o in zip(books, s.books_half, strict=True))),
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


def summarise(
    s: Track,
    target_velocity: tuple[float, float],
    limits: dict[str, Any] | None,
    total_mass_kg: Any,
    xp: Any,
):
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
    out.update(_energetics(s, ok, span, good, total_mass_kg, xp))
    return out


def _energetics(s: Track, ok: Any, span: Any, good: Any, total_mass_kg: Any, xp: Any) -> dict[str, Any]:
    """Distance, cost of transport and the most loaded motor's books over the judged window."""
    base_from = xp.where(ok[..., None], s.base_half, s.base_start)
    distance = xp.where(good, xp.sqrt(xp.sum((s.base_end - base_from) ** 2, axis=-1)), xp.nan)
    zero = _books0(xp, s.t_end.shape)
    start = Books(
        *(
            xp.where(ok.reshape(ok.shape + (1,) * (h.ndim - ok.ndim)), h, z)
            for h, z in zip(s.books_half, zero, strict=True)
        )
    )
    w = Books(*(e - b for e, b in zip(s.books, start, strict=True)))
    travels = good & (distance >= MIN_TRAVEL_SPEED_M_PER_S * span)
    weight_distance = xp.asarray(total_mass_kg) * GRAVITY_M_PER_S2 * xp.where(travels, distance, 1.0)
    hops = xp.where(w.touchdowns > 0, w.touchdowns, xp.nan)
    electrical, work, copper, transmission = (w.motor_j[..., i, :] for i in range(4))
    residual = xp.max(xp.abs(electrical - (work + copper + transmission)), axis=-1)
    rms = xp.sqrt(xp.max(w.current_sq_a2_s, axis=-1) / xp.where(good, span, 1.0))
    return {
        "distance_m": distance,
        "cost_of_transport": xp.where(travels, w.electrical_j / weight_distance, xp.nan),
        "mechanical_cost_of_transport": xp.where(travels, w.work_j / weight_distance, xp.nan),
        "max_motor_electrical_energy_per_hop_j": xp.max(electrical, axis=-1) / hops,
        "max_motor_rms_current_a": xp.where(good, rms, xp.nan),
        "motor_electrical_residual_j": residual / hops,
    }

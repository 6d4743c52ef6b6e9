"""Online hop metrics: phase events and energy bookkeeping carried step by step, hop records of fixed size.

Memory grows with the batch, never with the number of steps: each variant carries a few scalars and
MAX_HOPS-long hop records. Written over `xp` (numpy or jax.numpy) so both engines share it.

A step's events (touchdown, lift-off, apex) are staged in a few pending slots, and `flush` writes them
into the records: a write into the records is a gather and a scatter per field for every variant, which
cost 60% of the thesis engine's step when done every step. `scan` flushes once per block of steps
shorter than the lift-off debounce, in which no event can happen twice at two different hops.

A hop i runs from touchdown i to touchdown i+1 (stance i, then flight i). Energies at touchdowns and
the cumulative work and losses between them give each hop's balance:
    E(td_{i+1}) - E(td_i) = W_actuator - (damping + contact + stop + friction) + residual.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any, NamedTuple

import jax
import numpy as np

MAX_HOPS = 48
"""Hops recorded per variant (hops beyond are counted but not recorded)."""
LIFTOFF_DEBOUNCE_S = 0.02
"""A stance ends only after the foot has been off the ground this long: a light foot bounces for a few
milliseconds after touchdown, and those bounces belong to the stance (a real 20 ms flight is a 0.5 mm hop)."""


class HopStatus(IntEnum):
    """A variant's status code in the engines (`status` of the metrics): ok while it runs; diverged or
    fell when it stopped early (results.constraints.RowStatus names them in the rows)."""

    OK = 0
    DIVERGED = 1
    FELL = 2


STATUS_OK, STATUS_DIVERGED, STATUS_FELL = (int(s) for s in HopStatus)
"""The codes as plain ints, for the traced engine code."""
STATUS_NAMES = tuple(s.name.lower() for s in HopStatus)
"""The codes' names, indexed by code: ("ok", "diverged", "fell")."""
MAX_TILT_DEG = 45.0
"""A 3D hopper whose base tilts past this, or whose base ring touches the ground, has fallen."""
SPEED_LIMIT_M_PER_S = 100.0
"""A variant whose state is non-finite or moves faster than this has diverged."""
N_MOTORS = 3
"""The tripod's screws, each on its own motor: their squared currents are booked one by one, so that the
heat columns can follow the most loaded of them (mjx_model.metrics)."""
MOTOR_CURRENT_FIELDS = tuple(f"motor{k}_current_sq_a2_s" for k in range(N_MOTORS))
"""The hop-record fields of each motor's cumulative squared current (A^2 s) at each touchdown."""

EVENT_FIELDS = {
    "touchdown": (
        "energy_td_j",
        "work_j",
        "damping_j",
        "contact_j",
        "stop_j",
        "friction_j",
        "td_step_j",
        "electrical_j",
        "copper_j",
        "transmission_j",
        "current_sq_a2_s",
        *MOTOR_CURRENT_FIELDS,
    ),
    "flight": ("flight_s",),  # closed at the next touchdown
    "liftoff": ("stance_s", "peak_force_n", "stroke_m"),
    "apex": ("apex_m",),
}
"""The hop-record fields, by the event that writes them, each event all of its fields at one hop index
(electrical_j to the motors' current_sq fields are the DC motor's books, mjx_model.motor; NaN under the
ideal servo)."""
HOP_FIELDS = tuple(k for keys in EVENT_FIELDS.values() for k in keys)
MAX_BLOCK_STEPS = 32
"""`scan`'s largest block between flushes (at 0.5 ms: 16 ms, inside the 20 ms debounce)."""


class Obs(NamedTuple):
    """What the hop logic needs from one step (state at t, powers over t -> t+dt)."""

    t: Any
    foot_clearance_m: Any
    base_vz_m_per_s: Any
    energy_j: Any
    p_actuator_w: Any
    p_damping_w: Any
    p_contact_w: Any
    p_stop_w: Any
    actuator_force_n: Any  # max over the three actuators
    actuator_speed_m_per_s: Any  # max over the three actuators
    extension_m: Any  # mean extension of the three actuators beyond home
    tilt_deg: Any
    rim_clearance_m: Any
    finite: Any
    max_speed_m_per_s: Any
    p_friction_w: Any  # dry friction of the planariser and leg slides
    # ---- the DC motor (mjx_model.motor.Electrics, summed over the actuators); NaN: no motor model ----
    p_electrical_w: Any = float("nan")
    p_copper_w: Any = float("nan")
    p_transmission_w: Any = float("nan")
    current_sq_a2: Any = float("nan")
    motor_current_a: Any = float("nan")
    current_sq_each_a2: Any = None
    """(..., N_MOTORS) each motor's I^2; None where the three motors move alike (vertical mode), each
    then a third of current_sq_a2."""


class HopState(NamedTuple):
    """Per-variant carry."""

    status: Any
    in_stance: Any
    t_touchdown: Any
    t_last_contact: Any
    t_liftoff: Any
    n_touchdowns: Any
    n_liftoffs: Any
    rising: Any
    last_apex_m: Any
    work_j: Any
    damping_j: Any
    contact_j: Any
    stop_j: Any
    stance_peak_force_n: Any
    stance_stroke_m: Any
    peak_force_n: Any
    peak_speed_m_per_s: Any
    max_stroke_m: Any
    max_tilt_deg: Any
    end_time_s: Any  # when the variant diverged or fell (NaN while ok)
    hops: dict
    # ---- the DC motor's cumulative books and peak current ----
    electrical_j: Any
    copper_j: Any
    transmission_j: Any
    current_sq_a2_s: Any
    current_sq_each_a2_s: Any  # (..., N_MOTORS)
    peak_current_a: Any
    friction_j: Any = 0.0  # cumulative dry-friction loss
    pending: dict | None = None
    """Events not yet in `hops`: {"index": {event: hop}, "when": {event: bool}, "value": {field: value}}."""


def init(xp: Any, shape: tuple = (), release_apex_m: Any = 0.0) -> HopState:
    """Before release: in flight, nothing recorded; the release height counts as the last apex."""
    z = xp.zeros(shape)
    i = xp.zeros(shape, dtype=xp.int32)
    hops = {k: xp.full(shape + (MAX_HOPS,), xp.nan) for k in HOP_FIELDS}
    pending = {
        "index": {e: i for e in EVENT_FIELDS},
        "when": {e: xp.zeros(shape, dtype=bool) for e in EVENT_FIELDS},
        "value": {k: z for k in HOP_FIELDS},
    }
    return HopState(
        status=i,
        in_stance=xp.zeros(shape, dtype=bool),
        t_touchdown=z,
        t_last_contact=z,
        t_liftoff=z,
        n_touchdowns=i,
        n_liftoffs=i,
        rising=xp.zeros(shape, dtype=bool),
        last_apex_m=z + release_apex_m,
        work_j=z,
        damping_j=z,
        contact_j=z,
        stop_j=z,
        stance_peak_force_n=z,
        stance_stroke_m=z,
        peak_force_n=z,
        peak_speed_m_per_s=z,
        max_stroke_m=z,
        max_tilt_deg=z,
        end_time_s=z + xp.nan,
        hops=hops,
        friction_j=z,
        electrical_j=z,
        copper_j=z,
        transmission_j=z,
        current_sq_a2_s=z,
        current_sq_each_a2_s=xp.zeros(shape + (N_MOTORS,)),
        peak_current_a=z,
        pending=pending,
    )


def _put(xp, rec, idx, value, when):
    """rec[..., idx] = value where `when` and idx is in range: a one-hot select over the MAX_HOPS entries
    (jax) or an indexed write (numpy).

    Not a scatter in jax: XLA's CPU backend runs a batched scatter as a loop over the variants, several
    kernels each, where the select is one fused pass; `scan` flushes once per block of steps.
    """
    ok = when & (idx >= 0) & (idx < MAX_HOPS)
    i = xp.clip(idx, 0, MAX_HOPS - 1)
    if xp is np:
        if not ok.any():  # the native engine flushes every step; most steps have no event
            return rec
        rec = rec.copy()
        where = np.nonzero(ok)
        rec[where + (i[where],)] = np.broadcast_to(value, ok.shape)[where]
        return rec
    return xp.where(ok[..., None] & (xp.arange(MAX_HOPS) == i[..., None]), value[..., None], rec)


def update(s: HopState, o: Obs, dt: float, is_3d: bool, xp: Any) -> tuple[HopState, Any, Any]:
    """Advance the carry by one step; returns (state, touchdown_now, foot_on_ground).

    The controller extends while the foot is on the ground (raw contact, as a foot switch would tell)
    and updates per-stance settings at the debounced touchdown.
    """
    ok, status, live = _status(s, o, is_3d, xp)

    contact = o.foot_clearance_m < 0.0
    touchdown = live & contact & ~s.in_stance
    liftoff = live & s.in_stance & ~contact & (o.t - s.t_last_contact > LIFTOFF_DEBOUNCE_S)
    in_stance = xp.where(touchdown, True, xp.where(liftoff, False, s.in_stance))
    t_last_contact = xp.where(live & contact, o.t, s.t_last_contact)
    books = _books(s, o, live, dt, xp)

    # Touchdown i (i = number of earlier touchdowns): close flight i-1 and open hop i.
    i_td = s.n_touchdowns
    values = _event_values(s, o, books, dt)
    # Apex of flight i: the base stops rising (flight only, after at least one lift-off).
    rising = o.base_vz_m_per_s > 0.0
    apex = live & ~in_stance & s.rising & ~rising & (s.n_liftoffs > 0)
    events = {
        "touchdown": (i_td, touchdown),
        "flight": (i_td - 1, touchdown & (i_td > 0)),
        "liftoff": (s.n_liftoffs, liftoff),
        "apex": (s.n_liftoffs - 1, apex),
    }
    pending = _stage(xp, s.pending, events, values)

    stance_force = xp.where(touchdown, 0.0, s.stance_peak_force_n)
    stance_stroke = xp.where(touchdown, 0.0, s.stance_stroke_m)
    in_live_stance = live & in_stance
    stance_force = xp.where(in_live_stance, xp.maximum(stance_force, o.actuator_force_n), stance_force)
    stance_stroke = xp.where(in_live_stance, xp.maximum(stance_stroke, o.extension_m), stance_stroke)
    new = HopState(
        status=status,
        in_stance=in_stance,
        t_touchdown=xp.where(touchdown, o.t, s.t_touchdown),
        t_last_contact=t_last_contact,
        t_liftoff=xp.where(liftoff, s.t_last_contact, s.t_liftoff),
        n_touchdowns=s.n_touchdowns + touchdown.astype(s.n_touchdowns.dtype),
        n_liftoffs=s.n_liftoffs + liftoff.astype(s.n_liftoffs.dtype),
        rising=xp.where(live, rising, s.rising),
        last_apex_m=xp.where(apex, o.foot_clearance_m, s.last_apex_m),
        stance_peak_force_n=stance_force,
        stance_stroke_m=stance_stroke,
        peak_force_n=xp.where(live, xp.maximum(s.peak_force_n, o.actuator_force_n), s.peak_force_n),
        peak_speed_m_per_s=xp.where(
            live, xp.maximum(s.peak_speed_m_per_s, o.actuator_speed_m_per_s), s.peak_speed_m_per_s
        ),
        max_stroke_m=xp.where(live, xp.maximum(s.max_stroke_m, o.extension_m), s.max_stroke_m),
        max_tilt_deg=xp.where(live, xp.maximum(s.max_tilt_deg, o.tilt_deg), s.max_tilt_deg),
        end_time_s=xp.where(ok & ~live, o.t, s.end_time_s),
        hops=s.hops,
        peak_current_a=xp.where(live, xp.maximum(s.peak_current_a, o.motor_current_a), s.peak_current_a),
        pending=pending,
        **books,
    )
    return new, touchdown, live & contact


def _status(s: HopState, o: Obs, is_3d: bool, xp: Any) -> tuple[Any, Any, Any]:
    """(ok before this step, the status after it, live: still ok after it): a variant diverges on a
    non-finite or too fast state and, in 3D, falls on too much tilt or the base ring on the ground."""
    ok = s.status == STATUS_OK
    diverged = ok & (~o.finite | (o.max_speed_m_per_s > SPEED_LIMIT_M_PER_S))
    fell = ok & ~diverged & ((o.tilt_deg > MAX_TILT_DEG) | (o.rim_clearance_m < 0.0)) if is_3d else False
    status = xp.where(diverged, STATUS_DIVERGED, xp.where(fell, STATUS_FELL, s.status))
    live = ok & ~diverged & ~(fell if is_3d else xp.zeros_like(ok))
    return ok, status, live


def _books(s: HopState, o: Obs, live: Any, dt: float, xp: Any) -> dict[str, Any]:
    """The cumulative energy books (HopState fields) after this step, frozen once a variant is not live."""
    each = o.current_sq_each_a2
    if each is None:  # the motors move alike
        each = xp.asarray(o.current_sq_a2 / N_MOTORS)[..., None] + xp.zeros(N_MOTORS)
    return {
        "work_j": s.work_j + xp.where(live, o.p_actuator_w * dt, 0.0),
        "damping_j": s.damping_j + xp.where(live, o.p_damping_w * dt, 0.0),
        "contact_j": s.contact_j + xp.where(live, o.p_contact_w * dt, 0.0),
        "stop_j": s.stop_j + xp.where(live, o.p_stop_w * dt, 0.0),
        "friction_j": s.friction_j + xp.where(live, o.p_friction_w * dt, 0.0),
        "electrical_j": s.electrical_j + xp.where(live, o.p_electrical_w * dt, 0.0),
        "copper_j": s.copper_j + xp.where(live, o.p_copper_w * dt, 0.0),
        "transmission_j": s.transmission_j + xp.where(live, o.p_transmission_w * dt, 0.0),
        "current_sq_a2_s": s.current_sq_a2_s + xp.where(live, o.current_sq_a2 * dt, 0.0),
        "current_sq_each_a2_s": s.current_sq_each_a2_s + xp.where(live[..., None], each * dt, 0.0),
    }


def _event_values(s: HopState, o: Obs, books: dict[str, Any], dt: float) -> dict[str, Any]:
    """Every hop-record field's value should its event happen at this step."""
    return {
        "flight_s": o.t - s.t_liftoff,
        "energy_td_j": o.energy_j,
        "work_j": books["work_j"],
        "damping_j": books["damping_j"],
        "contact_j": books["contact_j"],
        "stop_j": books["stop_j"],
        "friction_j": books["friction_j"],
        # The touchdown step's own net work: the cumulative records above include it, the energy_td_j
        # of state t does not (metrics.hop_table takes it back out of the residual).
        "td_step_j": (o.p_actuator_w - o.p_damping_w - o.p_contact_w - o.p_stop_w - o.p_friction_w) * dt,
        "electrical_j": books["electrical_j"],
        "copper_j": books["copper_j"],
        "transmission_j": books["transmission_j"],
        "current_sq_a2_s": books["current_sq_a2_s"],
        **{key: books["current_sq_each_a2_s"][..., k] for k, key in enumerate(MOTOR_CURRENT_FIELDS)},
        # Lift-off i: stance i ends at the last contact.
        "stance_s": s.t_last_contact - s.t_touchdown,
        "peak_force_n": s.stance_peak_force_n,
        "stroke_m": s.stance_stroke_m,
        "apex_m": o.foot_clearance_m,
    }


def _stage(xp, pending: dict, events: dict, values: dict) -> dict:
    """The pending slots with this step's events in them (a later event of a kind replaces an earlier)."""
    index, when, value = dict(pending["index"]), dict(pending["when"]), dict(pending["value"])
    for event, (i, now) in events.items():
        index[event] = xp.where(now, i, index[event])
        when[event] = when[event] | now
        for key in EVENT_FIELDS[event]:
            value[key] = xp.where(now, values[key], value[key])
    return {"index": index, "when": when, "value": value}


def flush(s: HopState, xp: Any) -> HopState:
    """Write the pending events into the hop records and clear them; numpy engines flush every step."""
    p = s.pending
    hops = dict(s.hops)
    for event, keys in EVENT_FIELDS.items():
        for key in keys:
            hops[key] = _put(xp, hops[key], p["index"][event], p["value"][key], p["when"][event])
    when = {e: xp.zeros_like(w) for e, w in p["when"].items()}
    return s._replace(hops=hops, pending={**p, "when": when})


def block_steps(dt: float, n_steps: int) -> int:
    """Steps between flushes: the largest divisor of n_steps up to MAX_BLOCK_STEPS whose span is under the
    debounce, the shortest gap between two touchdowns, two lift-offs or two flights' apexes. A divisor,
    so that one loop of whole blocks runs every step: a remainder loop would compile the step twice."""
    fits = [k for k in range(1, MAX_BLOCK_STEPS + 1) if k * dt < LIFTOFF_DEBOUNCE_S and n_steps % k == 0]
    return max(fits, default=1)


def scan(body, carry: tuple, n_steps: int, timestep_s: float, at: int, batched: bool = False) -> tuple:
    """`jax.lax.scan(body, carry, None, n_steps)` for a carry holding a HopState at `carry[at]`, flushed
    once per `block_steps(timestep_s, n_steps)` steps; returns the final carry, records complete.
    `timestep_s` must be a Python number: the block is part of the traced program's shape. `batched`:
    the HopState holds a batch on its leading axis (a scan of a vmapped body), flushed per variant."""
    k = block_steps(timestep_s, n_steps)
    one = lambda s: flush(s, jax.numpy)  # noqa: E731
    flush_all = jax.vmap(one) if batched else one

    def block(c, _):
        c, _ = jax.lax.scan(body, c, None, length=k)
        return c[:at] + (flush_all(c[at]),) + c[at + 1 :], None

    carry, _ = jax.lax.scan(block, carry, None, length=n_steps // k)
    return carry

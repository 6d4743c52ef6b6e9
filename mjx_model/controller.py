"""Height control (thesis 7.5): a speed-limited ramp of actuator extension in stance, retraction in flight;
or the thesis's minimum-energy stance profile (chapter 4.1, `mjx_model.stance_profile`) played the same way.

Written over an array namespace `xp` (numpy or jax.numpy) so that the MJX engine (per variant, under
vmap) and the native engine (whole batch, numpy) run the very same control law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

from mjx_model import stance_profile

Kind = Literal["none", "ramp", "energy", "raibert", "min_energy"]
KINDS: tuple[str, ...] = ("none", "ramp", "energy", "raibert", "min_energy")
VERTICAL_ONLY: tuple[str, ...] = ("min_energy",)
"""Kinds that only vertical mode runs (the thesis's stance model is the vertical two-mass model)."""
PUMPS: tuple[str, ...] = ("ramp", "energy")
INTEGRAL_SHARE = 0.3
"""Energy law: integral gain per hop as a share of the proportional gain."""


@dataclass(frozen=True)
class Controller:
    """Which control law runs and its settings (static: part of the compiled function's identity).

    kind: `none` holds the actuators at home (passive drop); `ramp` extends them at rated speed from
    touchdown up to the full usable stroke and retracts them in flight (thesis 7.5), both at rated
    speed, so a short flight may not retract them fully; `energy` does the same with a per-stance
    stroke that PI feedback on the apex error sets once per hop (from zero), aiming the apex at
    `target_apex_m`; `raibert` (3D, `mjx_model.raibert`) runs the `pump` height law on the three
    actuators together, places the foot in flight and servos the body's attitude in stance;
    `min_energy` (vertical) plays each stance the thesis's minimum-energy profile (chapter 4.1) from the
    touchdown that fell from the last apex to a lift-off for `target_apex_m`, clipped to the usable stroke
    and limited to the rated speed, and retracts in flight as the ramp does.
    """

    kind: Kind = "ramp"
    target_apex_m: float | None = None
    """Energy law's and min_energy's apex target; None: RAIBERT_APEX_M for `raibert`, ENERGY_APEX_M for the
    others."""
    gain_m_per_m: float = 0.25
    """Energy law: proportional gain, per-stance stroke (m) per metre of apex error."""
    # ---- raibert (mjx_model.raibert) ----
    pump: str = "energy"
    """Raibert: the height law on the three actuators together, `ramp` or `energy`."""
    target_velocity_m_per_s: tuple[float, float] = (0.0, 0.0)
    """Raibert: commanded horizontal velocity of the centre of mass (x, y).

    Raibert's gains (foot_placement_gain_s, attitude_kp_n_m_per_rad, attitude_kd_n_m_s_per_rad) are
    per-variant Design fields (params.CONTROLLER_FIELDS), not settings of the compiled law."""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"controller kind = {self.kind!r} is not allowed: one of {', '.join(KINDS)}")
        if self.target_apex_m is None:
            object.__setattr__(self, "target_apex_m", default_apex_m(self.kind))
        if self.target_apex_m <= 0:
            raise ValueError(f"target_apex_m = {self.target_apex_m!r} is not allowed: a height > 0")
        if self.gain_m_per_m < 0:
            raise ValueError(f"gain_m_per_m = {self.gain_m_per_m!r} is not allowed: a gain >= 0")
        if self.pump not in PUMPS:
            raise ValueError(f"pump = {self.pump!r} is not allowed: one of {', '.join(PUMPS)}")
        v = tuple(float(x) for x in self.target_velocity_m_per_s)
        if len(v) != 2 or not all(math.isfinite(x) for x in v):
            raise ValueError(
                f"target_velocity_m_per_s = {self.target_velocity_m_per_s!r} is not allowed: [vx, vy], finite"
            )
        object.__setattr__(self, "target_velocity_m_per_s", v)


ENERGY_APEX_M = 0.10
"""Default apex target of the energy law (vertical mode, thesis 7.5)."""
RAIBERT_APEX_M = 0.05
"""Default apex target of the raibert controller's height law: a 5 cm hop (flight about 0.2 s, cycle
about 0.35 s) gives the thesis robot about 29 hops in 10 s; 0.10 m gives only 22 (a 0.43 s cycle)."""


def kinds_for(mode: str) -> tuple[str, ...]:
    """The controller kinds `mode` runs (VERTICAL_ONLY not in 3D)."""
    return tuple(k for k in KINDS if mode == "vertical" or k not in VERTICAL_ONLY)


def check_mode(c: Controller, mode: str) -> None:
    """Refuse a kind that `mode` cannot run (VERTICAL_ONLY in 3D)."""
    if c.kind not in kinds_for(mode):
        raise ValueError(
            f"controller kind = {c.kind!r} is not allowed in mode {mode!r}: it runs in mode 'vertical' only "
            "(the thesis's minimum-energy stance model is vertical); in 3D one of "
            + ", ".join(kinds_for("3d"))
        )


def default_apex_m(kind: str) -> float:
    """The apex target a controller of `kind` aims at when none is given."""
    return RAIBERT_APEX_M if kind == "raibert" else ENERGY_APEX_M


class ControlState(NamedTuple):
    """Per-variant controller memory (the min_energy fields are None under the other kinds)."""

    extension_m: Any  # commanded extension of each actuator beyond home
    stroke_cmd_m: Any  # extension the current stance aims for
    stroke_integral_m: Any  # energy law: integral part of the stroke command
    # ---- min_energy ----
    profile: stance_profile.Profile | None = None  # the design's profile (constant)
    alpha: Any = None  # this stance's profile coefficients, set at touchdown from the last apex
    since_touchdown_s: Any = None  # profile time of the next command
    stance_s: Any = None  # time in stance under the profile, cumulative
    clipped_s: Any = None  # ... of it with the profile outside [0, stroke]
    speed_limited_s: Any = None  # ... of it with the (clipped) profile moving faster than the rated speed


def init(c: Controller, stroke_m: Any, xp: Any, design: Any = None) -> ControlState:
    """Start retracted; the ramp aims for the whole usable stroke, the energy law starts from none;
    min_energy computes each design's profile (`design`: the designs the stroke is of)."""
    zero = xp.zeros_like(stroke_m)
    s = ControlState(
        extension_m=zero, stroke_cmd_m=zero if c.kind == "energy" else stroke_m, stroke_integral_m=zero
    )
    if c.kind != "min_energy":
        return s
    if design is None:
        raise ValueError("controller kind min_energy needs the designs to compute its profiles")
    p = stance_profile.profile(design, c.target_apex_m, zero, xp)
    a = xp.zeros_like(p.alpha_still)
    return s._replace(
        profile=p,
        alpha=a,
        since_touchdown_s=zero,
        stance_s=zero,
        clipped_s=zero,
        speed_limited_s=zero,
    )


def command(
    c: Controller,
    s: ControlState,
    in_stance: Any,
    touchdown: Any,
    last_apex_m: Any,
    speed_m_per_s: Any,
    stroke_m: Any,
    dt: float,
    xp: Any,
) -> ControlState:
    """Advance the extension command by one timestep.

    Args:
      c: the control law.
      s: its state.
      in_stance: whether the foot is on the ground, per variant.
      touchdown: whether this step is a touchdown.
      last_apex_m: foot clearance at the last apex (for `energy`).
      speed_m_per_s: rated actuator speed, the ramp's slope.
      stroke_m: usable stroke.
      dt: timestep.
      xp: numpy or jax.numpy.
    """
    if c.kind == "none":
        return s
    if c.kind == "raibert":
        raise ValueError("controller kind raibert commands three lengths: use mjx_model.raibert.command")
    if c.kind == "min_energy":
        return _min_energy(s, in_stance, touchdown, last_apex_m, speed_m_per_s, stroke_m, dt, xp)
    stroke_cmd, integral = s.stroke_cmd_m, s.stroke_integral_m
    if c.kind == "energy":
        # PI on the apex error, evaluated once per hop at touchdown; the integral alone (no P) rings.
        error = c.target_apex_m - last_apex_m
        new_integral = xp.clip(integral + INTEGRAL_SHARE * c.gain_m_per_m * error, 0.0, stroke_m)
        integral = xp.where(touchdown, new_integral, integral)
        command_now = xp.clip(integral + c.gain_m_per_m * error, 0.0, stroke_m)
        stroke_cmd = xp.where(touchdown, command_now, stroke_cmd)
    step = speed_m_per_s * dt
    target = xp.where(in_stance, stroke_cmd, 0.0)
    ext = s.extension_m + xp.clip(target - s.extension_m, -step, step)
    return s._replace(extension_m=ext, stroke_cmd_m=stroke_cmd, stroke_integral_m=integral)


def _min_energy(s: ControlState, in_stance, touchdown, last_apex_m, speed_m_per_s, stroke_m, dt, xp):
    """The profile's extension at the next step's time since touchdown, clipped to [0, stroke] and moved
    towards at most the rated speed; in flight back home as the ramp retracts. The coefficients are set
    at touchdown from the apex the hop fell from; the stance and limit times are counted for the books."""
    p = s.profile
    fresh = stance_profile.alpha(p, last_apex_m, xp).astype(s.alpha.dtype)  # the carry's (float32 runs)
    alpha = xp.where(touchdown[..., None], fresh, s.alpha)
    since = xp.where(touchdown, dt, s.since_touchdown_s + dt)
    u = stance_profile.displacement_m(p, alpha, since, xp)
    wanted = xp.where(in_stance, stance_profile.extension_m(p, u, xp), 0.0)
    target = xp.clip(wanted, 0.0, stroke_m)
    step = speed_m_per_s * dt
    ext = s.extension_m + xp.clip(target - s.extension_m, -step, step)
    stance_dt = xp.where(in_stance, dt, 0.0)
    clipped = (wanted < 0.0) | (wanted > stroke_m)
    limited = xp.abs(target - s.extension_m) > step
    return s._replace(
        extension_m=ext,
        alpha=alpha,
        since_touchdown_s=since,
        stance_s=s.stance_s + stance_dt,
        clipped_s=s.clipped_s + xp.where(clipped, stance_dt, 0.0),
        speed_limited_s=s.speed_limited_s + xp.where(limited, stance_dt, 0.0),
    )

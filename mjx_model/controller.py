"""Height control (thesis 7.5): a speed-limited ramp of actuator extension in stance, retraction in flight.

Written over an array namespace `xp` (numpy or jax.numpy) so that the MJX engine (per variant, under
vmap) and the native engine (whole batch, numpy) run the very same control law.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

Kind = Literal["none", "ramp", "energy"]
KINDS: tuple[str, ...] = ("none", "ramp", "energy")


@dataclass(frozen=True)
class Controller:
    """Which control law runs and its settings (static: part of the compiled function's identity).

    kind: `none` holds the actuators at home (passive drop); `ramp` extends them at rated speed from
    touchdown up to the full usable stroke and retracts them in flight (thesis 7.5); `energy` does
    the same with a per-stance stroke that integral feedback on the apex error sets, aiming the apex
    at `target_apex_m`.
    """

    kind: Kind = "ramp"
    target_apex_m: float = 0.10
    gain_m_per_m: float = 0.5
    """Energy controller: change of per-stance stroke (m) per metre of apex error."""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"controller kind = {self.kind!r} is not allowed: one of {', '.join(KINDS)}")
        if self.target_apex_m <= 0:
            raise ValueError(f"target_apex_m = {self.target_apex_m!r} is not allowed: a height > 0")
        if self.gain_m_per_m < 0:
            raise ValueError(f"gain_m_per_m = {self.gain_m_per_m!r} is not allowed: a gain >= 0")


class ControlState(NamedTuple):
    """Per-variant controller memory."""

    extension_m: Any  # commanded extension of each actuator beyond home
    stroke_cmd_m: Any  # extension the current stance aims for


def init(stroke_m: Any, xp: Any) -> ControlState:
    """Start retracted, aiming for the whole usable stroke."""
    return ControlState(extension_m=xp.zeros_like(stroke_m), stroke_cmd_m=stroke_m)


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
      in_stance: whether the foot is on the ground (debounced), per variant.
      touchdown: whether this step is a touchdown.
      last_apex_m: foot clearance at the last apex (for `energy`).
      speed_m_per_s: rated actuator speed, the ramp's slope.
      stroke_m: usable stroke.
      dt: timestep.
      xp: numpy or jax.numpy.
    """
    if c.kind == "none":
        return s
    stroke_cmd = s.stroke_cmd_m
    if c.kind == "energy":
        updated = xp.clip(stroke_cmd + c.gain_m_per_m * (c.target_apex_m - last_apex_m), 0.0, stroke_m)
        stroke_cmd = xp.where(touchdown, updated, stroke_cmd)
    step = speed_m_per_s * dt
    ext = xp.where(
        in_stance,
        xp.minimum(s.extension_m + step, stroke_cmd),
        xp.maximum(s.extension_m - step, 0.0),
    )
    return ControlState(extension_m=ext, stroke_cmd_m=stroke_cmd)

"""The motor's heat: the catalogue duty cycle it uses and a lumped winding temperature, written over `xp`.

Copper heating goes with I^2, so a motor carrying an rms current I_rms heats as one running a share

    duty_cycle_used = (I_rms / I_rated)^2

of the time at its rated current: the figure to hold against the catalogue's duty cycle. The winding is
one thermal node (heat capacity C, resistance R_th to the ambient, time constant tau = R_th C):

    C dT/dt = P - (T - T_amb) / R_th,   P = R I_rms^2  (the most loaded motor's mean copper loss),
    steady state T_ss = T_amb + P R_th,   from ambient  T(t) = T_amb + P R_th (1 - exp(-t / tau)),

the form of MuJoCo's thermal sensor plugin. P is the judged hops' mean (the hops after the first, as
every metric), so T(t) is continuous hopping at that mean: the within-hop ripple, far shorter than tau,
is averaged out. Each of the tripod's three screws has its own motor, and in 3D they share the load
unequally (running, one does nearly all the work): the columns are the most loaded motor's, the one with
the highest I_rms^2 over the judged hops, since it is the one that overheats. R is the design's constant
winding resistance (copper's rise with temperature is not modelled; the CARE33 defaults are fitted with the
same constant R, see mjx_model.catalogue). Under the ideal servo there is no current, so every column here
is NaN.
"""

from __future__ import annotations

from typing import Any

HEAT_AFTER_S = 600.0
"""The stated time of continuous hopping of `winding_temperature_10min_c`: 10 minutes from ambient."""
METRIC_NAMES_HEAT: tuple[str, ...] = (
    "duty_cycle_used",
    "motor_copper_loss_w",
    "winding_temperature_c",
    "winding_temperature_10min_c",
)
"""The heat columns (mjx_model.metrics), all the most loaded motor's: duty cycle used, mean copper loss, the
winding's steady-state temperature and its temperature after HEAT_AFTER_S of hopping from ambient."""


def duty_cycle_used(d, mean_sq_current_a2) -> Any:
    """(I_rms / I_rated)^2: the share of time at the rated current that heats the copper as much."""
    return mean_sq_current_a2 / d.motor_rated_current_a**2


def copper_loss_w(d, mean_sq_current_a2) -> Any:
    """One motor's mean copper loss R I_rms^2."""
    return d.motor_resistance_ohm * mean_sq_current_a2


def steady_temperature_c(d, loss_w) -> Any:
    """The winding's steady state under a constant loss: T_amb + P R_th."""
    return d.ambient_temperature_c + loss_w * d.motor_thermal_resistance_k_per_w


def temperature_after_c(d, loss_w, time_s, xp) -> Any:
    """The winding's temperature time_s after starting from ambient under a constant loss:
    T_amb + P R_th (1 - exp(-t / tau))."""
    rise = loss_w * d.motor_thermal_resistance_k_per_w
    return d.ambient_temperature_c + rise * (1.0 - xp.exp(-time_s / d.motor_thermal_time_constant_s))


def columns(d, mean_sq_current_a2, xp) -> dict[str, Any]:
    """METRIC_NAMES_HEAT from one motor's (the most loaded one's) mean squared current I_rms^2 over the
    judged hops (A^2; NaN where it is NaN, as under the ideal servo). Taken as I_rms^2, not I_rms, so no
    square root stands between the current and the optimiser's gradients."""
    loss = copper_loss_w(d, mean_sq_current_a2)
    return {
        "duty_cycle_used": duty_cycle_used(d, mean_sq_current_a2),
        "motor_copper_loss_w": loss,
        "winding_temperature_c": steady_temperature_c(d, loss),
        "winding_temperature_10min_c": temperature_after_c(d, loss, HEAT_AFTER_S, xp),
    }

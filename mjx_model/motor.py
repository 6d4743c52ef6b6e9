"""The voltage-driven DC motor behind each ball screw (thesis chapter 3; figure 6.5), written over `xp`.

    V u = R I + K_e omega,   torque K_t I (K_e = K_t in SI),   omega = 2 pi v / lead,
    force on the screw F = 2 pi eta K_t I / lead = G u - B v,
    G = 2 pi eta K_t V / (lead R)  (the stall force at full duty),  B = eta K_t K_e (2 pi / lead)^2 / R.

So one actuator is an affine MuJoCo actuator (gain G on the duty u, velocity bias -B: the back-EMF), and
the speed-load line v = v_0 (1 - F / G), v_0 = V lead / (2 pi K_e), emerges. The back-EMF damping is
stiff (B over the reflected rotor mass is a 30 us time constant for a CARE33H), so the model steps it
implicitly (MuJoCo's implicitfast; the thesis engine the same linearly implicit step). The position loop
(duty from the length error, P-only) and the current limit (which bounds u each step from the measured
speed) run in the controller's step, here, so the MJX, native and thesis engines share them. In 3D each of
the three screws has its own motor, and raibert's attitude law sees the duty loop as a position servo
(`servo_equivalent`).

Energy per step and actuator: electrical V u I = copper R I^2 + mechanical F v + transmission
(1 - eta) K_t I omega (the screw and gear friction that the overall efficiency eta stands for; it counts
eta in both directions, as the thesis's Q_p = eta tau / r does).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

ACTUATOR_MODELS: tuple[str, ...] = ("ideal", "dc_motor")
"""`ideal`: the constant-speed position servo (rated speed lead x motor speed, force-limited);
`dc_motor`: the voltage-driven DC motor of this module."""
DEFAULT_ACTUATOR_MODEL: dict[str, str] = {"vertical": "dc_motor", "3d": "dc_motor"}
"""Mode -> the actuator model a config (or `hopsweep mjcf` without one) uses when it names none: the DC
motor in both (in 3D one per tripod screw)."""
LOOP_RATE_DT = 0.25
"""Position loop gain as no-load speed x gain x timestep: the length error closes by this share per step
when the duty is not saturated (a P loop with a one-sample delay is well damped below about 0.25)."""


def force_constant_n_per_a(d) -> Any:
    """Linear force per ampere through the screw: 2 pi eta K_t / lead."""
    return 2.0 * math.pi * d.screw_efficiency * d.motor_torque_constant_n_m_per_a / d.lead_m


def rad_per_m(d) -> Any:
    """Motor angle per metre of screw travel, 2 pi / lead."""
    return 2.0 * math.pi / d.lead_m


def gain_n(d) -> Any:
    """G: force per unit duty at standstill, the stall force at full voltage (no current limit)."""
    return force_constant_n_per_a(d) * d.supply_voltage_v / d.motor_resistance_ohm


def back_emf_damping_n_s_per_m(d) -> Any:
    """B: the back-EMF as a linear damping, eta K_t K_e (2 pi / lead)^2 / R."""
    return (
        force_constant_n_per_a(d) * d.motor_torque_constant_n_m_per_a * rad_per_m(d) / d.motor_resistance_ohm
    )


def no_load_speed_m_per_s(d) -> Any:
    """Screw speed at full duty and no load: V / K_e turned into travel, V lead / (2 pi K_e)."""
    return d.supply_voltage_v / (d.motor_torque_constant_n_m_per_a * rad_per_m(d))


def current_limit_a(d, xp) -> Any:
    """The drive's current limit: motor_current_limit_a, lowered to where the force reaches the push load."""
    return xp.minimum(d.motor_current_limit_a, d.push_load_n / force_constant_n_per_a(d))


def force_limit_n(d, xp) -> Any:
    """Largest force one actuator pushes: the force constant at the current limit (at most the push load)."""
    return force_constant_n_per_a(d) * current_limit_a(d, xp)


def speed_at_load_m_per_s(d, force_n, xp) -> Any:
    """Steady screw speed at full duty against a load force_n (negative: stalled and pushed back), inside the
    current limit: v = v_0 (1 - F / G)."""
    return no_load_speed_m_per_s(d) * (1.0 - force_n / gain_n(d))


def duty(d, length_cmd_m, length_m, speed_m_per_s, dt: float, xp) -> Any:
    """The duty u (-1..1) of each actuator for the next step.

    A P loop on the length error, gain LOOP_RATE_DT / (v_0 dt), saturated at full duty and bounded so that
    |I| = |V u - K_e omega| / R stays within the current limit at the measured speed.

    Args:
      d: the design(s); length_cmd_m, length_m, speed_m_per_s: per actuator (trailing axis of 3 or none).
    """
    v0 = no_load_speed_m_per_s(d)
    k = LOOP_RATE_DT / (v0 * dt)
    emf = d.motor_torque_constant_n_m_per_a * rad_per_m(d) * speed_m_per_s / d.supply_voltage_v
    head = d.motor_resistance_ohm * current_limit_a(d, xp) / d.supply_voltage_v
    lo = xp.maximum(-1.0, emf - head)
    hi = xp.minimum(1.0, emf + head)
    return xp.minimum(xp.maximum(k * (length_cmd_m - length_m), lo), hi)


def servo_equivalent(d, dt: float, xp) -> tuple[Any, Any, Any]:
    """The duty loop seen as a position servo per actuator, for raibert's attitude law in 3D: (stiffness,
    damping, force limit), through which raibert turns a hip torque into length offsets as it does through
    the ideal servo's kp, kv and force range.

    Stiffness G x the loop gain (N per metre of length error while the duty is not saturated), damping the
    back-EMF B, force limit the force at the current limit. (The loop measures the length one step ahead,
    l + dt v, which adds G x gain x dt = LOOP_RATE_DT B to the damping; feeding that forward too makes the
    first stance chatter: its books' residual reaches 60 % of the hop's electrical energy.)"""
    loop = LOOP_RATE_DT / (no_load_speed_m_per_s(d) * dt)
    return gain_n(d) * loop, back_emf_damping_n_s_per_m(d), force_limit_n(d, xp)


class Electrics(NamedTuple):
    """One step's motor quantities, summed over the actuators (powers, W) or their largest (current, A)."""

    force_n: Any  # per actuator: the force the implicit step applied, G u - B v_1
    p_electrical_w: Any  # V u I
    p_copper_w: Any  # R I^2
    p_transmission_w: Any  # (1 - eta) K_t I omega at the step's mean speed
    current_sq_a2: Any  # sum over actuators of I^2 (for the rms current)
    peak_current_a: Any  # max |I|
    each_w: Any  # (..., 4, n) per actuator: electrical, mechanical F v (mean speed), copper, transmission
    current_sq_each_a2: Any  # (..., n) per actuator I^2


def electrics(d, u, speed_end_m_per_s, speed_mean_m_per_s, xp) -> Electrics:
    """The motor's currents, force and powers over one implicit step (per-actuator inputs, trailing axis).

    The implicit step applies the force at the step's end speed v_1, so I = (V u - K_e omega_1) / R; the
    mechanical power is that force at the mean speed (as every power in the books, see engine.observe).
    """
    omega1 = rad_per_m(d) * speed_end_m_per_s
    kt = d.motor_torque_constant_n_m_per_a
    current = (d.supply_voltage_v * u - kt * omega1) / d.motor_resistance_ohm
    force = force_constant_n_per_a(d) * current
    omega_m = rad_per_m(d) * speed_mean_m_per_s
    electrical = d.supply_voltage_v * u * current
    copper = d.motor_resistance_ohm * current**2
    transmission = (1.0 - d.screw_efficiency) * kt * current * omega_m
    return Electrics(
        force_n=force,
        p_electrical_w=xp.sum(electrical, axis=-1),
        p_copper_w=xp.sum(copper, axis=-1),
        p_transmission_w=xp.sum(transmission, axis=-1),
        current_sq_a2=xp.sum(current**2, axis=-1),
        peak_current_a=xp.max(xp.abs(current), axis=-1),
        each_w=xp.stack([electrical, force * speed_mean_m_per_s, copper, transmission], axis=-2),
        current_sq_each_a2=current**2,
    )


def derived(d, xp) -> dict[str, Any]:
    """The motor's derived columns for results tables."""
    return {
        "motor_force_constant_n_per_a": force_constant_n_per_a(d),
        "motor_stall_force_n": gain_n(d),
        "motor_back_emf_damping_n_s_per_m": back_emf_damping_n_s_per_m(d),
        "motor_no_load_speed_m_per_s": no_load_speed_m_per_s(d),
        "motor_force_limit_n": force_limit_n(d, xp),
        "motor_speed_at_push_load_m_per_s": speed_at_load_m_per_s(d, d.push_load_n, xp),
    }

"""SKF CARE33 linear actuators (thesis figure 6.5) as ball-screw parameters."""

from __future__ import annotations

import math
from dataclasses import dataclass

MOTOR_SPEED_REV_PER_S = 25.0 / 3.0
"""Motor speed shared by the family (500 rpm): it puts each model's speed inside its catalogue range."""


@dataclass(frozen=True)
class CatalogueActuator:
    """One catalogue actuator: figure 6.5's data and the ball-screw lead that reproduces it."""

    name: str
    push_load_n: float
    speed_range_m_per_s: tuple[float, float]
    max_stroke_m: float
    mass_kg: float
    duty_cycle: float
    lead_m: float

    # ---- the DC motor from the catalogue's electrical data ---------------------------------------
    @property
    def motor_torque_constant_n_m_per_a(self) -> float:
        """K_t = K_e from the no-load speed: I = 0 there, so V = K_e omega_0, omega_0 = 2 pi v_0 / lead."""
        return SUPPLY_VOLTAGE_V * self.lead_m / (2.0 * math.pi * self.speed_range_m_per_s[1])

    @property
    def motor_resistance_ohm(self) -> float:
        """R from the full-load speed at the rated current: V = R I + K_e omega_1, R = V (1 - v_1/v_0) / I."""
        slow, fast = self.speed_range_m_per_s
        return SUPPLY_VOLTAGE_V * (1.0 - slow / fast) / RATED_CURRENT_A

    @property
    def efficiency(self) -> float:
        """Overall efficiency eta (gear and screw) that makes the rated current push the rated load:
        F = 2 pi eta K_t I / lead."""
        kt = self.motor_torque_constant_n_m_per_a
        return self.push_load_n * self.lead_m / (2.0 * math.pi * kt * RATED_CURRENT_A)

    @property
    def motor_torque_n_m(self) -> float:
        """Motor torque that gives the rated push load through the screw: F = 2 pi eta tau / lead."""
        return self.push_load_n * self.lead_m / (2.0 * math.pi * self.efficiency)

    # ---- the motor's heat (mjx_model.thermal) from the duty cycle ---------------------------------
    @property
    def thermal_resistance_k_per_w(self) -> float:
        """R_th that puts the winding at its insulation limit when the motor runs its rated duty cycle at
        the rated current at the catalogue's highest ambient: T_lim = T_amb,max + D R I_rated^2 R_th."""
        loss_w = self.duty_cycle * self.motor_resistance_ohm * RATED_CURRENT_A**2
        return (WINDING_LIMIT_C - AMBIENT_MAX_C) / loss_w

    @property
    def thermal_time_constant_s(self) -> float:
        """tau = R_th C, C the motor's heat capacity MOTOR_HEAT_CAPACITY_J_PER_K."""
        return self.thermal_resistance_k_per_w * MOTOR_HEAT_CAPACITY_J_PER_K

    @property
    def speed_m_per_s(self) -> float:
        """Linear speed lead x motor speed, inside the catalogue's full-load to no-load range."""
        return self.lead_m * MOTOR_SPEED_REV_PER_S


SUPPLY_VOLTAGE_V = 24.0
"""Figure 6.5: every CARE33 runs on 24 V DC."""
RATED_CURRENT_A = 3.5
"""Figure 6.5's current consumption, read as the current at the rated push load, and used as the drive's
current limit (so the limit pushes exactly the rated load); also the duty cycle's rated current."""
AMBIENT_MAX_C = 50.0
"""Figure 6.5: the highest ambient temperature (-10 to +50 C), where the duty cycle must still hold."""
WINDING_LIMIT_C = 130.0
"""The winding's insulation limit: thermal class B (IEC 60085), the lower of the two classes usual in small
DC motors (B 130 C, F 155 C). Figure 6.5 gives no class: this is an assumption, and the conservative one."""
MOTOR_HEAT_CAPACITY_J_PER_K = 225.0
"""The motor's heat capacity, for the time constant: 0.5 kg of motor (an assumption: about a third of the
1.5-2.0 kg actuator; figure 6.5 gives no split) at 450 J/(kg K) (steel, the bulk of a brushed motor's
housing and laminations; copper is 385)."""

# The DC motor of each model comes from figure 6.5 alone (properties above): the no-load speed (the top of
# the speed range) gives K_t = K_e, the full-load speed (the bottom, at the rated push load and 3.5 A) gives
# R, and the push load at 3.5 A gives the overall efficiency. CARE33A/M/H: K_t 0.398/0.434/0.424 N m/A,
# R 2.29/1.87/1.98 ohm (one motor family, about 2 ohm), eta 0.29/0.37/0.43 (more reduction, more loss).
# Leads are chosen so that lead x 500 rpm falls in each catalogue speed range: 1.25 mm -> 10.4 mm/s
# (8-12), 2.5 mm -> 20.8 mm/s (16-22), 5 mm -> 41.7 mm/s (32-45). The 5 mm lead of the CARE33H is the
# thesis's "5 mm pitch": one screw turn per 0.120 s stance. Masses are the catalogue's 1.5-2.0 kg midpoint.
# Heat (properties above): figure 6.5 gives the duty cycle D at 3.5 A and the highest ambient (+50 C) but no
# thermal data, so R_th is the resistance that makes D at the rated current reach the insulation limit
# (class B, 130 C) at +50 C: R_th = 80 K / (D R I^2), CARE33A/M/H 19.1/17.5/11.0 K/W; tau = R_th x 225 J/K,
# 4290/3930/2470 s. So `duty_cycle_used <= rated` and `winding_temperature_c <= rated` agree at +50 C.
CATALOGUE: dict[str, CatalogueActuator] = {
    a.name: a
    for a in (
        CatalogueActuator("CARE33A", 2000.0, (0.008, 0.012), 0.300, 1.75, 0.15, 0.00125),
        CatalogueActuator("CARE33M", 1400.0, (0.016, 0.022), 0.500, 1.75, 0.20, 0.0025),
        CatalogueActuator("CARE33H", 800.0, (0.032, 0.045), 0.500, 1.75, 0.30, 0.005),
    )
}


def lookup(name: str) -> CatalogueActuator:
    """Return the catalogue actuator `name`, or raise KeyError naming the choices."""
    try:
        return CATALOGUE[name]
    except KeyError:
        raise KeyError(f"unknown actuator {name!r}; catalogue has {', '.join(CATALOGUE)}") from None

"""SKF CARE33 linear actuators (thesis figure 6.5) as ball-screw parameters."""

from __future__ import annotations

import math
from dataclasses import dataclass

MOTOR_SPEED_REV_PER_S = 25.0 / 3.0
"""Motor speed shared by the family (500 rpm): it puts each model's speed inside its catalogue range."""

SCREW_EFFICIENCY = 0.9
"""Ball-screw efficiency assumed for the family (ball screws run 0.85-0.95)."""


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

    @property
    def motor_torque_n_m(self) -> float:
        """Motor torque that gives the rated push load through the screw: F = 2 pi eta tau / lead."""
        return self.push_load_n * self.lead_m / (2.0 * math.pi * SCREW_EFFICIENCY)

    @property
    def speed_m_per_s(self) -> float:
        """Linear speed lead x motor speed, inside the catalogue's full-load to no-load range."""
        return self.lead_m * MOTOR_SPEED_REV_PER_S


# Leads are chosen so that lead x 500 rpm falls in each catalogue speed range: 1.25 mm -> 10.4 mm/s
# (8-12), 2.5 mm -> 20.8 mm/s (16-22), 5 mm -> 41.7 mm/s (32-45). The 5 mm lead of the CARE33H is the
# thesis's "5 mm pitch": one screw turn per 0.120 s stance. Masses are the catalogue's 1.5-2.0 kg midpoint.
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

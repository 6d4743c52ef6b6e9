"""Chapter 7.2.1: the transfer function (7.7)-(7.8) of the damped spring-mass, its poles and Bode data."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

THESIS_MASS_KG = 50.0
THESIS_DAMPING_N_S_PER_M = 500.0  # printed "Nm/s"
THESIS_SPRING_N_PER_M = 1000.0


class SecondOrder(NamedTuple):
    """H(s) = 1 / (M s^2 + c s + k) (7.7): force in, displacement out."""

    mass_kg: float = THESIS_MASS_KG
    damping_n_s_per_m: float = THESIS_DAMPING_N_S_PER_M
    spring_n_per_m: float = THESIS_SPRING_N_PER_M


def poles_rad_per_s(h: SecondOrder):
    """Roots of M s^2 + c s + k by the quadratic formula (complex when underdamped)."""
    disc = jnp.sqrt(jnp.asarray(h.damping_n_s_per_m**2 - 4.0 * h.mass_kg * h.spring_n_per_m, complex))
    return (-h.damping_n_s_per_m + jnp.array([disc, -disc])) / (2.0 * h.mass_kg)


def damping_ratio(h: SecondOrder):
    """zeta = c / (2 sqrt(k M)); 1.118 for (7.8): overdamped, so the 'oscillation' of 7.2 cannot occur."""
    return h.damping_n_s_per_m / (2.0 * jnp.sqrt(h.spring_n_per_m * h.mass_kg))


def natural_frequency_rad_per_s(h: SecondOrder):
    """omega_n = sqrt(k / M)."""
    return jnp.sqrt(h.spring_n_per_m / h.mass_kg)


class Bode(NamedTuple):
    """Bode data at the given frequencies: magnitude of H(j w) in dB re 1 m/N, phase in degrees."""

    omega_rad_per_s: jnp.ndarray
    magnitude_db: jnp.ndarray
    phase_deg: jnp.ndarray


def bode(h: SecondOrder, omega_rad_per_s) -> Bode:
    """H(j w) = 1 / (k - M w^2 + j c w); -20 log10 k = -60 dB at low frequency for (7.8)."""
    w = jnp.asarray(omega_rad_per_s, float)
    resp = 1.0 / (h.spring_n_per_m - h.mass_kg * w**2 + 1j * h.damping_n_s_per_m * w)
    return Bode(w, 20.0 * jnp.log10(jnp.abs(resp)), jnp.degrees(jnp.angle(resp)))

"""Shared fixtures: each compiled engine function is built once per test session."""

from __future__ import annotations

import numpy as np
import pytest

from mjx_model import runtime

runtime.configure()  # float64 and one XLA host device per core, before any JAX computation

from mjx_model.contract import EngineOptions  # noqa: E402
from mjx_model.controller import Controller  # noqa: E402
from mjx_model.engine import simulate  # noqa: E402
from mjx_model.params import Design  # noqa: E402

# A light foot and soft-ish stops keep the unsprung mode resolvable at a 0.1 ms step.
LIGHT = dict(
    foot_mass_kg=0.005,
    leg_mass_kg=0.0,
    actuator_mass_kg=0.0,
    stop_k_n_per_m=2e4,
    stop_damping_n_s_per_m=2.0,
    ground_damping_n_s_per_m=10.0,
)
PASSIVE_OPTIONS = EngineOptions(duration_s=2.6, timestep_s=0.0001)
PASSIVE_DESIGNS = {
    "light_5cm": Design(**LIGHT, drop_height_m=0.05),
    "light_10cm": Design(**LIGHT, drop_height_m=0.10),
    "damped": Design(**dict(LIGHT, foot_mass_kg=0.05), leg_damping_n_s_per_m=8.0, drop_height_m=0.08),
    "ground_stiff": Design(ground_k_n_per_m=1e5, ground_damping_n_s_per_m=20.0),
    "ground_mid": Design(ground_k_n_per_m=2e4, ground_damping_n_s_per_m=20.0),
    "ground_soft": Design(ground_k_n_per_m=5e3, ground_damping_n_s_per_m=20.0),
}

# Ramp control at the engine's default step; CARE33H (thesis) against the 4x slower CARE33A.
ACTUATED_OPTIONS = EngineOptions(duration_s=6.5, timestep_s=0.0005)
HOPPER = dict(foot_mass_kg=0.3, leg_damping_n_s_per_m=5.0, drop_height_m=0.05)
THESIS_CASE = Design.from_catalogue("CARE33H", body_mass_kg=5.1066, actuator_mass_kg=0.0, leg_mass_kg=0.0)


def run_named(designs: dict[str, Design], controller: Controller, options: EngineOptions):
    """Simulate a dict of designs; returns name -> (metrics row dict, hop records dict)."""
    res = simulate(Design.stack(list(designs.values())), controller, options)
    return {
        name: ({k: v[i] for k, v in res.metrics.items()}, {k: v[i] for k, v in res.hops.items()})
        for i, name in enumerate(designs)
    }


@pytest.fixture(scope="session")
def passive():
    return run_named(PASSIVE_DESIGNS, Controller("none"), PASSIVE_OPTIONS)


@pytest.fixture(scope="session")
def hopper_designs():
    return {
        "care33h": Design.from_catalogue("CARE33H", **HOPPER),
        "care33a": Design.from_catalogue("CARE33A", **HOPPER),
        "thesis": THESIS_CASE,
        "care33h_high": Design.from_catalogue("CARE33H", **dict(HOPPER, drop_height_m=0.16)),
    }


@pytest.fixture(scope="session")
def actuated(hopper_designs):
    return run_named(hopper_designs, Controller("ramp"), ACTUATED_OPTIONS)


def finite(x: np.ndarray) -> np.ndarray:
    """The recorded (finite) entries of a hop record."""
    return x[np.isfinite(x)]


# Issue 12: a foot-mass sweep at the config defaults (timestep_s: auto). The 5 g foot runs at 0.5 ms / 2^6,
# the 0.3 and 1 kg feet at 0.5 ms: two compiled functions (batch 2 each); 1.8 s holds 5 hops.
FOOT_SWEEP_KG = (0.005, 0.3, 1.0)
FOOT_SWEEP_OPTIONS = EngineOptions(duration_s=1.8, auto_timestep=True)


@pytest.fixture(scope="session")
def foot_sweep():
    lean = dict(actuator_mass_kg=0.0, leg_mass_kg=0.0, drop_height_m=0.05)  # the thesis's M on the spring
    designs = Design.from_columns({"foot_mass_kg": FOOT_SWEEP_KG, **lean})
    return designs, simulate(designs, Controller("none"), FOOT_SWEEP_OPTIONS)

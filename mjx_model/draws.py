"""Seeded random designs over named ranges: the batches the cross-checks (tests/) and the benchmarks draw."""

from __future__ import annotations

import numpy as np

from mjx_model.params import Design

THESIS_ROBOT = dict(
    body_mass_kg=5.1066,
    actuator_mass_kg=0.0,
    leg_mass_kg=0.0,
    foot_mass_kg=0.3,
    spring_k_n_per_m=3500.0,
    drop_height_m=0.05,
)
"""configs/thesis-design.yaml's robot (with the CARE33H actuator): the thesis's M = 5.1066 kg on its
3500 N/m spring, the actuators and leg lumped into it, a 0.3 kg foot, released 5 cm up."""

AROUND_THESIS = dict(
    body_mass_kg=(3.5, 6.5),
    foot_mass_kg=(0.2, 0.5),
    spring_k_n_per_m=(2500.0, 6000.0),
    leg_damping_n_s_per_m=(0.0, 8.0),
    drop_height_m=(0.03, 0.10),
    base_radius_m=(0.08, 0.13),
    lead_m=(0.004, 0.01),
)
"""Hopping designs around the thesis robot: the MJX / native cross-check and the engine benchmark."""

WIDE = dict(
    body_mass_kg=(2.0, 10.0),
    foot_mass_kg=(0.05, 0.5),
    leg_mass_kg=(0.0, 1.0),
    spring_k_n_per_m=(1000.0, 9000.0),
    leg_damping_n_s_per_m=(0.0, 10.0),
    leg_rest_length_m=(0.25, 0.5),
    base_radius_m=(0.05, 0.2),
    drop_height_m=(0.02, 0.2),
    lead_m=(0.002, 0.02),
    initial_tilt_deg=(-5.0, 5.0),
    ground_k_n_per_m=(1e4, 1e5),
    spring_travel_m=(0.03, 0.1),
    foot_friction=(0.2, 1.5),
)
"""Every model field a design moves, over wide ranges: the batched model against per-variant XML."""

THESIS_ENGINE = dict(
    body_mass_kg=(3.0, 6.0),
    foot_mass_kg=(0.15, 0.4),
    spring_k_n_per_m=(2500.0, 5000.0),
    drop_height_m=(0.03, 0.06),
    lead_m=(0.004, 0.008),
)
"""Where the thesis's reduced model and MJX must agree (no stop contact: see test_thesis_models)."""

PEER = dict(body_mass_kg=AROUND_THESIS["body_mass_kg"], spring_k_n_per_m=AROUND_THESIS["spring_k_n_per_m"])
"""Body mass and spring around the thesis robot: the native-peer benchmark's batch (benchmarks/bench_peer.py,
profile_engine.py)."""


def random_designs(n: int, seed: int, ranges: dict[str, tuple[float, float]], **fixed: float) -> Design:
    """n designs, each field in `ranges` uniform in its (low, high), seeded; `fixed` fields set as given."""
    rng = np.random.default_rng(seed)
    cols = {k: rng.uniform(lo, hi, n) for k, (lo, hi) in ranges.items()}
    cols.update({k: np.full(n, v) for k, v in fixed.items()})
    return Design.from_columns(cols)

"""The DC-motor actuator (issue 12.1): the catalogue's speed-load data, the speed-load line emerging in
simulation, the electrical energy books, and the MJX, native and thesis engines agreeing on it."""

from __future__ import annotations

import numpy as np
import pytest

from mjx_model import catalogue, motor, native, params
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.params import Design

DYNO_S = 0.6
DYNO_WINDOW_S = (0.35, 0.55)
"""The dyno's measuring window: after the load has come on (released standing, the leg's mode critically
damped at DYNO_RATE_RAD_S) and the screw has reached its speed (at 98 % of the push load the current limit
leaves 2 % of it to accelerate a 530 kg base: 0.3 s), before the 50 mm stroke runs out (25 mm at 45 mm/s)."""
DYNO_RATE_RAD_S = 100.0
DYNO_DROP_M = 0.0
DYNO_LOAD_SHARES = (0.0, 0.5, 0.98)
"""Loads as shares of the push load. Not 1.0: the fit puts 3.5 A at exactly the push load, where the
current limit sits, and a load a hair above it (the landing's overshoot) stalls the screw."""
LINE_RTOL = 0.005
"""Measured speed against v_0 (1 - F / G) at the measured load: 0.5 %. What is left beyond the motor law is
the base's acceleration as the load eases with the actuators' angle (1e-4 g) and the P loop's lag (the
command runs ahead at v_0, so the duty stays saturated): the measured agreement is 1e-4."""
RANGE_RTOL = 0.005
"""The fit puts the catalogue's two speeds on the range's two edges, so a speed is in the range within
this share of its edge (the same 0.5 % as the line)."""


def _dyno_designs() -> tuple[Design, list[tuple[str, float]]]:
    """Each CARE33 model standing on its foot under a base whose weight loads each actuator with a share of
    its push load, on a stiff, critically damped leg and ground: the ramp controller then lifts the base at
    the screw's loaded speed (the command runs ahead at the no-load speed)."""
    rows, labels = [], []
    cos0 = float(params.actuator_cosine(Design()))
    for name, act in catalogue.CATALOGUE.items():
        for share in DYNO_LOAD_SHARES:
            base_kg = max(share * act.push_load_n * params.N_ACTUATORS * cos0 / params.GRAVITY_M_PER_S2, 0.01)
            rows.append(
                Design.from_catalogue(
                    name,
                    body_mass_kg=base_kg,
                    actuator_mass_kg=0.0,
                    leg_mass_kg=0.0,
                    spring_k_n_per_m=base_kg * DYNO_RATE_RAD_S**2,
                    leg_damping_n_s_per_m=2.0 * base_kg * DYNO_RATE_RAD_S,
                    # A ground as stiff and as damped, under a foot as heavy: the load sits still on it.
                    foot_mass_kg=base_kg,
                    ground_k_n_per_m=base_kg * DYNO_RATE_RAD_S**2,
                    ground_damping_n_s_per_m=2.0 * base_kg * DYNO_RATE_RAD_S,
                    drop_height_m=DYNO_DROP_M,
                )
            )
            labels.append((name, share))
    return Design.stack(rows), labels


@pytest.fixture(scope="module")
def dyno():
    """Native MuJoCo (no compile, 3 s): per design, the mean screw speed over the window and the load."""
    return _dyno()


def _dyno():
    designs, labels = _dyno_designs()
    rec = []

    def trace(s: native.Step) -> None:
        f = s.f
        cos = f["ten_J"][:, 1]  # the first tendon's entry on the leg's axial dof (colind 0 1 0 1 0 1)
        rec.append((float(s.t[0]), f["ten_length"].mean(axis=1).copy(), cos.copy()))

    options = EngineOptions(duration_s=DYNO_S, actuator_model="dc_motor")
    res = native.simulate(designs, Controller("ramp"), options, trace=trace)
    t = np.array([r[0] for r in rec])
    length = np.stack([r[1] for r in rec])
    cos = np.stack([r[2] for r in rec])
    inside = (t >= DYNO_WINDOW_S[0]) & (t <= DYNO_WINDOW_S[1])
    i0, i1 = np.flatnonzero(inside)[[0, -1]]
    speed = (length[i1] - length[i0]) / (t[i1] - t[i0])
    base_kg = designs.body_mass_kg
    load = base_kg * params.GRAVITY_M_PER_S2 / (params.N_ACTUATORS * cos[inside].mean(axis=0))
    return designs, labels, speed, load, res


def test_catalogue_motor_is_figure_6_5():
    """K_t, R and eta from figure 6.5 give back its speeds, push load and current (the derivation)."""
    for act in catalogue.CATALOGUE.values():
        d = Design.from_catalogue(act.name)
        slow, fast = act.speed_range_m_per_s
        assert motor.no_load_speed_m_per_s(d) == pytest.approx(fast, rel=1e-12)
        assert motor.speed_at_load_m_per_s(d, act.push_load_n, np) == pytest.approx(slow, rel=1e-12)
        assert motor.force_limit_n(d, np) == pytest.approx(act.push_load_n, rel=1e-12)
        # The ideal servo's force limit is unchanged by the overall efficiency (the torque follows it).
        assert params.actuator_force_n(d) == pytest.approx(act.push_load_n, rel=1e-12)
        # One motor family: the three windings come out within 2.0 +- 0.3 ohm.
        assert 1.7 < act.motor_resistance_ohm < 2.3
    assert Design() == Design.from_catalogue("CARE33H")


def test_speed_load_line_emerges(dyno):
    """Simulated on native MuJoCo: the screw speed at no load and near the rated load lies in figure 6.5's
    range, falls with load, and sits on the motor's line v_0 (1 - F / G)."""
    designs, labels, speed, load, res = dyno
    assert (res.metrics["status"] == 0).all()
    by_model: dict[str, list[float]] = {}
    for i, (name, share) in enumerate(labels):
        d = designs.row(i)
        slow, fast = catalogue.CATALOGUE[name].speed_range_m_per_s
        assert load[i] == pytest.approx(share * d.push_load_n, abs=0.02 * d.push_load_n)
        assert speed[i] == pytest.approx(float(motor.speed_at_load_m_per_s(d, load[i], np)), rel=LINE_RTOL)
        assert slow * (1 - RANGE_RTOL) <= speed[i] <= fast * (1 + RANGE_RTOL), (name, share, speed[i])
        by_model.setdefault(name, []).append(speed[i])
    for name, speeds in by_model.items():
        assert np.all(np.diff(speeds) < 0), (name, speeds)  # slower under more load
    h = [i for i, (name, share) in enumerate(labels) if name == "CARE33H"]
    assert speed[h[0]] == pytest.approx(0.045, rel=RANGE_RTOL)  # no load: the top of 32-45 mm/s
    # Extrapolated along the measured points to the full push load: the bottom, 32 mm/s.
    slope = (speed[h[2]] - speed[h[0]]) / (load[h[2]] - load[h[0]])
    assert speed[h[0]] + slope * (800.0 - load[h[0]]) == pytest.approx(0.032, rel=RANGE_RTOL)

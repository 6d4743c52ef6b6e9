"""The DC-motor actuator (issue 12.1): the catalogue's speed-load data, the speed-load line emerging in
simulation, the electrical energy books, and the MJX, native and thesis engines agreeing on it."""

from __future__ import annotations

import numpy as np
import pytest
from test_native import APEX_TOL_F64_M, STANCE_TOL_F64_S, WORK_RTOL_F64, _assert_agree

from mjx_model import catalogue, motor, native, params
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.draws import THESIS_ENGINE, random_designs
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


# ---- the three engines on the motor, and its energy books ----------------------------------------------

DC_OPTIONS = EngineOptions("vertical", 1.5, 0.0005, actuator_model="dc_motor")
THESIS_RTOL = 0.02
"""Thesis engine against MJX, per hop: 2 %, the tolerance of test_thesis_models' actuator work (both run
the same motor law on the same command; what is left is their contact models' stance difference)."""
ELECTRICAL_RESIDUAL_SHARE = 0.02
"""|electrical - (work + copper + transmission)| per hop, as a share of the hop's electrical energy. The
motor's mechanical time constant (30 us) is below the step, so its speed jumps within one step when the
duty or the load does; the implicit step's current is taken at the end speed and the work at the mean
speed, and each such jump leaves K_t I (omega_1 - omega_0) dt / 2 (measured 0.5-1 % per hop at 0.5 ms)."""


@pytest.fixture(scope="module")
def dc_runs():
    """Five designs where the thesis model and MJX agree (test_thesis_models' draws) under the ramp, on MJX,
    native MuJoCo and the thesis engine (one MJX compile, shared by every check below)."""
    from mjx_model.engines import get_engine

    designs = random_designs(5, 21, THESIS_ENGINE, spring_travel_m=0.15)
    c = Controller("ramp")
    return designs, {name: get_engine(name)(designs, c, DC_OPTIONS) for name in ("mjx", "native", "thesis")}


def test_mjx_and_native_agree_on_the_motor(dc_runs):
    """Float64 MJX and MuJoCo C on the same implicitfast model and motor law: test_native's tolerances."""
    _, r = dc_runs
    _assert_agree(r["mjx"], r["native"], STANCE_TOL_F64_S, APEX_TOL_F64_M, WORK_RTOL_F64)
    for key in ("electrical_j", "copper_j", "transmission_j"):
        np.testing.assert_allclose(r["mjx"].hops[key], r["native"].hops[key], rtol=WORK_RTOL_F64, err_msg=key)
    for key in ("electrical_energy_per_hop_j", "peak_motor_current_a", "rms_motor_current_a"):
        np.testing.assert_allclose(r["mjx"].metrics[key], r["native"].metrics[key], rtol=WORK_RTOL_F64)


def test_thesis_engine_agrees_on_the_motor(dc_runs):
    """The thesis engine's linearly implicit motor step against MJX's implicitfast, first hop."""
    _, r = dc_runs
    mj, th = r["mjx"].hops, r["thesis"].hops
    np.testing.assert_allclose(th["stance_s"][:, 0], mj["stance_s"][:, 0], rtol=0.025)  # contact models
    for key in ("work_j", "electrical_j", "copper_j", "transmission_j"):
        np.testing.assert_allclose(th[key][:, 0], mj[key][:, 0], rtol=THESIS_RTOL, err_msg=key)
    np.testing.assert_allclose(
        r["thesis"].metrics["rms_motor_current_a"], r["mjx"].metrics["rms_motor_current_a"], rtol=THESIS_RTOL
    )


def test_electrical_energy_books_close(dc_runs):
    """Per hop, battery energy = mechanical work + copper + transmission losses, to the stated residual; the
    mechanical books still close (energy_residual_ratio within the issue's 2 % of the hop energy)."""
    _, r = dc_runs
    for name in ("mjx", "thesis"):
        h, m = r[name].hops, r[name].metrics
        ok = np.isfinite(h["electrical_j"])
        assert ok.sum() >= 10
        residual = h["electrical_j"] - (h["work_j"] + h["copper_j"] + h["transmission_j"])
        assert np.all(np.abs(residual[ok]) <= ELECTRICAL_RESIDUAL_SHARE * h["electrical_j"][ok]), name
        assert np.all(h["copper_j"][ok] > 0) and np.all(h["transmission_j"][ok] > 0)
        assert np.all(h["electrical_j"][ok] > h["work_j"][ok])
        assert np.all(m["energy_residual_ratio"] < 0.02)
        eff = m["actuator_work_per_stance_j"] / m["electrical_energy_per_hop_j"]
        np.testing.assert_allclose(m["motor_efficiency"], eff, rtol=1e-12)
        np.testing.assert_allclose(m["electrical_margin_j"], m["energy_margin_j"] / eff, rtol=1e-12)
        assert np.all(m["motor_efficiency"] < Design().screw_efficiency)  # eta less the copper


# ---- the config key -----------------------------------------------------------------------------------


def test_actuator_model_key():
    """`actuator_model` defaults to dc_motor in both modes (ideal stays selectable), is kept in the dumped
    config (so a resume under another default is refused), and a bad value is refused naming its line."""
    from sweep import config

    assert config.parse("name: x\n").engine_options().actuator_model == "dc_motor"
    assert config.parse("name: x\nmode: 3d\n").engine_options().actuator_model == "dc_motor"
    ideal_3d = config.parse("name: x\nmode: 3d\nactuator_model: ideal\n")
    assert ideal_3d.engine_options().actuator_model == "ideal"
    assert config.parse("name: x\nactuator_model: ideal\n").as_dict()["actuator_model"] == "ideal"
    assert config.parse("name: x\n").as_dict()["actuator_model"] == "dc_motor"
    with pytest.raises(config.ConfigError, match=r"c.yaml:2: actuator_model: .*'ideal' or 'dc_motor'"):
        config.parse("name: x\nactuator_model: servo\n", "c.yaml")


def test_dc_motor_template_plus_design_equals_compiled_xml():
    """The batched model's per-variant fields under dc_motor equal each design's own XML (test_variants)."""
    import copy

    import mujoco
    from test_variants import numeric_fields

    from mjx_model.draws import WIDE
    from mjx_model.mjcf import build_xml
    from mjx_model.variants import apply_design, template

    batch = random_designs(4, 5, {k: v for k, v in WIDE.items() if k != "initial_tilt_deg"})
    for i in range(4):
        d = batch.row(i)
        ref = numeric_fields(mujoco.MjModel.from_xml_string(build_xml(d, "vertical", 0.0005, "dc_motor")))
        m = copy.deepcopy(template("vertical", 0.0005, actuator_model="dc_motor"))
        apply_design(m, d, "vertical", "dc_motor")
        got = numeric_fields(m)
        assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        for name, a in ref.items():
            np.testing.assert_allclose(got[name], a, rtol=1e-9, atol=1e-12, err_msg=name)

"""The motor's heat (mjx_model.thermal): the duty cycle used, the lumped winding temperature, the CARE33
thermal defaults derived from figure 6.5, and a real vertical run carrying the columns."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp

from mjx_model import catalogue, hopstate, metrics, native, params, thermal
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.params import Design
from results import columns, dataset, scenario_files
from results.constraints import RATED, Constraint
from sweep import config, runner

HEAT = thermal.METRIC_NAMES_HEAT
RTOL = 1e-12
"""Closed forms against the same closed forms reached another way: float64 rounding only."""


def _carry(current_a, n_hops: int = 6, stance_s: float = 0.15, flight_s: float = 0.25):
    """A hop carry of motors drawing constant currents (current_a: one for all three actuators, or one
    each): every hop's books (cumulative at each touchdown) hold each motor's I^2 t of squared current, and
    their sums of squared current and of copper loss R I^2 t."""
    s = hopstate.init(np, (1,))
    period = stance_s + flight_s
    t_td = np.arange(n_hops) * period
    hops = dict(s.hops)
    full = np.full((1, hopstate.MAX_HOPS), np.nan)
    r = Design().motor_resistance_ohm
    each_a = np.broadcast_to(np.asarray(current_a, dtype=float), (params.N_ACTUATORS,))
    for key, value in {
        "stance_s": np.full(n_hops, stance_s),
        "flight_s": np.full(n_hops, flight_s),
        "apex_m": np.full(n_hops, 0.05),
        "current_sq_a2_s": np.sum(each_a**2) * t_td,
        "copper_j": r * np.sum(each_a**2) * t_td,
        **{key: i_a**2 * t_td for key, i_a in zip(hopstate.MOTOR_CURRENT_FIELDS, each_a, strict=True)},
    }.items():
        rec = full.copy()
        rec[0, :n_hops] = value
        hops[key] = rec
    for key in ("energy_td_j", "work_j", "damping_j", "contact_j", "stop_j", "friction_j", "td_step_j"):
        rec = full.copy()
        rec[0, :n_hops] = 0.0
        hops[key] = rec
    return s._replace(hops=hops, n_liftoffs=np.array([n_hops]))


@pytest.mark.parametrize("current_a", [1.0, 2.0, 3.5])
def test_duty_cycle_of_a_constant_current(current_a):
    """A constant current I through the hop books gives (I / 3.5 A)^2 and a copper loss R I^2 per motor:
    the books' three actuators and the hop period are divided out."""
    d = Design.stack([Design()])
    m = metrics.summarise(_carry(current_a), d)
    assert m["duty_cycle_used"][0] == pytest.approx((current_a / 3.5) ** 2, rel=RTOL)
    assert m["rms_motor_current_a"][0] == pytest.approx(current_a, rel=RTOL)
    loss_w = Design().motor_resistance_ohm * current_a**2
    assert m["motor_copper_loss_w"][0] == pytest.approx(loss_w, rel=RTOL)


def test_the_heat_is_the_most_loaded_motors():
    """Three motors at 1, 2 and 3 A: the heat columns are the 3 A motor's, (3 / 3.5)^2 and R 9 A^2, while
    the rms current is the three's together, sqrt(14 / 3) A."""
    d = Design.stack([Design()])
    m = metrics.summarise(_carry([1.0, 2.0, 3.0]), d)
    assert m["duty_cycle_used"][0] == pytest.approx((3.0 / 3.5) ** 2, rel=RTOL)
    assert m["motor_copper_loss_w"][0] == pytest.approx(Design().motor_resistance_ohm * 9.0, rel=RTOL)
    assert m["rms_motor_current_a"][0] == pytest.approx(math.sqrt(14.0 / 3.0), rel=RTOL)
    hot = thermal.columns(Design(), 9.0, np)
    for k in HEAT:
        assert m[k][0] == pytest.approx(hot[k], rel=RTOL), k


def test_steady_state_and_rise_are_the_first_order_closed_form():
    """T_ss = T_amb + P R_th, and C dT/dt = P - (T - T_amb) / R_th integrated from ambient (scipy, rtol
    1e-10) is T_amb + P R_th (1 - exp(-t / tau)) at every time; 63.2 % of the rise at t = tau."""
    d = Design(
        ambient_temperature_c=20.0, motor_thermal_resistance_k_per_w=8.0, motor_thermal_time_constant_s=900.0
    )
    loss_w = 5.0
    c = d.motor_thermal_time_constant_s / d.motor_thermal_resistance_k_per_w
    times = np.array([60.0, 300.0, 600.0, 900.0, 3600.0, 20000.0])

    def rhs(_t, temp):
        return [(loss_w - (temp[0] - d.ambient_temperature_c) / d.motor_thermal_resistance_k_per_w) / c]

    ode = solve_ivp(rhs, (0.0, times[-1]), [d.ambient_temperature_c], t_eval=times, rtol=1e-10, atol=1e-10)
    closed = thermal.temperature_after_c(d, loss_w, times, np)
    np.testing.assert_allclose(closed, ode.y[0], rtol=0, atol=1e-6)  # the ODE solver's tolerance
    assert thermal.steady_temperature_c(d, loss_w) == pytest.approx(20.0 + 5.0 * 8.0, rel=RTOL)
    at_tau = thermal.temperature_after_c(d, loss_w, 900.0, np)
    assert (at_tau - 20.0) / 40.0 == pytest.approx(1.0 - math.exp(-1.0), rel=RTOL)
    cols = thermal.columns(d, loss_w / d.motor_resistance_ohm, np)  # I_rms^2 that makes the loss
    assert cols["winding_temperature_10min_c"] == pytest.approx(float(closed[2]), rel=RTOL)
    jcols = thermal.columns(d, jnp.asarray(loss_w / d.motor_resistance_ohm), jnp)  # traced code, same law
    for k in HEAT:
        assert float(jcols[k]) == pytest.approx(float(cols[k]), rel=RTOL)


# Figure 6.5, read by hand: speeds (mm/s) full load to no load, 3.5 A, duty cycles; +50 C the top ambient.
FIGURE_6_5 = {"CARE33A": (8.0, 12.0, 0.15), "CARE33M": (16.0, 22.0, 0.20), "CARE33H": (32.0, 45.0, 0.30)}


@pytest.mark.parametrize("name", list(FIGURE_6_5))
def test_care33_defaults_reproduce_their_derivation(name):
    """The rated current for the rated duty cycle at +50 C puts the winding at the class-B limit, 130 C,
    and uses exactly the rated duty cycle; R_th is 80 K / (D R I^2) with R = 24 V (1 - v_1 / v_0) / 3.5 A
    from the figure's own numbers."""
    slow, fast, duty = FIGURE_6_5[name]
    r_ohm = 24.0 * (1.0 - slow / fast) / 3.5
    d = Design.from_catalogue(name, ambient_temperature_c=50.0)
    assert d.motor_duty_cycle_share == duty
    assert d.motor_thermal_resistance_k_per_w == pytest.approx(80.0 / (duty * r_ohm * 3.5**2), rel=RTOL)
    tau_s = d.motor_thermal_resistance_k_per_w * 225.0
    assert d.motor_thermal_time_constant_s == pytest.approx(tau_s, rel=RTOL)
    cols = thermal.columns(d, duty * 3.5**2, np)  # 3.5 A for the share D of the time: I_rms^2 = D I^2
    assert cols["duty_cycle_used"] == pytest.approx(duty, rel=RTOL)
    assert cols["winding_temperature_c"] == pytest.approx(catalogue.WINDING_LIMIT_C, rel=RTOL)
    assert cols["winding_temperature_10min_c"] < catalogue.WINDING_LIMIT_C


def test_rated_means_the_duty_cycle_and_the_insulation_limit():
    """`{max: rated}` on the heat columns is the design's catalogue duty cycle and insulation limit."""
    df = pd.DataFrame(
        {
            "duty_cycle_used": [0.1, 0.4],
            "motor_duty_cycle_share": [0.3, 0.3],
            "winding_temperature_c": [100.0, 140.0],
            "motor_winding_limit_c": [130.0, 130.0],
        }
    )
    duty = Constraint.parse("duty_cycle_used", max="rated")
    np.testing.assert_allclose(duty.margin(df), [0.2, -0.1], rtol=RTOL)
    temp = Constraint.parse("winding_temperature_c", max="rated")
    np.testing.assert_allclose(temp.margin(df), [30.0, -10.0], rtol=RTOL)
    assert RATED["winding_temperature_10min_c"] == "motor_winding_limit_c"
    for name in HEAT:  # every heat column is in the results schema, with its unit
        assert columns.lookup(name).group == "metric"
    assert columns.lookup("winding_temperature_c").unit == "°C"
    assert columns.lookup("motor_thermal_resistance_k_per_w").unit == "K/W"


@pytest.fixture(scope="module")
def vertical_run():
    """Native MuJoCo (no compile), the CARE33H on its 5 mm and on a 20 mm lead, 1.5 s (3 hops), on the DC
    motor and on the ideal servo; the 20 mm lead's second copy at a hotter ambient."""
    designs = Design.stack(
        [
            Design.from_catalogue("CARE33H"),
            Design.from_catalogue("CARE33H", lead_m=0.02),
            Design.from_catalogue("CARE33H", lead_m=0.02, ambient_temperature_c=45.0),
        ]
    )
    return {
        model: native.simulate(
            designs, Controller("ramp"), EngineOptions(duration_s=1.5, actuator_model=model)
        ).metrics
        for model in ("dc_motor", "ideal")
    }


def test_a_vertical_run_carries_the_heat_columns(vertical_run):
    """On the DC motor the columns are finite and agree with the copper books (integrated from R I^2 each
    step, apart from the squared-current books they come from); on the ideal servo they are NaN."""
    m = vertical_run["dc_motor"]
    assert (m["status"] == 0).all()
    for k in HEAT:
        assert np.isfinite(m[k]).all(), k
    hop_s = m["stance_time_s"] + m["flight_time_s"]
    np.testing.assert_allclose(m["motor_copper_loss_w"] * 3 * hop_s, m["copper_loss_per_hop_j"], rtol=1e-9)
    np.testing.assert_allclose(m["duty_cycle_used"], m["rms_motor_current_a"] ** 2 / 3.5**2, rtol=1e-9)
    assert (m["winding_temperature_c"] > m["winding_temperature_10min_c"]).all()
    assert (m["winding_temperature_10min_c"][:2] > 25.0).all()
    assert m["duty_cycle_used"][1] > m["duty_cycle_used"][0]  # the faster screw works its motor harder
    # The ambient is a condition only: the same hops, every temperature 20 K hotter.
    assert m["duty_cycle_used"][2] == pytest.approx(m["duty_cycle_used"][1], rel=RTOL)
    for k in ("winding_temperature_c", "winding_temperature_10min_c"):
        assert m[k][2] - m[k][1] == pytest.approx(20.0, rel=1e-9)
    ideal = vertical_run["ideal"]
    assert (ideal["status"] == 0).all()
    for k in HEAT:
        assert np.isnan(ideal[k]).all(), k


def test_ambient_temperature_is_a_scenario_condition(tmp_path):
    """`scenarios: ambient_temperature_c` sets the air each scenario meets: the same hops, every winding
    temperature shifted by the ambient's difference, and the hottest scenario the critical one of
    `winding_temperature_c: {max: rated}`."""
    cfg = config.parse(
        "name: hot\nengine: native\nduration_s: 1.5\ntimestep_s: 0.0005\n"
        "design: {actuator: CARE33H, lead_m: 0.02}\n"
        "constraints: {winding_temperature_c: {max: rated}, duty_cycle_used: {max: rated}}\n"
        "scenarios:\n  ambient_temperature_c: {values: [10.0, 50.0]}\n"
    )
    out = runner.run(cfg, output=tmp_path / "run").output
    (index,) = dataset.chunk_files(out)
    rows = pd.read_parquet(scenario_files.scenario_path(out, index)).set_index("scenario")
    assert rows["ambient_temperature_c"].tolist() == [25.0, 10.0, 50.0]  # scenario 0: the design's own
    temps = rows["winding_temperature_c"] - rows["ambient_temperature_c"]
    np.testing.assert_allclose(temps, temps.iloc[0], rtol=1e-9)  # the rise: a property of the hops alone
    robust = dataset.read_chunk(out, index)  # the design's robust row: its worst scenario's values
    assert robust["robust_scenario"].tolist() == [2]
    assert robust["winding_temperature_c"].iloc[0] == pytest.approx(rows.loc[2, "winding_temperature_c"])

"""The thesis's results checked one by one: printed value, corrected analytic value, thesis models, MJX.

Each result is one small function in CHECKS that builds its Check. A Check carries two verdicts:
`thesis_holds`, whether the thesis's own printed number (or the value its printed equation gives)
agrees with a reference derived independently of the engines; and `engines_agree`, whether the thesis
models (and MJX, where MJX can simulate the case) reproduce that reference within the row's tolerance,
which says why it is that size. Only `engines_agree` can fail the validation: a thesis that is wrong is
a finding, an engine that is wrong is a bug. Erratum rows (kind "erratum") correct a printed equation
in closed form, with nothing simulated: they carry `thesis_holds` only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from mjx_model import catalogue, params
from mjx_model.contract import EngineOptions, SimResult
from mjx_model.controller import Controller
from mjx_model.params import Design
from mjx_model.thesis import ch7, min_energy, models, pumping, transfer
from mjx_model.thesis import engine as thesis_engine
from mjx_model.thesis.integrate import rk4_trajectory


@dataclass(frozen=True)
class Check:
    """One thesis result, every value in `unit`.

    Attributes:
        name: what is checked, with the case (masses, drop).
        equation: the thesis's equation numbers.
        unit: unit of printed, reference, thesis, mjx and tolerance.
        printed: the thesis's printed number, or the value its printed equation gives; None where the
            thesis prints neither.
        reference: the value derived independently of both engines (corrected equation, closed form or a
            separate simulation).
        thesis: the thesis models' value (mjx_model.thesis), None where they do not compute it.
        mjx: MJX's value, None where MJX cannot simulate the case or was left out.
        tolerance: the allowed |value - reference|, for the engines and for the printed number.
        why: why the tolerance is that size.
        verdict: which of the thesis's statements holds, in words.
        printed_resolution: one unit of the printed number's last digit (0.01 for "-2.76"); 0 takes the
            printed number as exact. Used by thesis_holds only, never by the engines' verdict.
        kind: "check" (the engines are compared: decides the exit status) or "erratum" (a printed
            equation corrected in closed form: nothing simulated, engines_agree is None).
    """

    name: str
    equation: str
    unit: str
    printed: float | None
    reference: float
    thesis: float | None
    mjx: float | None
    tolerance: float
    why: str
    verdict: str
    printed_resolution: float = 0.0
    kind: Literal["check", "erratum"] = "check"

    @property
    def passed(self) -> bool:
        """True when something was computed and every computed value is within tolerance (NaN fails)."""
        vals = [v for v in (self.thesis, self.mjx) if v is not None]
        return bool(vals) and all(
            math.isfinite(v) and abs(v - self.reference) <= self.tolerance for v in vals
        )

    @property
    def engines_agree(self) -> bool | None:
        """Whether the engines agree with the reference (`passed`); None for an erratum row."""
        return None if self.kind == "erratum" else self.passed

    @property
    def thesis_holds(self) -> bool | None:
        """Whether the thesis's printed number holds; None where it prints none.

        It holds when |printed - reference| <= max(tolerance, printed_resolution / 2): the row's own
        tolerance, or, for a number the thesis rounds, half a unit of its last printed digit (the
        reference rounds to the printed digits: "-2.76" holds for -2.7639 although 0.0039 exceeds the
        1e-3 the engines get). A non-finite printed value never holds.
        """
        if self.printed is None:
            return None
        allowed = max(self.tolerance, 0.5 * self.printed_resolution)
        return math.isfinite(self.printed) and abs(self.printed - self.reference) <= allowed


# Designs of the engine checks, every contact number pinned (not the defaults) so the checks do not move
# with them. Stiff ground (K_G = 5e5 N/m, 140 x K_L) and long travel keep ground compliance and the bump
# stop out of the passive checks. Ground damping: 300 N s/m (0.4 of critical) for the 0.3 kg foot, 100
# for the 0.1 kg one: MJX's soft contact at 0.25 ms needs B_G dt / m_foot below ~0.3 (at 0.45 its energy
# balance is 2 % off, at 0.75 the light foot's stance falls apart), which the thesis engine does not.
_CONTACT = dict(
    leg_damping_n_s_per_m=0.0,
    spring_travel_m=0.15,
    stop_k_n_per_m=2e5,
    stop_damping_n_s_per_m=200.0,
    ground_k_n_per_m=5e5,
    ground_damping_n_s_per_m=300.0,
)
LIGHT = Design(
    **{**_CONTACT, "ground_damping_n_s_per_m": 100.0},
    body_mass_kg=5.1066,
    actuator_mass_kg=0.0,
    leg_mass_kg=0.0,
    foot_mass_kg=0.1,
)
"""The thesis's 5.1066 kg on 3500 N/m, undamped, with a light foot: sprung mass = the M of (6.1)."""
HEAVY = Design(**_CONTACT)
"""The default robot (sprung 10.75 kg, foot 0.3 kg), undamped: the recursion (7.14) case."""
PITCH = LIGHT.replace(actuator_stroke_m=0.005, ground_k_n_per_m=1e5, ground_damping_n_s_per_m=100.0)
"""LIGHT with a 5 mm stroke per stance (the "5 mm pitch" of (6.2)) on a softer ground (1e5 N/m)."""
OPTIONS = EngineOptions(mode="vertical", duration_s=1.0, timestep_s=0.00025)

Engine = Callable[[Design, Controller, EngineOptions], SimResult]
Values = Mapping[str, float]
"""Engine numbers by key (_engine_values); an empty mapping where MJX is left out."""
Progress = Callable[[str], None]
"""Told, before each step, what is computed next (a check, or an engine run and the checks it feeds)."""


def _passive_values(sim: Engine) -> dict[str, float]:
    """Two passive drops (LIGHT, HEAVY) in one batch."""
    passive = sim(Design.stack([LIGHT, HEAVY]), Controller(kind="none"), OPTIONS)
    apex, stance = passive.hops["apex_m"], passive.hops["stance_s"]
    return {
        "stance_light_s": float(stance[0, 0]),
        "apex_ratio_light": float(apex[0, 1] / apex[0, 0]),
        "apex_ratio_heavy": float(apex[1, 1] / apex[1, 0]),
        "residual_ratio": float(np.nanmax(passive.metrics["energy_residual_ratio"])),
    }


def _pitch_values(sim: Engine) -> dict[str, float]:
    """One 5 mm ramp stance (PITCH)."""
    ramp = sim(
        Design.stack([PITCH]), Controller(kind="ramp"), EngineOptions(duration_s=0.6, timestep_s=0.00025)
    )
    return {"pitch_work_j": float(ramp.hops["work_j"][0, 0])}


# ---- the CARE33 motors on a dyno (figure 6.5) -------------------------------------------------------

DYNO_LOAD_SHARE = 0.8
"""The dyno's loaded case, as a share of the push load; the speed at the push load is extrapolated along
the line through it and the no-load speed, as a dyno test would. Not the push load itself: the catalogue
fit puts the current limit (3.5 A) there, where the screw holds its load but gives way to the landing's
13.5 % overshoot (0.8 x 1.135 < 1)."""
DYNO_RATE_RAD_S = 100.0
"""The dyno's leg and ground: the base settles on them at this rate, critically damped (its weight comes
on with a 13.5 % overshoot, which DYNO_LOAD_SHARE leaves room for)."""
DYNO_WINDOW_S = (0.4, 0.6)
"""The screw speed is the stroke gained between two runs this long, over their difference (the engines
report the stroke used, not a time series): by 0.4 s the load is on and the screw at its speed (at 99 %
load the current limit leaves 1 % of the push load to speed the base up: 0.3 s for the CARE33H's 242 kg);
the 50 mm stroke lasts 1.1 s at 45 mm/s."""


def dyno_design(name: str, load_share: float) -> Design:
    """Catalogue actuator `name` lifting a base whose weight loads each actuator with load_share of its push
    load: vertical actuators (base and leg radius equal, so the load does not change as they extend),
    released standing on a stiff, critically damped leg and ground, with a leg and a foot as heavy as the
    base (they rest on the ground and load nothing; their mass keeps the explicit leg damping of the thesis
    engine well inside its step). The ramp's command runs ahead at the no-load speed, so the screw runs at
    full duty at its loaded speed."""
    act = catalogue.CATALOGUE[name]
    base_kg = max(load_share * act.push_load_n * params.N_ACTUATORS / params.GRAVITY_M_PER_S2, 0.01)
    stiff, damped = base_kg * DYNO_RATE_RAD_S**2, 2.0 * base_kg * DYNO_RATE_RAD_S
    return Design.from_catalogue(
        name,
        body_mass_kg=base_kg,
        actuator_mass_kg=0.0,
        leg_mass_kg=base_kg,
        base_radius_m=0.05,
        leg_attach_radius_m=0.05,
        spring_k_n_per_m=stiff,
        leg_damping_n_s_per_m=damped,
        foot_mass_kg=base_kg,
        ground_k_n_per_m=stiff,
        ground_damping_n_s_per_m=damped,
        drop_height_m=0.0,
    )


def _dyno_values(sim: Engine) -> dict[str, float]:
    """Each CARE33 at no load and at 99 % of its push load: its steady screw speed over DYNO_WINDOW_S."""
    cases = [(name, share) for name in catalogue.CATALOGUE for share in (0.0, DYNO_LOAD_SHARE)]
    designs = Design.stack([dyno_design(*c) for c in cases])
    stroke = [
        sim(designs, Controller(kind="ramp"), EngineOptions(duration_s=t, actuator_model="dc_motor"))
        for t in DYNO_WINDOW_S
    ]
    dt = DYNO_WINDOW_S[1] - DYNO_WINDOW_S[0]
    speed = (stroke[1].metrics["stroke_used_m"] - stroke[0].metrics["stroke_used_m"]) / dt
    out = {f"speed_{name}_{share:g}": float(v) for (name, share), v in zip(cases, speed, strict=True)}
    for name in catalogue.CATALOGUE:  # along the measured line to the full push load
        free, loaded = out[f"speed_{name}_0"], out[f"speed_{name}_{DYNO_LOAD_SHARE:g}"]
        out[f"speed_{name}_1"] = free + (loaded - free) / DYNO_LOAD_SHARE
    return out


ENGINE_RUNS: list[tuple[str, Callable[[Engine], dict[str, float]]]] = [
    ("passive drops of LIGHT and HEAVY, for (2.20), (7.14), (hop books)", _passive_values),
    ("one 5 mm ramp stance, for (6.2)", _pitch_values),
    ("each CARE33 on a dyno (DC motor), for figure 6.5", _dyno_values),
]
"""The engine runs the checks need, each with what it is and which checks use it."""


def _engine_values(sim: Engine, progress: Progress | None = None, engine: str = "") -> dict[str, float]:
    """The engine numbers the checks need: two passive drops and one 5 mm ramp stance."""
    out: dict[str, float] = {}
    for label, run in ENGINE_RUNS:
        if progress is not None:
            progress(f"{engine}: {label}" if engine else label)
        out.update(run(sim))
    return out


def _first_stance_work_j(run: ch7.Ch7Run) -> float:
    """Actuator work up to the end of the first stance (the first upward crossing of contact)."""
    x, u = np.asarray(run.x_m), np.asarray(run.u_m)
    contact = u - x > 0.0
    end = np.nonzero(contact[:-1] & ~contact[1:])[0][0]
    return float(np.asarray(run.actuator_work_j)[end])


def _decay_rate(h: transfer.SecondOrder, pole: float, duration_s: float) -> float:
    """Rate of the free response started on the eigenvector of `pole`, from the simulated ODE (RK4)."""

    def f(_, y):
        x, v = y
        return jnp.stack([v, -(h.damping_n_s_per_m * v + h.spring_n_per_m * x) / h.mass_kg])

    dt = 1e-3
    ys = rk4_trajectory(f, jnp.array([1.0, pole]), dt, int(round(duration_s / dt)))
    return float(jnp.log(ys[-1, 0]) / duration_s)


def _response_db(h: transfer.SecondOrder, omega: float) -> float:
    """|x| / |F| in dB from simulating M x'' + c x' + k x = sin(omega t) to steady state (RK4)."""

    def f(t, y):
        x, v = y
        return jnp.stack(
            [v, (jnp.sin(omega * t) - h.damping_n_s_per_m * v - h.spring_n_per_m * x) / h.mass_kg]
        )

    dt, n = 1e-3, 12000  # 12 s: the slow pole's transient (e^{-2.76 t}) is down to 4e-15
    ys = rk4_trajectory(f, jnp.zeros(2), dt, n)
    period = int(round(2 * math.pi / omega / dt))
    tail = np.asarray(ys[-2 * period :, 0])
    return float(20.0 * np.log10(0.5 * (tail.max() - tail.min())))


def _static_db(h: transfer.SecondOrder, per_mass: bool) -> float:
    """DC gain in dB from the simulated step response (F = 1 N), with or without the 1/M of (7.9)."""
    scale = 1.0 / h.mass_kg if per_mass else 1.0

    def f(_, y):
        x, v = y
        return jnp.stack([v, scale - (h.damping_n_s_per_m * v + h.spring_n_per_m * x) / h.mass_kg])

    ys = rk4_trajectory(f, jnp.zeros(2), 1e-3, 12000)
    return float(20.0 * np.log10(ys[-1, 0]))


# One function per thesis result. Each takes the thesis engine's and MJX's values (_engine_values) and
# builds its Check; the first line of its docstring names it while it runs (the progress of validate).


def stance_time_check(th: Values, mj: Values) -> Check:
    """(2.20), (6.1) stance time of 5.1066 kg on 3500 N/m."""
    m_light = float(params.sprung_mass_kg(LIGHT))
    t_220 = math.pi * math.sqrt(m_light / LIGHT.spring_k_n_per_m)
    t_grav = float(params.stance_time_gravity_s(LIGHT))
    return Check(
        name="stance time, 5.1066 kg on 3500 N/m, 5 cm drop",
        equation="(2.20), (6.1)",
        unit="s",
        printed=0.120e-3,
        printed_resolution=1e-6,
        reference=t_grav,
        thesis=th["stance_light_s"],
        mjx=mj.get("stance_light_s"),
        tolerance=0.02 * t_grav,
        why="2 %: the foot (0.1 kg) and series ground (K_G = 5e5 N/m, +0.4 %) and screw-servo "
        "compliance; (2.20) misses by 19 %",
        verdict=f"printed '0.120 ms' is {t_220:.4f} s (a unit slip); pi sqrt(M/k) is the v -> inf limit, "
        f"the gravity-corrected (pi + 2 atan(g / w v)) / w = {t_grav:.4f} s holds",
    )


def energy_estimate_check(th: Values, mj: Values) -> Check:
    """(6.2) thesis energy estimate: work of a 5 mm stroke in one stance."""
    m_light = float(params.sprung_mass_kg(LIGHT))
    stroke_axial = float(
        models.ch4_axial_for_extension_m(PITCH.actuator_stroke_m, thesis_engine.model_params(PITCH))
    )
    run = ch7.simulate(
        models.Ch7Params(
            m_light, PITCH.spring_k_n_per_m, 0.0, 0.0, float(params.leg_speed_m_per_s(PITCH)), stroke_axial
        ),
        PITCH.drop_height_m,
        0.4,
        1e-5,
    )
    w_ref = _first_stance_work_j(run)
    half_kx2 = 0.5 * PITCH.spring_k_n_per_m * PITCH.actuator_stroke_m**2
    return Check(
        name="work of a 5 mm stroke in one stance",
        equation="(6.2)",
        unit="J",
        printed=0.0437,
        printed_resolution=1e-4,
        reference=w_ref,
        thesis=th["pitch_work_j"],
        mjx=mj.get("pitch_work_j"),
        tolerance=0.10 * w_ref,
        why="10 %: the reference is the chapter-7.5 one-mass model; the engines add the foot, ground "
        "compliance and the servo's lag",
        verdict=f"1/2 k x^2 = {half_kx2:.5f} J is an unloaded spring's energy; the spring loaded by the "
        f"body takes int F dx = {w_ref:.3f} J ({w_ref / half_kx2:.0f} x), so (6.2) does not hold",
    )


def _apex_ratio_check(label: str, d: Design, key: str, th: Values, mj: Values) -> Check:
    """Passive apex ratio per hop of design `d`: (7.14)'s mu against the momentum lift-off's mu^2."""
    ms, mu_kg = float(params.sprung_mass_kg(d)), d.foot_mass_kg
    mu = ms / (ms + mu_kg)
    hops = pumping.simulate_hops(ms, mu_kg, d.spring_k_n_per_m, d.drop_height_m, 3, "momentum")
    sim_ratio = float(hops.apex_m[1] / hops.apex_m[0])
    return Check(
        name=f"passive apex ratio per hop, {label}",
        equation="(7.14) vs (3.39)",
        unit="-",
        printed=mu,
        reference=mu**2,
        thesis=th[key],
        mjx=mj.get(key),
        tolerance=0.01,
        why="0.01: beyond the plastic pick-up the servo, the ground damper (the foot's bounce) and the "
        f"stop take 0.1-0.8 % more per hop (measured); mu - mu^2 = {mu - mu**2:.4f}",
        verdict=f"(7.14) gives mu = {mu:.4f}: it keeps the energy through lift-off, which a stop picking "
        f"up the foot cannot; with the momentum of (3.39) the hop keeps mu^2 = {mu**2:.4f} (chapter-3 "
        f"hybrid simulation: {sim_ratio:.6f}), which holds",
    )


def apex_ratio_light_check(th: Values, mj: Values) -> Check:
    """(7.14) vs (3.39) passive apex ratio per hop, light foot (0.1 kg)."""
    return _apex_ratio_check("light foot (0.1 kg)", LIGHT, "apex_ratio_light", th, mj)


def apex_ratio_heavy_check(th: Values, mj: Values) -> Check:
    """(7.14) vs (3.39) passive apex ratio per hop, default robot (foot 0.3 kg)."""
    return _apex_ratio_check("default robot (foot 0.3 kg)", HEAVY, "apex_ratio_heavy", th, mj)


def apex_recursion_check(th: Values, mj: Values) -> Check:
    """(7.13) apex after one hop with a loss-free lift-off."""
    ms, mu_kg, l0 = float(params.sprung_mass_kg(HEAVY)), HEAVY.foot_mass_kg, HEAVY.leg_rest_length_m
    hops = pumping.simulate_hops(ms, mu_kg, HEAVY.spring_k_n_per_m, HEAVY.drop_height_m, 3, "energy")
    h1 = float(pumping.recursion_7_14(HEAVY.drop_height_m + l0, ms, mu_kg, l0)) - l0
    return Check(
        name="apex after one hop with a loss-free lift-off",
        equation="(7.13)",
        unit="m",
        printed=None,
        reference=h1,
        thesis=float(hops.apex_m[0]),
        mjx=None,
        tolerance=1e-6,
        why="1 um: RK4 at 0.1 ms with events located to 1e-12 s",
        verdict="(7.13)-(7.14) are right for their own assumption (touchdown the only loss)",
    )


def liftoff_ratio_check(th: Values, mj: Values) -> Check:
    """(3.40)-(3.41) lift-off velocity ratio, screw locked."""
    p3 = models.Ch3Params(5.1, 0.4, 0.3, 1e3, 0.005 / (2 * math.pi), 0.9, 3500.0, 0.0, 0.35)
    v_after, _ = models.ch3_liftoff(jnp.array([1.0, 0.0]), p3)
    mu3 = (5.1 + 0.4) / (5.1 + 0.4 + 0.3)
    return Check(
        name="lift-off velocity ratio, screw locked",
        equation="(3.40)-(3.41)",
        unit="-",
        printed=None,
        reference=mu3,
        thesis=float(v_after[0]),
        mjx=None,
        tolerance=1e-6,
        why="1e-6: J = 1e3 kg m^2 is a locked screw to 1e-9",
        verdict="the plastic pick-up in (z, p, foot) conserves momentum and reduces to "
        "mu = (m_t - m_u) / m_t",
    )


def _pole_check(name: str, printed: float, index: int, duration_s: float) -> Check:
    """Pole `index` of (7.8)'s H(s) (sorted, 0 the fast one) against the simulated decay rate."""
    h = transfer.SecondOrder()
    pole = float(np.sort(np.real(np.asarray(transfer.poles_rad_per_s(h))))[index])
    return Check(
        name=f"{name} pole of H(s) = 1 / (50 s^2 + 500 s + 1000)",
        equation="(7.8)",
        unit="rad/s",
        printed=printed,
        printed_resolution=0.01,
        reference=pole,
        thesis=_decay_rate(h, pole, duration_s),
        mjx=None,
        tolerance=1e-3,
        why="1e-3 rad/s: RK4 at 1 ms on a pure exponential",
        verdict="the printed poles hold",
    )


def slow_pole_check(th: Values, mj: Values) -> Check:
    """(7.8) slow pole of H(s)."""
    return _pole_check("slow", -2.76, 1, 1.0)


def fast_pole_check(th: Values, mj: Values) -> Check:
    """(7.8) fast pole of H(s)."""
    return _pole_check("fast", -7.24, 0, 0.5)


def bode_static_check(th: Values, mj: Values) -> Check:
    """(7.8), fig. 7.7 Bode magnitude at low frequency."""
    h = transfer.SecondOrder()
    return Check(
        name="Bode magnitude at low frequency",
        equation="(7.8), fig. 7.7",
        unit="dB",
        printed=-60.0,
        reference=-20 * math.log10(h.spring_n_per_m),
        thesis=_static_db(h, per_mass=True),
        mjx=None,
        tolerance=0.01,
        why="0.01 dB: the simulated step response settled 12 s (33 slow time constants)",
        verdict=f"-60 dB holds with the 1/M that (7.9) drops: without it the gain is "
        f"{_static_db(h, per_mass=False):.1f} dB",
    )


def bode_natural_frequency_check(th: Values, mj: Values) -> Check:
    """(7.8), fig. 7.7 Bode magnitude at omega_n."""
    h = transfer.SecondOrder()
    zeta = float(transfer.damping_ratio(h))
    wn = float(transfer.natural_frequency_rad_per_s(h))
    return Check(
        name="Bode magnitude at omega_n = 4.47 rad/s",
        equation="(7.8), fig. 7.7",
        unit="dB",
        printed=None,
        reference=float(transfer.bode(h, jnp.array([wn])).magnitude_db[0]),
        thesis=_response_db(h, wn),
        mjx=None,
        tolerance=0.01,
        why="0.01 dB: sinusoidal steady state from simulation, two periods",
        verdict=f"damping ratio c / 2 sqrt(kM) = {zeta:.3f} > 1: (7.8)'s values are overdamped, no "
        "resonance and no bounce; the oscillation of fig. 7.6 needs zeta < 1",
    )


def min_energy_check(th: Values, mj: Values) -> Check:
    """(4.18)-(4.23) least stance effort for a hop 5 -> 6 cm."""
    d = Design(ground_k_n_per_m=1e5, ground_damping_n_s_per_m=100.0)
    model = min_energy.stance_model(d, 0.05, 0.06)
    sol = min_energy.min_energy_input(model)
    gam, x_free, seg = min_energy.discretised(model, 200)
    e = np.asarray(model.x_target - x_free)
    u_best = np.linalg.lstsq(np.asarray(gam), e, rcond=None)[0]
    cost_200 = 0.5 * float(seg) * float(u_best @ u_best)
    j_star = float(sol.cost_m2_s)
    t_grav = float(params.stance_time_gravity_s(d, math.sqrt(2.0 * params.GRAVITY_M_PER_S2 * 0.05)))
    j_grav = float(min_energy.min_energy_input(min_energy.stance_model(d, 0.05, 0.06, t_grav)).cost_m2_s)
    return Check(
        name="least stance effort for a hop 5 -> 6 cm (default robot)",
        equation="(4.18)-(4.23)",
        unit="m^2 s",
        printed=None,
        reference=j_star,
        thesis=cost_200,
        mjx=None,
        tolerance=0.01 * j_star,
        why="1 %: the best input of 200 held segments (exact ZOH, min-norm) can only cost more, by O(1/200)",
        verdict="the Gramian input is the least effort; no held input of the discretised problem beats "
        f"it. Most of it buys the thesis's T = pi sqrt(M/k) = {float(model.duration_s):.3f} s: over the "
        f"gravity stance ({t_grav:.3f} s) the same hop costs {j_grav:.2e} m^2 s "
        f"({j_star / j_grav:.0f} x less)",
    )


def energy_residual_check(th: Values, mj: Values) -> Check:
    """(hop books) energy balance residual of the passive drops."""
    return Check(
        name="energy balance residual / hop energy, passive drops",
        equation="(hop books)",
        unit="-",
        printed=None,
        reference=0.0,
        thesis=th["residual_ratio"],
        mjx=mj.get("residual_ratio"),
        tolerance=0.01,
        why="1 %: semi-implicit Euler's bounded energy error at 0.25 ms with stiff contacts",
        verdict="closes",
    )


FOOT_AHEAD_M = 0.05
"""x_S of the (5.3) vs (5.7) example: the foot 5 cm ahead of the centre of mass at touchdown."""


def foot_placement_erratum(th: Values, mj: Values) -> Check:
    """(5.3) vs (5.7) foot placement leg angle (erratum, closed form)."""
    leg_m = float(Design().leg_rest_length_m)  # the R of (5.3): hip to foot, 0.35 m
    reference = math.asin(FOOT_AHEAD_M / leg_m)  # (5.3) with (5.5): phi_d = arcsin(x_S / R)
    as_printed = math.asin(FOOT_AHEAD_M)  # (5.7) at t = t_k: arcsin(x_S0 + x_S_delta), x_S in metres
    return Check(
        name=f"foot placement leg angle, x_S = {FOOT_AHEAD_M * 100:.0f} cm, L = {leg_m:.2f} m",
        equation="(5.3) vs (5.7)",
        unit="rad",
        printed=as_printed,
        reference=reference,
        thesis=None,
        mjx=None,
        tolerance=1e-6,
        why="1e-6 rad: both sides are closed forms, nothing is simulated",
        verdict=f"(5.7) takes the arcsin of a length: arcsin(x_S) = {as_printed:.4f} rad, which changes "
        f"with the unit of x_S; with the 1/R of (5.3), arcsin(x_S / L) = {reference:.4f} rad "
        f"({math.degrees(reference):.2f} deg) holds",
        kind="erratum",
    )


def _speed_check(name: str, loaded: bool) -> Callable[[Values, Values], Check]:
    """The check of one CARE33 model's screw speed, at no load or near its push load."""
    act = catalogue.CATALOGUE[name]
    slow, fast = act.speed_range_m_per_s
    key = f"speed_{name}_{1 if loaded else 0}"
    where = f"at its {act.push_load_n:g} N push load (from 80 %)" if loaded else "at no load"

    def check(th: Values, mj: Values) -> Check:
        value = slow if loaded else fast
        mjx = mj.get(key)
        return Check(
            name=f"{name} screw speed {where}, 24 V, DC motor",
            equation="fig. 6.5",
            unit="mm/s",
            printed=1e3 * value,
            printed_resolution=1.0,
            reference=1e3 * value,
            thesis=1e3 * th[key],
            mjx=None if mjx is None else 1e3 * mjx,
            tolerance=1e3 * 0.01 * value,
            why="1 %: the fit (K_t from the no-load speed, R from the full-load one at 3.5 A) puts the "
            "catalogue's speeds on the motor's line; the dyno measures it at no load and 80 % load (the "
            "rated speed extrapolated), to the landing's and the geometry's 1e-4",
            verdict=f"in the catalogue's {1e3 * slow:g}-{1e3 * fast:g} mm/s (full load to no load)",
        )

    check.__doc__ = f"fig. 6.5 {name} screw speed {where}."
    return check


CARE33_CHECKS = [_speed_check(name, loaded) for name in catalogue.CATALOGUE for loaded in (False, True)]


CHECKS: list[Callable[[Values, Values], Check]] = [
    stance_time_check,
    energy_estimate_check,
    apex_ratio_light_check,
    apex_ratio_heavy_check,
    apex_recursion_check,
    liftoff_ratio_check,
    slow_pole_check,
    fast_pole_check,
    bode_static_check,
    bode_natural_frequency_check,
    min_energy_check,
    energy_residual_check,
    foot_placement_erratum,
    *CARE33_CHECKS,
]
"""Every thesis result, in the order validate prints them."""


def check_label(check: Callable[[Values, Values], Check]) -> str:
    """What `check` computes, for progress messages: the first line of its docstring."""
    return (check.__doc__ or check.__name__).strip().splitlines()[0].rstrip(".")


def thesis_checks(mjx: Values | None, progress: Progress | None = None) -> list[Check]:
    """Every check, in CHECKS order.

    Args:
        mjx: MJX's values, mjx_values(), or None to leave MJX out (its column stays empty).
        progress: called with a label before each engine run and each check.

    Returns:
        One Check per entry of CHECKS.
    """
    say = progress or (lambda _label: None)
    with jax.enable_x64(True):
        th = _engine_values(thesis_engine.simulate, say, "thesis engine")
        mj: Values = mjx or {}
        out = []
        for check in CHECKS:
            say(check_label(check))
            out.append(check(th, mj))
        return out


def mjx_values(progress: Progress | None = None) -> dict[str, float]:
    """MJX's numbers for the checks (two tiny batches, each compiled: about a minute on two cores)."""
    from mjx_model.engine import simulate

    return _engine_values(simulate, progress, "MJX")

"""The thesis's results checked one by one: printed value, corrected analytic value, thesis models, MJX.

Each Check compares the thesis models' value (and MJX's, where MJX can simulate the case) with a
reference that is derived independently of both; the tolerance says why it is that size. Where the
thesis's printed number disagrees with its own equations the verdict says which holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from mjx_model import params, tripod
from mjx_model.controller import Controller
from mjx_model.engine import EngineOptions, SimResult
from mjx_model.params import Design
from mjx_model.thesis import ch7, min_energy, models, pumping, transfer
from mjx_model.thesis import engine as thesis_engine
from mjx_model.thesis.integrate import rk4_trajectory


@dataclass(frozen=True)
class Check:
    """One thesis result: in `unit`; passes when every computed value is within tolerance of reference."""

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

    @property
    def passed(self) -> bool:
        vals = [v for v in (self.thesis, self.mjx) if v is not None]
        return bool(vals) and all(
            math.isfinite(v) and abs(v - self.reference) <= self.tolerance for v in vals
        )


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


def _engine_values(sim: Engine) -> dict[str, float]:
    """The engine numbers the checks need: two passive drops and one 5 mm ramp stance."""
    passive = sim(Design.stack([LIGHT, HEAVY]), Controller(kind="none"), OPTIONS)
    ramp = sim(
        Design.stack([PITCH]), Controller(kind="ramp"), EngineOptions(duration_s=0.6, timestep_s=0.00025)
    )
    apex, stance = passive.hops["apex_m"], passive.hops["stance_s"]
    return {
        "stance_light_s": float(stance[0, 0]),
        "apex_ratio_light": float(apex[0, 1] / apex[0, 0]),
        "apex_ratio_heavy": float(apex[1, 1] / apex[1, 0]),
        "residual_ratio": float(np.nanmax(passive.metrics["energy_residual_ratio"])),
        "pitch_work_j": float(ramp.hops["work_j"][0, 0]),
    }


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


def thesis_checks(mjx: dict[str, float] | None) -> list[Check]:
    """Every check; `mjx` holds _engine_values(mjx_model.engine.simulate), or None to leave MJX out."""
    with jax.enable_x64(True):
        return _checks(_engine_values(thesis_engine.simulate), mjx)


def mjx_values() -> dict[str, float]:
    """MJX's numbers for the checks (three tiny batches, about a minute on two cores)."""
    from mjx_model.engine import simulate

    return _engine_values(simulate)


def _checks(th: dict[str, float], mj: dict[str, float] | None) -> list[Check]:
    mj = mj or {}
    out: list[Check] = []
    m_light = float(params.sprung_mass_kg(LIGHT))
    t_220 = math.pi * math.sqrt(m_light / LIGHT.spring_k_n_per_m)
    t_grav = float(params.stance_time_gravity_s(LIGHT))
    out.append(
        Check(
            "stance time, 5.1066 kg on 3500 N/m, 5 cm drop",
            "(2.20), (6.1)",
            "s",
            0.120e-3,
            t_grav,
            th["stance_light_s"],
            mj.get("stance_light_s"),
            0.02 * t_grav,
            "2 %: the foot (0.1 kg) and series ground (K_G = 5e5 N/m, +0.4 %) and screw-servo compliance; "
            "(2.20) misses by 19 %",
            f"printed '0.120 ms' is {t_220:.4f} s (a unit slip); pi sqrt(M/k) is the v -> inf limit, the "
            f"gravity-corrected (pi + 2 atan(g / w v)) / w = {t_grav:.4f} s holds",
        )
    )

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
    out.append(
        Check(
            "work of a 5 mm stroke in one stance",
            "(6.2)",
            "J",
            0.0437,
            w_ref,
            th["pitch_work_j"],
            mj.get("pitch_work_j"),
            0.10 * w_ref,
            "10 %: the reference is the chapter-7.5 one-mass model; the engines add the foot, ground "
            "compliance and the servo's lag",
            f"1/2 k x^2 = {half_kx2:.5f} J is an unloaded spring's energy; the spring loaded by the body "
            f"takes int F dx = {w_ref:.3f} J ({w_ref / half_kx2:.0f} x), so (6.2) does not hold",
        )
    )

    for label, d, key in (
        ("light foot (0.1 kg)", LIGHT, "apex_ratio_light"),
        ("default robot (foot 0.3 kg)", HEAVY, "apex_ratio_heavy"),
    ):
        ms, mu_kg = float(params.sprung_mass_kg(d)), d.foot_mass_kg
        mu = ms / (ms + mu_kg)
        hops = pumping.simulate_hops(ms, mu_kg, d.spring_k_n_per_m, d.drop_height_m, 3, "momentum")
        sim_ratio = float(hops.apex_m[1] / hops.apex_m[0])
        out.append(
            Check(
                f"passive apex ratio per hop, {label}",
                "(7.14) vs (3.39)",
                "-",
                mu,
                mu**2,
                th[key],
                mj.get(key),
                0.01,
                "0.01: beyond the plastic pick-up the servo, the ground damper (the foot's bounce) and the "
                f"stop take 0.1-0.8 % more per hop (measured); mu - mu^2 = {mu - mu**2:.4f}",
                f"(7.14) gives mu = {mu:.4f}: it keeps the energy through lift-off, which a stop picking up "
                f"the foot cannot; with the momentum of (3.39) the hop keeps mu^2 = {mu**2:.4f} (chapter-3 "
                f"hybrid simulation: {sim_ratio:.6f}), which holds",
            )
        )

    ms, mu_kg, l0 = float(params.sprung_mass_kg(HEAVY)), HEAVY.foot_mass_kg, HEAVY.leg_rest_length_m
    hops = pumping.simulate_hops(ms, mu_kg, HEAVY.spring_k_n_per_m, HEAVY.drop_height_m, 3, "energy")
    h1 = float(pumping.recursion_7_14(HEAVY.drop_height_m + l0, ms, mu_kg, l0)) - l0
    out.append(
        Check(
            "apex after one hop with a loss-free lift-off",
            "(7.13)",
            "m",
            None,
            h1,
            float(hops.apex_m[0]),
            None,
            1e-6,
            "1 um: RK4 at 0.1 ms with events located to 1e-12 s",
            "(7.13)-(7.14) are right for their own assumption (touchdown the only loss)",
        )
    )

    p3 = models.Ch3Params(5.1, 0.4, 0.3, 1e3, 0.005 / (2 * math.pi), 0.9, 3500.0, 0.0, 0.35)
    v_after, _ = models.ch3_liftoff(jnp.array([1.0, 0.0]), p3)
    mu3 = (5.1 + 0.4) / (5.1 + 0.4 + 0.3)
    out.append(
        Check(
            "lift-off velocity ratio, screw locked",
            "(3.40)-(3.41)",
            "-",
            None,
            mu3,
            float(v_after[0]),
            None,
            1e-6,
            "1e-6: J = 1e3 kg m^2 is a locked screw to 1e-9",
            "the plastic pick-up in (z, p, foot) conserves momentum and reduces to mu = (m_t - m_u) / m_t",
        )
    )

    h = transfer.SecondOrder()
    poles = np.sort(np.real(np.asarray(transfer.poles_rad_per_s(h))))
    for name, printed, pole in (("slow", -2.76, poles[1]), ("fast", -7.24, poles[0])):
        out.append(
            Check(
                f"{name} pole of H(s) = 1 / (50 s^2 + 500 s + 1000)",
                "(7.8)",
                "rad/s",
                printed,
                float(pole),
                _decay_rate(h, float(pole), 1.0 if name == "slow" else 0.5),
                None,
                1e-3,
                "1e-3 rad/s: RK4 at 1 ms on a pure exponential",
                "the printed poles hold",
            )
        )
    zeta = float(transfer.damping_ratio(h))
    out.append(
        Check(
            "Bode magnitude at low frequency",
            "(7.8), fig. 7.7",
            "dB",
            -60.0,
            -20 * math.log10(h.spring_n_per_m),
            _static_db(h, per_mass=True),
            None,
            0.01,
            "0.01 dB: the simulated step response settled 12 s (33 slow time constants)",
            f"-60 dB holds with the 1/M that (7.9) drops: without it the gain is "
            f"{_static_db(h, per_mass=False):.1f} dB",
        )
    )
    wn = float(transfer.natural_frequency_rad_per_s(h))
    out.append(
        Check(
            "Bode magnitude at omega_n = 4.47 rad/s",
            "(7.8), fig. 7.7",
            "dB",
            None,
            float(transfer.bode(h, jnp.array([wn])).magnitude_db[0]),
            _response_db(h, wn),
            None,
            0.01,
            "0.01 dB: sinusoidal steady state from simulation, two periods",
            f"damping ratio c / 2 sqrt(kM) = {zeta:.3f} > 1: (7.8)'s values are overdamped, no resonance and "
            "no bounce; the oscillation of fig. 7.6 needs zeta < 1",
        )
    )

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
    out.append(
        Check(
            "least stance effort for a hop 5 -> 6 cm (default robot)",
            "(4.18)-(4.23)",
            "m^2 s",
            None,
            j_star,
            cost_200,
            None,
            0.01 * j_star,
            "1 %: the best input of 200 held segments (exact ZOH, min-norm) can only cost more, by O(1/200)",
            "the Gramian input is the least effort; no held input of the discretised problem beats it. "
            f"Most of it buys the thesis's T = pi sqrt(M/k) = {float(model.duration_s):.3f} s: over the "
            f"gravity stance ({t_grav:.3f} s) the same hop costs {j_grav:.2e} m^2 s "
            f"({j_star / j_grav:.0f} x less)",
        )
    )

    # (5.7) as printed takes the arcsin of a length; (5.3) divides by the leg length R. The raibert
    # controller implements the meaning: the leg angle that puts the foot x_S ahead of the CoM.
    x_s, leg = 0.02, float(Design().leg_rest_length_m)
    reach = np.array([x_s, 0.0, -math.sqrt(leg**2 - x_s**2)]) / leg
    out.append(
        Check(
            "leg angle for a 2 cm foot placement, L = 0.35 m",
            "(5.3), (5.7)",
            "deg",
            math.degrees(math.asin(x_s)),
            math.degrees(math.asin(x_s / leg)),
            -math.degrees(float(tripod.hip_angles(reach, np)[1])),
            None,
            1e-9,
            "1e-9 deg: the controller's hip angle for that foot direction, exact geometry",
            "(5.7) as printed, arcsin(x_s0 + x_sD - xdot_d t), takes the arcsin of a length: the 1/R of "
            "(5.3) is missing; phi_d = arcsin(x_S / R) with R the leg length is what mjx_model.raibert uses",
        )
    )

    out.append(
        Check(
            "energy balance residual / hop energy, passive drops",
            "(hop books)",
            "-",
            None,
            0.0,
            th["residual_ratio"],
            mj.get("residual_ratio"),
            0.01,
            "1 %: semi-implicit Euler's bounded energy error at 0.25 ms with stiff contacts",
            "closes",
        )
    )
    return out

"""The thesis's models (mjx_model.thesis): derivations, conservation, symmetry, recursion, LQR, and vs MJX."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_model import Controller, Design, params
from mjx_model.contract import EngineOptions
from mjx_model.draws import THESIS_ENGINE, random_designs
from mjx_model.params import GRAVITY_M_PER_S2 as G
from mjx_model.thesis import ch7, min_energy, models, pumping, transfer
from mjx_model.thesis import engine as th_engine
from mjx_model.thesis.integrate import rk4_trajectory

jax.config.update("jax_enable_x64", True)

# Euler-Lagrange by autodiff and the hand-derived accelerations are the same algebra in float64: they
# must agree to rounding (1e-9 relative leaves room for the 2x2 solve's conditioning).
DERIVATION_RTOL = 1e-9


def euler_lagrange(kinetic, potential, q, v, qforce):
    """q'' from d/dt dL/dv - dL/dq = Q by automatic differentiation of L = T - V."""

    def lag(q_, v_):
        return kinetic(q_, v_) - potential(q_)

    mass = jax.hessian(lag, argnums=1)(q, v)
    dl_dq = jax.grad(lag, argnums=0)(q, v)
    mixed = jax.jacfwd(jax.grad(lag, argnums=1), argnums=0)(q, v)
    return jnp.linalg.solve(mass, dl_dq - mixed @ v + qforce)


def ch3(**kw):
    base = dict(
        body_mass_kg=5.1,
        slide_mass_kg=0.4,
        foot_mass_kg=0.3,
        rotor_inertia_kg_m2=1e-6,
        screw_ratio_m_per_rad=0.005 / (2 * math.pi),
        efficiency=0.9,
        spring_k_n_per_m=3500.0,
        damping_n_s_per_m=12.0,
        rest_length_m=0.35,
        planariser_friction_n=2.0,
        leg_friction_n=3.0,
    )
    base.update(kw)
    return models.Ch3Params(**base)


def ch4(**kw):
    d = Design(leg_damping_n_s_per_m=8.0)
    p = th_engine.model_params(jax.tree.map(jnp.asarray, d))
    return p._replace(**kw)


RNG = np.random.default_rng(4)
STATES = [(jnp.asarray(RNG.normal(size=2) * 0.05), jnp.asarray(RNG.normal(size=2))) for _ in range(4)]


@pytest.mark.parametrize("q_off, v", STATES)
def test_ch3_stance_is_euler_lagrange(q_off, v):
    p = ch3()
    q = jnp.array([0.32, 0.0]) + q_off
    tau = 0.3

    def s_of(q_):
        return q_[0] - q_[1]

    def virtual_work_q(q_, v_):
        # Q = sum f_i grad(x_i): damper, leg friction on s = z - p; planariser on z; torque on theta = p / r.
        grad_s = jax.grad(s_of)(q_)
        sdot = grad_s @ v_
        f_s = -p.damping_n_s_per_m * sdot - p.leg_friction_n * jnp.tanh(sdot / models.FRICTION_SPEED_M_PER_S)
        f_z = -p.planariser_friction_n * jnp.tanh(v_[0] / models.FRICTION_SPEED_M_PER_S)
        return (
            f_s * grad_s
            + jnp.array([f_z, 0.0])
            + p.efficiency * tau * jnp.array([0.0, 1.0]) / p.screw_ratio_m_per_rad
        )

    ref = euler_lagrange(
        lambda q_, v_: models.ch3_stance_kinetic_j(q_, v_, p),
        lambda q_: models.ch3_stance_potential_j(q_, p),
        q,
        v,
        virtual_work_q(q, v),
    )
    np.testing.assert_allclose(models.ch3_stance_accel(q, v, tau, p), ref, rtol=DERIVATION_RTOL, atol=1e-9)


@pytest.mark.parametrize("q_off, v", STATES)
def test_ch3_flight_is_euler_lagrange(q_off, v):
    p = ch3()
    q = jnp.array([0.5, 0.0]) + q_off
    tau = -0.2
    qf = jnp.array(
        [
            -p.planariser_friction_n * jnp.tanh(v[0] / models.FRICTION_SPEED_M_PER_S),
            p.efficiency * tau / p.screw_ratio_m_per_rad,
        ]
    )
    ref = euler_lagrange(
        lambda q_, v_: models.ch3_flight_kinetic_j(q_, v_, p),
        lambda q_: models.ch3_flight_potential_j(q_, p),
        q,
        v,
        qf,
    )
    np.testing.assert_allclose(models.ch3_flight_accel(q, v, tau, p), ref, rtol=DERIVATION_RTOL, atol=1e-9)


@pytest.mark.parametrize("case", ["stance", "stop", "bump", "flight"])
def test_ch4_is_euler_lagrange(case):
    par = ch4()
    # (z, p, y): in stance the foot is 2 mm into the ground and the spring 3 cm in; "stop": the leg 1 mm
    # past rest in flight; "bump": 1 mm beyond the travel.
    d_target = {"stance": 0.03, "stop": -0.001, "bump": float(par.spring_travel_m) + 0.001, "flight": 0.01}[
        case
    ]
    y = -0.002 if case in ("stance", "bump") else 0.05
    p_leg = 0.012
    z = float(par.leg_length_m) + y + p_leg - d_target
    q = jnp.array([z, p_leg, y])
    v = jnp.array([0.3, -0.2, 0.1])
    f_act = 57.0
    forces = models.ch4_forces(q, v, f_act, par)
    grad_d = jax.grad(lambda q_: models.ch4_compression_m(q_, par))(q)
    # Non-conservative part only: the damper and the stop's damping act on d, the ground's on y; the
    # elastic parts are potentials (spring in V, the stop and ground stiffness as their own potentials).
    d = models.ch4_compression_m(q, par)

    def potential(q_):
        dd = models.ch4_compression_m(q_, par)
        stop_pe = (
            0.5
            * par.stop_k_n_per_m
            * (jnp.minimum(dd, 0.0) ** 2 + jnp.maximum(dd - par.spring_travel_m, 0.0) ** 2)
        )
        ground_pe = 0.5 * par.ground_k_n_per_m * jnp.minimum(q_[2], 0.0) ** 2
        return models.ch4_potential_j(q_, par) + stop_pe + ground_pe

    ddot = grad_d @ v
    stop_damp = forces.stop_n - par.stop_k_n_per_m * (
        -jnp.minimum(d, 0.0) - jnp.maximum(d - par.spring_travel_m, 0.0)
    )
    ground_damp = forces.ground_n - par.ground_k_n_per_m * (-jnp.minimum(q[2], 0.0))
    qf = (forces.damping_n + stop_damp) * grad_d + jnp.array([0.0, f_act, ground_damp])
    assert float(ddot) != 0.0
    ref = euler_lagrange(lambda q_, v_: models.ch4_kinetic_j(q_, v_, par), potential, q, v, qf)
    np.testing.assert_allclose(models.ch4_accel(q, v, f_act, par), ref, rtol=DERIVATION_RTOL, atol=1e-8)


def test_ch7_is_euler_lagrange():
    p = models.Ch7Params(5.0, 3500.0, 20.0, 15.0)
    x, v, u, udot = -0.02, 0.4, 0.004, 0.04

    def kin(q_, v_):
        return 0.5 * p.mass_kg * v_[0] ** 2

    qf = jnp.array([p.damping_n_s_per_m * (udot - v) + p.force_n])
    ref = euler_lagrange(
        kin, lambda q_: models.ch7_potential_j(q_[0], u, p), jnp.array([x]), jnp.array([v]), qf
    )
    np.testing.assert_allclose(models.ch7_accel(x, v, u, udot, p), ref[0], rtol=DERIVATION_RTOL)


def test_ch3_stance_conserves_energy_and_is_time_reversible():
    p = ch3(damping_n_s_per_m=0.0, planariser_friction_n=0.0, leg_friction_n=0.0)
    y0 = (jnp.array([0.30, 0.004]), jnp.array([-0.8, 0.3]))

    def f(_, y):
        q, v = y
        return (v, models.ch3_stance_accel(q, v, 0.0, p))

    def energy(q, v):
        return models.ch3_stance_kinetic_j(q, v, p) + models.ch3_stance_potential_j(q, p)

    n, dt = 4000, 2.5e-5  # 0.1 s, a few oscillations of the stiff (slide + rotor) mode
    qs, vs = rk4_trajectory(f, y0, dt, n)
    e = jax.vmap(energy)(qs, vs)
    # RK4 at 25 us on modes up to ~60 rad/s: energy error ~ (w dt)^4 per unit time, far below 1e-9 J.
    assert float(jnp.max(jnp.abs(e - energy(*y0)))) < 1e-9
    back_q, back_v = rk4_trajectory(f, (qs[-1], -vs[-1]), dt, n)
    np.testing.assert_allclose(back_q[-1], y0[0], atol=1e-10)
    np.testing.assert_allclose(-back_v[-1], y0[1], atol=1e-9)


def test_ch4_conserves_energy_without_losses():
    par = ch4(damping_n_s_per_m=0.0, stop_damping_n_s_per_m=0.0, ground_damping_n_s_per_m=0.0)

    def energy(q, v):
        d = models.ch4_compression_m(q, par)
        stop = (
            0.5
            * par.stop_k_n_per_m
            * (jnp.minimum(d, 0.0) ** 2 + jnp.maximum(d - par.spring_travel_m, 0.0) ** 2)
        )
        ground = 0.5 * par.ground_k_n_per_m * jnp.minimum(q[2], 0.0) ** 2
        return models.ch4_kinetic_j(q, v, par) + models.ch4_potential_j(q, par) + stop + ground

    def f(_, y):
        q, v = y
        return (v, models.ch4_accel(q, v, 0.0, par))

    q0 = jnp.array([par.leg_length_m + 0.03, 0.0, 0.03])  # a free drop: flight, touchdown, stance, p free
    y0 = (q0, jnp.zeros(3))
    qs, vs = rk4_trajectory(f, y0, 1e-5, 30000)  # 0.3 s
    e = jax.vmap(energy)(qs, vs)
    # The one-sided ground and stop switch inside RK4 steps (second-order kinks); 10 us steps on a
    # 400 rad/s ground mode keep the drift below 1e-5 of the 5 J drop energy.
    assert float(jnp.max(jnp.abs(e - e[0]))) < 5e-5
    assert float(jnp.min(qs[:, 2])) < 0.0  # it did land


def test_stance_is_symmetric_and_matches_the_gravity_formula():
    m, k, drop = 10.75, 3500.0, 0.05
    hops = pumping.simulate_hops(m, 1e-9, k, drop, 2, "momentum")
    v = math.sqrt(2 * G * drop)
    w = math.sqrt(k / m)
    # Undamped stance is symmetric in time: it lifts off at the touchdown speed, after the time the
    # closed form gives; events are located to ~1e-12 s, so 1e-9 s / 1e-9 m/s.
    np.testing.assert_allclose(hops.liftoff_speed_m_per_s[0], hops.touchdown_speed_m_per_s[0], rtol=1e-9)
    np.testing.assert_allclose(hops.stance_s[0], (math.pi + 2 * math.atan(G / (w * v))) / w, atol=1e-9)
    np.testing.assert_allclose(hops.apex_m[0], drop, rtol=1e-9)  # massless foot: the same apex (7.1)


@pytest.mark.parametrize("rule, power", [("momentum", 2), ("energy", 1)])
def test_recursion_7_14_against_simulation(rule, power):
    m, foot, l0 = 10.75, 0.3, 0.35
    hops = pumping.simulate_hops(m, foot, 3500.0, 0.05, 4, rule)
    apex = np.asarray(hops.apex_m)
    mu = m / (m + foot)
    # Independent of the simulation: the closed form of each rule; RK4 with located events to 1e-9.
    np.testing.assert_allclose(apex[1:] / apex[:-1], mu**power, rtol=1e-9)
    rec = pumping.recursion_7_14 if rule == "energy" else pumping.recursion_momentum
    np.testing.assert_allclose(apex[1] + l0, rec(apex[0] + l0, m, foot, l0), rtol=1e-9)
    # The touchdown loss is the foot's kinetic energy (3.22), every hop.
    np.testing.assert_allclose(hops.impact_loss_j, 0.5 * foot * np.asarray(hops.touchdown_speed_m_per_s) ** 2)


def test_liftoff_conserves_momentum_and_reduces_to_mu():
    p = ch3()
    v = jnp.array([1.1, 0.2])
    after, lost = models.ch3_liftoff(v, p)
    a = models.ch3_alpha_kg(p)
    # Linear momentum (z and foot rows of M3 q') is conserved; the foot leaves with the slide.

    def mom(zd, pd, yd):
        return (p.body_mass_kg + p.slide_mass_kg) * zd - p.slide_mass_kg * pd + p.foot_mass_kg * yd

    np.testing.assert_allclose(mom(after[0], after[1], after[0] - after[1]), mom(v[0], v[1], 0.0), rtol=1e-12)
    assert float(lost) > 0.0 and a > p.slide_mass_kg
    locked, _ = models.ch3_liftoff(jnp.array([1.0, 0.0]), ch3(rotor_inertia_kg_m2=1e6))
    mu = (p.body_mass_kg + p.slide_mass_kg) / models.ch3_total_mass_kg(p)
    np.testing.assert_allclose(locked[0], mu, rtol=1e-9)  # (3.40)-(3.41)


def test_chapter7_cases_energy_books():
    cases = {
        "spring": models.Ch7Params(5.1, 3500.0),
        "damper": models.Ch7Params(5.1, 3500.0, 20.0),
        "force": models.Ch7Params(5.1, 3500.0, 20.0, 40.0),
        "ramp": models.Ch7Params(5.1, 3500.0, 0.0, 0.0, 0.047, 0.0057),
    }
    apex = {}
    for name, p in cases.items():
        run = ch7.simulate(p, 0.05, 0.8, 1e-5)
        gain = run.actuator_work_j + run.force_work_j - run.damper_loss_j
        # The books are integrated with the state: E(t) - E(0) equals them to RK4 error (1e-7 J of 2.5 J).
        assert float(jnp.max(jnp.abs(run.energy_j - run.energy_j[0] - gain))) < 1e-6, name
        a = np.asarray(ch7.apexes_m(run))
        apex[name] = a[np.isfinite(a)]
    np.testing.assert_allclose(apex["spring"][:2], 0.05, rtol=1e-6)  # 7.1: the same height every hop
    assert apex["damper"][0] < 0.05 and apex["force"][0] > apex["damper"][0]  # 7.2 decays, 7.3 pumps
    assert apex["ramp"][0] > 0.05  # 7.5: the ramp raises the hop
    settle = ch7.simulate(models.Ch7Params(5.1, 3500.0, 60.0), 0.01, 4.0, 1e-4)
    np.testing.assert_allclose(
        settle.x_m[-1], ch7.static_deflection_m(models.Ch7Params(5.1, 3500.0)), rtol=1e-4
    )


def test_transfer_function_7_8():
    h = transfer.SecondOrder()
    poles = np.sort(np.real(np.asarray(transfer.poles_rad_per_s(h))))
    np.testing.assert_allclose(poles, np.sort(np.roots([50.0, 500.0, 1000.0]).real), rtol=1e-12)
    np.testing.assert_allclose(poles, [-7.24, -2.76], atol=5e-3)  # the printed values, to their 3 digits
    np.testing.assert_allclose(transfer.damping_ratio(h), 1.118, atol=5e-4)  # overdamped
    b = transfer.bode(h, jnp.array([1e-4, 1e3, 1e4]))
    np.testing.assert_allclose(b.magnitude_db[0], -60.0, atol=1e-6)
    np.testing.assert_allclose(b.magnitude_db[1] - b.magnitude_db[2], 40.0, atol=0.01)  # -40 dB/decade
    # Against simulation: the steady sinusoidal response of M x'' + c x' + k x = sin(w t), RK4.
    for w in (1.0, 4.47, 20.0):

        def f(t, y, w=w):
            return jnp.stack([y[1], (jnp.sin(w * t) - 500.0 * y[1] - 1000.0 * y[0]) / 50.0])

        dt = 5e-4
        ys = rk4_trajectory(f, jnp.zeros(2), dt, 30000)  # 15 s: transients down to e^{-41}
        tail = np.asarray(ys[-int(2 * math.pi / w / dt) - 1 :, 0])
        amp_db = 20 * math.log10(0.5 * (tail.max() - tail.min()))
        # 0.01 dB: the peak sampled every 0.5 ms is within (w dt)^2 / 8 of the true one.
        np.testing.assert_allclose(amp_db, transfer.bode(h, jnp.array([w])).magnitude_db[0], atol=0.01)


@pytest.fixture(scope="module")
def stance_problem():
    d = Design()
    m = min_energy.stance_model(d, 0.05, 0.06)
    return m, min_energy.min_energy_input(m)


def test_gramian_against_quadrature(stance_problem):
    m, _ = stance_problem
    n = 4001
    s = jnp.linspace(0.0, m.duration_s, n)
    e = jax.vmap(lambda t: jax.scipy.linalg.expm(m.a * t) @ m.b)(s)
    integrand = e[:, :, None] * e[:, None, :]
    wts = jnp.ones(n).at[1:-1:2].set(4.0).at[2:-1:2].set(2.0) * (s[1] - s[0]) / 3.0  # Simpson
    w_quad = jnp.einsum("i,ijk->jk", wts, integrand)
    w = min_energy.gramian(m.a, m.b, m.duration_s)
    # Compared on the correlation scale W_ij / sqrt(W_ii W_jj) (entries span five decades and the small
    # off-diagonal ones are differences of large parts): Simpson with 4000 intervals on modes up to
    # ~400 rad/s, (w h)^4 / 180 ~ 1e-9 of the integrand's scale, so 1e-7.
    scale = jnp.sqrt(jnp.outer(jnp.diag(w_quad), jnp.diag(w_quad)))
    np.testing.assert_allclose(w / scale, w_quad / scale, atol=1e-7)


def test_min_energy_input_reaches_the_lift_off_state(stance_problem):
    m, sol = stance_problem

    def f(t, x):
        u = m.b @ (jax.scipy.linalg.expm(m.a.T * (m.duration_s - t)) @ sol.nu)
        return m.a @ x + m.b * u + m.c

    n = 8000
    xs = rk4_trajectory(f, m.x0, float(m.duration_s) / n, n)
    # RK4 with 8000 steps on a 400 rad/s mode: (w h)^4 ~ 1e-8 relative; the target has |x| ~ 1.
    np.testing.assert_allclose(xs[-1], m.x_target, atol=1e-8)
    # Its cost by quadrature of the simulated input equals the closed form 1/2 e^T W^-1 e.
    ts = jnp.linspace(0.0, m.duration_s, n + 1)
    u = min_energy.input_at(m, sol, ts)
    np.testing.assert_allclose(0.5 * jnp.trapezoid(u**2, ts), sol.cost_m2_s, rtol=1e-6)


def test_no_generic_optimiser_finds_a_cheaper_input(stance_problem):
    so = pytest.importorskip("scipy.optimize")
    m, sol = stance_problem
    j_star = float(sol.cost_m2_s)
    for n_seg, seed in ((30, 0), (60, 1)):
        gam, x_free, seg = min_energy.discretised(m, n_seg)
        gam, e, h = np.asarray(gam), np.asarray(m.x_target - x_free), float(seg)
        res = so.minimize(
            lambda u, h=h: 0.5 * h * u @ u,
            np.random.default_rng(seed).normal(0, 0.05, n_seg),
            jac=lambda u, h=h: h * u,
            method="SLSQP",
            options=dict(maxiter=1000, ftol=1e-16),
            constraints=[dict(type="eq", fun=lambda u, g=gam, e=e: g @ u - e, jac=lambda u, g=gam: g)],
        )
        assert res.success
        np.testing.assert_allclose(gam @ res.x, e, atol=1e-9)  # it reaches the lift-off state
        # Held inputs are a subset of all inputs: none can cost less than J* (1e-9: rounding only).
        assert res.fun >= j_star * (1 - 1e-9)
    # And J* is attained in the limit: 400 held segments cost within 0.5 % (the gap shrinks as 1/n^2).
    gam, x_free, seg = min_energy.discretised(m, 400)
    u = np.linalg.lstsq(np.asarray(gam), np.asarray(m.x_target - x_free), rcond=None)[0]
    assert j_star <= 0.5 * float(seg) * u @ u <= 1.005 * j_star


def test_engine_grad_and_vmap():
    d = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), Design())
    q0, v0 = th_engine.initial_state(d)

    def height_after(k):
        dd = d.replace(spring_k_n_per_m=k)

        def body(c, _):
            q, v = c
            q1, v1, _ = th_engine.step(q, v, 0.0, dd, 2.5e-4)
            return (q1, v1), None

        # Falling at 1 m/s from 5 cm: lands at 0.05 s and is 0.05 s into the stance at the end.
        (q, _), _ = jax.lax.scan(body, (q0, v0 - jnp.array([1.0, 0.0, 1.0])), None, length=400)
        return q[0]

    g = jax.grad(height_after)(3500.0)
    fd = (height_after(3500.5) - height_after(3499.5)) / 1.0
    assert np.isfinite(float(g))
    np.testing.assert_allclose(g, fd, rtol=1e-4)  # central difference is O(h^2) ~ 1e-8 relative
    batched = jax.vmap(height_after)(jnp.array([3000.0, 3500.0]))
    np.testing.assert_allclose(batched[1], height_after(3500.0), rtol=1e-12)


def test_thesis_engine_rejects_3d():
    with pytest.raises(ValueError, match="mode"):
        th_engine.simulate(
            Design.stack([Design()]), Controller(kind="none"), EngineOptions(mode="3d", duration_s=0.1)
        )


# ---- thesis engine vs MJX on random designs ------------------------------------------------------------


def thesis_designs(n: int, seed: int, **fixed) -> Design:
    return random_designs(n, seed, THESIS_ENGINE, spring_travel_m=0.15, **fixed)


OPTS = EngineOptions(mode="vertical", duration_s=0.9, timestep_s=0.00025)


@pytest.fixture(scope="module")
def passive_stiff():
    """Stiff ground (K_G = 5e5 N/m), no damping: the two contact models should then agree."""
    from mjx_model.engine import simulate

    d = thesis_designs(3, 11, ground_k_n_per_m=5e5, leg_damping_n_s_per_m=0.0)
    c = Controller(kind="none")
    return d, simulate(d, c, OPTS), th_engine.simulate(d, c, OPTS)


@pytest.fixture(scope="module")
def ramp_default():
    """The default (softer) ground and the ramp controller."""
    from mjx_model.engine import simulate

    d = thesis_designs(3, 12)
    c = Controller(kind="ramp")
    return d, simulate(d, c, OPTS), th_engine.simulate(d, c, OPTS)


def test_engines_agree_on_stance_and_apex_decay_on_stiff_ground(passive_stiff):
    d, mj, th = passive_stiff
    for r in (mj, th):
        assert (r.metrics["status"] == 0).all()
    # Stance: 1 %: the foot, servo and ground compliance are modelled alike; what is left is MJX's
    # soft-constraint contact against the thesis's penalty spring (measured 0.3-0.4 %).
    np.testing.assert_allclose(th.hops["stance_s"][:, 0], mj.hops["stance_s"][:, 0], rtol=0.01)
    # Both match the gravity-corrected spring-mass stance to 2 % (foot mass and series compliance).
    np.testing.assert_allclose(mj.hops["stance_s"][:, 0], params.stance_time_gravity_s(d), rtol=0.02)

    # Apex decay per hop: the engines agree to 0.01 (measured 0.001-0.003: their dampers take energy
    # alike). Both sit near the plastic lift-off mu^2 and far from (7.14)'s mu: 0.02 below mu^2
    # (measured 0.005-0.016, growing with the foot's mass: the servo, stop and ground dampers take
    # 0.5-1.6 % of the hop beyond the plastic pick-up), and always nearer mu^2 than mu.
    def ratio(r):
        return r.hops["apex_m"][:, 1] / r.hops["apex_m"][:, 0]

    np.testing.assert_allclose(ratio(th), ratio(mj), atol=0.01)
    mu = params.sprung_mass_kg(d) / params.total_mass_kg(d)
    np.testing.assert_allclose(ratio(th), mu**2, atol=0.02)
    assert np.all(np.abs(ratio(th) - mu) > np.abs(ratio(th) - mu**2))
    assert np.nanmax(th.metrics["energy_residual_ratio"]) < 0.01  # energy books close to 1 %


def test_engines_agree_on_actuator_work(ramp_default):
    _, mj, th = ramp_default
    # 2 %: both run MJX's servo law on the same command (measured 0.5-0.8 %); the rest comes from the
    # contact models' stance difference (test_stance_difference_is_the_ground_compliance).
    np.testing.assert_allclose(th.hops["work_j"][:, 0], mj.hops["work_j"][:, 0], rtol=0.02)
    # 3 %: the stroke is the ramp speed times the time on the ground, which differs as the stance does.
    np.testing.assert_allclose(th.hops["stroke_m"][:, 0], mj.hops["stroke_m"][:, 0], rtol=0.03)


def test_stance_difference_is_the_ground_compliance():
    """On the default ground (K_G = 1e5 N/m) the stance is longer than the rigid-ground formula: K_G is a
    spring in series with K_L, and the thesis engine follows the formula with k K_G / (k + K_G).

    MJX's soft contact (impedance 0.01, solref from K_G, B_G) gives stances between the two formulas,
    1-2 % shorter than the thesis engine's: its constraint is not exactly a one-sided spring-damper
    (with B_G = 0 the two differ by 6 %, so the gap sits in how the contact damping acts).
    """
    from mjx_model.engine import simulate

    d = thesis_designs(3, 13)
    c = Controller(kind="none")
    mj, th = simulate(d, c, OPTS), th_engine.simulate(d, c, OPTS)
    k_series = d.spring_k_n_per_m * d.ground_k_n_per_m / (d.spring_k_n_per_m + d.ground_k_n_per_m)
    rigid = params.stance_time_gravity_s(d)
    series = params.stance_time_gravity_s(d.replace(spring_k_n_per_m=k_series))
    assert np.all(series / rigid - 1 > 0.015)  # the compliance effect is larger than the tolerances below
    # 0.7 %: the foot's own ground bounce and the 0.25 ms step are left (measured 0.2-0.3 %).
    np.testing.assert_allclose(th.hops["stance_s"][:, 0], series, rtol=0.007)
    # 2.5 %: the contact models' difference above (measured 1.1-1.9 %).
    np.testing.assert_allclose(mj.hops["stance_s"][:, 0], th.hops["stance_s"][:, 0], rtol=0.025)
    assert np.all(mj.hops["stance_s"][:, 0] > rigid)

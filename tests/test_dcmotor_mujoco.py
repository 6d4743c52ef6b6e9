"""An independent check of hopsweep's DC-motor law (mjx_model/motor.py) against MuJoCo's own `dcmotor`
actuator (C, native MuJoCo 4; no MJX), on one CARE33H screw: a slide joint carrying a 1 kg nut, the screw
the actuator's gear.

MuJoCo's stateless dcmotor (no inductance) computes, at the actuator (the motor shaft, gear 2 pi / lead):
torque = (K / R) (V - K omega), clipped to +-K I_max by `saturation` (an explicit clamp: a clipped step
gets no implicit back-EMF damping), and implicitfast steps the -K^2 / R gear^2 damping of an unclipped one.
It has no transmission efficiency. So the design maps onto it two ways:
- `dcmotor`: the physical motor (K, R, V, I_max, rotor J) on a lossless screw; it equals hopsweep's law at
  eta = 1, and for the catalogue's eta it is a screw 1/eta times as strong.
- `dcmotor_folded`: eta folded into the winding (R / eta, I_max eta): the same force law F = G u - B v as
  hopsweep's, so the same motion, with MuJoCo's current eta times hopsweep's (the screw's loss is not a
  current in MuJoCo, so its battery and copper energy are eta times hopsweep's too).

Last, hopsweep's own tripod MJCF with a dcmotor on each screw's tendon moves as its affine actuators do.

`python tests/test_dcmotor_mujoco.py` prints the table of docs/model/dc-motor.md ("Checked against MuJoCo's
dcmotor").
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple

import mujoco
import numpy as np
import pytest

from mjx_model import mjcf, motor, params
from mjx_model.params import Design

DT_S = 0.0005
"""hopsweep's default step."""
FINE_DT_S = 1e-5
"""A step at which MuJoCo's clipped (explicit) current limit is stable on this screw: a clipped step moves
the speed by F_lim dt / m (1867 N on 2.58 kg: 0.72 m/s per ms), which must land inside the unclipped band
of 2 I_max R / (K gear) = 26 mm/s; at 0.5 ms it jumps 0.36 m/s and the current flips between +-I_max
(measured: flips at 0.1 ms, settles at 0.05 ms and below)."""
NUT_KG = 1.0
LINE_S = 0.05
"""Steady state: the mechanical time constant (m + J gear^2) / B is 42 us (eta folded) or 18 us (eta = 1)
with the 1 kg nut, so the implicit step settles to round-off in a few of its 100 steps."""
PUSH_S = 0.15
PUSH_K_N_PER_M = 1e5
"""A spring the screw compresses from rest at full voltage: 6 mm and 600 N in 0.15 s, short of the
800 N current limit, so the push runs along the line after its start."""
STALL_SHARES = (0.0, 0.25, 0.5, 0.75, 1.0, 1.2)
"""Loads as shares of the stall force G (no current limit): free, along the line, stalled, back-driven."""
LIMIT_SHARES = (0.0, 0.5, 0.98)
"""Loads as shares of the force at the current limit, the motor as sold (800 N for a CARE33H)."""
EXACT_RTOL = 1e-9
"""The same equations in float64 by two code paths (dcmotor's (K/R)(V - K omega) gear against the affine
G u - B v; the implicit step on both): measured 4e-16 (speeds, currents, energies, travel); 1e-9 leaves
room for other CPUs' round-off over 300 steps and still fails any difference in the law (a 1e-6 change of
the motor constant fails 11 of the 12 tests; at half the stall force the speed does not depend on K)."""
LIMIT_RTOL = 1e-3
"""hopsweep against MuJoCo at FINE_DT_S on the push with the current limit: energies as a share of the
push's battery energy, and the travel. They differ only in the start's current-limited kick (0.1 ms),
which hopsweep's bound (set from the step's start speed, then stepped implicitly) slows by M / (M + B dt)
= 0.81 here: measured 2-3e-4 (battery, copper, work, travel); 1e-3 is 3x the largest."""


def as_sold() -> Design:
    """The thesis's CARE33H: figure 6.5's motor through its 5 mm screw at eta = 0.43."""
    return Design.from_catalogue("CARE33H")


def lossless(d: Design) -> Design:
    """The same motor and drive on a lossless screw (the push load raised to the force at the current limit,
    so the drive's 3.5 A stays the limit)."""
    return d.replace(
        screw_efficiency=1.0,
        push_load_n=2.0 * math.pi * d.motor_torque_constant_n_m_per_a * d.motor_current_limit_a / d.lead_m,
    )


def unlimited(d: Design) -> Design:
    """The law without a current limit (both models), for the whole line up to stall and beyond."""
    return d.replace(motor_current_limit_a=1e6, push_load_n=1e9)


def dcmotor_attributes(d: Design, fold_efficiency: bool) -> dict[str, float]:
    """The design's motor as `<dcmotor>` attributes on the screw's slide joint (gear: rad per m of travel)."""
    eta = d.screw_efficiency if fold_efficiency else 1.0
    return {
        "gear": 2.0 * math.pi / d.lead_m,
        "motorconst": d.motor_torque_constant_n_m_per_a,
        "resistance": d.motor_resistance_ohm / eta,
        "current_limit": float(motor.current_limit_a(d, np)) * eta,
        "armature": d.motor_rotor_inertia_kg_m2,
    }


def model_xml(d: Design, model: str, dt: float, spring_k: float, limited: bool) -> str:
    """One slide joint (the nut, NUT_KG), a spring of spring_k on it, driven by `model`'s actuator."""
    if model == "hopsweep":  # mjcf.dc_motor_actuators' law on the joint, the rotor as its armature
        gain, damping = (float(x) for x in mjcf.dc_motor_gains(d))
        act = (
            f'<general joint="screw" gaintype="fixed" gainprm="{gain:.17g}" biastype="affine" '
            f'biasprm="0 0 {-damping:.17g}" ctrllimited="true" ctrlrange="-1 1"/>'
        )
        armature = float(params.reflected_inertia_kg(d))
    else:
        a = dcmotor_attributes(d, model == "dcmotor_folded")
        sat = f'saturation="0 {a["current_limit"]:.17g} 0"' if limited else ""
        act = (
            f'<dcmotor joint="screw" gear="{a["gear"]:.17g}" motorconst="{a["motorconst"]:.17g}" '
            f'resistance="{a["resistance"]:.17g}" armature="{a["armature"]:.17g}" {sat} '
            f'ctrllimited="true" ctrlrange="{-d.supply_voltage_v:.17g} {d.supply_voltage_v:.17g}"/>'
        )
        armature = 0.0
    return (
        f'<mujoco><option timestep="{dt}" integrator="implicitfast" gravity="0 0 0"/><worldbody>'
        f'<body name="nut"><joint name="screw" type="slide" axis="0 0 1" stiffness="{spring_k}" '
        f'armature="{armature:.17g}"/><geom type="box" size="0.01 0.01 0.01" mass="{NUT_KG}" contype="0" '
        f'conaffinity="0"/></body></worldbody><actuator>{act}</actuator></mujoco>'
    )


class Run(NamedTuple):
    """One run at full voltage: per step the end state and the current the step applied; energies over it."""

    x_m: np.ndarray
    v_m_per_s: np.ndarray
    current_a: np.ndarray  # MuJoCo's own current under `dcmotor_folded` (eta x hopsweep's)
    electrical_j: float
    copper_j: float
    transmission_j: float  # hopsweep's (1 - eta) K_t I omega; MuJoCo has none
    mechanical_j: float  # from the state alone: spring + kinetic energy + work against the load


def run(
    d: Design,
    model: str,
    *,
    dt: float = DT_S,
    duration_s: float = LINE_S,
    load_n: float = 0.0,
    spring_k: float = 0.0,
    limited: bool = True,
    v_start: float = 0.0,
) -> Run:
    """Full voltage on `model` ("hopsweep", "dcmotor", "dcmotor_folded") against a constant load_n (opposing
    extension) and a spring, from rest (or v_start) at x = 0, in native MuJoCo with implicitfast.

    hopsweep is driven as native.py drives it: motor.duty from the sensed length and speed (the command far
    ahead, so the duty sits on its bound: full voltage, or the current limit), motor.electrics at the step's
    end and mean speeds. MuJoCo's current is the torque its implicit step applied over K: the explicit
    actuator torque plus qDeriv times the speed change; a clipped step's terminal voltage is the one that
    drives the clipped current, R I + K omega (a drive that chops its supply; hopsweep's bound does the same).
    """
    m = mujoco.MjModel.from_xml_string(model_xml(d, model, dt, spring_k, limited))
    data = mujoco.MjData(m)
    data.qvel[0] = v_start
    data.qfrc_applied[0] = -load_n
    n = int(round(duration_s / dt))
    x, v, cur = np.zeros(n), np.zeros(n), np.zeros(n)
    e = np.zeros(3)  # electrical, copper, transmission
    volts, kt = d.supply_voltage_v, d.motor_torque_constant_n_m_per_a
    hop = model == "hopsweep"
    a = None if hop else dcmotor_attributes(d, model == "dcmotor_folded")
    sense = (0.0, v_start)
    for i in range(n):
        v0, x0 = float(data.qvel[0]), float(data.qpos[0])
        if hop:
            u = motor.duty(d, 1e3, sense[0], sense[1], dt, np)
            data.ctrl[0] = u
        else:
            data.ctrl[0] = volts
        mujoco.mj_step(m, data)
        v1 = float(data.qvel[0])
        if hop:
            el = motor.electrics(d, np.array([u]), np.array([v1]), np.array([0.5 * (v0 + v1)]), np)
            cur[i] = float(el.force_n[0] / motor.force_constant_n_per_a(d))
            e += dt * np.array([float(el.p_electrical_w), float(el.p_copper_w), float(el.p_transmission_w)])
            sense = (x0 + dt * v1, v1)
        else:
            applied = data.qfrc_actuator[0] + data.qDeriv[0] * (v1 - v0)
            cur[i] = applied / (a["gear"] * kt)
            clipped = a["current_limit"] if limited else math.inf
            clipped = abs(data.actuator_force[0]) >= kt * clipped * (1.0 - 1e-12)
            omega = a["gear"] * 0.5 * (v0 + v1)
            terminal = a["resistance"] * cur[i] + kt * omega if clipped else volts
            e += dt * np.array([terminal * cur[i], a["resistance"] * cur[i] ** 2, 0.0])
        x[i], v[i] = data.qpos[0], v1
    mass = float(params.reflected_inertia_kg(d)) + NUT_KG
    mech = 0.5 * spring_k * x[-1] ** 2 + 0.5 * mass * (v[-1] ** 2 - v_start**2) + load_n * x[-1]
    return Run(x, v, cur, *e, mech)


# ---- the tests ------------------------------------------------------------------------------------------


def test_dcmotor_compiles_to_the_design_motor():
    """The mapping as MuJoCo compiles it: gainprm = [R, K]; figure 6.5's operating point through `nominal`
    (voltage, stall torque K V / R, no-load speed) gives the same K and R; `saturation` sets forcerange to
    +-K I_max; the rotor J on the gear adds J gear^2, hopsweep's reflected inertia."""
    d = as_sold()
    a = dcmotor_attributes(d, fold_efficiency=False)
    m = mujoco.MjModel.from_xml_string(model_xml(d, "dcmotor", DT_S, 0.0, limited=True))
    kt, r = d.motor_torque_constant_n_m_per_a, d.motor_resistance_ohm
    np.testing.assert_allclose(m.actuator_gainprm[0, :2], [r, kt], rtol=1e-15)
    np.testing.assert_allclose(m.actuator_forcerange[0], [-kt * 3.5, kt * 3.5], rtol=1e-15)
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    full = np.zeros((1, 1))
    mujoco.mj_fullM(m, data, full)
    assert full[0, 0] == pytest.approx(NUT_KG + float(params.reflected_inertia_kg(d)), rel=1e-12)
    no_load_rad_s = a["gear"] * float(motor.no_load_speed_m_per_s(d))  # 45 mm/s at the screw
    nominal = f"{d.supply_voltage_v} {kt * d.supply_voltage_v / r:.17g} {no_load_rad_s:.17g}"
    xml = model_xml(d, "dcmotor", DT_S, 0.0, limited=False)
    xml = xml.replace(f'motorconst="{kt:.17g}" resistance="{r:.17g}"', f'nominal="{nominal}"')
    np.testing.assert_allclose(
        mujoco.MjModel.from_xml_string(xml).actuator_gainprm[0, :2], [r, kt], rtol=1e-12
    )


@pytest.mark.parametrize("share", STALL_SHARES)
def test_speed_load_line_to_stall(share):
    """Without a current limit, from rest against a constant load: the lossless screw's steady speed and
    current are the same on MuJoCo's dcmotor, on hopsweep's law and on v_0 (1 - F / G), free to stall and
    back-driven; with eta folded into R, the same speed at the catalogue's eta, and MuJoCo's current eta
    times hopsweep's."""
    for d, folded in ((unlimited(lossless(as_sold())), False), (unlimited(as_sold()), True)):
        load = share * float(motor.gain_n(d))
        hop = run(d, "hopsweep", load_n=load, limited=False)
        mj = run(d, "dcmotor_folded" if folded else "dcmotor", load_n=load, limited=False)
        v0 = float(motor.no_load_speed_m_per_s(d))
        line = float(motor.speed_at_load_m_per_s(d, load, np))
        stall_a = d.supply_voltage_v / d.motor_resistance_ohm
        assert hop.v_m_per_s[-1] == pytest.approx(line, abs=EXACT_RTOL * v0)
        assert mj.v_m_per_s[-1] == pytest.approx(line, abs=EXACT_RTOL * v0)
        eta = d.screw_efficiency if folded else 1.0
        assert hop.current_a[-1] == pytest.approx(share * stall_a, abs=EXACT_RTOL * stall_a)
        assert mj.current_a[-1] == pytest.approx(eta * share * stall_a, abs=EXACT_RTOL * stall_a)


@pytest.mark.parametrize("share", LIMIT_SHARES)
def test_speed_load_line_as_sold(share):
    """The motor as sold, with its 3.5 A limit, running free at 45 mm/s when the load comes on: the screw
    slows onto the line inside the limit on both models (lossless: MuJoCo's dcmotor = hopsweep at eta = 1;
    the catalogue's eta: MuJoCo's lossless screw runs at hopsweep's speed for eta times the load, and draws
    eta times its current, which is the screw efficiency the dcmotor has no place for)."""
    d = as_sold()
    load = share * float(motor.force_limit_n(d, np))
    v0 = float(motor.no_load_speed_m_per_s(d))
    hop = run(d, "hopsweep", load_n=load, v_start=v0)
    hop1 = run(lossless(d), "hopsweep", load_n=load, v_start=v0)
    mj = run(d, "dcmotor", load_n=load, v_start=v0)
    assert hop.v_m_per_s[-1] == pytest.approx(float(motor.speed_at_load_m_per_s(d, load, np)), abs=1e-9 * v0)
    assert mj.v_m_per_s[-1] == pytest.approx(hop1.v_m_per_s[-1], abs=EXACT_RTOL * v0)
    assert mj.current_a[-1] == pytest.approx(hop1.current_a[-1], abs=EXACT_RTOL * 3.5)
    eta = d.screw_efficiency
    aided = float(motor.speed_at_load_m_per_s(d, eta * load, np))
    assert mj.v_m_per_s[-1] == pytest.approx(aided, abs=EXACT_RTOL * v0)
    assert mj.current_a[-1] == pytest.approx(eta * hop.current_a[-1], abs=EXACT_RTOL * 3.5)
    assert np.abs(hop.current_a).max() <= 3.5 * (1 + 1e-12)


def test_spring_push_energy_without_limit():
    """A constant-voltage push against a spring from rest (no current limit), at hopsweep's step: battery,
    copper and mechanical energy, travel and peak current are MuJoCo's on the lossless screw; with eta
    folded, the same motion and MuJoCo's battery and copper energy eta times hopsweep's, whose books
    carry the rest as the transmission loss."""
    d1 = unlimited(lossless(as_sold()))
    hop, mj = (
        run(d1, k, duration_s=PUSH_S, spring_k=PUSH_K_N_PER_M, limited=False) for k in ("hopsweep", "dcmotor")
    )
    for key in ("electrical_j", "copper_j", "mechanical_j"):
        assert getattr(mj, key) == pytest.approx(getattr(hop, key), rel=EXACT_RTOL), key
    assert hop.transmission_j == 0.0
    np.testing.assert_allclose(mj.x_m, hop.x_m, rtol=EXACT_RTOL, atol=EXACT_RTOL * hop.x_m[-1])
    np.testing.assert_allclose(mj.current_a, hop.current_a, rtol=EXACT_RTOL, atol=EXACT_RTOL * 3.5)
    d = unlimited(as_sold())
    hop, mj = (
        run(d, k, duration_s=PUSH_S, spring_k=PUSH_K_N_PER_M, limited=False)
        for k in ("hopsweep", "dcmotor_folded")
    )
    eta = d.screw_efficiency
    assert mj.electrical_j == pytest.approx(eta * hop.electrical_j, rel=EXACT_RTOL)
    assert mj.copper_j == pytest.approx(eta * hop.copper_j, rel=EXACT_RTOL)
    assert mj.mechanical_j == pytest.approx(hop.mechanical_j, rel=EXACT_RTOL)
    np.testing.assert_allclose(mj.x_m, hop.x_m, rtol=EXACT_RTOL, atol=EXACT_RTOL * hop.x_m[-1])


def test_spring_push_with_current_limit():
    """The same push on the motor as sold (3.5 A limit; lossless screw), at a step that resolves the start's
    current-limited kick: hopsweep's energy and travel are MuJoCo's within LIMIT_RTOL. At hopsweep's own step
    MuJoCo's explicit clamp chatters (the current flips sign step after step), while hopsweep's first step
    draws I_max M / (M + B dt), not I_max: its bound is set from the step's start speed and the implicit
    back-EMF then takes the step's speed gain off the current (an inertia B dt = 72 kg added while the
    limit holds, against 2.6 kg)."""
    d1 = lossless(as_sold())
    fine = {
        k: run(d1, k, dt=FINE_DT_S, duration_s=PUSH_S, spring_k=PUSH_K_N_PER_M)
        for k in ("hopsweep", "dcmotor")
    }
    scale = fine["dcmotor"].electrical_j
    for key in ("electrical_j", "copper_j", "mechanical_j"):
        diff = getattr(fine["hopsweep"], key) - getattr(fine["dcmotor"], key)
        assert abs(diff) <= LIMIT_RTOL * scale, (key, diff)
    assert fine["hopsweep"].x_m[-1] == pytest.approx(fine["dcmotor"].x_m[-1], rel=LIMIT_RTOL)
    assert np.abs(fine["dcmotor"].current_a).max() == pytest.approx(3.5, rel=1e-12)
    coarse = {k: run(d1, k, duration_s=0.01, spring_k=PUSH_K_N_PER_M) for k in ("hopsweep", "dcmotor")}
    assert np.count_nonzero(np.diff(np.sign(coarse["dcmotor"].current_a)) != 0) >= 10
    mass = NUT_KG + float(params.reflected_inertia_kg(d1))
    b_dt = float(motor.back_emf_damping_n_s_per_m(d1)) * DT_S
    assert coarse["hopsweep"].current_a[0] == pytest.approx(3.5 * mass / (mass + b_dt), rel=1e-9)


TRIPOD_STEPS = 1000
"""0.5 s at DT_S: the drop, the touchdown and a stance and more of pumping, the three screws apart in 3D."""


def tripod_models(d: Design, mode: str) -> tuple[mujoco.MjModel, mujoco.MjModel]:
    """hopsweep's own MJCF (mjcf.build_xml, dc_motor), and the same with each screw's affine actuator
    replaced by a `<dcmotor>` on its tendon (eta folded into R; the rotor J as the actuator's armature, in
    place of the tendon's J gear^2)."""
    xml = mjcf.build_xml(d, mode, DT_S, "dc_motor")
    a = dcmotor_attributes(d, fold_efficiency=True)
    volts = d.supply_voltage_v

    def dcmotor(match: re.Match) -> str:
        i = match.group(1)
        return (
            f'<dcmotor name="actuator{i}" tendon="actuator{i}" gear="{a["gear"]:.17g}" '
            f'motorconst="{a["motorconst"]:.17g}" resistance="{a["resistance"]:.17g}" '
            f'armature="{a["armature"]:.17g}" ctrllimited="true" ctrlrange="{-volts:.17g} {volts:.17g}"/>'
        )

    swapped = re.sub(r'<general name="actuator(\d)" tendon="actuator\d"[^/]*/>', dcmotor, xml)
    swapped = re.sub(r'(<spatial name="actuator\d") armature="[^"]*"', r"\1", swapped)
    assert swapped.count("<dcmotor") == 3 and swapped.count("armature=") == 3
    return mujoco.MjModel.from_xml_string(xml), mujoco.MjModel.from_xml_string(swapped)


def drive_tripod(m: mujoco.MjModel, d: Design, dcmotor: bool) -> tuple[np.ndarray, np.ndarray]:
    """Drop the tripod and pump its three screws (each its own sine about 3 mm out) through motor.duty;
    per step the state and hopsweep's current: motor.electrics on the affine model, MuJoCo's torque over
    K eta on the dcmotor one (both at the step's end state)."""
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    home = data.ten_length.copy()
    phase = np.array([0.0, 2.1, 4.2])
    qpos, current = np.zeros((TRIPOD_STEPS, m.nq)), np.zeros((TRIPOD_STEPS, 3))
    for i in range(TRIPOD_STEPS):
        cmd = home + 0.003 + 0.004 * np.sin(2.0 * math.pi * 3.0 * data.time + phase)
        u = motor.duty(d, cmd, data.ten_length, data.ten_velocity, DT_S, np)
        data.ctrl[:] = d.supply_voltage_v * u if dcmotor else u
        mujoco.mj_step(m, data)
        mujoco.mj_forward(m, data)  # the end state's tendon speeds and (dcmotor) torque
        qpos[i] = data.qpos
        if dcmotor:
            current[i] = data.actuator_force / (d.motor_torque_constant_n_m_per_a * d.screw_efficiency)
        else:
            v = data.ten_velocity
            current[i] = motor.electrics(d, u, v, v, np).force_n / motor.force_constant_n_per_a(d)
    return qpos, current


@pytest.mark.parametrize("mode", ["vertical", "3d"])
def test_tripod_screws_are_dcmotors(mode):
    """In hopsweep's own tripod model, MuJoCo's dcmotor on each screw's tendon gives the inertia, the
    motion and the currents of hopsweep's affine actuator, under the same duty loop: the motor law is
    MuJoCo's on the real transmission (spatial tendons, contact, the three screws apart in 3D)."""
    d = as_sold()
    models = tripod_models(d, mode)
    inertia = []
    for m in models:
        data = mujoco.MjData(m)
        mujoco.mj_forward(m, data)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, data, full)
        inertia.append(full)
    np.testing.assert_allclose(inertia[1], inertia[0], rtol=1e-12, atol=1e-12)
    q_hop, i_hop = drive_tripod(models[0], d, dcmotor=False)
    q_mj, i_mj = drive_tripod(models[1], d, dcmotor=True)
    travel = np.ptp(q_hop, axis=0).max()
    assert travel > 0.05  # it dropped and moved
    np.testing.assert_allclose(q_mj, q_hop, rtol=0, atol=EXACT_RTOL * travel)
    assert np.abs(i_hop).max() > 0.5  # the screws worked
    np.testing.assert_allclose(i_mj, i_hop, rtol=0, atol=EXACT_RTOL * 3.5)


# ---- the table of docs/model/dc-motor.md --------------------------------------------------------------


def ramp_start_peak_a(d: Design, dt: float, load_n: float = 100.0, duration_s: float = 0.02) -> float:
    """hopsweep's peak current as a ramp command (at v_0, from rest) starts the nut against load_n: the
    position loop's gain, 0.25 / (v_0 dt), sets how fast the screw comes up to speed."""
    m = mujoco.MjModel.from_xml_string(model_xml(d, "hopsweep", dt, 0.0, limited=True))
    data = mujoco.MjData(m)
    data.qfrc_applied[0] = -load_n
    v0, sense, peak = float(motor.no_load_speed_m_per_s(d)), (0.0, 0.0), 0.0
    for _ in range(int(round(duration_s / dt))):
        u = motor.duty(d, v0 * data.time, sense[0], sense[1], dt, np)
        data.ctrl[0] = u
        x0 = float(data.qpos[0])
        mujoco.mj_step(m, data)
        v1 = float(data.qvel[0])
        el = motor.electrics(d, np.array([u]), np.array([v1]), np.array([v1]), np)
        peak = max(peak, float(el.force_n[0] / motor.force_constant_n_per_a(d)))
        sense = (x0 + dt * v1, v1)
    return peak


def _table() -> None:
    """Print the page's numbers: the speed-load line both ways, currents, and the pushes' energies."""
    d = as_sold()
    eta, v0 = d.screw_efficiency, float(motor.no_load_speed_m_per_s(d))
    print(
        "| load (N) | hopsweep, eta 0.43 (mm/s, A) | dcmotor lossless (mm/s, A) | hopsweep eta 1 (mm/s, A) |"
    )
    print("| --- | --- | --- | --- |")
    for load in (0.0, 200.0, 400.0, 600.0, 784.0, 1500.0, 1829.3):
        hop = run(d, "hopsweep", load_n=load, v_start=v0) if load <= 800 else None
        mj = run(d, "dcmotor", load_n=load, v_start=v0)
        hop1 = run(lossless(d), "hopsweep", load_n=load, v_start=v0)
        h = f"{hop.v_m_per_s[-1] * 1e3:.3f}, {hop.current_a[-1]:.3f}" if hop else "beyond the limit"
        print(
            f"| {load:.1f} | {h} | {mj.v_m_per_s[-1] * 1e3:.3f}, {mj.current_a[-1]:.3f} | "
            f"{hop1.v_m_per_s[-1] * 1e3:.3f}, {hop1.current_a[-1]:.3f} |"
        )
    print()
    print("| no limit: load / G | hopsweep, eta 0.43 (mm/s, A) | dcmotor R / eta (mm/s, A) | line (mm/s) |")
    print("| --- | --- | --- | --- |")
    free = unlimited(d)
    for share in STALL_SHARES:
        load = share * float(motor.gain_n(free))
        hop, mj = (run(free, k, load_n=load, limited=False) for k in ("hopsweep", "dcmotor_folded"))
        print(
            f"| {share:g} ({load:.1f} N) | {hop.v_m_per_s[-1] * 1e3:.3f}, {hop.current_a[-1]:.3f} | "
            f"{mj.v_m_per_s[-1] * 1e3:.3f}, {mj.current_a[-1]:.3f} | "
            f"{float(motor.speed_at_load_m_per_s(free, load, np)) * 1e3:.3f} |"
        )
    print()
    print(
        "| push, 0.15 s | step | travel (mm) | peak I (A) | battery (J) | copper (J) | transmission (J) "
        "| work (J) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    cases = [
        ("no limit, eta 1: hopsweep", unlimited(lossless(d)), "hopsweep", DT_S, False),
        ("no limit, eta 1: dcmotor", unlimited(lossless(d)), "dcmotor", DT_S, False),
        ("no limit, eta 0.43: hopsweep", unlimited(d), "hopsweep", DT_S, False),
        ("no limit, eta 0.43: dcmotor R/eta", unlimited(d), "dcmotor_folded", DT_S, False),
        ("3.5 A, eta 1: hopsweep", lossless(d), "hopsweep", FINE_DT_S, True),
        ("3.5 A, eta 1: dcmotor", lossless(d), "dcmotor", FINE_DT_S, True),
        ("3.5 A, eta 1: hopsweep", lossless(d), "hopsweep", DT_S, True),
        ("3.5 A, eta 1: dcmotor", lossless(d), "dcmotor", DT_S, True),
        ("3.5 A, eta 0.43: hopsweep", d, "hopsweep", FINE_DT_S, True),
        ("3.5 A, eta 0.43: hopsweep", d, "hopsweep", DT_S, True),
    ]
    for label, dd, model, dt, lim in cases:
        r = run(dd, model, dt=dt, duration_s=PUSH_S, spring_k=PUSH_K_N_PER_M, limited=lim)
        print(
            f"| {label} | {dt * 1e3:g} ms | {r.x_m[-1] * 1e3:.4f} | {np.abs(r.current_a).max():.3f} | "
            f"{r.electrical_j:.4f} | {r.copper_j:.4f} | {r.transmission_j:.4f} | {r.mechanical_j:.4f} |"
        )
    print()
    steps = (5e-4, 2.5e-4, 1.25e-4, 6.25e-5, 1e-5)
    peaks = " / ".join(f"{ramp_start_peak_a(d, dt):.2f}" for dt in steps)
    at = " / ".join(f"{dt * 1e3:g}" for dt in steps)
    print(f"ramp start against 100 N, peak current (A) at {at} ms: {peaks}")
    for mode in ("vertical", "3d"):
        models = tripod_models(d, mode)
        (q0, i0), (q1, i1) = drive_tripod(models[0], d, False), drive_tripod(models[1], d, True)
        print(
            f"tripod {mode}: dcmotor - hopsweep, max |q| {np.abs(q1 - q0).max():.1e} (travel "
            f"{np.ptp(q0, axis=0).max():.3f}), max |I| {np.abs(i1 - i0).max():.1e} A "
            f"(peak {np.abs(i0).max():.2f} A)"
        )
    print(
        f"\neta = {eta:.4f}, v_0 = {v0 * 1e3:.1f} mm/s, G = {float(motor.gain_n(d)):.1f} N, "
        f"mujoco {mujoco.__version__}"
    )


if __name__ == "__main__":
    _table()

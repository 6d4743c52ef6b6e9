"""MJCF of the chapter-6 tripod hopper: base ring, three actuators at 120 degrees, sprung leg with stops.

`Layout` holds every model number that depends on the design, computed by one function; the XML writer
and the batched-model builder (`mjx_model.variants`) both use it, so the two cannot drift apart.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mjx_model import motor, params
from mjx_model.params import Design

Mode = Literal["vertical", "3d"]
MODES: tuple[str, ...] = ("vertical", "3d")

FOOT_RADIUS_M = 0.02
"""Radius of the foot's contact sphere."""
BASE_THICKNESS_M = 0.02
SERVO_STIFFNESS_RATIO = 300.0
"""Actuator servo stiffness along the leg, as a multiple of the leg spring: a near-rigid ball screw."""
SERVO_MAX_RATE_DT = 0.3
"""Cap on the servo's natural frequency times the timestep: a light, fast screw (small reflected
inertia) would be stiffer than semi-implicit Euler resolves; the cap keeps it as stiff as the step allows."""
SERVO_DAMPING_RATIO = 0.3
"""Servo damping as a fraction of critical for the axial mode (leg, foot and reflected inertia): a lightly
damped screw drive; more damping would dissipate a visible share of each hop in the servo alone."""
IMPEDANCE = 0.01
"""Constant MuJoCo constraint impedance d (solimp d0 = dmax) for the ground contact and the stops.

With negative solref (-s, -b) a soft constraint obeys m r'' = (1 - d) F_applied - m s r - m b r' (m its
effective mass): a spring-damper of stiffness m s and damping m b carrying a share (1 - d) of the load,
the rest carried rigidly. tests/test_engine_physics.py measures both: static penetration 0.99 F/K and
ringing at sqrt(K/m).
d = 0.01 makes the ground and the stops the thesis's springs (K_G, B_G; K_L2, B_L2) carrying 99% of
the load; MuJoCo's usual d ~ 0.95 would carry it nearly rigidly whatever the stiffness."""
IMPRATIO_3D = 100.0
"""MuJoCo's `impratio` in 3D (elliptic friction cone): the friction rows' regulariser is the normal row's
over this. The impedance d = IMPEDANCE that makes the ground a true normal spring would otherwise apply
to the friction rows too (regulariser (1 - d) / d = 99 times the rows' inverse mass, so the friction
force is 1% of what stops the foot): the foot slid centimetres per stance. Over 100 the regulariser
equals the rows' inverse mass (eps = 0.99), and friction holds (< 0.1 mm per stance, tests/test_friction.py).
1000 grips no better and leaves MJX's two Newton iterations unconverged (1e-4 m off a converged solve
over 1.5 s; 100 converges to 1e-14)."""
FRICTION_RATE_DT = 2.0
"""Friction rows' velocity feedback times the timestep: a negative `solreffriction` (0, -IMPEDANCE x this
/ dt) is a reference acceleration -b v_slip with b = this / dt. With the regulariser eps = 0.99 (see
IMPRATIO_3D) one step removes b dt / (1 + eps) of the slip velocity: 2.0 cancels it in one step;
above 2 (1 + eps) the explicit feedback would overshoot and ring."""
ACTUATOR_END_MARGIN_M = 0.01
"""Travel from the actuators' home to their retracted end stop: a servo overpowered by a landing gives way
that far and no further (without the stop, the leg would be pushed up to the base plane)."""
ANGLES_RAD = tuple(2.0 * math.pi * i / params.N_ACTUATORS for i in range(params.N_ACTUATORS))


Number = float | np.ndarray
"""A Layout entry: a float for a scalar design, an (n,) array (or a float shared by all) for a batch."""


@dataclass(frozen=True)
class Layout:
    """Numbers of the MJCF derived from a design: floats for a scalar design, (n,) arrays for a batch."""

    base_mass_kg: Number
    base_inertia_kg_m2: tuple[Number, Number, Number]
    leg_inertia_kg_m2: tuple[Number, Number, Number]
    leg_com_z_m: Number
    foot_inertia_kg_m2: tuple[Number, Number, Number]
    foot_z_m: Number
    base_sites: tuple[tuple[Number, Number, Number], ...]
    leg_sites: tuple[tuple[Number, Number, Number], ...]
    home_length_m: Number
    servo_kp: Number
    servo_kv: Number
    force_n: Number
    armature_kg: Number
    ground_solref: tuple[Number, Number]
    stop_solref: tuple[Number, Number]
    end_stop_solref: tuple[Number, Number]
    friction_solref: tuple[Number, Number]  # the foot's friction rows (3D): no stiffness, damping 1 / dt
    base_height_m: Number
    base_quat: tuple[Number, Number, Number, Number]  # the 3D release tilt, about the world x axis


def servo_axial_stiffness_n_per_m(d: Design, timestep_s: float):
    """The three actuators' stiffness along the leg: SERVO_STIFFNESS_RATIO x the spring, capped so the
    axial mode (leg, foot and reflected inertia) rings at most at SERVO_MAX_RATE_DT / timestep."""
    xp = params._xp(d)
    cap = axial_mass_kg(d) * (SERVO_MAX_RATE_DT / timestep_s) ** 2
    return xp.minimum(SERVO_STIFFNESS_RATIO * d.spring_k_n_per_m, cap)


def axial_mass_kg(d: Design):
    """Mass moved by the actuators' axial travel: leg, foot and three reflected rotors along the leg."""
    rotors = params.N_ACTUATORS * params.reflected_inertia_kg(d) * params.actuator_cosine(d) ** 2
    return d.leg_mass_kg + d.foot_mass_kg + rotors


def servo_gains(d: Design, timestep_s: float):
    """Each actuator's position servo (kp N/m, kv N s/m, force limit N), numpy or jax alike.

    The axial stiffness (servo_axial_stiffness_n_per_m) and SERVO_DAMPING_RATIO of critical damping of
    the axial mode, shared by the N actuators in parallel along the leg: axial = N kp cos^2. MJX (through
    `layout`) and the thesis engine both take their servo from here.
    """
    xp = params._xp(d)
    k_axial = servo_axial_stiffness_n_per_m(d, timestep_s)
    c_axial = SERVO_DAMPING_RATIO * 2.0 * xp.sqrt(k_axial * axial_mass_kg(d))
    n_cos2 = params.N_ACTUATORS * params.actuator_cosine(d) ** 2
    return k_axial / n_cos2, c_axial / n_cos2, params.actuator_force_n(d)


def layout(d: Design, timestep_s: float) -> Layout:
    """Every design-dependent model number for a model stepped at timestep_s, of a scalar design (the XML
    writer) or a batch (mjx_model.variants writes a batch's numbers into one mujoco.batch.Batch)."""
    r_base, r_leg, depth = d.base_radius_m, d.leg_attach_radius_m, d.actuator_attach_depth_m
    n = params.N_ACTUATORS
    base_mass = d.body_mass_kg + n * d.actuator_mass_kg
    # Base: a disk of body mass plus the three actuators as point masses on the ring.
    ixx = d.body_mass_kg * r_base**2 / 4.0 + 1.5 * d.actuator_mass_kg * r_base**2 + 1e-6
    izz = d.body_mass_kg * r_base**2 / 2.0 + 3.0 * d.actuator_mass_kg * r_base**2 + 1e-6
    # Upper leg: a rod from the hip to the foot's top.
    rod = d.leg_rest_length_m - 2.0 * FOOT_RADIUS_M
    il = d.leg_mass_kg * rod**2 / 12.0 + 1e-6
    foot_i = 0.4 * d.foot_mass_kg * FOOT_RADIUS_M**2 + 1e-7
    armature = params.reflected_inertia_kg(d)
    axial_mass = axial_mass_kg(d)
    servo_kp, servo_kv, force_n = servo_gains(d, timestep_s)
    # Negative solref = (-s, -b): MuJoCo's aref = -(b/d) v - (s/d^2) d r makes the constraint a spring m s
    # and damper m b on the effective mass m (see IMPEDANCE); so s = K / m and b = B / m.
    sprung = params.sprung_mass_kg(d)
    reduced = d.foot_mass_kg * sprung / (d.foot_mass_kg + sprung)
    ground = (-d.ground_k_n_per_m / d.foot_mass_kg, -d.ground_damping_n_s_per_m / d.foot_mass_kg)
    stop = (-d.stop_k_n_per_m / reduced, -d.stop_damping_n_s_per_m / reduced)
    # The actuators' end stops: the same stiffness and damping, on the axial chain's effective mass.
    end_stop = (-d.stop_k_n_per_m / axial_mass, -d.stop_damping_n_s_per_m / axial_mass)
    tilt = np.radians(d.initial_tilt_deg)
    return Layout(
        base_mass_kg=base_mass,
        base_inertia_kg_m2=(ixx, ixx, izz),
        leg_inertia_kg_m2=(il, il, 1e-6),
        leg_com_z_m=-rod / 2.0,
        foot_inertia_kg_m2=(foot_i, foot_i, foot_i),
        foot_z_m=-(d.leg_rest_length_m - FOOT_RADIUS_M),
        base_sites=tuple((r_base * math.cos(a), r_base * math.sin(a), 0.0) for a in ANGLES_RAD),
        leg_sites=tuple((r_leg * math.cos(a), r_leg * math.sin(a), -depth) for a in ANGLES_RAD),
        home_length_m=np.hypot(r_base - r_leg, depth),
        servo_kp=servo_kp,
        servo_kv=servo_kv,
        force_n=force_n,
        armature_kg=armature,
        ground_solref=ground,
        stop_solref=stop,
        end_stop_solref=end_stop,
        friction_solref=(0.0, -IMPEDANCE * FRICTION_RATE_DT / timestep_s),
        base_height_m=d.drop_height_m + d.leg_rest_length_m * np.cos(tilt),
        base_quat=(np.cos(tilt / 2.0), np.sin(tilt / 2.0), 0.0, 0.0),
    )


def _actuators(reduced: bool) -> tuple[int, int]:
    """(actuators modelled, actuators each stands for): (3, 1), or (1, 3) in the reduced model."""
    return (1, params.N_ACTUATORS) if reduced else (params.N_ACTUATORS, 1)


def _v(xs) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.atleast_1d(xs))


def build_xml(
    d: Design,
    mode: Mode = "vertical",
    timestep_s: float = 0.0005,
    actuator_model: str = "ideal",
    reduced: bool = False,
) -> str:
    """MJCF text of one design; loads in `python -m mujoco.viewer --mjcf FILE`.

    `reduced` (vertical mode only): the three actuators as one tendon and actuator of three times their
    armature, gains and force range. Without hip joints the three act alike (the same length, Jacobian
    and force, by symmetry), so this is the same model with a third of the tendon and actuator work:
    the MJX engine's vertical model (`engine.REDUCED_VERTICAL`). The export and the native engine keep
    all three.
    """
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r} is not allowed: one of {', '.join(MODES)}")
    check_actuator_model(actuator_model, mode)
    if reduced and mode != "vertical":
        raise ValueError(f"reduced = True is not allowed in mode {mode!r}: only in 'vertical'")
    n_act, copies = _actuators(reduced)
    d = d.validated()
    lay = layout(d, timestep_s)
    condim = 1 if mode == "vertical" else 3
    solimp = f"{IMPEDANCE} {IMPEDANCE} 0.001 0.5 2"
    if mode == "vertical":
        cone, collide, pair = 'cone="pyramidal"', "", ""
    else:
        # 3D: the foot touches the ground through one explicit pair, whose friction rows get their own
        # solreffriction, and an elliptic cone, where impratio stiffens the friction rows alone.
        cone = f'cone="elliptic" impratio="{IMPRATIO_3D:.17g}"'
        collide = ' contype="0" conaffinity="0"'
        mu = f"{d.foot_friction:.17g}"
        pair = (
            f'\n    <pair name="foot_ground" geom1="ground" geom2="foot" condim="3" '
            f'friction="{mu} {mu} 0.005 0.0001 0.0001" solref="{_v(lay.ground_solref)}" '
            f'solreffriction="{_v(lay.friction_solref)}" solimp="{solimp}"/>'
        )
    if mode == "3d" and d.planariser_friction_n > 0:
        raise ValueError(
            f"planariser_friction_n = {d.planariser_friction_n!r} is not allowed in mode '3d': 0 (the 3D "
            "base is free; the planariser is the vertical mode's slide)"
        )
    if mode == "vertical":
        base_joint = (
            f'<joint name="base_z" type="slide" axis="0 0 1"{_frictionloss(d.planariser_friction_n)}/>'
        )
        hip = ""
        quat = "1 0 0 0"
    else:
        base_joint = '<freejoint name="base_free"/>'
        hip = (
            '<joint name="hip_x" type="hinge" axis="1 0 0"/>\n'
            '        <joint name="hip_y" type="hinge" axis="0 1 0"/>'
        )
        quat = _v(lay.base_quat)
    sites_base = "\n      ".join(
        f'<site name="base_site{i}" pos="{_v(p)}" size="0.008"/>'
        for i, p in enumerate(lay.base_sites[:n_act])
    )
    sites_leg = "\n          ".join(
        f'<site name="leg_site{i}" pos="{_v(p)}" size="0.006"/>' for i, p in enumerate(lay.leg_sites[:n_act])
    )
    tendons = "\n    ".join(
        f'<spatial name="actuator{i}" armature="{copies * lay.armature_kg:.17g}" width="0.006" '
        f'rgba="0.9 0.5 0.1 1"><site site="base_site{i}"/><site site="leg_site{i}"/></spatial>'
        for i in range(n_act)
    )
    force = copies * lay.force_n
    actuators = "\n    ".join(
        f'<position name="actuator{i}" tendon="actuator{i}" kp="{copies * lay.servo_kp:.17g}" '
        f'kv="{copies * lay.servo_kv:.17g}" forcelimited="true" forcerange="{-force:.17g} {force:.17g}" '
        f'ctrllimited="false"/>'
        for i in range(n_act)
    )
    integrator = "Euler"
    if actuator_model == "dc_motor":
        actuators, integrator = dc_motor_actuators(d, reduced), "implicitfast"
    rod_bottom = -(d.leg_rest_length_m - 2.0 * FOOT_RADIUS_M)
    return f"""<mujoco model="hopsweep-tripod-{mode}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep_s:.17g}" gravity="0 0 {-params.GRAVITY_M_PER_S2}" integrator="{integrator}"
          {cone} iterations="2" ls_iterations="1">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="1M"/>
  <visual><global offwidth="800" offheight="600"/></visual>
  <worldbody>
    <geom name="ground" type="plane" size="3 3 0.1" condim="{condim}" friction="1 0.005 0.0001"{collide}
          solref="{_v(lay.ground_solref)}" solimp="{solimp}" rgba="0.8 0.8 0.8 1"/>
    <body name="base" pos="0 0 {lay.base_height_m:.17g}" quat="{quat}">
      {base_joint}
      <inertial pos="0 0 0" mass="{lay.base_mass_kg:.17g}" diaginertia="{_v(lay.base_inertia_kg_m2)}"/>
      <geom name="base_ring" type="cylinder" size="{d.base_radius_m:.17g} {BASE_THICKNESS_M / 2}"
            contype="0" conaffinity="0" rgba="0.3 0.4 0.7 0.6"/>
      {sites_base}
      <body name="leg" pos="0 0 0">
        {hip}
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
        <body name="leg_upper" pos="0 0 0">
          <joint name="leg_axial" type="slide" axis="0 0 -1"
                 range="{-ACTUATOR_END_MARGIN_M} {d.actuator_max_stroke_m:.17g}"
                 solreflimit="{_v(lay.end_stop_solref)}" solimplimit="{solimp}"/>
          <inertial pos="0 0 {lay.leg_com_z_m:.17g}" mass="{d.leg_mass_kg + 1e-6:.17g}"
                    diaginertia="{_v(lay.leg_inertia_kg_m2)}"/>
          <geom name="leg_tube" type="capsule" fromto="0 0 0 0 0 {rod_bottom:.17g}" size="0.012"
                contype="0" conaffinity="0" rgba="0.6 0.6 0.6 1"/>
          {sites_leg}
          <body name="foot" pos="0 0 {lay.foot_z_m:.17g}">
            <joint name="spring" type="slide" axis="0 0 1" stiffness="{d.spring_k_n_per_m:.17g}"
                   springref="0" damping="{d.leg_damping_n_s_per_m:.17g}"{_frictionloss(d.leg_friction_n)}
                   range="0 {d.spring_travel_m:.17g}" solreflimit="{_v(lay.stop_solref)}"
                   solimplimit="{solimp}"/>
            <inertial pos="0 0 0" mass="{d.foot_mass_kg:.17g}" diaginertia="{_v(lay.foot_inertia_kg_m2)}"/>
            <geom name="foot" type="sphere" size="{FOOT_RADIUS_M}" condim="{condim}" rgba="0.2 0.2 0.2 1"
                  solref="{_v(lay.ground_solref)}" solimp="{solimp}"{collide}/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="base" body2="foot"/>{pair}
  </contact>
  <tendon>
    {tendons}
  </tendon>
  <actuator>
    {actuators}
  </actuator>
</mujoco>
"""


# ---- dry friction: MuJoCo frictionloss rows on the planariser and leg slides -------------


def _frictionloss(force_n: float) -> str:
    """The joint's frictionloss attribute, written only when there is friction: a row with zero friction
    is not free in MJX (its rows are fixed by the model's structure and would act as a velocity lock)."""
    return f' frictionloss="{force_n:.17g}"' if force_n > 0 else ""


def friction_keys(d: Design) -> np.ndarray:
    """(n, 2) per design: whether the planariser and the leg slide have friction rows (the structure)."""
    return np.stack(
        [np.atleast_1d(d.planariser_friction_n) > 0, np.atleast_1d(d.leg_friction_n) > 0], axis=-1
    )


def friction_key(d: Design) -> tuple[bool, bool]:
    """The one friction structure of a batch (mjx_model.timestep.plan splits a mixed batch)."""
    keys = friction_keys(d)
    if not (keys == keys[0]).all():
        raise ValueError("a batch mixes designs with and without dry friction: run it through timestep.plan")
    return bool(keys[0, 0]), bool(keys[0, 1])


def friction_template(key: tuple[bool, bool]) -> Design:
    """A design of the friction structure `key` (for the template models that fix the rows)."""
    return Design(planariser_friction_n=float(key[0]), leg_friction_n=float(key[1]))


# ---- the DC motor (mjx_model.motor) ----------------------------------------------------------------


def check_actuator_model(actuator_model: str, mode: str) -> None:
    """Raise ValueError naming `actuator_model` unless it is one of motor.ACTUATOR_MODELS (both modes)."""
    if actuator_model not in motor.ACTUATOR_MODELS:
        raise ValueError(
            f"actuator_model = {actuator_model!r} is not allowed: one of {', '.join(motor.ACTUATOR_MODELS)}"
        )


def dc_motor_gains(d: Design):
    """Each actuator's affine force law: gain G on the duty, velocity bias -B (numpy or jax alike)."""
    return motor.gain_n(d), motor.back_emf_damping_n_s_per_m(d)


def dc_motor_actuators(d: Design, reduced: bool = False) -> str:
    """The MJCF actuators of actuator_model dc_motor: force = G u - B v on each tendon, u the duty in -1..1
    (`reduced`: one actuator of three times G and B, build_xml's reduced model).

    No forcerange: the current limit bounds u each step (mjx_model.motor.duty). The model steps with
    implicitfast, which treats the back-EMF's -B v implicitly (it is far too stiff for explicit Euler)."""
    n_act, copies = _actuators(reduced)
    gain, damping = (copies * float(x) for x in dc_motor_gains(d))
    return "\n    ".join(
        f'<general name="actuator{i}" tendon="actuator{i}" gaintype="fixed" gainprm="{gain:.17g}" '
        f'biastype="affine" biasprm="0 0 {-damping:.17g}" ctrllimited="true" ctrlrange="-1 1"/>'
        for i in range(n_act)
    )


def timestep_ratio(d: Design, timestep_s: float):
    """The fastest rate of the model times the timestep: stiffest mode (ground on the foot, stop on the
    foot, actuator servo) or fastest damping rate (B / m of ground and stop).

    Semi-implicit Euler needs this well below 1; below 0.5 the itemised energy balance holds within a
    few per cent. Sweeps report it per design as `stiffest_mode_dt_ratio`.
    """
    xp = params._xp(d)
    sprung = params.sprung_mass_kg(d)
    reduced = d.foot_mass_kg * sprung / (d.foot_mass_kg + sprung)
    with np.errstate(over="ignore"):  # a stiffness near the float limit: its rate is inf, not a warning
        rates = (
            xp.sqrt(d.ground_k_n_per_m / d.foot_mass_kg),
            xp.sqrt(d.stop_k_n_per_m / reduced),
            xp.sqrt(servo_axial_stiffness_n_per_m(d, timestep_s) / axial_mass_kg(d)),
            d.ground_damping_n_s_per_m / d.foot_mass_kg,
            d.stop_damping_n_s_per_m / reduced,
        )
        return timestep_s * functools.reduce(xp.maximum, rates)

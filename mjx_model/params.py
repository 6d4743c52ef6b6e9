"""Design parameters of the tripod hopper, with units in their names, and the quantities derived from them."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import jax
import numpy as np

from mjx_model import catalogue, motor

GRAVITY_M_PER_S2 = 9.81
CONTROLLER_FIELDS: tuple[str, ...] = (
    "foot_placement_gain_s",
    "attitude_kp_n_m_per_rad",
    "attitude_kd_n_m_s_per_rad",
)
"""Design fields that are the raibert controller's gains: per variant (vmapped with the geometry, so one
compiled function serves a whole gain sweep) and written under `controller:` in a config."""
N_ACTUATORS = 3
"""Linear actuators around the base ring, at 120 degrees (thesis chapter 6)."""
AMBIENT_TEMPERATURE_C = 25.0
"""The default ambient: a room (figure 6.5 allows -10 to +50 C; a scenario can sweep it)."""
_CARE33H = catalogue.CATALOGUE["CARE33H"]
"""The default design's actuator."""


def catalogue_values(act: catalogue.CatalogueActuator) -> dict[str, float]:
    """The design fields a catalogue actuator sets (lead, torque, push load, stroke, mass, DC motor, heat)."""
    return dict(
        lead_m=act.lead_m,
        motor_speed_rev_per_s=catalogue.MOTOR_SPEED_REV_PER_S,
        motor_torque_n_m=act.motor_torque_n_m,
        screw_efficiency=act.efficiency,
        supply_voltage_v=catalogue.SUPPLY_VOLTAGE_V,
        motor_resistance_ohm=act.motor_resistance_ohm,
        motor_torque_constant_n_m_per_a=act.motor_torque_constant_n_m_per_a,
        motor_current_limit_a=catalogue.RATED_CURRENT_A,
        push_load_n=act.push_load_n,
        actuator_max_stroke_m=act.max_stroke_m,
        actuator_mass_kg=act.mass_kg,
        motor_rated_current_a=catalogue.RATED_CURRENT_A,
        motor_duty_cycle_share=act.duty_cycle,
        motor_thermal_resistance_k_per_w=act.thermal_resistance_k_per_w,
        motor_thermal_time_constant_s=act.thermal_time_constant_s,
        motor_winding_limit_c=catalogue.WINDING_LIMIT_C,
    )


CATALOGUE_FIELDS: tuple[str, ...] = tuple(catalogue_values(_CARE33H))
"""Design fields a catalogue actuator sets: a design that changes one is no longer that catalogue entry."""


class DesignError(ValueError):
    """A design parameter outside its physical range; names the field, the bad value and what is allowed."""

    def __init__(self, field_name: str, value: Any, allowed: str):
        self.field_name, self.value, self.allowed = field_name, value, allowed
        super().__init__(f"{field_name} = {value!r} is not allowed: {allowed}")


def _p(default: float, low: float, *, strict: bool = True, high: float | None = None, doc: str = ""):
    """A design field: its default, its physical bounds and a one-line meaning."""
    return field(default=default, metadata={"low": low, "strict": strict, "high": high, "doc": doc})


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Design:
    """One hopper design (scalars) or a batch of designs (arrays with a leading variant axis).

    Defaults are the thesis's robot (chapter 6) with a CARE33H actuator; every field is a pytree leaf
    so a batch is the same class holding arrays, and the engine vmaps over it.
    """

    body_mass_kg: float = _p(5.1, 0.0, doc="base ring, battery and electronics (thesis M)")
    foot_mass_kg: float = _p(0.3, 0.0, doc="unsprung mass below the spring (thesis m_u, part 1)")
    leg_mass_kg: float = _p(0.4, 0.0, strict=False, doc="leg parts 2 and 3, above the spring")
    actuator_mass_kg: float = _p(1.75, 0.0, strict=False, doc="each actuator's own mass, on the base")
    spring_k_n_per_m: float = _p(3500.0, 0.0, doc="leg spring stiffness K_L")
    leg_damping_n_s_per_m: float = _p(0.0, 0.0, strict=False, doc="viscous damping c across the spring")
    leg_rest_length_m: float = _p(0.35, 0.0, doc="hip to foot with the spring at rest, actuators home")
    spring_travel_m: float = _p(0.12, 0.0, doc="spring compression to the mechanical stop")
    stop_k_n_per_m: float = _p(2.0e5, 0.0, doc="mechanical stop stiffness K_L2 (both ends of travel)")
    stop_damping_n_s_per_m: float = _p(200.0, 0.0, strict=False, doc="mechanical stop damping B_L2")
    lead_m: float = _p(0.005, 0.0, doc="ball-screw lead (pitch): travel per motor turn")
    motor_speed_rev_per_s: float = _p(catalogue.MOTOR_SPEED_REV_PER_S, 0.0, doc="motor speed")
    motor_torque_n_m: float = _p(_CARE33H.motor_torque_n_m, 0.0, doc="motor torque available at the screw")
    screw_efficiency: float = _p(
        _CARE33H.efficiency,
        0.0,
        high=1.0,
        doc="efficiency eta from motor torque to screw force, 0 < eta <= 1",
    )
    motor_rotor_inertia_kg_m2: float = _p(1.0e-6, 0.0, strict=False, doc="rotor inertia J")
    push_load_n: float = _p(800.0, 0.0, doc="rated push load of one actuator (caps the screw force)")
    # ---- the DC motor (actuator_model dc_motor; mjx_model.motor), defaults the CARE33H's ----
    supply_voltage_v: float = _p(
        catalogue.SUPPLY_VOLTAGE_V, 0.0, doc="dc_motor: supply voltage V at full duty"
    )
    motor_resistance_ohm: float = _p(_CARE33H.motor_resistance_ohm, 0.0, doc="dc_motor: winding resistance R")
    motor_torque_constant_n_m_per_a: float = _p(
        _CARE33H.motor_torque_constant_n_m_per_a, 0.0, doc="dc_motor: torque constant K_t (= K_e, V s/rad)"
    )
    motor_current_limit_a: float = _p(
        catalogue.RATED_CURRENT_A, 0.0, doc="dc_motor: the drive's current limit"
    )
    # ---- the motor's heat (mjx_model.thermal), defaults the CARE33H's (mjx_model.catalogue) ----
    motor_rated_current_a: float = _p(
        catalogue.RATED_CURRENT_A, 0.0, doc="heat: the catalogue's rated current, the duty cycle's reference"
    )
    motor_duty_cycle_share: float = _p(
        _CARE33H.duty_cycle,
        0.0,
        high=1.0,
        doc="heat: the catalogue's duty cycle, share of time at rated current",
    )
    motor_thermal_resistance_k_per_w: float = _p(
        _CARE33H.thermal_resistance_k_per_w, 0.0, doc="heat: winding to ambient thermal resistance R_th"
    )
    motor_thermal_time_constant_s: float = _p(
        _CARE33H.thermal_time_constant_s, 0.0, doc="heat: the winding's thermal time constant R_th C"
    )
    motor_winding_limit_c: float = _p(
        catalogue.WINDING_LIMIT_C, -273.15, doc="heat: the winding's insulation limit (class B: 130 C)"
    )
    ambient_temperature_c: float = _p(
        AMBIENT_TEMPERATURE_C, -273.15, doc="heat: ambient temperature (a scenario condition)"
    )
    actuator_stroke_m: float = _p(0.05, 0.0, doc="stroke the controller may use per stance")
    actuator_max_stroke_m: float = _p(0.5, 0.0, doc="the actuator's own stroke (catalogue)")
    base_radius_m: float = _p(0.10, 0.0, doc="radius of the base ring carrying the actuators")
    leg_attach_radius_m: float = _p(0.02, 0.0, strict=False, doc="radius of the actuators' leg joints")
    actuator_attach_depth_m: float = _p(0.15, 0.0, doc="hip to the actuators' leg joints, along the leg")
    drop_height_m: float = _p(0.05, 0.0, strict=False, doc="foot clearance above the ground at release")
    ground_k_n_per_m: float = _p(1.0e5, 0.0, doc="ground contact stiffness K_G (>> spring_k_n_per_m)")
    ground_damping_n_s_per_m: float = _p(100.0, 0.0, strict=False, doc="ground contact damping B_G")
    initial_tilt_deg: float = _p(0.0, -45.0, strict=False, high=45.0, doc="leg tilt at release (3D)")
    foot_friction: float = _p(1.0, 0.0, strict=False, doc="Coulomb friction coefficient, foot on ground (3D)")
    # ---- dry (Coulomb) friction of the slides, thesis (3.9)-(3.30) ---------------
    planariser_friction_n: float = _p(
        0.0, 0.0, strict=False, doc="Coulomb friction F_fr,p of the planariser on the base's slide (vertical)"
    )
    leg_friction_n: float = _p(
        0.0,
        0.0,
        strict=False,
        doc="Coulomb friction F_fr,s of the foot tube sliding in the leg (spring travel)",
    )
    # ---- the raibert controller's gains (per variant; set under `controller:` in a config) ----
    foot_placement_gain_s: float = _p(
        0.05, 0.0, strict=False, doc="raibert: k_x of x_S = T_s xdot / 2 + k_x (xdot - xdot_d)"
    )
    attitude_kp_n_m_per_rad: float = _p(
        20.0, 0.0, strict=False, doc="raibert: stance attitude stiffness, hip torque per radian of tilt"
    )
    attitude_kd_n_m_s_per_rad: float = _p(
        1.0, 0.0, strict=False, doc="raibert: stance attitude damping, hip torque per rad/s of tilt rate"
    )

    # ---- construction -------------------------------------------------------------------------
    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of every design parameter, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_catalogue(cls, name: str, **overrides: float) -> Design:
        """A design with catalogue actuator `name` (lead, torque, push load, stroke, mass, DC motor and its
        heat), then overrides."""
        try:
            act = catalogue.lookup(name)
        except KeyError as e:
            raise DesignError("actuator", name, f"one of {', '.join(catalogue.CATALOGUE)}") from e
        values = catalogue_values(act)
        values.update(overrides)
        return cls(**values).validated()

    @classmethod
    def stack(cls, designs: list[Design]) -> Design:
        """A batch from a list of scalar designs."""
        return jax.tree.map(lambda *xs: np.asarray(xs, dtype=np.float64), *designs)

    @classmethod
    def from_columns(cls, columns: dict[str, Any], n: int | None = None) -> Design:
        """A batch from a mapping of field name -> array (or scalar, broadcast to n); others default."""
        unknown = set(columns) - set(cls.field_names())
        if unknown:
            raise DesignError(sorted(unknown)[0], columns[sorted(unknown)[0]], "a Design field name")
        arrays = {k: np.asarray(v, dtype=np.float64) for k, v in columns.items()}
        if n is None:
            n = max((a.size for a in arrays.values() if a.ndim), default=1)
        full = {}
        for f in dataclasses.fields(cls):
            a = arrays.get(f.name, np.float64(f.default))
            full[f.name] = np.broadcast_to(a, (n,)).astype(np.float64).copy()
        return cls(**full).validated()

    def replace(self, **changes: Any) -> Design:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def columns(self) -> dict[str, np.ndarray]:
        """Field name -> numpy array (one value per variant)."""
        return {k: np.atleast_1d(np.asarray(getattr(self, k))) for k in self.field_names()}

    def __len__(self) -> int:
        return int(np.atleast_1d(np.asarray(self.body_mass_kg)).shape[0])

    def row(self, i: int) -> Design:
        """Variant i of a batch as a scalar design."""
        return Design(**{k: float(v[i]) for k, v in self.columns().items()})

    # ---- validation ---------------------------------------------------------------------------
    def validated(self) -> Design:
        """Return self, or raise DesignError naming the first non-physical field and value."""
        for f in dataclasses.fields(self):
            v = np.asarray(getattr(self, f.name), dtype=np.float64)
            low, high, strict = f.metadata["low"], f.metadata["high"], f.metadata["strict"]
            bad = ~np.isfinite(v) | ((v <= low) if strict else (v < low))
            if high is not None:
                bad |= v > high
            if np.any(bad):
                rel = ">" if strict else ">="
                allowed = f"a finite value {rel} {low:g}" + ("" if high is None else f" and <= {high:g}")
                raise DesignError(f.name, _first(v, bad), f"{allowed} ({f.metadata['doc']})")
        over = np.asarray(self.actuator_stroke_m) > np.asarray(self.actuator_max_stroke_m)
        if np.any(over):
            raise DesignError(
                "actuator_stroke_m",
                _first(np.asarray(self.actuator_stroke_m), over),
                f"at most the actuator's own stroke, actuator_max_stroke_m = "
                f"{_first(np.asarray(self.actuator_max_stroke_m), over)}",
            )
        deep = np.asarray(self.actuator_attach_depth_m) >= np.asarray(self.leg_rest_length_m)
        if np.any(deep):
            raise DesignError(
                "actuator_attach_depth_m",
                _first(np.asarray(self.actuator_attach_depth_m), deep),
                "less than leg_rest_length_m: the actuators join the leg above the spring",
            )
        return self


def _first(v: np.ndarray, mask: np.ndarray) -> float:
    return float(np.broadcast_to(v, mask.shape)[mask][0]) if np.ndim(mask) else float(v)


# ---- derived quantities (numpy or jax arrays alike) ------------------------------------------------


def actuator_speed_m_per_s(d: Design):
    """Rated linear speed of one actuator: lead x motor speed."""
    return d.lead_m * d.motor_speed_rev_per_s


def actuator_force_n(d: Design):
    """Force one actuator can push: the screw's 2 pi eta tau / lead, capped by the rated push load."""
    xp = _xp(d)
    return xp.minimum(2.0 * math.pi * d.screw_efficiency * d.motor_torque_n_m / d.lead_m, d.push_load_n)


def reflected_inertia_kg(d: Design):
    """Rotor inertia seen along the actuator axis: J (2 pi / lead)^2."""
    return d.motor_rotor_inertia_kg_m2 * (2.0 * math.pi / d.lead_m) ** 2


def actuator_cosine(d: Design):
    """Cosine of the angle between each actuator and the leg at home: the share of its force along the leg."""
    xp = _xp(d)
    dx = d.base_radius_m - d.leg_attach_radius_m
    return d.actuator_attach_depth_m / xp.sqrt(dx**2 + d.actuator_attach_depth_m**2)


def leg_force_n(d: Design):
    """Axial force the three actuators can put on the leg together: 3 F cos(theta)."""
    return N_ACTUATORS * actuator_force_n(d) * actuator_cosine(d)


def leg_speed_m_per_s(d: Design):
    """Axial leg speed when the actuators run at rated speed: v / cos(theta)."""
    return actuator_speed_m_per_s(d) / actuator_cosine(d)


def sprung_mass_kg(d: Design):
    """Mass carried by the spring: body, three actuators and the upper leg (thesis M)."""
    return d.body_mass_kg + N_ACTUATORS * d.actuator_mass_kg + d.leg_mass_kg


def total_mass_kg(d: Design):
    """Whole robot: sprung mass plus the foot."""
    return sprung_mass_kg(d) + d.foot_mass_kg


def touchdown_speed_m_per_s(d: Design):
    """Speed at the first touchdown after a drop of drop_height_m."""
    return _xp(d).sqrt(2.0 * GRAVITY_M_PER_S2 * d.drop_height_m)


def stance_time_thesis_s(d: Design):
    """(2.20), (6.1): half a spring-mass period, pi sqrt(M / k); the limit of fast touchdowns."""
    return math.pi * _xp(d).sqrt(sprung_mass_kg(d) / d.spring_k_n_per_m)


def stance_time_gravity_s(d: Design, v_td=None):
    """Spring-mass stance with gravity: (pi + 2 atan(g / (w v))) / w, w = sqrt(k / M)."""
    xp = _xp(d)
    v = touchdown_speed_m_per_s(d) if v_td is None else v_td
    w = xp.sqrt(d.spring_k_n_per_m / sprung_mass_kg(d))
    return (math.pi + 2.0 * xp.arctan(GRAVITY_M_PER_S2 / (w * xp.maximum(v, 1e-12)))) / w


def flight_time_s(d: Design, hop_height_m=None):
    """(2.21): sqrt(8 H / g) for a hop of H at the foot (the drop height by default)."""
    h = d.drop_height_m if hop_height_m is None else hop_height_m
    return _xp(d).sqrt(8.0 * h / GRAVITY_M_PER_S2)


def stroke_per_stance_m(d: Design):
    """Stroke one actuator can run in one (thesis) stance at rated speed, capped by the usable stroke."""
    return _xp(d).minimum(actuator_speed_m_per_s(d) * stance_time_thesis_s(d), d.actuator_stroke_m)


def thesis_energy_estimate_j(d: Design):
    """(6.2): 1/2 k x^2 with x = rated speed x pi sqrt(M/k); equals (pi^2 / 2) M v^2, free of k."""
    x = actuator_speed_m_per_s(d) * stance_time_thesis_s(d)
    return 0.5 * d.spring_k_n_per_m * x**2


def tip_angle_deg(d: Design):
    """Body tilt at which the base ring meets the ground with the spring fully compressed: atan(L_min / R),
    L_min = leg_rest_length_m - spring_travel_m (hip to ground, thesis 6.3-6.4: a wide base on a short leg
    falls sooner)."""
    xp = _xp(d)
    return xp.degrees(xp.arctan((d.leg_rest_length_m - d.spring_travel_m) / d.base_radius_m))


def hip_torque_limit_n_m(d: Design):
    """Largest pure torque about the hip (no net axial force) that the three actuators' force limits allow
    about every horizontal axis at home: 1.5 F R a / l (see mjx_model.tripod.HIP_TORQUE_SHARE)."""
    xp = _xp(d)
    dx = d.base_radius_m - d.leg_attach_radius_m
    arm = d.base_radius_m * d.actuator_attach_depth_m / xp.sqrt(dx**2 + d.actuator_attach_depth_m**2)
    return 1.5 * actuator_force_n(d) * arm


def derived(d: Design) -> dict[str, np.ndarray]:
    """Every derived quantity by its column name, for results tables."""
    return {
        "actuator_speed_m_per_s": actuator_speed_m_per_s(d),
        "actuator_force_n": actuator_force_n(d),
        "reflected_inertia_kg": reflected_inertia_kg(d),
        "actuator_cosine": actuator_cosine(d),
        "leg_force_n": leg_force_n(d),
        "leg_speed_m_per_s": leg_speed_m_per_s(d),
        "sprung_mass_kg": sprung_mass_kg(d),
        "total_mass_kg": total_mass_kg(d),
        "touchdown_speed_m_per_s": touchdown_speed_m_per_s(d),
        "stance_time_thesis_s": stance_time_thesis_s(d),
        "stance_time_analytic_s": stance_time_gravity_s(d),
        "flight_time_analytic_s": flight_time_s(d),
        "stroke_per_stance_m": stroke_per_stance_m(d),
        "thesis_energy_estimate_j": thesis_energy_estimate_j(d),
        "tip_angle_deg": tip_angle_deg(d),
        "hip_torque_limit_n_m": hip_torque_limit_n_m(d),
        **motor.derived(d, _xp(d)),  # the DC motor's line (actuator_model dc_motor)
    }


def _xp(d: Design):
    """numpy for concrete values, jax.numpy inside traced code."""
    return jax.numpy if isinstance(d.body_mass_kg, jax.Array) else np

"""Raibert's three-part control through the tripod (thesis chapter 5, 6.3-6.4): `controller.kind: raibert`.

1. Hopping height: the existing ramp / energy law (thesis 7.5) on all three actuators together: an
   axial travel of the leg, ramped at the actuators' rated speed.
2. Speed by foot placement, in flight (5.1-5.3): the foot is aimed at
       x_S = T_s xdot / 2 + k_x (xdot - xdot_d)
   from the centre of mass, in x and in y, with T_s the measured stance time of the last hop and xdot
   the CoM velocity; the leg angle is phi_d = arcsin(x_S / L), L the leg length (the meaning of 5.3 and
   of 5.7, whose printed arcsin of a length lacks 5.3's 1/R). The target is a direction in the world;
   the hip angles that point the leg there are worked out in the base's frame as it is now (a flight
   swing turns the base the other way, by `swing_ratio` x the leg's world turn). In the flight after
   release the target is held within RELEASE_TILT_BUDGET_DEG of predicted touchdown tilt.
3. Body attitude, in stance (5.3-5.6): the hip torque tau = -k_p (theta - theta_pre) - k_d theta_dot
   about pitch and roll servos the base about the foot, to a pre-tilt theta_pre = PRE_TILT_SHARE x
   ratio x the next flight's predicted leg turn (so the flight's reaction ends the other side of upright
   rather than twice as far out). The three actuators are stiff position servos (ball
   screws), so a torque is a small servo deflection: the actuator forces F = J^-T (Q_hip, 0) that make the
   hip torque with no axial force, over the servo stiffness, added to the lengths the leg has now. The
   servo's own damping on the hip motion is cancelled by a velocity feed-forward (the hip is a torque
   source in stance, as on Raibert's hoppers); the attitude forces are capped at the actuators' force.
   The first stance after release differs: at its touchdown the robot has no speed yet, so the pre-tilt
   sees no next swing and starts too late. There the base's rate is servoed to the rate that, held to
   the next touchdown, makes lift-off and touchdown tilt opposite (the next flight's excursion centred
   on upright), from a prediction of the lift-off state by the angular momentum about the foot
   (`liftoff_prediction`) and the flight's reaction (tilt + (w_base + ratio w_leg) T_f - ratio dphi).

Every command becomes three actuator lengths through the tripod's inverse kinematics (`tripod`), and
every step each length moves at most rated speed x dt (the ball screw's speed) and stays within the
usable stroke about home, both ways (`actuator_stroke_m`).

Allocation within the speed limit: attitude (stance) or swing (flight) first, scaled as a whole so the
direction is kept; the axial travel of the height law then gets what headroom is left on the busiest
actuator. Counters of the steps on which each limit bound (swing and attitude speed, attitude force,
stroke, pumping starved) become the `*_limited_share` metrics.

Written over `xp` (numpy or jax.numpy) like `controller`: the MJX engine runs it per variant under vmap
inside lax.scan, the native engine over the whole batch in numpy.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from mjx_model import controller as ctl
from mjx_model import hopstate, tripod
from mjx_model.tripod import matvec, max_last, rmatvec, sum_last

MAX_LEG_ANGLE_DEG = 30.0
"""Foot placement asks for at most this leg angle from the vertical."""

PRE_TILT_SHARE = 0.5
"""Stance pre-tilt: the share of the next flight's predicted base turn that the stance servo
leans the body against beforehand. In flight no torque acts about the centre of mass, so a leg turn of
dphi in the world turns the base by -ratio dphi (`swing_ratio`, 2.42 on the thesis robot); 0.5 centres
the flight's excursion on upright instead of starting it there (running at 0.1 m/s the tilt peaks at
5.8 degrees, not 10.4)."""
MAX_PRE_TILT_DEG = 8.0
"""The stance pre-tilt is capped at this."""
LEG_RATE_SHARE = 1.5
"""The pre-tilt's prediction of the next flight's leg turn: from the leg's world angle now plus this
share of its rate now times the flight time, to the foot-placement target. 1 is the leg's own momentum
alone; 1.5 (measured) keeps the 0.1 m/s run's mean speed closer to the command (0.0927 against 0.0910 m/s;
0.0941 without pre-tilt)."""
RELEASE_TILT_BUDGET_DEG = 11.0
"""In the flight after release, the leg's world target is held where the predicted base tilt at
touchdown (the tilt now minus ratio x the leg's world turn still to come) stays within this. A tilted
release starts with the leg tilted as much as the base; bringing it under the centre of mass turns the
base by ratio x the release tilt (5 -> 17 degrees on the thesis robot with the 20 mm lead). Landing
the foot off the centre of mass instead makes the first stance throw the robot off faster, and the next
flight must swing the leg the further: measured from 5 degrees on the 20 mm lead, 12 peaks at 12.2
degrees (0.17 m/s after the first stance), 11 at 11.2 (0.22 m/s), 10.75 at 13.2, 10.5 or less falls.
Later flights are not limited (foot placement is what keeps the robot up)."""
FIRST_STANCE_RATE_GAIN = 10.0
"""The first stance's rate servo runs at this multiple of attitude_kd_n_m_s_per_rad (1 N m s / rad by
default: with the base's 0.013 kg m^2 a 13 ms lag, and the reaction through the leg left it 30-60 deg/s
behind its rate target; at 10x the stance uses the actuators' full speed, measured)."""
G = 9.81


class Geometry(NamedTuple):
    """Per-variant numbers the control law needs (arrays with the batch's leading axes)."""

    base_sites: Any  # (..., 3, 3), base frame
    leg_sites: Any  # (..., 3, 3), leg frame
    home_m: Any  # (..., 3) actuator lengths at home (tendon_length0)
    servo_kp: Any  # (...) servo stiffness per actuator, N/m
    servo_kv: Any  # (...) servo damping per actuator, N s/m
    force_n: Any  # (...) actuator force limit
    speed_m_per_s: Any  # (...) rated actuator speed
    stroke_m: Any  # (...) usable stroke
    leg_length_m: Any  # (...) hip to ground contact with spring at rest and the actuators home
    radial_m: Any  # (...) base radius - leg attach radius
    depth_m: Any  # (...) actuator attach depth
    placement_gain_s: Any  # (...) k_x (Design.foot_placement_gain_s)
    kp_n_m_per_rad: Any  # (...) attitude stiffness (Design.attitude_kp_n_m_per_rad)
    kd_n_m_s_per_rad: Any  # (...) attitude damping (Design.attitude_kd_n_m_s_per_rad)
    swing_ratio: Any  # (...) I_leg / I_base in flight: a leg turn of dphi turns the base by -ratio dphi


def geometry(d, home_m, servo_kp, servo_kv, speed_m_per_s, force_n, xp) -> Geometry:
    """Geometry and gains of design batch `d` with the model's home lengths and servo gains.

    The controller's gains are design fields (params.CONTROLLER_FIELDS), so they are per variant: vmapped
    with the rest of the design in MJX, a column of the batch in native."""
    base, leg = tripod.sites(d, xp)
    return Geometry(
        base_sites=base,
        leg_sites=leg,
        home_m=home_m,
        servo_kp=servo_kp,
        servo_kv=servo_kv,
        force_n=force_n,
        speed_m_per_s=speed_m_per_s,
        stroke_m=xp.asarray(d.actuator_stroke_m),
        leg_length_m=xp.asarray(d.leg_rest_length_m),
        radial_m=xp.asarray(d.base_radius_m - d.leg_attach_radius_m),
        depth_m=xp.asarray(d.actuator_attach_depth_m),
        placement_gain_s=xp.asarray(d.foot_placement_gain_s),
        kp_n_m_per_rad=xp.asarray(d.attitude_kp_n_m_per_rad),
        kd_n_m_s_per_rad=xp.asarray(d.attitude_kd_n_m_s_per_rad),
        swing_ratio=swing_ratio(d, xp),
    )


def swing_ratio(d, xp) -> Any:
    """I_leg / I_base about the hip axes in flight (mjcf.layout's masses; the pair's CoM is fixed).

    With no torque about the centre of mass, I_base w_base + I_leg w_leg = const, where I_base is the
    base's inertia about its centre (the hip) and I_leg the leg's inertia about its own centre plus the
    reduced mass of base and leg at the leg centre's distance from the hip."""
    from mjx_model import mjcf

    r_base, foot_r = xp.asarray(d.base_radius_m), mjcf.FOOT_RADIUS_M
    i_base = d.body_mass_kg * r_base**2 / 4.0 + 1.5 * d.actuator_mass_kg * r_base**2 + 1e-6
    m_base = d.body_mass_kg + 3.0 * d.actuator_mass_kg
    rod = d.leg_rest_length_m - 2.0 * foot_r
    foot_z = d.leg_rest_length_m - foot_r
    m_leg = d.leg_mass_kg + d.foot_mass_kg + 2e-6
    about_hip = d.leg_mass_kg * rod**2 / 3.0 + d.foot_mass_kg * foot_z**2 + 0.4 * d.foot_mass_kg * foot_r**2
    arm = (d.leg_mass_kg * rod / 2.0 + d.foot_mass_kg * foot_z) / m_leg
    i_leg = about_hip - m_leg * arm**2 + m_base * m_leg / (m_base + m_leg) * arm**2
    return xp.asarray(i_leg / i_base)


class Obs(NamedTuple):
    """State t as the controller sees it."""

    base_xmat: Any  # (..., 3, 3) base orientation in the world
    base_omega: Any  # (..., 3) base angular velocity, world frame
    hip_pos: Any  # (..., 3) hip (base origin), world
    com: Any  # (..., 3) the whole robot's centre of mass, world
    hip_q: Any  # (..., 2) hip_x, hip_y angles
    hip_qd: Any  # (..., 2) their rates
    axial_m: Any  # (...) axial travel of the leg


class State(NamedTuple):
    """Per-variant controller memory."""

    ctrl_m: Any  # (..., 3) commanded actuator lengths
    pump: ctl.ControlState  # the height law; its extension_m is the pumping extension achieved
    axial_m: Any  # commanded axial travel (the pumping extension as leg travel)
    stance_s: Any  # measured stance time of the last hop (T_s)
    com_prev: Any  # (..., 3) CoM at the previous step
    started: Any  # whether com_prev is set
    swing_limited: Any  # steps on which the flight swing was speed-limited
    attitude_limited: Any  # steps on which the stance attitude command was speed-limited
    force_limited: Any  # steps on which the attitude forces were capped at the actuator force
    stroke_limited: Any  # steps on which a length was clipped at the stroke
    pump_starved: Any  # steps on which the height law got less travel than it asked for


def pump_law(c: ctl.Controller) -> ctl.Controller:
    """The height law that the raibert controller runs on the three actuators together."""
    return ctl.Controller(kind=c.pump, target_apex_m=c.target_apex_m, gain_m_per_m=c.gain_m_per_m)


def init(c: ctl.Controller, g: Geometry, stance_s: Any, xp: Any) -> State:
    """At home, retracted; T_s starts at the spring-mass estimate `stance_s` until a stance is measured."""
    zero = xp.zeros_like(g.stroke_m)
    i = xp.zeros(zero.shape, dtype=xp.int32)
    return State(
        ctrl_m=g.home_m + 0.0,
        pump=ctl.init(pump_law(c), g.stroke_m, xp),
        axial_m=zero,
        stance_s=zero + stance_s,
        com_prev=xp.zeros(zero.shape + (3,)),
        started=xp.zeros(zero.shape, bool),
        swing_limited=i,
        attitude_limited=i,
        force_limited=i,
        stroke_limited=i,
        pump_starved=i,
    )


def _solve3(a: Any, b: Any, xp: Any) -> Any:
    """x with a x = b for (..., 3, 3) a and (..., 3) b, by Cramer's rule (no batched LAPACK needed)."""
    c0, c1, c2 = a[..., :, 0], a[..., :, 1], a[..., :, 2]
    det = sum_last(c0 * xp.cross(c1, c2))
    x0 = sum_last(b * xp.cross(c1, c2))
    x1 = sum_last(c0 * xp.cross(b, c2))
    x2 = sum_last(c0 * xp.cross(c1, b))
    return xp.stack([x0, x1, x2], axis=-1) / det[..., None]


def tilt(xmat: Any, xp: Any) -> tuple[Any, Any]:
    """Base tilt about world x and about world y (radians) from its z axis."""
    zb = xmat[..., :, 2]
    return xp.arctan2(-zb[..., 1], zb[..., 2]), xp.arctan2(zb[..., 0], zb[..., 2])


def command(
    c: ctl.Controller,
    s: State,
    o: Obs,
    g: Geometry,
    on_ground: Any,
    touchdown: Any,
    hs: Any,
    dt: float,
    xp: Any,
) -> State:
    """Advance the three length commands by one timestep.

    Args:
      c: the controller (kind raibert): its height law and commanded velocity.
      s: its state.
      o: state t.
      g: the variant's geometry and gains.
      on_ground: whether the foot touches the ground now (the foot switch).
      touchdown: whether this step is a (debounced) touchdown.
      hs: the hop carry (hopstate.HopState): last apex and the last stance's touchdown and lift-off.
      dt: timestep.
      xp: numpy or jax.numpy.
    """
    vel = xp.where(s.started[..., None], (o.com - s.com_prev) / dt, 0.0)
    done = ~hs.in_stance & (hs.n_liftoffs > 0)
    stance_s = xp.where(done, hs.t_liftoff - hs.t_touchdown, s.stance_s)
    step = g.speed_m_per_s * dt
    pump, axial_want = _height_law(c, s, g, on_ground, touchdown, hs, dt, xp)

    qx, qy = o.hip_q[..., 0], o.hip_q[..., 1]
    length_now, jac = tripod.kinematics(g.base_sites, g.leg_sites, qx, qy, s.axial_m, xp)
    rot = o.base_xmat

    # ---- flight: foot placement -----------------------------------------------------------------
    target_v, leg_len, direction = _placement_direction(c, s, o, g, vel, stance_s, xp)
    tx, ty = tilt(rot, xp)
    axis_x, axis_y, leg_now, leg_omega = _leg_in_world(o, rot, qx, qy, xp)
    lx, ly = _leg_tilt(leg_now, xp)
    wx, wy = _leg_tilt(direction, xp)
    wx, wy, swing_target = _swing_target(s, g, hs, rot, tx, ty, lx, ly, wx, wy, xp)

    # ---- stance: attitude servo -----------------------------------------------------------------
    flight_s = 2.0 * math.sqrt(2.0 * c.target_apex_m / G)
    tau = _pre_tilt_torque(o, g, tx, ty, lx, ly, wx, wy, leg_omega, flight_s, xp)
    first = _first_stance_torque(c, o, g, hs, vel, stance_s, leg_now, leg_len, target_v, tx, ty, flight_s, xp)
    tau = xp.where((hs.n_liftoffs == 0)[..., None], first, tau)
    attitude_target, capped = _attitude_target(o, g, tau, axis_x, axis_y, length_now, jac, tx, xp)

    # ---- allocation within the speed limit: attitude / swing first, pumping with what is left --
    target = xp.where(on_ground[..., None], attitude_target, swing_target)
    ctrl, axial, scale, travel, want, clipped = _allocate(s, g, target, axial_want, jac, step, xp)
    achieved = xp.sqrt(g.radial_m**2 + (g.depth_m + axial) ** 2) - g.home_m[..., 0]
    one = xp.where(hs.status == hopstate.STATUS_OK, xp.ones_like(s.swing_limited), 0)  # count live steps only
    return State(
        ctrl_m=ctrl,
        pump=pump._replace(extension_m=achieved),
        axial_m=axial,
        stance_s=stance_s,
        com_prev=o.com,
        started=xp.ones_like(s.started),
        swing_limited=s.swing_limited + xp.where(~on_ground & (scale < 1.0), one, 0 * one),
        attitude_limited=s.attitude_limited + xp.where(on_ground & (scale < 1.0), one, 0 * one),
        force_limited=s.force_limited + xp.where(on_ground & capped, one, 0 * one),
        stroke_limited=s.stroke_limited + xp.where(clipped, one, 0 * one),
        pump_starved=s.pump_starved + xp.where(travel < xp.abs(want) - 1e-12, one, 0 * one),
    )


def _height_law(
    c: ctl.Controller, s: State, g: Geometry, on_ground: Any, touchdown: Any, hs: Any, dt: float, xp: Any
) -> tuple[ctl.ControlState, Any]:
    """The height law's step, and the axial travel that gives its desired pumping extension."""
    pump = ctl.command(
        pump_law(c), s.pump, on_ground, touchdown, hs.last_apex_m, g.speed_m_per_s, g.stroke_m, dt, xp
    )
    axial_want = xp.sqrt(xp.maximum((g.home_m[..., 0] + pump.extension_m) ** 2 - g.radial_m**2, 0.0))
    axial_want = axial_want - g.depth_m
    return pump, axial_want


def _placement_direction(
    c: ctl.Controller, s: State, o: Obs, g: Geometry, vel: Any, stance_s: Any, xp: Any
) -> tuple[Any, Any, Any]:
    """The commanded velocity, the leg's length now, and the world direction (hip to foot) that puts the
    foot at x_S = T_s xdot / 2 + k_x (xdot - xdot_d) from the CoM, within MAX_LEG_ANGLE_DEG."""
    target_v = xp.asarray(c.target_velocity_m_per_s, dtype=vel.dtype)
    v_xy = vel[..., :2]
    x_s = 0.5 * stance_s[..., None] * v_xy + g.placement_gain_s[..., None] * (v_xy - target_v)
    offset = o.com[..., :2] + x_s - o.hip_pos[..., :2]
    leg_len = g.leg_length_m + s.axial_m
    reach = leg_len * math.sin(math.radians(MAX_LEG_ANGLE_DEG))
    norm = xp.sqrt(sum_last(offset**2))
    offset = offset * xp.minimum(1.0, reach / xp.maximum(norm, 1e-12))[..., None]
    down = -xp.sqrt(xp.maximum(leg_len**2 - sum_last(offset**2), 0.0))
    direction = xp.concatenate([offset, down[..., None]], axis=-1) / leg_len[..., None]
    return target_v, leg_len, direction


def _leg_in_world(o: Obs, rot: Any, qx: Any, qy: Any, xp: Any) -> tuple[Any, Any, Any, Any]:
    """The hips' axes in the world, and the leg now: its axis (hip to foot) and its angular velocity."""
    axis_x = rot[..., :, 0]
    axis_y = matvec(rot, xp.stack([xp.zeros_like(qx), xp.cos(qx), xp.sin(qx)], -1))
    leg_now = matvec(rot, xp.stack([-xp.sin(qy), xp.sin(qx) * xp.cos(qy), -xp.cos(qx) * xp.cos(qy)], axis=-1))
    leg_omega = o.base_omega + axis_x * o.hip_qd[..., :1] + axis_y * o.hip_qd[..., 1:]
    return axis_x, axis_y, leg_now, leg_omega


def _swing_target(
    s: State, g: Geometry, hs: Any, rot: Any, tx: Any, ty: Any, lx: Any, ly: Any, wx: Any, wy: Any, xp: Any
) -> tuple[Any, Any, Any]:
    """The leg's world target tilt (after release, held within RELEASE_TILT_BUDGET_DEG of predicted
    touchdown tilt) and the actuator lengths that point the leg there from the base as it is now."""
    ratio = g.swing_ratio
    # Flight: a leg turn dphi turns the base by -ratio dphi; after release, keep the touchdown tilt
    # within RELEASE_TILT_BUDGET_DEG.
    budget = xp.where(hs.n_liftoffs > 0, math.inf, math.radians(RELEASE_TILT_BUDGET_DEG))
    wx = xp.clip(wx, lx + (tx - budget) / ratio, lx + (tx + budget) / ratio)
    wy = xp.clip(wy, ly + (ty - budget) / ratio, ly + (ty + budget) / ratio)
    up = xp.stack([xp.tan(wy), -xp.tan(wx), xp.ones_like(wx)], axis=-1)
    direction = -up / xp.sqrt(sum_last(up**2))[..., None]
    dir_base = rmatvec(rot, direction)  # R^T d
    fqx, fqy = tripod.hip_angles(dir_base, xp)
    return wx, wy, tripod.lengths(g.base_sites, g.leg_sites, fqx, fqy, s.axial_m, xp)


def _pre_tilt_torque(
    o: Obs, g: Geometry, tx: Any, ty: Any, lx: Any, ly: Any, wx: Any, wy: Any, leg_omega: Any, flight_s, xp
) -> Any:
    """The stance attitude servo's torque about the pre-tilt: the next flight swings the leg from about
    where it is (plus its rate over the flight) to the foot-placement target, and turns the base by
    -ratio x that; the body leans against a share of it."""
    ratio = g.swing_ratio
    cap = math.radians(MAX_PRE_TILT_DEG)
    pre_x = xp.clip(
        PRE_TILT_SHARE * ratio * (wx - lx - LEG_RATE_SHARE * leg_omega[..., 0] * flight_s), -cap, cap
    )
    pre_y = xp.clip(
        PRE_TILT_SHARE * ratio * (wy - ly - LEG_RATE_SHARE * leg_omega[..., 1] * flight_s), -cap, cap
    )
    return xp.stack(
        [
            -g.kp_n_m_per_rad * (tx - pre_x) - g.kd_n_m_s_per_rad * o.base_omega[..., 0],
            -g.kp_n_m_per_rad * (ty - pre_y) - g.kd_n_m_s_per_rad * o.base_omega[..., 1],
            xp.zeros_like(tx),
        ],
        axis=-1,
    )


def _first_stance_torque(
    c: ctl.Controller,
    o: Obs,
    g: Geometry,
    hs: Any,
    vel: Any,
    stance_s: Any,
    leg_now: Any,
    leg_len: Any,
    target_v: Any,
    tx: Any,
    ty: Any,
    flight_s: float,
    xp: Any,
) -> Any:
    """The first stance after release: a servo of the base's rate to the one that, held to the next
    touchdown, centres the next flight's excursion on upright (the pre-tilt law starts too late there:
    it sees no speed at touchdown)."""
    ratio = g.swing_ratio
    elapsed = hs.t_last_contact - hs.t_touchdown
    t_s = xp.maximum(stance_s - elapsed, 0.0)
    v_lo, p_lo = liftoff_prediction(o.com, vel, leg_now, leg_len, t_s, c.target_apex_m, xp)
    lo_x, lo_y, om_x, om_y = _leg_tilt_and_rate(p_lo, v_lo, leg_len, c.target_apex_m, xp)
    x_lo = 0.5 * stance_s[..., None] * v_lo + g.placement_gain_s[..., None] * (v_lo - target_v)
    w_lo_x, w_lo_y = xp.arctan2(x_lo[..., 1], leg_len), xp.arctan2(-x_lo[..., 0], leg_len)
    horizon = 2.0 * t_s + flight_s
    rate_x = -(2.0 * tx + ratio * (lo_x + om_x * flight_s - w_lo_x)) / horizon
    rate_y = -(2.0 * ty + ratio * (lo_y + om_y * flight_s - w_lo_y)) / horizon
    k_rate = FIRST_STANCE_RATE_GAIN * g.kd_n_m_s_per_rad
    return xp.stack(
        [
            -k_rate * (o.base_omega[..., 0] - rate_x),
            -k_rate * (o.base_omega[..., 1] - rate_y),
            xp.zeros_like(tx),
        ],
        axis=-1,
    )


def _attitude_target(
    o: Obs, g: Geometry, tau: Any, axis_x: Any, axis_y: Any, length_now: Any, jac: Any, tx: Any, xp: Any
) -> tuple[Any, Any]:
    """The lengths that make hip torque `tau` with no axial force (F = J^-T (Q_hip, 0), capped at the
    actuator force, over the servo stiffness, plus the servo damping's feed-forward), and whether the
    cap bound."""
    # A hinge's torque Q turns the leg by +Q and the base by -Q about its axis.
    q_hip = xp.stack([-sum_last(axis_x * tau), -sum_last(axis_y * tau), xp.zeros_like(tx)], axis=-1)
    force = _solve3(xp.swapaxes(jac, -1, -2), q_hip, xp)  # J^T F = (Q_x, Q_y, 0)
    peak = max_last(xp.abs(force), xp)
    capped = peak > g.force_n
    force = force * xp.minimum(1.0, g.force_n / xp.maximum(peak, 1e-12))[..., None]
    feed = (g.servo_kv / g.servo_kp)[..., None] * matvec(jac[..., :, :2], o.hip_qd)
    return length_now + force / g.servo_kp[..., None] + feed, capped


def _allocate(
    s: State, g: Geometry, target: Any, axial_want: Any, jac: Any, step: Any, xp: Any
) -> tuple[Any, Any, Any, Any, Any, Any]:
    """Move toward `target` within the speed limit (scaled as a whole), then give the height law's axial
    travel the headroom left on the busiest actuator, and clip to the stroke.

    Returns:
      (lengths, axial travel, the speed scale, the travel given, the travel wanted, whether clipped).
    """
    delta = target - s.ctrl_m
    biggest = max_last(xp.abs(delta), xp)
    scale = xp.minimum(1.0, step / xp.maximum(biggest, 1e-15))
    moved = delta * scale[..., None]
    want = axial_want - s.axial_m
    sign = xp.where(want >= 0.0, 1.0, -1.0)
    arm = xp.maximum(jac[..., :, 2], 1e-6)  # dl/ds > 0 for every actuator below the base
    room = -max_last(-(step[..., None] - sign[..., None] * moved) / arm, xp)
    travel = xp.clip(room, 0.0, xp.abs(want))
    axial = s.axial_m + sign * travel
    ctrl = s.ctrl_m + moved + jac[..., :, 2] * (sign * travel)[..., None]
    low, high = g.home_m - g.stroke_m[..., None], g.home_m + g.stroke_m[..., None]
    clipped = xp.any((ctrl < low) | (ctrl > high), axis=-1)
    ctrl = xp.clip(ctrl, low, high)
    return ctrl, axial, scale, travel, want, clipped


def liftoff_prediction(
    com: Any, vel: Any, leg: Any, leg_len: Any, t_s: Any, apex_m: float, xp: Any
) -> tuple[Any, Any]:
    """Predicted horizontal CoM velocity (..., 2) and CoM-minus-foot offset (..., 2) at lift-off.

    In stance the ground force acts at the foot, so about the foot only gravity changes the angular
    momentum: per horizontal axis H / M = p vz - z v (p = CoM - foot, z = CoM height above the ground)
    changes at -g p. Over the t_s left, with p moving at the mean of the velocity now and at lift-off
    and the CoM leaving along the leg at the vertical speed of the target apex, at height leg_len:
        v_lo = ((p + v t_s / 2) vz_lo - H_lo / M) / leg_len / (1 - t_s vz_lo / (2 leg_len)).
    The CoM lies on the leg's line (the base's centre is the hip, the rest of the mass is on the leg),
    so p follows from the leg's direction `leg` (hip to foot, world) and z."""
    z = com[..., 2]
    p = leg[..., :2] * (z / leg[..., 2])[..., None]
    v = vel[..., :2]
    ts = t_s[..., None]
    h_lo = p * vel[..., 2:3] - z[..., None] * v - G * (p + v * ts / 2.0) * ts
    vz_lo = math.sqrt(2.0 * G * apex_m)
    z_lo = leg_len[..., None]
    # (the last factor is 0.8 on the thesis robot; floored so that no design divides by zero)
    v_lo = ((p + v * ts / 2.0) * vz_lo - h_lo) / z_lo / xp.maximum(1.0 - ts * vz_lo / (2.0 * z_lo), 0.25)
    return v_lo, p + (v + v_lo) * ts / 2.0


def _leg_tilt_and_rate(p: Any, v: Any, leg_len: Any, apex_m: float, xp: Any) -> tuple[Any, Any, Any, Any]:
    """The leg's tilt about world x and y (as `_leg_tilt`) and their rates at lift-off, from the CoM's
    offset p from the foot and velocity v there (the CoM rising at the target apex's speed)."""
    vz = math.sqrt(2.0 * G * apex_m)
    den = leg_len**2 + sum_last(p**2)
    return (
        xp.arctan2(-p[..., 1], leg_len),
        xp.arctan2(p[..., 0], leg_len),
        (-v[..., 1] * leg_len + p[..., 1] * vz) / den,
        (v[..., 0] * leg_len - p[..., 0] * vz) / den,
    )


def _leg_tilt(direction: Any, xp: Any) -> tuple[Any, Any]:
    """A leg's tilt about world x and y (radians), as `tilt` measures the base: from its axis up."""
    return xp.arctan2(direction[..., 1], -direction[..., 2]), xp.arctan2(
        -direction[..., 0], -direction[..., 2]
    )


class Indices(NamedTuple):
    """Addresses in qpos / qvel that the observation reads (3D model)."""

    hip_qpos: tuple[int, int]
    hip_dof: tuple[int, int]
    axial_qpos: int
    omega_dof: tuple[int, int, int]  # the free joint's angular velocity (base frame)


def indices(m: Any) -> Indices:
    """Indices of the hips, the axial travel and the base's angular velocity in MjModel `m`."""
    free = int(m.joint("base_free").dofadr[0])
    return Indices(
        hip_qpos=(int(m.joint("hip_x").qposadr[0]), int(m.joint("hip_y").qposadr[0])),
        hip_dof=(int(m.joint("hip_x").dofadr[0]), int(m.joint("hip_y").dofadr[0])),
        axial_qpos=int(m.joint("leg_axial").qposadr[0]),
        omega_dof=(free + 3, free + 4, free + 5),
    )

"""Kinematics of the tripod hip (thesis 6.4): three actuators from the base ring to the leg.

The leg hangs from the base's centre (the hip) on two hinges, `hip_x` then `hip_y` (MuJoCo composes a
body's joints in order, so the leg's orientation in the base frame is Rx(qx) Ry(qy)), and slides along
its own axis by the axial travel s. Actuator i runs from base site b_i (radius R, at 120 degrees, in the
base plane) to leg site p_i (radius r, depth a below the hip, on the leg), so its length is

    l_i(qx, qy, s) = | b_i - Rx(qx) Ry(qy) (p_i - s e_z) |.

This is the tripod's inverse kinematics: a leg angle and an axial travel are three actuator lengths.
Its Jacobian dl/d(qx, qy, s) turns actuator forces into hip torques and axial force (the moment arms),
and back. Everything is written over `xp` (numpy or jax.numpy) with the design's numbers broadcast
over leading axes, so the MJX engine (one variant under vmap) and the native engine (the whole batch)
use the same code.
"""

from __future__ import annotations

import math
from typing import Any

from mjx_model.params import Design, _xp

ANGLES_RAD = tuple(2.0 * math.pi * i / 3.0 for i in range(3))
"""Angular positions of the three actuators on the ring (as mjcf.ANGLES_RAD)."""


def sites(d: Design, xp: Any = None) -> tuple[Any, Any]:
    """Base sites (..., 3, 3) in the base frame and leg sites (..., 3, 3) in the leg frame (home)."""
    xp = xp or _xp(d)
    cos = xp.asarray([math.cos(a) for a in ANGLES_RAD])
    sin = xp.asarray([math.sin(a) for a in ANGLES_RAD])
    rb = xp.asarray(d.base_radius_m)[..., None]
    rl = xp.asarray(d.leg_attach_radius_m)[..., None]
    depth = xp.asarray(d.actuator_attach_depth_m)[..., None]
    zero = xp.zeros_like(rb * cos)
    base = xp.stack([rb * cos, rb * sin, zero], axis=-1)
    leg = xp.stack([rl * cos, rl * sin, zero - depth], axis=-1)
    return base, leg


def sum_last(x: Any) -> Any:
    """x summed over its short last axis term by term, in order: elementwise arithmetic, which XLA fuses
    with what is around it, where a reduction or a small dot is a kernel of its own at every step."""
    out = x[..., 0]
    for i in range(1, x.shape[-1]):
        out = out + x[..., i]
    return out


def max_last(x: Any, xp: Any) -> Any:
    """x's largest entry over its short last axis, as `sum_last` adds."""
    out = x[..., 0]
    for i in range(1, x.shape[-1]):
        out = xp.maximum(out, x[..., i])
    return out


def matvec(a: Any, v: Any) -> Any:
    """a v for (..., m, n) a and (..., n) v, written out as `sum_last` adds."""
    out = a[..., :, 0] * v[..., None, 0]
    for j in range(1, a.shape[-1]):
        out = out + a[..., :, j] * v[..., None, j]
    return out


def rmatvec(a: Any, v: Any) -> Any:
    """a^T v for (..., n, m) a and (..., n) v, written out as `sum_last` adds."""
    out = a[..., 0, :] * v[..., 0, None]
    for j in range(1, a.shape[-2]):
        out = out + a[..., j, :] * v[..., j, None]
    return out


def _rotate(r: Any, p: Any) -> Any:
    """Points p (..., k, 3) rotated by r (..., 3, 3): (..., k, 3), each r p_k written out."""
    out = r[..., None, :, 0] * p[..., :, 0, None]
    for j in range(1, 3):
        out = out + r[..., None, :, j] * p[..., :, j, None]
    return out


def _rot(qx: Any, qy: Any, xp: Any) -> tuple[Any, Any, Any]:
    """Rx(qx) Ry(qy) and its derivatives by qx and by qy, each (..., 3, 3)."""
    cx, sx, cy, sy = xp.cos(qx), xp.sin(qx), xp.cos(qy), xp.sin(qy)
    z = xp.zeros_like(cx)

    def m(rows):
        return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)

    # Rx Ry = [[cy, 0, sy], [sx sy, cx, -sx cy], [-cx sy, sx, cx cy]]
    r = m([[cy, z, sy], [sx * sy, cx, -sx * cy], [-cx * sy, sx, cx * cy]])
    r_qx = m([[z, z, z], [cx * sy, -sx, -cx * cy], [sx * sy, cx, -sx * cy]])
    r_qy = m([[-sy, z, cy], [sx * cy, z, sx * sy], [-cx * cy, z, -cx * sy]])
    return r, r_qx, r_qy


def lengths(base: Any, leg: Any, qx: Any, qy: Any, s: Any, xp: Any) -> Any:
    """The three actuator lengths (..., 3) for hip angles qx, qy and axial travel s."""
    return kinematics(base, leg, qx, qy, s, xp)[0]


def kinematics(base: Any, leg: Any, qx: Any, qy: Any, s: Any, xp: Any) -> tuple[Any, Any]:
    """Actuator lengths (..., 3) and their Jacobian (..., 3, 3): column j is dl / d(qx, qy, s)[j]."""
    r, r_qx, r_qy = _rot(qx, qy, xp)
    e_z = xp.asarray([0.0, 0.0, 1.0])
    p = leg - xp.asarray(s)[..., None, None] * e_z  # leg sites with the axial travel, leg frame
    world = _rotate(r, p)  # leg sites in the base frame
    diff = base - world
    length = xp.sqrt(sum_last(diff**2))
    u = diff / length[..., None]  # unit vectors from leg site to base site
    # dl = -u . d(world): by qx, by qy (rotating the sites) and by s (world moves by -R e_z per unit s).
    d_qx = -sum_last(u * _rotate(r_qx, p))
    d_qy = -sum_last(u * _rotate(r_qy, p))
    d_s = sum_last(u * r[..., None, :, 2])
    return length, xp.stack([d_qx, d_qy, d_s], axis=-1)


def hip_angles(direction: Any, xp: Any) -> tuple[Any, Any]:
    """Hip angles (qx, qy) that point the leg (hip to foot) along unit `direction` (..., 3), base frame.

    The leg axis is Rx(qx) Ry(qy) (0, 0, -1) = (-sin qy, sin qx cos qy, -cos qx cos qy).
    """
    qy = -xp.arcsin(xp.clip(direction[..., 0], -1.0, 1.0))
    qx = xp.arctan2(direction[..., 1], -direction[..., 2])
    return qx, qy


def axial_travel(d: Design, extension_m: Any, xp: Any = None) -> Any:
    """Axial travel s at which all three actuators are `extension_m` longer than home (leg upright)."""
    xp = xp or _xp(d)
    dx = d.base_radius_m - d.leg_attach_radius_m
    home = xp.sqrt(dx**2 + d.actuator_attach_depth_m**2)
    return xp.sqrt(xp.maximum((home + extension_m) ** 2 - dx**2, 0.0)) - d.actuator_attach_depth_m


HIP_TORQUE_SHARE = 1.5
"""The pure torque (no net axial force) three actuators at 120 degrees with forces within +-F make about
the weakest horizontal axis, in units of F x the largest moment arm: 1.5 (axis through an actuator's
radial direction's perpendicular: arms -1, 1/2, 1/2 with forces -F, F/2, F/2); about the strongest axis,
sqrt(3). tests/test_raibert.py checks it by linear programming over every axis."""

"""Fixed-step integrators of the thesis models: RK4 for reference runs, semi-implicit Euler for the engine."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax


def rk4_step(f: Callable[[Any, Any], Any], t: Any, y: Any, h: Any) -> Any:
    """One classical Runge-Kutta step of y' = f(t, y) over h (y any pytree); error O(h^5) per step."""

    def axpy(a, dy, y0):
        return jax.tree.map(lambda y_, d_: y_ + a * d_, y0, dy)

    k1 = f(t, y)
    k2 = f(t + 0.5 * h, axpy(0.5 * h, k1, y))
    k3 = f(t + 0.5 * h, axpy(0.5 * h, k2, y))
    k4 = f(t + h, axpy(h, k3, y))
    return jax.tree.map(lambda y_, a, b, c, d: y_ + h / 6.0 * (a + 2.0 * b + 2.0 * c + d), y, k1, k2, k3, k4)


def rk4_trajectory(f: Callable[[Any, Any], Any], y0: Any, dt: float, n_steps: int) -> Any:
    """States at t = dt, 2 dt, ..., n_steps dt (leading axis n_steps) of y' = f(t, y) from y(0) = y0."""

    def body(carry, _):
        t, y = carry
        y1 = rk4_step(f, t, y, dt)
        return (t + dt, y1), y1

    _, ys = jax.lax.scan(body, (0.0, y0), None, length=n_steps)
    return ys


def semi_implicit_euler(q: Any, v: Any, a: Any, dt: float) -> tuple[Any, Any]:
    """v1 = v0 + dt a(q0, v0), q1 = q0 + dt v1: symplectic, so conservative springs keep a bounded error."""
    v1 = v + dt * a
    return q + dt * v1, v1

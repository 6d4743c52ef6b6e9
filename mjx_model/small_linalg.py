"""Small dense Cholesky factorisations, triangular solves and products written out as plain arithmetic.

MJX factors the mass matrix and the Newton solver's Hessian with `jax.scipy.linalg.cho_factor` and
`cho_solve` (three factorisations and six solves per step for the vertical hopper). On the CPU JAX lowers
each to a LAPACK call per variant of the batch: 78 us for a factorisation and its two solves of 512
3x3 matrices, against 3.6 us for the same arithmetic as elementwise operations over the batch
(measured in one process). `unrolled(fn)` rewrites fn's jaxpr, nested jit, while, cond and scan bodies
included, so that every such operation on a matrix of at most MAX_N rows is the textbook algorithm
(column-by-column Cholesky, forward and back substitution) in plain arithmetic, which vmap then batches.
Same algorithm, same operation order as LAPACK's unblocked kernels up to the summation order of the
dot products, so the results agree to round-off (tests/test_small_linalg.py).

MJX's many small products (10x10 mass matrix times a vector, the constraint Jacobian's rows) are
rewritten too, as a broadcast multiply and a sum over the contracted axes: XLA's CPU backend runs a
batched `dot_general` as one library call per product (or a YNNPACK kernel), where a multiply-and-sum
fuses with its neighbours into one pass over the batch.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax.extend import core as jcore
from jax.extend import source_info_util
from jax.extend.core import primitives as prims

MAX_N = 8
"""Largest matrix written out: the vertical hopper's 3x3. The 3D hopper's 10x10 keeps the library call:
written out, its engine steps about 1.15x faster but takes about twice as long to compile."""

MAX_DOT_K = 64
"""Largest contraction (the product of the contracted dimensions) of a product written out: above every
product of the hopper's step (at most its 10 degrees of freedom), where a multiply-and-sum is still one
short elementwise pass per output."""

_REWRITTEN = ("cholesky", "triangular_solve", "dot_general")
_CALLS = ("jit", "pjit", "closed_call", "core_call")


def unrolled(fn: Callable) -> Callable:
    """fn, traced once to a jaxpr and evaluated with its small Cholesky factorisations and triangular solves
    written out (see the module docstring); same signature and pytrees in and out."""

    @functools.wraps(fn)
    def wrapped(*args):
        closed, shape = jax.make_jaxpr(fn, return_shape=True)(*args)
        out = _eval(closed.jaxpr, closed.consts, jax.tree.leaves(args))
        return jax.tree.unflatten(jax.tree.structure(shape), out)

    return wrapped


def cholesky(a: jax.Array) -> jax.Array:
    """Lower Cholesky factor of a[..., n, n] from its lower triangle, column by column (LAPACK's potf2),
    entry by entry: under vmap each entry is one elementwise pass over the batch."""
    n = a.shape[-1]
    low: list[list[Any]] = [[None] * n for _ in range(n)]
    for j in range(n):
        pivot = jnp.sqrt(a[..., j, j] - _dot(low[j][:j], low[j][:j]))
        low[j][j] = pivot
        for i in range(j + 1, n):
            low[i][j] = (a[..., i, j] - _dot(low[i][:j], low[j][:j])) / pivot
    zero = jnp.zeros_like(a[..., 0, 0])
    return jnp.stack([jnp.stack([zero if x is None else x for x in row], -1) for row in low], -2)


def triangular_solve(
    a: jax.Array,
    b: jax.Array,
    *,
    left_side: bool,
    lower: bool,
    transpose_a: bool,
    conjugate_a: bool = False,
    unit_diagonal: bool,
) -> jax.Array:
    """`jax.lax.linalg.triangular_solve` by substitution: op(a) x = b (left_side) or x op(a) = b, op(a) = a
    or its transpose, a's other triangle ignored (real matrices: conjugate_a changes nothing)."""
    del conjugate_a
    n = a.shape[-1]
    # Solve t x = c row by row: t the effective left-hand matrix, c b's rows (its columns on the right).
    flip = transpose_a != (not left_side)  # the right side solves op(a)^T x^T = b^T
    t_lower = lower != flip

    def t(i: int, k: int) -> jax.Array:
        return (a[..., k, i] if flip else a[..., i, k])[..., None]

    c = [b[..., i, :] for i in range(n)] if left_side else [b[..., :, i] for i in range(n)]
    x: list[Any] = [None] * n
    for i in range(n) if t_lower else range(n - 1, -1, -1):
        known = range(i) if t_lower else range(i + 1, n)
        r = c[i] - _dot([t(i, k) for k in known], [x[k] for k in known])
        x[i] = r if unit_diagonal else r / t(i, i)
    return jnp.stack(x, -2 if left_side else -1)


def dot_general(
    lhs: jax.Array,
    rhs: jax.Array,
    *,
    dimension_numbers: Any,
    preferred_element_type: Any = None,
    **_precision_and_sharding: Any,
) -> jax.Array:
    """`jax.lax.dot_general` as a broadcast multiply and a sum over the contracted axes; the same output
    layout (batch, lhs free, rhs free) and dtype."""
    (lc, rc), (lb, rb) = dimension_numbers
    lf = [i for i in range(lhs.ndim) if i not in (*lc, *lb)]
    rf = [i for i in range(rhs.ndim) if i not in (*rc, *rb)]
    nb, nl, nr, nc = len(lb), len(lf), len(rf), len(lc)
    left = jnp.transpose(lhs, (*lb, *lf, *lc))
    left = left.reshape(left.shape[: nb + nl] + (1,) * nr + left.shape[nb + nl :])
    right = jnp.transpose(rhs, (*rb, *rf, *rc))
    right = right.reshape(right.shape[:nb] + (1,) * nl + right.shape[nb:])
    out = (left * right).sum(axis=tuple(range(nb + nl + nr, nb + nl + nr + nc)))
    return out if preferred_element_type is None else out.astype(preferred_element_type)


def _dot(u: list, v: list) -> Any:
    """sum_k u[k] v[k] in order (0 for empty lists), as LAPACK's unblocked kernels add."""
    return sum((p * q for p, q in zip(u, v, strict=True)), 0.0)


def _small(eqn: Any) -> bool:
    """Whether eqn is one of _REWRITTEN on floats small enough to write out (MAX_N, MAX_DOT_K)."""
    if eqn.primitive.name not in _REWRITTEN:
        return False
    aval = eqn.invars[0].aval
    if not jnp.issubdtype(aval.dtype, jnp.floating):
        return False
    if eqn.primitive.name == "dot_general":
        (contracted, _), _ = eqn.params["dimension_numbers"]
        return math.prod(aval.shape[i] for i in contracted) <= MAX_DOT_K
    return aval.shape[-1] <= MAX_N


def _contains(jaxpr: Any) -> bool:
    """Whether a jaxpr, nested ones included, holds an operation this module writes out."""
    for eqn in jaxpr.eqns:
        if _small(eqn):
            return True
        if any(_contains(sub) for sub in _sub_jaxprs(eqn.params)):
            return True
    return False


def _sub_jaxprs(params: dict) -> list:
    out = []
    for v in params.values():
        for x in v if isinstance(v, (tuple, list)) else (v,):
            if isinstance(x, jcore.ClosedJaxpr):
                out.append(x.jaxpr)
            elif isinstance(x, jcore.Jaxpr):
                out.append(x)
    return out


def _rewrite(closed: jcore.ClosedJaxpr) -> jcore.ClosedJaxpr:
    """A closed jaxpr with the same signature, its small factorisations and solves written out."""
    if not _contains(closed.jaxpr):
        return closed
    avals = [jax.ShapeDtypeStruct(v.aval.shape, v.aval.dtype) for v in closed.jaxpr.invars]
    return jax.make_jaxpr(lambda *xs: _eval(closed.jaxpr, closed.consts, xs))(*avals)


def _eval(jaxpr: Any, consts: list, args: list) -> list:
    """jax.core.eval_jaxpr with the rewrites: small cholesky and triangular_solve written out, calls
    inlined, while / cond / scan bodies rewritten in place."""
    env: dict = {}

    def read(v: Any) -> Any:
        return v.val if isinstance(v, jcore.Literal) else env[v]

    for v, x in zip(jaxpr.constvars, consts, strict=True):
        env[v] = x
    for v, x in zip(jaxpr.invars, args, strict=True):
        env[v] = x
    for eqn in jaxpr.eqns:
        with source_info_util.user_context(
            eqn.source_info.traceback,
            name_stack=source_info_util.current_name_stack() + eqn.source_info.name_stack,
        ):
            outs = _eval_eqn(eqn, [read(v) for v in eqn.invars])
        for v, x in zip(eqn.outvars, outs, strict=True):
            env[v] = x
    return [read(v) for v in jaxpr.outvars]


def _eval_eqn(eqn: Any, invals: list) -> list:
    """One equation's outputs, rewritten where it is (or holds) a small factorisation, solve or product."""
    name, params = eqn.primitive.name, eqn.params
    nested = any(_contains(sub) for sub in _sub_jaxprs(params))
    if name == "cholesky" and _small(eqn):
        return [cholesky(invals[0])]
    if name == "triangular_solve" and _small(eqn):
        return [triangular_solve(*invals, **params)]
    if name == "dot_general" and _small(eqn):
        return [dot_general(*invals, **params)]
    if name in _CALLS and nested:
        inner = params.get("jaxpr", params.get("call_jaxpr"))
        closed = inner if isinstance(inner, jcore.ClosedJaxpr) else jcore.ClosedJaxpr(inner, ())
        return _eval(closed.jaxpr, closed.consts, invals)
    if nested:
        params = _rewritten_params(eqn.primitive, params)
    with eqn.ctx.manager:
        ans = eqn.primitive.bind(*invals, **eqn.primitive.get_bind_params(params))
    return ans if eqn.primitive.multiple_results else [ans]


def _rewritten_params(primitive: Any, params: dict) -> dict:
    """A while, cond or scan's parameters with its bodies rewritten (same signatures); any other
    primitive's unchanged, so what it holds keeps the library call."""
    if primitive is prims.while_p:
        return {
            **params,
            "cond_jaxpr": _rewrite(params["cond_jaxpr"]),
            "body_jaxpr": _rewrite(params["body_jaxpr"]),
        }
    if primitive is prims.cond_p:
        return {**params, "branches": tuple(_rewrite(b) for b in params["branches"])}
    if primitive is prims.scan_p:
        return {**params, "jaxpr": _rewrite(params["jaxpr"])}
    return params

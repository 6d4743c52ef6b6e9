"""mjx_model.small_linalg against JAX's LAPACK-backed factorisations and solves, and its jaxpr rewrite.

Tolerances: the written-out algorithm is LAPACK's unblocked one, so the two differ only in the order
their dot products add up; on these well-conditioned matrices (condition number under 100) that is a
few units of the last place. 1e-13 relative (450 ulps) leaves room for the 10x10 case and no more.
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_model import small_linalg

TOL = 1e-13


def _spd(n: int, batch: int = 4, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((batch, n, n))
    return x @ np.swapaxes(x, -1, -2) + n * np.eye(n)


def _rel(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("n", [1, 2, 3, 6, 10])
def test_cholesky_matches_lapack(n):
    a = _spd(n)
    got = small_linalg.cholesky(jnp.asarray(a))
    assert _rel(got, jnp.linalg.cholesky(a)) < TOL
    assert np.all(np.triu(np.asarray(got), 1) == 0.0)  # the upper triangle is zero, as jnp's


def test_cholesky_reads_the_lower_triangle_only():
    a = _spd(3)
    garbage = a + np.triu(np.full((3, 3), 7.0), 1)  # upper triangle wrong: LAPACK ignores it
    assert _rel(small_linalg.cholesky(jnp.asarray(garbage)), jnp.linalg.cholesky(a)) < TOL


def test_cholesky_of_an_indefinite_matrix_is_not_finite():
    """MJX would turn a failed factorisation into a diverged variant; so must the written-out one."""
    a = np.diag([1.0, -1.0, 2.0])
    assert not np.all(np.isfinite(np.asarray(small_linalg.cholesky(jnp.asarray(a)))))


@pytest.mark.parametrize(
    "left_side,lower,transpose_a,unit_diagonal", list(itertools.product([True, False], repeat=4))
)
@pytest.mark.parametrize("n", [1, 3, 10])
def test_triangular_solve_matches_lapack(n, left_side, lower, transpose_a, unit_diagonal):
    low = np.asarray(jnp.linalg.cholesky(_spd(n)))
    a = low if lower else np.swapaxes(low, -1, -2)
    other = np.triu(np.ones((n, n)), 1) if lower else np.tril(np.ones((n, n)), -1)
    a = a + other  # the other triangle: ignored
    rng = np.random.default_rng(1)
    b = rng.standard_normal((4, n, 2) if left_side else (4, 2, n))
    flags = dict(left_side=left_side, lower=lower, transpose_a=transpose_a, unit_diagonal=unit_diagonal)
    want = jax.lax.linalg.triangular_solve(jnp.asarray(a), jnp.asarray(b), **flags)
    assert _rel(small_linalg.triangular_solve(jnp.asarray(a), jnp.asarray(b), **flags), want) < TOL


def _nested(a, b):
    """cho_factor / cho_solve inside jit, a while loop, a cond and a scan, as MJX's step holds them."""

    def solve(x):
        return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), x[..., None])[..., 0]

    def body(x, _):
        x = jax.lax.while_loop(lambda s: s[1] < 2, lambda s: (solve(s[0]) + s[0], s[1] + 1), (x, 0))[0]
        return jax.lax.cond(jnp.sum(x) > 0, solve, lambda y: -y, x), None

    return jax.jit(lambda b: jax.lax.scan(body, b, None, length=3)[0])(b)


def _eqns(jaxpr) -> list:
    """Every equation of a jaxpr, nested bodies included."""
    return list(jaxpr.eqns) + [
        s for e in jaxpr.eqns for sub in small_linalg._sub_jaxprs(e.params) for s in _eqns(sub)
    ]


def _primitives(jaxpr) -> set[str]:
    return {e.primitive.name for e in _eqns(jaxpr)}


@pytest.mark.parametrize("n", [3, small_linalg.MAX_N])
def test_unrolled_rewrites_nested_bodies_and_agrees(n):
    a, b = _spd(n)[0], np.random.default_rng(2).standard_normal(n)
    fast = small_linalg.unrolled(_nested)
    assert {"cholesky", "triangular_solve"} <= _primitives(jax.make_jaxpr(_nested)(a, b).jaxpr)
    assert not {"cholesky", "triangular_solve"} & _primitives(jax.make_jaxpr(fast)(a, b).jaxpr)
    assert _rel(fast(a, b), _nested(a, b)) < TOL
    batch_a, batch_b = _spd(n, 5, seed=3), np.random.default_rng(4).standard_normal((5, n))
    assert _rel(jax.vmap(fast)(batch_a, batch_b), jax.vmap(_nested)(batch_a, batch_b)) < TOL


def test_unrolled_keeps_the_library_call_for_large_matrices():
    n = small_linalg.MAX_N + 1
    a, b = _spd(n)[0], np.ones(n)
    fast = small_linalg.unrolled(_nested)
    assert "cholesky" in _primitives(jax.make_jaxpr(fast)(a, b).jaxpr)
    assert _rel(fast(a, b), _nested(a, b)) < TOL


def test_unrolled_derivative_matches():
    """Forward mode through the rewrite, for a symmetric matrix built from the parameter (as MJX's M is)."""
    x = np.random.default_rng(5).standard_normal((3, 3))

    def f(fn, s):
        a = (x + s * np.eye(3)) @ (x + s * np.eye(3)).T + 3.0 * np.eye(3)
        return fn(a, jnp.ones(3))

    slow = jax.jacfwd(lambda s: f(_nested, s))(0.3)
    fast = jax.jacfwd(lambda s: f(small_linalg.unrolled(_nested), s))(0.3)
    assert _rel(fast, slow) < 1e-12  # a derivative of a 3-deep solve chain: a few hundred ulps more


DOT_CASES = {
    # name: (lhs shape, rhs shape, ((lhs contracted, rhs contracted), (lhs batch, rhs batch)))
    "matrix-vector": ((10, 10), (10,), (((1,), (0,)), ((), ()))),
    "vector-matrix": ((5,), (5, 10), (((0,), (0,)), ((), ()))),
    "matrix-matrix": ((5, 10), (10, 3), (((1,), (0,)), ((), ()))),
    "transposed": ((10, 5), (10, 3), (((0,), (0,)), ((), ()))),
    "batched": ((4, 6, 3), (4, 3, 6), (((2,), (1,)), ((0,), (0,)))),
    "batch in the middle": ((6, 4, 3), (3, 4), (((2,), (0,)), ((1,), (1,)))),
    "two contracted": ((3, 6, 2), (2, 3, 5), (((0, 2), (1, 0)), ((), ()))),
    "outer product": ((4,), (3,), (((), ()), ((), ()))),
}


@pytest.mark.parametrize("case", DOT_CASES)
def test_dot_general_matches_xla(case):
    """Against lax.dot_general on every layout of MJX's products. Bound: two sums of k products in any
    order differ by at most 2 k eps sum |a_i b_i| (each is within k eps of the exact sum)."""
    lhs_shape, rhs_shape, dims = DOT_CASES[case]
    rng = np.random.default_rng(6)
    lhs, rhs = rng.standard_normal(lhs_shape), rng.standard_normal(rhs_shape)
    want = jax.lax.dot_general(jnp.asarray(lhs), jnp.asarray(rhs), dims)
    got = small_linalg.dot_general(jnp.asarray(lhs), jnp.asarray(rhs), dimension_numbers=dims)
    assert got.shape == want.shape and got.dtype == want.dtype
    scale = jax.lax.dot_general(jnp.abs(jnp.asarray(lhs)), jnp.abs(jnp.asarray(rhs)), dims)
    k = max(1, int(np.prod([lhs_shape[i] for i in dims[0][0]])))
    assert np.all(np.abs(np.asarray(got - want)) <= 2 * k * np.finfo(want.dtype).eps * np.asarray(scale))


def _products(a, m):
    """Small and large products inside a jit and a scan, as MJX's step holds them."""

    def body(x, _):
        return jnp.tanh(a @ x) + (m @ jnp.ones(m.shape[1])) @ (m[:, : x.shape[0]].T @ x), None

    return jax.jit(lambda x: jax.lax.scan(body, x, None, length=2)[0])(jnp.ones(a.shape[1]))


def test_unrolled_writes_out_small_products_only():
    rng = np.random.default_rng(7)
    a = rng.standard_normal((10, 10)) / 10
    m = rng.standard_normal((10, small_linalg.MAX_DOT_K + 1)) / 10  # its (10 x 65) @ (65,): kept
    fast = small_linalg.unrolled(_products)
    assert (
        len([e for e in _eqns(jax.make_jaxpr(_products)(a, m).jaxpr) if e.primitive.name == "dot_general"])
        == 4
    )
    kept = [e for e in _eqns(jax.make_jaxpr(fast)(a, m).jaxpr) if e.primitive.name == "dot_general"]
    assert [e.invars[0].aval.shape[-1] for e in kept] == [small_linalg.MAX_DOT_K + 1]
    assert _rel(fast(a, m), _products(a, m)) < TOL

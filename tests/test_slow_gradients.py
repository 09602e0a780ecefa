"""Heavy gradient checks (second order; each compiles large nested programs): the slow suite.

The default suite checks first derivatives of every output in every parameter (forward and
reverse) against finite differences and check_grads; here the same at second order.
"""
import jax
import jax.numpy as jnp
import pytest
from jax.test_util import check_grads

import jaxcouette as jc

pytestmark = pytest.mark.slow


def test_check_grads_solve_gas_second_order():
    """Both branches (a = 0.7 < a_th, 1.3 > a_th), second order forward, first order reverse."""

    @jax.jit
    def f(aa, al):
        s = jc.solve_gas(aa * jnp.array([0.7, 1.3]), alpha=al)
        return jnp.concatenate([s.gamma, s.eta, s.N, s.M, s.kappa, s.phi, s.a_c])

    check_grads(f, (1.0, 0.5), order=2, modes=("fwd",), atol=1e-6, rtol=1e-5, eps=1e-6)


def test_check_grads_solve_gas_reverse():
    """Reverse mode of every gas output, both branches (the default suite checks reverse mode through
    the impurity's nested roots and forward mode of every output against finite differences)."""

    @jax.jit
    def f(aa, al):
        s = jc.solve_gas(aa * jnp.array([0.7, 1.3]), alpha=al)
        return jnp.concatenate([s.gamma, s.eta, s.N, s.M, s.kappa, s.phi, s.a_c])

    check_grads(f, (1.0, 0.5), order=1, modes=("rev",), atol=1e-6, rtol=1e-5, eps=1e-6)


def test_impurity_second_order_gradient():
    """d²χ/dμ² by nested implicit-function rules vs a central difference of the first derivative."""
    g1 = jax.jit(jax.vmap(jax.grad(lambda mu: jc.solve_impurity(1.2, alpha=0.6, mass_ratio=mu).chi)))
    g2 = jax.jit(jax.grad(jax.grad(lambda mu: jc.solve_impurity(1.2, alpha=0.6, mass_ratio=mu).chi)))
    h = 1e-5
    d = g1(jnp.array([2.0 + h, 2.0 - h]))
    assert abs(float(g2(2.0)) - float(d[0] - d[1]) / (2 * h)) < 1e-6



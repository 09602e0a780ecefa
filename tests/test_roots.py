"""roots: safeguarded Newton (stopping rules, iteration counts), golden section, implicit rule."""
import jax
import jax.numpy as jnp
import numpy as np

import jaxcouette as jc
from jaxcouette.diagnostics import gamma_iterations
from jaxcouette.roots import golden_min, implicit_root, newton_bisect


def test_newton_simple_root_quadratic_stop():
    f = lambda x: x**3 - 2.0
    x, its = newton_bisect(f, jnp.array([0.0]), jnp.array([4.0]), jnp.array([1.0]), return_iterations=True)
    assert abs(float(x[0]) - 2.0 ** (1 / 3)) <= 4e-16 * 2.0 ** (1 / 3)
    assert int(its[0]) <= 8  # 1 -> 2^(1/3): quadratic convergence, no confirming iteration needed


def test_newton_bisection_fallback_and_bracket():
    # Newton from x0 = 0.1 on atan overshoots far outside [-1, 3]: bisection steps take over
    f = lambda x: jnp.arctan(x - 1.0)
    x = newton_bisect(f, jnp.array(-1.0), jnp.array(3.0), jnp.array(-0.9))
    assert abs(float(x) - 1.0) < 1e-15


def test_newton_double_root_not_accepted_early():
    # f = (x-1)^2 sign(x-1): linear convergence; the quadratic-convergence test must not stop it
    f = lambda x: (x - 1.0) * jnp.abs(x - 1.0)
    x = newton_bisect(f, jnp.array(0.0), jnp.array(3.0), jnp.array(2.5))
    assert abs(float(x) - 1.0) < 1e-7


def test_newton_residual_tolerance_stops_in_rounding_noise():
    # a root near 0 where the residual is pure rounding: with ftol the loop stops at once
    f = lambda x: 1e-3 * x + jax.lax.stop_gradient(1e-17 * jnp.sin(1e18 * x))
    _, its = newton_bisect(f, jnp.array(-1.0), jnp.array(1.0), jnp.array(1e-12), ftol=1e-16,
                           return_iterations=True)
    assert int(its) <= 3


def test_gas_newton_iterations_bounded():
    """Regression: with a pure step test (|step| <= 4e-16|γ|) the γ Newton bounced in rounding noise
    and 6.5-9 % of random shear rates hit the 60-iteration cap (mean 12); the chunk holding such a
    point paid 60 iterations for all its points. Now every point stops within 8 (mean ≈ 4)."""
    cp = jc.critical_point(z=0.25)
    ath = float(cp.a_th)
    rng = np.random.default_rng(3)
    a = np.concatenate([rng.uniform(1.001 * float(cp.a_c), 2.5, 512),
                        ath * (1 + np.array([-1e-9, -1e-12, 0.0, 1e-12, 1e-9])), [5.0, 20.0]])
    d = gamma_iterations(a, z=0.25)
    its = np.asarray(d.iterations)
    assert its.max() <= 8 and its.mean() < 5.0, (its.max(), its.mean())
    np.testing.assert_allclose(np.asarray(d.residual), 0.0, atol=1e-13 * float(np.max(a**2)))
    # the same roots as the public solver, to the rounding floor of γ (~eps a²/S absolute)
    np.testing.assert_allclose(np.asarray(d.gamma), np.asarray(jc.solve_gas(a, z=0.25).gamma), rtol=1e-13, atol=1e-15)


def test_golden_min_and_implicit_root():
    x, fx = golden_min(lambda x: (x - 0.3) ** 2 + 1.0, jnp.array(0.0), jnp.array(1.0), iters=80)
    assert abs(float(x) - 0.3) < 1e-7 and abs(float(fx) - 1.0) < 1e-14
    residual = lambda x, p: x**2 - p
    solve = lambda p: newton_bisect(lambda x: x**2 - p, jnp.zeros_like(p), 1.0 + p, 1.0 + 0 * p)
    root = lambda p: implicit_root(residual, solve, p)
    p = jnp.array(2.0)
    assert abs(float(root(p)) - np.sqrt(2.0)) < 1e-15
    assert abs(float(jax.grad(root)(p)) - 0.5 / np.sqrt(2.0)) < 1e-15
    assert abs(float(jax.grad(jax.grad(root))(p)) + 0.25 * 2.0**-1.5) < 1e-14

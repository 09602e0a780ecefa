"""``system=`` in place of the physical keywords, at every theory entry point (issue 24).

For each entry point: the system gives bit for bit the numbers of the keywords it stands for (also
with the keywords repeated at the system's values), a keyword that contradicts the system raises a
ValueError naming both values, and a System with several tracers puts the species on a trailing axis
(each column the single-tracer values). ``theory_at`` is the one evaluation of the theory at a system;
``System.theory`` is it.
"""
import dataclasses

import jax
import numpy as np
import pytest

import jaxcouette as jc
from jaxcouette import distribution, sweep
from jaxcouette.diagnostics import gamma_iterations
from jaxcouette.system import System, resolve

GAS = System.of(alpha=0.5, model="viscosity")
GAS_KW = dict(alpha=0.5, model="viscosity")
ONE = System.of(alpha=0.5, mass_ratio=2.0, size_ratio=1.5, alpha12=0.7)
ONE_KW = dict(alpha=0.5, mass_ratio=2.0, size_ratio=1.5, alpha12=0.7, model="gk")
TWO = System.of(alpha=0.5, mass_ratio=(2.0, 0.5), size_ratio=(1.5, 1.0), alpha12=0.7)
A = np.array([1.15, 1.3])  # above a_c of both presets at alpha = 0.5


def same(x, y):
    """Bit for bit (the same computation on the same shapes)."""
    lx, ly = jax.tree_util.tree_leaves(x), jax.tree_util.tree_leaves(y)
    assert len(lx) == len(ly)
    for u, v in zip(lx, ly):
        np.testing.assert_array_equal(np.asarray(u), np.asarray(v))


def close(x, y):
    """To rounding (one species column of a batch against the species alone: another shape, so XLA may
    vectorise the elementwise arithmetic differently)."""
    for u, v in zip(jax.tree_util.tree_leaves(x), jax.tree_util.tree_leaves(y)):
        np.testing.assert_allclose(np.asarray(u, float), np.asarray(v, float), rtol=1e-13, atol=1e-15)


# ------------------------------------------------------------------------ the same numbers
SLOW = pytest.mark.slow  # entry points whose (eager or unbucketed) programs no other default test compiles
GAS_CALLS = [
    ("solve_gas", lambda **k: jc.solve_gas(A, **k)),
    ("critical_point", lambda **k: jc.critical_point(**k)),
    ("threshold_shear", lambda **k: jc.threshold_shear(**k)),
    pytest.param("threshold_slope", lambda **k: jc.threshold_slope(**k), marks=SLOW),
    ("gas_rheology", lambda **k: jc.gas_rheology(0.05, a=1.0, **k)),
    pytest.param("gas_a2", lambda **k: jc.gas_a2(np.array([-0.01, 0.05]), **k), marks=SLOW),
    ("zeta_over_nu", lambda **k: jc.zeta_over_nu(**k)),
    pytest.param("gamma_iterations", lambda **k: gamma_iterations(A, **k), marks=SLOW),
    ("shear_grid", lambda **k: sweep.shear_grid(points=5, **k)),
    ("gas_table", lambda **k: sweep.gas_table(A, **k)),
]


@pytest.mark.parametrize("name, call", GAS_CALLS)
def test_gas_entry_points(name, call):
    by_kw = call(**GAS_KW)
    same(call(system=GAS), by_kw)
    same(call(system=GAS, alpha=0.5), by_kw)  # a keyword equal to the system's value is fine
    same(call(system=System.of(alpha=0.5, model="viscosity", mass_ratio=2.0)), by_kw)  # tracers ignored


@pytest.mark.parametrize("name, call", [p if isinstance(p, tuple) else p.values for p in GAS_CALLS])
def test_gas_entry_points_refuse_a_contradiction(name, call):
    with pytest.raises(ValueError, match=rf"{name}: alpha = 0.6 contradicts the system's alpha = 0.5"):
        call(system=GAS, alpha=0.6)
    with pytest.raises(ValueError, match=r"model = 'gk' contradicts the system's model = 'viscosity'"):
        call(system=GAS, model="gk")


def test_a_system_given_by_z():
    s = System(z=0.3)
    same(jc.solve_gas(A, system=s), jc.solve_gas(A, z=0.3))
    same(jc.critical_point(system=s, z=0.3), jc.critical_point(z=0.3))
    assert float(jc.zeta_over_nu(system=s)) == 0.3
    with pytest.raises(ValueError, match=r"z = 0.2 contradicts the system's z = 0.3"):
        jc.solve_gas(A, system=s, z=0.2)
    with pytest.raises(ValueError, match=r"alpha = 0.5 contradicts the system \(which gives z = 0.3\)"):
        jc.solve_gas(A, system=s, alpha=0.5)
    with pytest.raises(ValueError, match="gives z = 0.3, not alpha"):
        jc.solve_impurity(A, system=System(z=0.3, tracers=(jc.Tracer(2.0),)))
    # z of an alpha system: the system's z, as a keyword too
    same(jc.solve_gas(A, system=GAS, z=float(GAS.z_value)), jc.solve_gas(A, **GAS_KW))


IMPURITY_CALLS = [
    ("solve_impurity", lambda **k: jc.solve_impurity(A, **k)),
    pytest.param("impurity_rates", lambda **k: jc.impurity_rates(np.array([1.2, 1.6]), **k), marks=SLOW),
    pytest.param("impurity_residual", lambda **k: jc.impurity_residual(np.array([1.2, 1.6]), a=A, gamma=0.02, **k),
                 marks=SLOW),
]


@pytest.mark.parametrize("name, call", IMPURITY_CALLS)
def test_impurity_entry_points(name, call):
    by_kw = call(**ONE_KW)
    same(call(system=ONE), by_kw)
    same(call(system=ONE, mass_ratio=2.0, size_ratio=1.5, alpha12=0.7, model=jc.GK), by_kw)
    # several tracers: a trailing species axis, each column the single tracer's values
    many = call(system=TWO)
    for j in range(2):
        close(jax.tree_util.tree_map(lambda v: np.asarray(v)[..., j], many), call(system=TWO.select(j)))
    # one number standing for every species is equal when every species has it
    same(call(system=TWO, alpha12=0.7), many)


@pytest.mark.parametrize("name, call", [p if isinstance(p, tuple) else p.values for p in IMPURITY_CALLS])
def test_impurity_entry_points_refuse_a_contradiction(name, call):
    with pytest.raises(ValueError, match=rf"{name}: mass_ratio = 3.0 contradicts the system's mass_ratio = 2.0"):
        call(system=ONE, mass_ratio=3.0)
    with pytest.raises(ValueError, match=r"alpha12 = 0.5 contradicts the system's alpha12 = 0.7"):
        call(system=ONE, alpha12=0.5)
    with pytest.raises(ValueError, match=r"size_ratio = 1.0 contradicts the system's size_ratio = 1.5"):
        call(system=ONE, size_ratio=1.0)
    with pytest.raises(ValueError, match=r"model = 'viscosity' contradicts the system's model = 'gk'"):
        call(system=ONE, model="viscosity")
    with pytest.raises(ValueError, match="no tracer species"):
        call(system=GAS)
    with pytest.raises(ValueError, match=r"mass_ratio = 2.0 contradicts the system's mass_ratio = \[2.0, 0.5\]"):
        call(system=TWO, mass_ratio=2.0)


@pytest.mark.parametrize("name, call", [
    ("velocity_marginal", lambda c, **k: jc.velocity_marginal(c, component="y", a=1.2, **k)),
    ("velocity_distribution", lambda c, **k: jc.velocity_distribution(np.stack([c, -c], -1), a=1.2, **k)),
    ("velocity_density", lambda c, **k: jc.velocity_density(np.stack([c, -c, c], -1), a=1.2, **k)),
])
def test_distribution_entry_points(name, call):
    c = np.array([0.3, 1.1])
    same(call(c, system=GAS), call(c, **GAS_KW))
    by_kw = call(c, **ONE_KW)  # a system with a tracer: the tracer's distribution
    same(call(c, system=ONE), by_kw)
    with pytest.raises(ValueError, match=r"the distribution: alpha = 0.6 contradicts the system's alpha = 0.5"):
        call(c, system=ONE, alpha=0.6)
    many = call(c, system=TWO)
    assert many.shape == c.shape + (2,)
    close(many[..., 0], call(c, system=TWO.select(0)))


@pytest.mark.slow  # their programs are compiled by the slow tests of test_distribution.py
def test_other_distribution_functions():
    c = np.array([0.4])
    same(distribution.plane_marginal(c, angle=0.3, a=1.2, system=ONE),
         distribution.plane_marginal(c, angle=0.3, a=1.2, **ONE_KW))
    same(distribution.negative_gamma_tails(a=0.95, system=GAS), distribution.negative_gamma_tails(a=0.95, **GAS_KW))


def test_sweep_tables():
    s = System.of(alpha=0.5, mass_ratio=(2.0, 0.5))
    by_kw = sweep.impurity_table(A, alpha=0.5, mass_ratio=(2.0, 0.5))
    same(sweep.impurity_table(A, system=s), by_kw)
    table = sweep.theory_table(A, system=s)
    same({k: table[k] for k in by_kw}, by_kw)
    same({k: table[k] for k in sweep.gas_table(A, alpha=0.5)}, sweep.gas_table(A, alpha=0.5))
    with pytest.raises(ValueError, match=r"impurity_table: alpha12 = 0.4 contradicts the system's alpha12"):
        sweep.impurity_table(A, system=s, alpha12=0.4)


# ------------------------------------------------------------------------ theory_at
def test_theory_at_is_the_solvers_in_the_systems_shapes():
    th = jc.theory_at(A, system=TWO)
    same(th.gas, jc.solve_gas(A, alpha=0.5))
    same(th.impurity, jc.solve_impurity(A[:, None], alpha=0.5, alpha12=0.7, mass_ratio=np.array([2.0, 0.5]),
                                        size_ratio=np.array([1.5, 1.0])))
    assert th.impurity.chi.shape == (2, 2)
    one = jc.theory_at(A, system=ONE)
    same(one.impurity, jc.solve_impurity(A, **ONE_KW))
    assert jc.theory_at(A, system=GAS).impurity is None
    f = one.fields()
    assert {"gamma", "eta", "a_c", "chi", "eta1", "N1", "kappa1"} <= set(f) and "result" not in f
    same(TWO.theory(A), th)  # System.theory is theory_at
    # a sequence of systems, one per entry of a's leading axis (an ensemble)
    members = (ONE, dataclasses.replace(ONE, alpha=0.6, tracers=(jc.Tracer(2.0, 1.5, 0.7),)))
    aa = np.stack([A, A])
    ens = jc.theory_at(aa, system=members)
    for i, s in enumerate(members):
        np.testing.assert_allclose(ens.impurity.chi[i], jc.theory_at(A, system=s).impurity.chi, rtol=1e-12)
    with pytest.raises(ValueError, match="leading axis"):
        jc.theory_at(A[:1], system=members)
    with pytest.raises(ValueError, match="differ in model"):
        jc.theory_at(aa, system=(ONE, dataclasses.replace(ONE, model="viscosity")))


@pytest.mark.slow  # 60 s: the traced impurity programs (jit and grad) compile here
def test_theory_at_under_jit_and_grad():
    f = jax.jit(lambda a: jc.theory_at(a, system=ONE).impurity.chi)
    np.testing.assert_allclose(f(A), jc.theory_at(A, system=ONE).impurity.chi, rtol=1e-12)
    g = jax.grad(lambda a: jc.theory_at(a, system=ONE).impurity.chi)(1.2)
    g_kw = jax.grad(lambda a: jc.solve_impurity(a, **ONE_KW).chi)(1.2)
    assert float(g) == float(g_kw)


def test_a_traced_keyword_beside_a_system_is_refused():
    with pytest.raises(ValueError, match="traced value cannot be checked"):
        jax.jit(lambda al: jc.solve_gas(A, system=GAS, alpha=al).gamma)(0.5)


# ------------------------------------------------------------------------ the rule itself
def test_the_one_rule():
    assert resolve(None, "f", alpha=None, model=None, size_ratio=None) == dict(alpha=None, model="gk",
                                                                                size_ratio=1.0)
    r = resolve(TWO, "f", alpha=0.5, mass_ratio=(2.0, 0.5), size_ratio=None)
    assert r["alpha"] == 0.5 and np.array_equal(r["mass_ratio"], [2.0, 0.5]) and np.array_equal(r["size_ratio"],
                                                                                                [1.5, 1.0])
    assert resolve(ONE, "f", mass_ratio=np.float64(2.0))["mass_ratio"] == 2.0
    with pytest.raises(ValueError, match="system must be a jaxcouette.System"):
        resolve({"alpha": 0.5}, "f", alpha=None)
    with pytest.raises(ValueError, match=r"f: mass_ratio = 2.0 contradicts the system \(which gives no tracer species\)"):
        resolve(System.of(alpha=0.5), "f", mass_ratio=2.0)
    with pytest.raises(ValueError, match="solve_impurity: the system has no tracer species"):
        jc.solve_impurity(A, system=System.of(alpha=0.5), mass_ratio=2.0)
    assert jc.System is System and jc.Tracer is jc.system.Tracer


def test_one_place_for_z_of_alpha():
    """z = rho (1 - alpha)/2 and alpha = 1 - 2 z/rho: models.Laws, the presets' methods are it."""
    from jaxcouette.models import FAMILY

    for m in (jc.GK, jc.VISCOSITY, jc.CollisionModel("x", 1.3)):
        for al in (0.3, 0.5, 0.9):
            assert m.z(al) == FAMILY.z(al, m.rho) == m.rho * (1.0 - al) / 2.0
            assert abs(m.alpha(m.z(al)) - al) <= 2e-16
    with pytest.raises(ValueError, match="no inverse"):
        from jaxcouette.models import model_laws

        model_laws(jc.CustomModel("c", lambda al: al))[0].alpha(0.2, 1.0)

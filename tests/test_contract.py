"""The public contract, checked across the whole package (issue: one public contract).

* one parameter dialect: keyword-only after the first argument, the same names everywhere
  (``alpha``/``z`` with ``model``, ``alpha12``, ``mass_ratio``, ``size_ratio``);
* NamedTuple pytree results with a ``result`` code and its ``converged`` shorthand;
* the edges: empty batches give empty results, messages show the value as the user wrote it,
  non-numeric input is refused;
* no private name crosses a module boundary, nor is used by tests, benchmarks or examples.
"""
import ast
import inspect
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcouette as jc

ROOT = pathlib.Path(__file__).resolve().parents[1]
FORBIDDEN_NAMES = {"mu", "omega", "mass", "size", "restitution"}
# functions whose positional arguments are the mathematical variables of the function itself
MATH_POSITIONAL = {"F0m": 3, "F1m": 3, "heat_flux_integrals": 3}


def _public_functions():
    return {n: getattr(jc, n) for n in jc.__all__ if inspect.isfunction(getattr(jc, n))}


def test_keyword_only_and_one_dialect():
    for name, fn in _public_functions().items():
        params = list(inspect.signature(fn).parameters.values())
        npos = MATH_POSITIONAL.get(name, 1)
        for p in params[npos:]:
            assert p.kind is inspect.Parameter.KEYWORD_ONLY, (name, p.name)
        names = {p.name for p in params}
        assert not names & FORBIDDEN_NAMES, (name, names & FORBIDDEN_NAMES)
        if {"alpha", "z"} <= names or "model" in names:
            assert "model" in names, name
    # the collision-model laws speak the same dialect
    for model in (jc.GK, jc.CustomModel("c", lambda al: al, lambda chi, **kw: (1, 1, 1))):
        p = inspect.signature(model.rates).parameters
        assert [n for n in p if n != "chi"] == ["alpha", "alpha12", "mass_ratio", "size_ratio"]
    with pytest.raises(TypeError):
        jc.threshold_shear(0.25)  # keyword-only: positional z is refused
    with pytest.raises(TypeError):
        jc.zeta_over_nu(0.5, "gk")


def test_results_are_namedtuples_with_result_codes():
    sols = [jc.solve_gas(1.0, alpha=0.5), jc.solve_impurity(1.0, alpha=0.5, mass_ratio=2.0),
            jc.critical_point(alpha=0.5)]
    for s in sols:
        assert isinstance(s, tuple) and hasattr(s, "_fields")
        assert "result" in s._fields and "converged" in s._fields
        assert int(s.result) == jc.Result.SUCCESS and bool(s.converged)
        assert jax.tree_util.tree_structure(s).num_leaves == len(jax.tree_util.tree_leaves(s))
    for r in (jc.gas_rheology(0.05, a=1.0, alpha=0.5), jc.impurity_rates(1.5, alpha=0.5, mass_ratio=2.0),
              jc.heat_flux_integrals(0.1, 0.25, 1.0)):
        assert hasattr(r, "_fields")
    assert jc.Result(3).name == "INVALID_INPUT"


def test_empty_batches_give_empty_results():
    e = jnp.zeros(0)
    s = jc.solve_gas(e, alpha=0.5)
    assert all(np.shape(v) == (0,) for v in s)
    i = jc.solve_impurity(e, alpha=0.5, mass_ratio=2.0)
    assert i.chi.shape == (0,) and i.gas.gamma.shape == (0,) and i.result.shape == (0,)
    assert jc.solve_gas(jnp.zeros((0, 3)), alpha=jnp.array([0.3, 0.5, 0.7])).gamma.shape == (0, 3)
    assert jc.F0m(e, 0.25, 0).shape == (0,)
    assert jc.gas_a2(e, alpha=0.5).shape == (0,)
    assert jc.critical_point(z=e).a_c.shape == (0,)
    assert jc.threshold_shear(alpha=e).shape == (0,)
    assert jax.jit(lambda a: jc.solve_gas(a, alpha=0.5).gamma)(e).shape == (0,)


@pytest.mark.parametrize("call, text", [
    (lambda: jc.solve_gas(1.0, alpha=0), r"alpha must lie in \(0, 1\], got 0$"),
    (lambda: jc.solve_gas(1.0, alpha=np.float64(0.0)), r"got 0\.0$"),
    (lambda: jc.solve_gas(1.0, alpha=jnp.asarray(2.0)), r"got 2\.0$"),
    (lambda: jc.solve_gas(np.array([1.0, -2.0]), alpha=0.5), r"a must lie in \[0, inf\), got -2\.0 \(at index 1\)"),
    (lambda: jc.solve_impurity(1.0, alpha=0.5, mass_ratio=-3), r"mass_ratio must lie in \(0, inf\), got -3$"),
    (lambda: jc.impurity_rates(1.0, alpha=0.5, mass_ratio=2.0, size_ratio=0), r"size_ratio .* got 0$"),
    (lambda: jc.critical_point(z=-1), r"z must lie in \[0, inf\), got -1$"),
])
def test_messages_show_the_value_as_typed(call, text):
    with pytest.raises(ValueError, match=text):
        call()


@pytest.mark.parametrize("bad", ["1.0", None, True, 1 + 2j, ["1", "2"], object()])
def test_non_numeric_input_is_refused(bad):
    calls = [
        ("a", lambda: jc.solve_gas(bad, alpha=0.5)),
        ("alpha", lambda: jc.solve_gas(1.0, alpha=bad)),
        ("mass_ratio", lambda: jc.solve_impurity(1.0, alpha=0.5, mass_ratio=bad)),
        ("y", lambda: jc.F0m(bad, 0.25, 0)),
        ("gamma", lambda: jc.gas_a2(bad, alpha=0.5)),
        ("chi", lambda: jc.impurity_rates(bad, alpha=0.5, mass_ratio=2.0)),
    ]
    for name, call in calls:
        if bad is None and name == "alpha":
            continue  # alpha=None means "give z instead": the "exactly one" error
        with pytest.raises(ValueError, match=name):
            call()


def _private_uses(path):
    """(line, text) of private names imported from jaxcouette modules or read as attributes of them."""
    tree = ast.parse(path.read_text())
    jc_names, out = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            ours = node.level > 0 or mod.split(".")[0] == "jaxcouette"
            if not ours:
                continue
            for al in node.names:
                if al.name.startswith("_") and not al.name.startswith("__"):
                    out.append((node.lineno, f"from {'.' * node.level}{mod} import {al.name}"))
                else:
                    jc_names.add(al.asname or al.name)
        elif isinstance(node, ast.Import):
            for al in node.names:
                if al.name.split(".")[0] == "jaxcouette":
                    jc_names.add((al.asname or al.name).split(".")[0])
        elif (isinstance(node, ast.Assign) and isinstance(node.value, ast.Subscript)
              and "jaxcouette" in ast.unparse(node.value.slice)):  # X = sys.modules["jaxcouette..."]
            jc_names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                and isinstance(node.value, ast.Name) and node.value.id in jc_names
                and node.attr not in ("_replace", "_fields", "_asdict")):
            out.append((node.lineno, f"{node.value.id}.{node.attr}"))
    return out


def test_no_private_names_cross_module_boundaries():
    files = sorted((ROOT / "jaxcouette").rglob("*.py"))
    files += sorted(p for d in ("tests", "benchmarks", "examples") for p in (ROOT / d).rglob("*.py"))
    bad = {str(p.relative_to(ROOT)): u for p in files if (u := _private_uses(p))}
    assert not bad, bad

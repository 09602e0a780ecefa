"""The program store (jaxcouette.programs): traced programs kept on disk, found again by a fresh
process, identical results, corruption and unstable keys handled; the program counter."""
import pathlib
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcouette as jc
from jaxcouette import programs
from jaxcouette.programs import ProgramCounter, stored_jit

TRACED = []


def toy():
    """A fresh function object each call: JAX's in-process trace cache does not know it (as in a
    new process), the store does (same name, statics and shapes)."""
    def _toy(x, n):
        TRACED.append(1)  # runs only when the function is traced
        return {"s": jnp.sum(jnp.sin(x) * n), "v": jnp.cos(x) ** n}
    return _toy


@pytest.fixture()
def store(tmp_path, monkeypatch):
    """A private store directory (the session's store is left alone)."""
    with programs.use_store(tmp_path):
        yield tmp_path


def test_a_second_process_finds_the_program_instead_of_tracing(store):
    x = np.linspace(0.0, 1.0, 5)
    TRACED.clear()
    out1 = stored_jit(toy(), static_argnums=1, name="toy")(x, 3)
    assert len(TRACED) == 1
    files = list(store.glob("toy-*.exported"))
    assert len(files) == 1
    TRACED.clear()
    fresh = stored_jit(toy(), static_argnums=1, name="toy")
    out2 = fresh(x, 3)
    assert TRACED == []  # deserialised, not traced
    np.testing.assert_array_equal(out1["s"], out2["s"])
    np.testing.assert_array_equal(out1["v"], out2["v"])
    # another static value or shape is another program
    fresh(x, 2)
    fresh(np.linspace(0, 1, 6), 3)
    assert len(list(store.glob("toy-*.exported"))) == 3


def test_corrupt_or_foreign_files_are_replaced(store):
    x = np.linspace(0.0, 1.0, 5)
    ref = stored_jit(toy(), static_argnums=1, name="toy")(x, 3)
    (path,) = store.glob("toy-*.exported")
    path.write_bytes(path.read_bytes()[:100])  # truncated (a writer killed half way)
    TRACED.clear()
    out = stored_jit(toy(), static_argnums=1, name="toy")(x, 3)
    assert len(TRACED) == 1  # traced again
    np.testing.assert_array_equal(out["s"], ref["s"])
    TRACED.clear()
    stored_jit(toy(), static_argnums=1, name="toy")(x, 3)
    assert TRACED == []  # the file was healed


def test_unstable_static_arguments_are_not_stored(store):
    class Opaque:  # default repr carries an address: not the same key in another process
        pass

    stored_jit(lambda x, o: x * 2.0, static_argnums=1, name="opaque")(np.ones(3), Opaque())
    assert list(store.glob("opaque-*")) == []


def test_inside_a_trace_the_plain_program_runs(store):
    f = stored_jit(toy(), static_argnums=1, name="toy")
    g = jax.grad(lambda x: f(x, 3)["s"])(jnp.linspace(0.0, 1.0, 5))
    np.testing.assert_allclose(g, 3 * np.cos(np.linspace(0.0, 1.0, 5)), rtol=1e-14)
    assert list(store.glob("toy-*")) == []  # nothing exported for traced calls


def test_store_off_without_cache():
    with programs.use_store(None):
        assert programs.store_status()["dir"] is None
        TRACED.clear()
        out = stored_jit(toy(), static_argnums=1, name="toy")(np.ones(3), 2)
    assert len(TRACED) == 1 and np.isfinite(out["s"])


def test_stored_solver_programs_give_the_plain_programs_results_bit_for_bit():
    """The exported gas and chi programs (what a fresh process runs) against the plain jit of the
    same functions on the same inputs: identical arrays."""
    from jaxcouette import gas, impurity
    from jaxcouette.models import FAMILY
    from jaxcouette.quadrature import get_rule

    r = get_rule("default")
    a = np.linspace(0.65, 2.0, 8)
    z = np.full(8, 0.25)
    gc, a2c, _ = jc.critical.critical_for(z, r)
    s1 = gas.solve_gas_given_critical(a, z, gc, a2c, r)
    s2 = gas.solve_gas_given_critical.jitted(a, z, gc, a2c, r)
    for k in ("gamma", "eta", "N", "kappa", "ambiguity"):
        np.testing.assert_array_equal(getattr(s1, k), getattr(s2, k), err_msg=k)
    args = (a, np.full(8, 0.5), np.full(8, 0.7), np.full(8, 2.0), np.full(8, 1.0), np.asarray(s1.gamma),
            np.asarray(s1.result), np.full(8, 5.0 / 3.0))
    c1 = impurity.chi_program(*args, FAMILY, r)
    c2 = impurity.chi_program.jitted(*args, FAMILY, r)
    for k in ("chi", "eta1", "N1", "M1", "kappa1"):
        np.testing.assert_array_equal(c1[k], c2[k], err_msg=k)


@pytest.mark.slow  # two fresh processes, the first compiling into an empty cache
def test_a_fresh_process_traces_none_of_the_solver_programs(tmp_path):
    """Two fresh processes with one cache directory: the second traces only trivial wrappers and
    compiles nothing new (cache hits), and gets the same numbers."""
    code = textwrap.dedent("""
        import json, jax
        jax.config.update("jax_enable_x64", True)
        import jaxcouette as jc
        from jaxcouette.programs import ProgramCounter
        with ProgramCounter() as pc:
            g = float(jc.solve_gas(1.2, alpha=0.5).gamma)
            c = float(jc.solve_impurity(1.2, alpha=0.5, mass_ratio=2.0, model="viscosity").chi)
        print(json.dumps(dict(g=g, c=c, traces=pc.traces, seconds=pc.times["traces"])))
    """)
    import json
    import os

    env = dict(os.environ, JAXCOUETTE_CACHE_DIR=str(tmp_path))
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    run = lambda: json.loads(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,  # noqa: E731
                                            text=True, check=True).stdout.strip().splitlines()[-1])
    first, second = run(), run()
    assert (first["g"], first["c"]) == (second["g"], second["c"])
    assert list(pathlib.Path(tmp_path, "jaxcouette-programs").glob("solve_chi-*.exported"))
    # the second process traces only the wrappers of the stored programs (and tiny host helpers)
    assert second["seconds"] < 0.25 * first["seconds"], (first, second)


def test_program_counter_counts_a_new_program():
    with ProgramCounter() as pc:
        jax.jit(lambda x: x * 3.0 + 1.0)(np.arange(7.0))
    assert pc.traces >= 1 and pc.compiles >= 1


def test_a_preset_is_a_number_not_a_program():
    """After the "gk" solves, "viscosity" (and any CollisionModel) traces and compiles nothing."""
    jc.solve_impurity(np.array([0.9, 1.2]), alpha=0.5, mass_ratio=2.0)
    with ProgramCounter() as pc:
        v = jc.solve_impurity(np.array([1.3, 1.5]), alpha=0.5, mass_ratio=2.0, model="viscosity")
        o = jc.solve_impurity(np.array([1.3, 1.5]), alpha=0.5, mass_ratio=2.0, model=jc.CollisionModel("x", 1.3))
    assert (pc.traces, pc.compiles) == (0, 0), pc
    assert np.all(v.converged) and np.all(o.converged) and not np.allclose(v.chi, o.chi)


def test_cli_warmup_builds_the_programs(monkeypatch, capsys):
    """``jaxcouette warmup`` builds the solve and fitting programs (here one small fitting program,
    the one tests/test_fit.py also uses) and says where they are kept."""
    from jaxcouette import cli
    from jaxcouette.fit import warmup

    monkeypatch.setattr(warmup, "WARM_FITS", (("gas", ("alpha",), 8),))
    assert cli.main(["warmup"]) == 0
    out = capsys.readouterr().out
    assert "[warmup] fit of 8 gas points" in out and "jaxcouette-programs" in out and "done: 2 steps" in out

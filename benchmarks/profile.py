"""Where the time of a γ(a) solve goes: cost per quadrature node of each ingredient, and the
Newton iteration counts (the numbers quoted in README_BENCH.md §2).

Usage: python benchmarks/profile.py [--n 4096]
"""
import argparse

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.scipy.special import dawsn, erfcx  # noqa: E402

import jaxcouette as jc  # noqa: E402
from jaxcouette import roots, special  # noqa: E402
from jaxcouette.critical import critical_core  # noqa: E402
from jaxcouette.gas import gamma_bracket  # noqa: E402
from jaxcouette.metadata import machine_line  # noqa: E402
from jaxcouette.quadrature import get_rule  # noqa: E402

from common import timed  # noqa: E402  (benchmarks/common.py)


def per_node(f, x, repeats=5):
    """Nanoseconds per element of the jitted ``f`` (best of ``repeats``, common.timed)."""
    return timed(jax.jit(f), x, repeats=repeats).steady / x.size * 1e9


def newton_counts(n, rule="default", **kw):
    z = jnp.asarray(0.25)
    gc, a2c, _ = critical_core(z, get_rule(rule))
    a = jnp.asarray(np.random.default_rng(0).uniform(1.02 * float(jnp.sqrt(a2c)), 2.5, n))
    f, lo, hi, x0, ftol = gamma_bracket(a, jnp.full_like(a, 0.25), gc, get_rule(rule))
    kw = {"ftol": ftol, **kw}
    _, its = jax.jit(lambda: roots.newton_bisect(f, lo, hi, x0, return_iterations=True, **kw))()
    return np.asarray(its)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=4096)
    args = ap.parse_args(argv)
    print(f"# machine: {machine_line()}")
    # psi = (x - 3.5)/10 below: both signs, ~3 % of the nodes in the series range |psi| < 0.01
    x = jnp.asarray(np.random.default_rng(0).uniform(0.1, 7.0, (1024, 128)))
    rows = [
        ("erfcx (jax.scipy)", lambda x: erfcx(x)),
        ("erfcx (Cody, used by A)", lambda x: special.erfcx(x)),
        ("dawsn", lambda x: dawsn(x)),
        ("exp", jnp.exp),
        ("series branch only (|psi| < 0.01)", lambda x: special.gaussian_averages(x * 1e-3, ("Phi2m1",))),
        ("sigma kernel", lambda x: special.sigma_kernel(x, 0.25)),
        ("averages A-1, Phi2-1", lambda x: special.gaussian_averages((x - 3.5) * 0.1, ("Am1", "Phi2m1"))),
        ("averages A-1, Phi2-1 + JVP", lambda x: jax.jvp(
            lambda p: special.gaussian_averages(p, ("Am1", "Phi2m1")), ((x - 3.5) * 0.1,), (jnp.ones_like(x),))),
    ]
    print("| ingredient | ns per node |")
    print("|---|---|")
    for name, f in rows:
        print(f"| {name} | {per_node(f, x):.1f} |")
    its = newton_counts(args.n)
    old = newton_counts(args.n, ftol=0.0, accept=0.0)
    print()
    print(f"Newton iterations per point ({args.n} shear rates, z = 0.25, both branches):")
    print(f"  stopping rule now (quadratic-convergence + residual test): mean {its.mean():.2f}, max {its.max()}")
    print(f"  step test only (|step| <= 4e-16|x|):                     mean {old.mean():.2f}, max {old.max()}, "
          f"{np.mean(old >= 60) * 100:.1f} % at the 60-iteration cap")
    a = jnp.asarray(np.random.default_rng(1).uniform(0.63, 2.5, args.n))
    for rule in ("fast", "default", "precise"):
        f = jax.jit(lambda a, rule=rule: jc.solve_gas(a, alpha=0.5, rule=rule, errors="nan").gamma)
        print(f"  solve_gas γ only [{rule}]: {timed(f, a, repeats=1).steady / args.n * 1e6:.1f} µs per point")


if __name__ == "__main__":
    main()

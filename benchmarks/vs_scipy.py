"""jaxcouette against the obvious SciPy script (quad + brentq), measured side by side in one run.

What is compared (preset "gk", alpha = 0.5 so z = 0.25; impurity alpha12 = 0.5, mu = 2, omega = 1):

* F_{0,m}: accuracy at a set of (y, z, m) points and time per evaluation;
* gamma(a): time per point for batches of 10, 10^3, 10^5 shear rates drawn uniformly from
  [1.02 a_c, 2.5] (both branches), accuracy against 30-digit mpmath on a subsample;
* gradients d gamma/da and d gamma/d alpha: SciPy by central finite differences (2 extra solves per
  parameter), jaxcouette by implicit differentiation (custom_jvp): two forward-mode JVPs of the
  batched ``solve_gas`` call sharing one primal solve;
* chi(a) (impurity temperature ratio).

jaxcouette side: ``jax.jit`` of the public batched call (``solve_gas(a, alpha=...).gamma``,
``solve_impurity(...).chi``), which blocks the batch internally; timed after a warm-up call.

SciPy reference ("careful researcher script"): the stable Gaussian average
A = sqrt(pi) theta erfcx(theta) (psi > 0), 2 theta~ dawsn(theta~) (psi < 0), 25-term series for
|psi| < 0.01; each F by ``quad`` on [0, 64] with points=[0.25, 1, 4, 16] plus ``quad`` on
[64, inf), epsabs = 1e-14, epsrel = 1e-11; gamma by ``brentq`` on a^2(gamma) - a^2 (bracket
[0, (a^2 - a_th^2)/3] doubled above a_th, [gamma_c, 0] below; gamma_c from
``jaxcouette.critical_point``, computed once per z and not counted); chi by ``brentq`` on
R(ln chi) over [ln 1e-3, ln 1e3] (docs/theory.md §7.3).

For the batches of 10^3 and 10^5 the SciPy side (pure Python loop, cost strictly linear in the
batch) is timed on a random subsample and reported per point; the table says how many points.

Usage::

    python benchmarks/vs_scipy.py            # full sizes (about 15 min on 2 cores)
    python benchmarks/vs_scipy.py --quick    # CI-sized run
    python benchmarks/vs_scipy.py --out out/bench

Writes ``vs_scipy.csv``, ``vs_scipy_accuracy.csv`` and ``vs_scipy.png`` into ``--out``.
"""
from __future__ import annotations

import argparse
import csv
import functools
import math
import os

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import mpmath as mp  # noqa: E402
import numpy as np  # noqa: E402

import common  # noqa: E402
import jaxcouette as jc  # noqa: E402

import reference as ref  # noqa: E402  (tests/references/reference.py, on the path through common)

ALPHA = 0.5
Z = (1.0 - ALPHA) / 2.0  # preset "gk"
MU, OMEGA, ALPHA12 = 2.0, 1.0, 0.5
A_MAX = 2.5

# ============================================================================ SciPy script and mpmath
# Both come from tests/references/reference.py (written from the formulas, independent of the package's
# numerics); gamma_c for the SciPy brentq bracket is the package's (computed once per z, not timed).
sp_F = ref.F_sp


@functools.lru_cache(maxsize=None)
def _gamma_c(z):
    return float(jc.critical_point(z=z).gamma_c)


def sp_gamma(a, z=Z):
    """gamma(a) by brentq on a^2(gamma) - a^2 (both branches)."""
    return ref.gamma_sp(a, z, gamma_c=_gamma_c(z) if a * a < 1.5 * z * (1 + z) ** 2 else None)


def sp_gamma_grad(a, alpha=ALPHA, h_a=1e-6, h_al=1e-6):
    """(d gamma/da, d gamma/d alpha) by central finite differences (4 extra solves)."""
    z = lambda al: (1.0 - al) / 2.0  # noqa: E731
    ga = (sp_gamma(a + h_a, z(alpha)) - sp_gamma(a - h_a, z(alpha))) / (2 * h_a)
    gal = (sp_gamma(a, z(alpha + h_al)) - sp_gamma(a, z(alpha - h_al))) / (2 * h_al)
    return ga, gal


def sp_chi(a, z=Z):
    """chi(a): gas gamma by brentq, then brentq on R(ln chi) over [ln 1e-3, ln 1e3]."""
    return ref.chi_sp(a, z, alpha=ALPHA, alpha12=ALPHA12, mass_ratio=MU, size_ratio=OMEGA, gamma=sp_gamma(a, z))


mp.mp.dps = ref.DPS


def mp_gamma(a, g0, z=Z):
    return ref.gamma_mp(a, z, g0)


def mp_gamma_grad(a, g, z=Z, h=mp.mpf("1e-9")):
    """Implicit-function derivatives at 30 digits: dg/da = 2a/a2_g, dg/dalpha = a2_z/(2 a2_g)."""
    g, z = mp.mpf(g), mp.mpf(z)
    a2g = (ref.a2_mp(g + h, z) - ref.a2_mp(g - h, z)) / (2 * h)
    a2z = (ref.a2_mp(g, z + h) - ref.a2_mp(g, z - h)) / (2 * h)
    return 2 * mp.mpf(a) / a2g, a2z / (2 * a2g)


def mp_chi(a, g, chi0):
    return ref.chi_mp(a, g, chi0, alpha=ALPHA, alpha12=ALPHA12, mass_ratio=MU, size_ratio=OMEGA)


# ============================================================================ jaxcouette side
def make_jax_fns(rule="default"):
    """The calls a user writes: ``solve_gas`` on the whole batch (blocked internally), jitted.

    The gradient (dγ/da, dγ/dα) per point is two forward-mode JVPs sharing one primal solve
    (``vmap`` over the two tangents; implicit-function rule). Under ``jit`` only the returned
    outputs are computed (XLA drops the unused rheology).
    """
    def gamma(a, alpha):
        return jc.solve_gas(a, alpha=alpha, errors="nan", rule=rule).gamma

    def grad(a, alpha):
        tangents = (jnp.stack([jnp.ones_like(a), jnp.zeros_like(a)]), jnp.array([0.0, 1.0]))
        d = jax.vmap(lambda ta, tal: jax.jvp(gamma, (a, alpha), (ta, tal))[1])(*tangents)
        return d[0], d[1]

    return jax.jit(gamma), jax.jit(grad)


def make_jax_chi(rule="default"):
    def chi(a, alpha):
        return jc.solve_impurity(a, alpha=alpha, alpha12=ALPHA12, mass_ratio=MU, size_ratio=OMEGA, errors="nan",
                                 rule=rule).chi

    return jax.jit(chi)


def time_jax(fn, *args, repeats=3):
    """(compile+first-run time minus steady time, steady time) of fn(*args)."""
    t = common.timed(fn, *args, repeats=repeats)
    return t.compile, t.steady


time_py = common.timed_py


def relerr(x, ref):
    x = np.asarray(x, dtype=float)
    ref = np.asarray([float(r) for r in ref])
    return float(np.max(np.abs(x - ref) / np.maximum(np.abs(ref), 1e-300)))


# ============================================================================ main
def machine_info():
    return common.machine()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="CI-sized run")
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--rules", default="default,precise", help="comma-separated jaxcouette quadrature levels")
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    quick = args.quick
    batches = [10, 1000] if quick else [10, 1000, 100_000]
    n_sub = 4 if quick else 20  # SciPy subsample for batches > 10
    n_sub_grad = 2 if quick else 6
    n_mp = 2 if quick else 4
    rng = np.random.default_rng(12345)
    info = machine_info()
    print("# machine:", info, "(shared machine: other jobs may run concurrently)")
    cp = jc.critical_point(z=Z)
    gc, ac = float(cp.gamma_c), float(cp.a_c)
    a_lo = 1.02 * ac
    print(f"# gk, alpha={ALPHA}, z={Z}, a_th={math.sqrt(1.5 * Z * (1 + Z) ** 2):.6f}, a_c={ac:.6f}, gamma_c={gc:.6f}")
    print(f"# shear rates uniform in [{a_lo:.4f}, {A_MAX}]")

    rows = []  # table rows
    acc_rows = []

    rules = args.rules.split(",")

    # ---------------------------------------------------------------- F_{0,m} accuracy and speed
    fpts = [(0.01, 0.25, 0), (0.1, 0.0, 2), (1.0, 0.5, 4), (10.0, 0.05, 1), (-0.05, 0.25, 2), (-0.02, 0.25, 0)]
    if quick:
        fpts = fpts[::2]
    mp_vals = [ref.F_float_mp(0, m, y, z) for (y, z, m) in fpts]
    sp_vals = [sp_F(0, m, y, z) for (y, z, m) in fpts]
    e_sp_F = max(abs(s_ - r) / abs(r) for s_, r in zip(sp_vals, mp_vals))
    e_jx_F = {}
    for rule in rules:
        jx_vals = [float(jc.F0m(y, z, m, rule=rule)) for (y, z, m) in fpts]
        for (y, z, m), r, s_, j in zip(fpts, mp_vals, sp_vals, jx_vals):
            acc_rows.append(dict(quantity="F0m", rule=rule, point=f"y={y},z={z},m={m}", mpmath=repr(r),
                                 scipy_relerr=abs(s_ - r) / abs(r), jax_relerr=abs(j - r) / abs(r)))
        e_jx_F[rule] = max(abs(j - r) / abs(r) for j, r in zip(jx_vals, mp_vals))
    ys = rng.uniform(-0.05, 2.0, 200)
    n_sp_F = 20 if quick else 100
    t_sp_F, _ = time_py(lambda y: sp_F(0, 0, y, Z), ys[:n_sp_F])
    for n in batches:
        yv = jnp.asarray(rng.uniform(-0.05, 2.0, n))
        for rule in rules:
            f1 = lambda y, rule=rule: jc.ffunctions.f_moments(y, jnp.full_like(y, Z), (0,), (), rule=rule)[0][..., 0]
            # blocks of 1000 bound the (n, nodes) intermediates
            f = jax.jit(f1 if n <= 20_000 else (lambda y: jax.lax.map(f1, y.reshape(-1, 1000)).reshape(-1)))
            comp, t = time_jax(f, yv)
            rows.append(dict(quantity="F00", rule=rule, batch=n, jax_per_point=t / n, jax_compile=comp,
                             scipy_per_point=t_sp_F, scipy_points_timed=n_sp_F, ratio=t_sp_F / (t / n),
                             jax_relerr=e_jx_F[rule], scipy_relerr=e_sp_F))
            print(f"F00 [{rule}] n={n}: jax {t / n:.3g} s/pt (compile {comp:.2f} s), scipy {t_sp_F:.3g} s/pt, "
                  f"ratio {t_sp_F / (t / n):.0f}", flush=True)

    # ---------------------------------------------------------------- gamma(a) forward + gradient
    fns = {rule: make_jax_fns(rule) for rule in rules}
    mp_ref = None
    for n in batches:
        a_np = rng.uniform(a_lo, A_MAX, n)
        a = jnp.asarray(a_np)
        sub = np.arange(n) if n <= 10 else rng.choice(n, n_sub, replace=False)
        t_sp, g_sp = time_py(sp_gamma, a_np[sub])
        subg = sub[:n_sub_grad]
        t_spg, _ = time_py(sp_gamma_grad, a_np[subg])
        if mp_ref is None:  # accuracy against mpmath on the first batch's subsample (same distribution)
            idx = sub[:n_mp]
            g_mp = [mp_gamma(a_np[i], g_sp[k]) for k, i in enumerate(idx)]
            d_mp = [mp_gamma_grad(a_np[i], g_mp[k]) for k, i in enumerate(idx)]
            gsp_idx = [sp_gamma_grad(float(a_np[i])) for i in idx]
            e_sp_g = relerr([g_sp[k] for k in range(len(idx))], g_mp)
            e_sp_d = max(relerr([d[j] for d in gsp_idx], [d[j] for d in d_mp]) for j in (0, 1))
            mp_ref = (a_np[idx], g_mp, d_mp)
            for k, i in enumerate(idx):
                acc_rows.append(dict(quantity="gamma", rule="scipy", point=f"a={a_np[i]!r}", mpmath=mp.nstr(g_mp[k], 20),
                                     scipy_relerr=abs(g_sp[k] - float(g_mp[k])) / abs(float(g_mp[k]))))
        for rule in rules:
            fwd, grad = fns[rule]
            c_f, t_f = time_jax(fwd, a, ALPHA, repeats=3 if n < 10**5 else 1)
            c_g, t_g = time_jax(grad, a, ALPHA, repeats=3 if n < 10**5 else 1)
            g_jax = np.asarray(fwd(a, ALPHA))
            a_mp, g_mp, d_mp = mp_ref
            g_j = np.asarray(fwd(jnp.asarray(a_mp), ALPHA))
            d_j = [np.asarray(v) for v in grad(jnp.asarray(a_mp), ALPHA)]
            e_jx_g = relerr(g_j, g_mp)
            e_jx_d = max(relerr(d_j[j], [d[j] for d in d_mp]) for j in (0, 1))
            if n == batches[0]:
                for k in range(len(a_mp)):
                    acc_rows.append(dict(quantity="gamma", rule=rule, point=f"a={a_mp[k]!r}",
                                         mpmath=mp.nstr(g_mp[k], 20),
                                         jax_relerr=abs(g_j[k] - float(g_mp[k])) / abs(float(g_mp[k]))))
                print(f"  [{rule}] accuracy vs mpmath ({len(a_mp)} pts): gamma scipy {e_sp_g:.2g} jax {e_jx_g:.2g}; "
                      f"grad scipy-FD {e_sp_d:.2g} jax {e_jx_d:.2g}", flush=True)
            agree = relerr(g_jax[sub], g_sp)  # sanity: jax agrees with scipy on the whole timed subsample
            rows.append(dict(quantity="gamma", rule=rule, batch=n, jax_per_point=t_f / n, jax_compile=c_f,
                             scipy_per_point=t_sp, scipy_points_timed=len(sub), ratio=t_sp / (t_f / n),
                             jax_relerr=e_jx_g, scipy_relerr=e_sp_g, jax_vs_scipy_maxrel=agree))
            rows.append(dict(quantity="grad(a,alpha)", rule=rule, batch=n, jax_per_point=t_g / n, jax_compile=c_g,
                             scipy_per_point=t_spg, scipy_points_timed=len(subg), ratio=t_spg / (t_g / n),
                             jax_relerr=e_jx_d, scipy_relerr=e_sp_d, grad_over_forward=t_g / t_f))
            print(f"gamma [{rule}] n={n}: jax {t_f / n:.3g} s/pt (compile {c_f:.1f} s), scipy {t_sp:.3g} s/pt "
                  f"[{len(sub)} pts], ratio {t_sp / (t_f / n):.0f}; jax-vs-scipy {agree:.2g}", flush=True)
            print(f"grad  [{rule}] n={n}: jax {t_g / n:.3g} s/pt (compile {c_g:.1f} s, grad/fwd {t_g / t_f:.2f}), "
                  f"scipy-FD {t_spg:.3g} s/pt [{len(subg)} pts], ratio {t_spg / (t_g / n):.0f}", flush=True)

    # ---------------------------------------------------------------- chi(a) (impurity)
    chi_fns = {rule: make_jax_chi(rule) for rule in rules}
    n_sub_chi = 2 if quick else 6
    chi_ref = None
    for n in batches:
        a_np = rng.uniform(a_lo, A_MAX, n)
        a = jnp.asarray(a_np)
        sub = np.arange(min(n, n_sub_chi)) if n <= 10 else rng.choice(n, n_sub_chi, replace=False)
        t_sc, chi_sp = time_py(sp_chi, a_np[sub])
        if chi_ref is None:
            idx = sub[: (1 if quick else 2)]
            c_mp = [mp_chi(a_np[i], mp_gamma(a_np[i], sp_gamma(float(a_np[i]))), chi_sp[k]) for k, i in enumerate(idx)]
            e_sp_c = relerr([chi_sp[k] for k in range(len(idx))], c_mp)
            chi_ref = (a_np[idx], c_mp)
            for k, i in enumerate(idx):
                acc_rows.append(dict(quantity="chi", rule="scipy", point=f"a={a_np[i]!r}", mpmath=mp.nstr(c_mp[k], 20),
                                     scipy_relerr=abs(chi_sp[k] - float(c_mp[k])) / float(c_mp[k])))
        for rule in rules:
            chi_fn = chi_fns[rule]
            c_c, t_c = time_jax(chi_fn, a, ALPHA, repeats=3 if n < 10**5 else 1)
            chi_jax = np.asarray(chi_fn(a, ALPHA))
            a_mp, c_mp = chi_ref
            c_j = np.asarray(chi_fn(jnp.asarray(a_mp), ALPHA))
            e_jx_c = relerr(c_j, c_mp)
            if n == batches[0]:
                for k in range(len(a_mp)):
                    acc_rows.append(dict(quantity="chi", rule=rule, point=f"a={a_mp[k]!r}", mpmath=mp.nstr(c_mp[k], 20),
                                         jax_relerr=abs(c_j[k] - float(c_mp[k])) / float(c_mp[k])))
            agree = relerr(chi_jax[sub], chi_sp)
            rows.append(dict(quantity="chi", rule=rule, batch=n, jax_per_point=t_c / n, jax_compile=c_c,
                             scipy_per_point=t_sc, scipy_points_timed=len(sub), ratio=t_sc / (t_c / n),
                             jax_relerr=e_jx_c, scipy_relerr=e_sp_c, jax_vs_scipy_maxrel=agree))
            print(f"chi   [{rule}] n={n}: jax {t_c / n:.3g} s/pt (compile {c_c:.1f} s), scipy {t_sc:.3g} s/pt "
                  f"[{len(sub)} pts], ratio {t_sc / (t_c / n):.0f}; jax-vs-scipy {agree:.2g}", flush=True)

    # ---------------------------------------------------------------- output
    keys = ["quantity", "rule", "batch", "jax_per_point", "jax_compile", "scipy_per_point", "scipy_points_timed", "ratio",
            "jax_relerr", "scipy_relerr", "jax_vs_scipy_maxrel", "grad_over_forward"]
    with open(os.path.join(args.out, "vs_scipy.csv"), "w", newline="") as fh:
        fh.write(f"# {info}\n")
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(args.out, "vs_scipy_accuracy.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, ["quantity", "rule", "point", "mpmath", "scipy_relerr", "jax_relerr"])
        w.writeheader()
        w.writerows(acc_rows)

    print()
    print("| quantity | rule | batch | jaxcouette s/pt | compile s | SciPy s/pt (pts timed) | ratio | rel. err jax | rel. err SciPy | grad/fwd |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        gf = r.get("grad_over_forward")
        print(f"| {r['quantity']} | {r['rule']} | {r['batch']:.0e} | {r['jax_per_point']:.3g} | {r['jax_compile']:.1f} | "
              f"{r['scipy_per_point']:.3g} ({r['scipy_points_timed']}) | {r['ratio']:.0f}× | {r['jax_relerr']:.1e} | "
              f"{r['scipy_relerr']:.1e} | {'' if gf is None else f'{gf:.2f}'} |")

    if not args.no_plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7.5, 5))
        labels = {"gamma": "γ(a)", "grad(a,alpha)": "∇γ (a, α)", "chi": "χ(a)", "F00": "F₀,₀"}
        for q, mk in (("gamma", "o"), ("grad(a,alpha)", "s"), ("chi", "^"), ("F00", "x")):
            color = None
            for rule, ls in zip(rules, ("-", ":", "-.")):
                rs = [r for r in rows if r["quantity"] == q and r["rule"] == rule]
                if not rs:
                    continue
                b = [r["batch"] for r in rs]
                (ln,) = ax.loglog(b, [r["jax_per_point"] for r in rs], mk + ls, color=color,
                                  label=f"jaxcouette {labels[q]} [{rule}]")
                color = ln.get_color()
            ax.loglog(b, [r["scipy_per_point"] for r in rs], mk + "--", color=color, mfc="none",
                      label=f"SciPy {labels[q]}")
        ax.set_xlabel("batch size")
        ax.set_ylabel("time per point [s]")
        ax.set_title(f"jaxcouette vs SciPy quad+brentq ({os.cpu_count()} CPU cores, shared)")
        ax.legend(fontsize=7, ncol=2)
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(os.path.join(args.out, "vs_scipy.png"), dpi=120)
    return rows, acc_rows


if __name__ == "__main__":
    main()

"""What accuracy costs in time: quadrature level / node count vs error and time.

For every rule (the named levels, log-trapezoid node counts, Gauss–Laguerre for comparison):
  * max relative error of F_{0,m}, F_{1,m} (m = 0..4) over the reference table of docs/theory.md §10.1
    (recomputed at 30 digits with tests/references/reference.py), split into y > 0 and y < 0 rows;
  * time per F evaluation in a jitted batch of 10^5 (y, z) points;
  * cost per point of solve_gas (forward, and with d/da) and solve_impurity (forward, with d/dmu)
    in a jitted batch of 10^4 shear rates (compile time reported separately).
Prints a table with the machine noted and writes accuracy_vs_time.csv / .png to --out.
Usage: python benchmarks/accuracy_vs_time.py [--quick] [--out out/bench]
"""
import argparse
import csv
import os
import pathlib
import platform

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import jaxcouette as jc  # noqa: E402

import common  # noqa: E402
import reference  # noqa: E402  (tests/references/reference.py, on the path through common)

# the (y, z) rows of docs/theory.md §10.1; the references are recomputed here at 30 digits (mpmath)
F_ROWS = [(-0.05, 0.0), (-0.05, 0.25), (-0.05, 0.5), (0.01, 0.0), (0.01, 0.25), (0.01, 0.5), (0.1, 0.0),
          (0.1, 0.25), (0.1, 0.5), (1.0, 0.0), (1.0, 0.25), (1.0, 0.5), (-0.02, 0.25), (0.5, 0.05), (10.0, 0.05),
          (10.0, 0.25)]


def timed(f, *args, repeat=3):
    t = common.timed(f, *args, repeats=repeat)
    return t.first, t.steady


def f_errors(rule):
    worst = {"y>0": 0.0, "y<0": 0.0}
    for y, z in F_ROWS:
        key = "y>0" if y > 0 else "y<0"
        for m in range(5):
            for k, f in ((0, jc.F0m), (1, jc.F1m)):
                r = reference.F_float_mp(k, m, y, z)
                worst[key] = max(worst[key], abs(float(f(y, z, m, rule=rule)) - r) / abs(r))
    return worst


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true", help="small batches (CI-sized)")
    p.add_argument("--out", default="out/bench")
    args = p.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    nF = 10_000 if args.quick else 100_000
    nS = 1_000 if args.quick else 10_000
    machine = f"{platform.platform()}, {os.cpu_count()} CPUs, jax {jax.__version__} ({jax.default_backend()})"
    print(f"machine: {machine}")

    rules = [("fast", "fast"), ("default", "default"), ("precise", "precise")]
    rules += [(f"trap{n}", jc.LogTrapezoid(n)) for n in (48, 96, 160, 256)]
    rules += [(f"GL{n}", jc.GaussLaguerre(n)) for n in (64, 128)]
    key = jax.random.PRNGKey(0)
    y = jax.random.uniform(key, (nF,), minval=-0.05, maxval=10.0)
    z = jax.random.uniform(jax.random.PRNGKey(1), (nF,), minval=0.0, maxval=3.0)
    a = jnp.linspace(0.62, 2.5, nS)
    rows = []
    for name, rule in rules:
        n = rule.n if hasattr(rule, "n") else jc.LEVELS[rule].n
        err = f_errors(rule)
        fF = jax.jit(lambda y, z, r=rule: jc.F0m(y, z, 2, rule=r))
        cF, tF = timed(fF, y, z)
        row = dict(rule=name, nodes=n, err_ypos=err["y>0"], err_yneg=err["y<0"], F_us=1e6 * tF / nF, F_compile_s=cF)
        if name in ("fast", "default", "precise"):
            g = jax.jit(lambda a, r=rule: jc.solve_gas(a, alpha=0.5, rule=r).gamma)
            gg = jax.jit(jax.vmap(jax.grad(lambda a, r=rule: jc.solve_gas(a, alpha=0.5, rule=r).gamma)))
            im = jax.jit(lambda a, r=rule: jc.solve_impurity(a, alpha=0.5, mass_ratio=2.0, rule=r).chi)
            ig = jax.jit(jax.vmap(jax.grad(lambda m, a, r=rule: jc.solve_impurity(a, alpha=0.5, mass_ratio=m, rule=r).chi), (None, 0)))
            c1, t1 = timed(g, a, repeat=1)
            c2, t2 = timed(gg, a, repeat=1)
            c3, t3 = timed(im, a, repeat=1)
            c4, t4 = timed(ig, 2.0, a, repeat=1)
            row.update(gas_us=1e6 * t1 / nS, gas_grad_us=1e6 * t2 / nS, gas_compile_s=c1,
                       imp_us=1e6 * t3 / nS, imp_grad_us=1e6 * t4 / nS, imp_compile_s=c3)
        rows.append(row)
        print(row, flush=True)

    keys = ["rule", "nodes", "err_ypos", "err_yneg", "F_us", "F_compile_s", "gas_us", "gas_grad_us", "gas_compile_s",
            "imp_us", "imp_grad_us", "imp_compile_s"]
    with open(out / "accuracy_vs_time.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in keys})
    print(f"\nmachine: {machine}; F batch {nF}, solver batch {nS}")
    print("| rule | nodes | max rel err y>0 | y<0 | µs per F | gas µs/pt | gas+grad µs/pt | impurity µs/pt | imp+grad µs/pt |")
    print("|---|---|---|---|---|---|---|---|---|")
    fmt = lambda v: "" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))
    for r in rows:
        print(f"| {r['rule']} | {r['nodes']} | {r['err_ypos']:.1e} | {r['err_yneg']:.1e} | {r['F_us']:.2f} | "
              f"{fmt(r.get('gas_us'))} | {fmt(r.get('gas_grad_us'))} | {fmt(r.get('imp_us'))} | {fmt(r.get('imp_grad_us'))} |")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for fam, marker in (("trap", "o"), ("GL", "s")):
        sel = [r for r in rows if (r["rule"].startswith("GL") == (fam == "GL"))]
        ax.loglog([r["F_us"] for r in sel], [max(r["err_ypos"], r["err_yneg"], 1e-16) for r in sel], marker,
                  label="log-trapezoid" if fam == "trap" else "Gauss–Laguerre")
        for r in sel:
            ax.annotate(f"{r['rule']} ({r['nodes']})", (r["F_us"], max(r["err_ypos"], r["err_yneg"], 1e-16)), fontsize=7)
    ax.set_xlabel(r"time per $F_{0,2}$ evaluation [µs] (batch %d)" % nF)
    ax.set_ylabel(r"max relative error of $F_{k,m}$ (docs/theory.md §10.1 table)")
    ax.set_title("accuracy vs cost, " + platform.machine() + f", {os.cpu_count()} CPUs", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "accuracy_vs_time.png", dpi=120)
    print(f"wrote {out}/accuracy_vs_time.csv, .png")


if __name__ == "__main__":
    main()

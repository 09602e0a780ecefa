"""Sweep of the gas solution: γ(a) and the reduced rheology for α = 0.5 (both branches).

Writes ``gas_sweep.csv`` (+ ``gas_sweep.json`` with the settings and versions) and
``gas_sweep.png`` to ``--out``.  Usage: ``python examples/gas_sweep.py --out out``.
"""
import argparse
import json
import pathlib
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxcouette as jc  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--alpha", type=float, default=0.5)
    p.add_argument("--model", default="gk", choices=["gk", "viscosity"])
    p.add_argument("--points", type=int, default=400)
    p.add_argument("--a-max", type=float, default=2.0)
    p.add_argument("--out", default="out")
    args = p.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    z = float(jc.zeta_over_nu(args.alpha, model=args.model))
    cp = jc.critical_point(z=z)
    gc, ac = float(cp.gamma_c), float(cp.a_c)
    ath = float(jc.threshold_shear(z=z))
    a = jnp.linspace(ac * (1 + 1e-6), args.a_max, args.points)
    t0 = time.perf_counter()
    sol = jax.block_until_ready(jc.solve_gas(a, z=z))
    elapsed = time.perf_counter() - t0
    cols = ["a", "gamma", "eta", "Pxx", "Pyy", "Pzz", "N", "M", "kappa", "phi", "ambiguity", "converged"]
    data = np.column_stack([np.asarray(getattr(sol, c), dtype=float) for c in cols])
    np.savetxt(out / "gas_sweep.csv", data, delimiter=",", header=",".join(cols), comments="")
    meta = dict(
        alpha=args.alpha, model=args.model, z=z, a_th=ath, a_c=ac, gamma_c=gc, points=args.points,
        seconds=elapsed, jaxcouette=jc.__version__, jax=jax.__version__, python=platform.python_version(),
        machine=platform.platform(),
    )
    (out / "gas_sweep.json").write_text(json.dumps(meta, indent=2))
    print(f"alpha = {args.alpha} ({args.model}): z = {z:.6g}, a_th = {ath:.9f}, a_c = {ac:.9f}, gamma_c = {gc:.9g}")
    print(f"{args.points} shear rates solved in {elapsed:.2f} s (including compilation)")
    print(f"{'a':>8} {'gamma':>12} {'eta*':>10} {'N':>10} {'M':>10} {'kappa*':>10} {'phi*':>10}")
    for i in np.linspace(0, args.points - 1, 12).astype(int):
        r = dict(zip(cols, data[i]))
        print(f"{r['a']:8.4f} {r['gamma']:12.6g} {r['eta']:10.6f} {r['N']:10.6f} {r['M']:10.6f} {r['kappa']:10.6f} {r['phi']:10.6f}")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: skipping the plot (pip install 'jaxcouette[plot]')")
        return
    a2 = np.asarray(a) ** 2
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    ax = axs[0]
    ax.plot(a2, sol.gamma, "k-")
    ax.set_xlabel(r"$a^2$")
    ax.set_ylabel(r"$\gamma$")
    ax.set_title(rf"curvature, $\alpha={args.alpha}$ ({args.model})")
    ax = axs[1]
    for c, lab in (("eta", r"$\eta^*$"), ("N", r"$N$"), ("M", r"$M$"), ("Pyy", r"$P_{yy}/p$")):
        ax.plot(a2, getattr(sol, c), label=lab)
    ax.set_xlabel(r"$a^2$")
    ax.set_title("rheology")
    ax.legend()
    ax = axs[2]
    ax.plot(a2, sol.kappa, label=r"$\kappa^*$")
    ax.plot(a2, sol.phi, label=r"$\phi^*$")
    ax.set_xlabel(r"$a^2$")
    ax.set_title("heat flux")
    ax.legend()
    for ax in axs:
        ax.axvline(ath**2, color="gray", ls="--", lw=1)
        ax.axvline(ac**2, color="gray", ls=":", lw=1)
        ax.grid(alpha=0.3)
    axs[0].axhline(0, color="gray", lw=0.5)
    ymin = axs[0].get_ylim()[1]
    axs[0].text(ath**2, ymin * 0.9, r" $a_{th}^2$", color="gray")
    axs[0].text(ac**2, ymin * 0.8, r" $a_c^2$", color="gray")
    fig.tight_layout()
    fig.savefig(out / "gas_sweep.png", dpi=120)
    print(f"wrote {out / 'gas_sweep.csv'}, {out / 'gas_sweep.json'}, {out / 'gas_sweep.png'}")


if __name__ == "__main__":
    main()

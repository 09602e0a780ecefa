"""Theory curves of the seed paper's Fig. 1(b) and Fig. 2: the granular impurity at α = 0.5, ω = 1.

Fig. 1(b): temperature ratio χ = T1/T2 vs a² for mass ratios μ = 2 and 0.5.
Fig. 2(a): η1* and N1 vs a² (μ = 2); Fig. 2(b): M1 vs a² (μ = 2).
Both branches are drawn (γ < 0 dashed-dotted light for a_c < a < a_th), with a_th and a_c marked.
Writes impurity_sweep.csv / .json / .png to --out.  Usage: python examples/impurity_sweep.py --out out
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
    p = argparse.ArgumentParser(description="impurity theory curves (seed Figs. 1b, 2)")
    p.add_argument("--alpha", type=float, default=0.5)
    p.add_argument("--model", default="gk", choices=["gk", "viscosity"])
    p.add_argument("--points", type=int, default=240)
    p.add_argument("--a-max", type=float, default=1.75)
    p.add_argument("--out", default="out")
    args = p.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    z = float(jc.zeta_over_nu(args.alpha, model=args.model))
    ath = float(jc.threshold_shear(z=z))
    cp = jc.critical_point(z=z)
    _, ac = float(cp.gamma_c), float(cp.a_c)
    a = np.linspace(ac * (1 + 1e-6), args.a_max, args.points)
    mus = np.array([2.0, 0.5])
    # one call for both mass ratios: broadcast a (n, 1) against mu (1, 2)
    solve = jax.jit(lambda a, mu: jc.solve_impurity(a, alpha=args.alpha, mass_ratio=mu, model=args.model))
    t0 = time.perf_counter()
    s = jax.block_until_ready(solve(jnp.asarray(a)[:, None], jnp.asarray(mus)[None, :]))
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    s = jax.block_until_ready(solve(jnp.asarray(a)[:, None], jnp.asarray(mus)[None, :]))
    t_run = time.perf_counter() - t0
    print(f"alpha = {args.alpha} ({args.model}), z = {z:.6g}: a_th = {ath:.6f}, a_c = {ac:.6f}")
    print(f"{2 * args.points} impurity states: {t_first:.1f} s first call (compilation), {t_run:.3f} s after")

    cols = ["a", "a2", "gamma"]
    data = [a, a**2, np.asarray(s.gas.gamma[:, 0])]
    for j, mu in enumerate(mus):
        for c in ("chi", "eta1", "N1", "M1", "Pyy1", "kappa1", "phi1"):
            cols.append(f"{c}_mu{mu:g}")
            data.append(np.asarray(getattr(s, c)[:, j]))
    cols.append("converged")
    data.append(np.asarray(jnp.all(s.converged, axis=1), dtype=float))
    data = np.column_stack(data)
    np.savetxt(out / "impurity_sweep.csv", data, delimiter=",", header=",".join(cols), comments="")
    meta = dict(alpha=args.alpha, alpha12=args.alpha, size_ratio=1.0, mass_ratios=mus.tolist(), model=args.model,
                z=z, a_th=ath, a_c=ac, points=args.points, seconds_first=t_first, seconds=t_run,
                jaxcouette=jc.__version__, jax=jax.__version__, python=platform.python_version(),
                machine=platform.platform())
    (out / "impurity_sweep.json").write_text(json.dumps(meta, indent=2))
    i_th = np.searchsorted(a, ath)
    print(f"at a_th: chi(mu=2) = {float(np.interp(ath, a, s.chi[:, 0])):.8f}, chi(mu=0.5) = {float(np.interp(ath, a, s.chi[:, 1])):.8f}")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: skipping the plot (pip install 'jaxcouette[plot]')")
        return
    a2 = a**2
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.2))

    def branch_plot(ax, y, style, label):
        ax.plot(a2[i_th:], y[i_th:], style, color="k", label=label)
        ax.plot(a2[: i_th + 1], y[: i_th + 1], style, color="tab:blue", alpha=0.8)

    ax = axs[0]
    branch_plot(ax, np.asarray(s.chi[:, 0]), "-", r"$\mu=2$")
    branch_plot(ax, np.asarray(s.chi[:, 1]), "--", r"$\mu=0.5$")
    ax.set_ylabel(r"$\chi = T_1/T_2$")
    ax.set_title(r"Fig. 1(b): temperature ratio")
    ax.legend(loc="center right")
    ax = axs[1]
    branch_plot(ax, np.asarray(s.eta1[:, 0]), "-", r"$\eta_1^*$")
    branch_plot(ax, np.asarray(s.N1[:, 0]), "--", r"$N_1$")
    ax.set_title(r"Fig. 2(a): $\eta_1^*$, $N_1$ ($\mu=2$)")
    ax.legend()
    ax = axs[2]
    branch_plot(ax, np.asarray(s.M1[:, 0]), "-", r"$M_1$")
    ax.axhline(0, color="gray", lw=0.5)
    ax.set_ylabel(r"$M_1$")
    ax.set_title(r"Fig. 2(b): $M_1$ ($\mu=2$)")
    for ax in axs:
        ax.set_xlabel(r"$a^2$")
        ax.axvline(ath**2, color="gray", ls="--", lw=1)
        ax.axvline(ac**2, color="gray", ls=":", lw=1)
        lo, hi = ax.get_ylim()
        ax.text(ath**2, lo + 0.04 * (hi - lo), r" $a_{\rm th}^2$", color="gray")
        ax.text(ac**2, lo + 0.12 * (hi - lo), r" $a_c^2$", color="gray")
        ax.grid(alpha=0.3)
    fig.suptitle(rf"granular impurity, $\alpha=\alpha_{{12}}={args.alpha}$, $\omega=1$ ({args.model}); "
                 r"blue: $\gamma<0$ continuation", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "impurity_sweep.png", dpi=120)
    print(f"wrote {out}/impurity_sweep.csv, .json, .png")


if __name__ == "__main__":
    main()

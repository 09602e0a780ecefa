"""The six Couette classes from the kinetic solver (issue 26): the class map over (T_w+/T_w−, U_w) at
α = 0.5 ("gk", length 8, lower wall at T_w− = 1), and the bulk relations γ(a), χ(a) (μ = 2) of every
channel of the map against the theory — which do not depend on the walls (the theory's central claim).

Classes (jaxcouette.couette_classes): 0/1: γ > 0 with the temperature maximum inside/outside the
channel, 2/3: γ < 0 with the minimum inside/outside, 4: γ = 0 uniform, 5: γ = 0 linear temperature.

    python benchmarks/kinetic_classes.py [--ratios 1,1.5,2,3,5] [--speeds 2,5,8,12,16,20,28] [--out docs/kinetic_classes.png]

Writes benchmarks/results/kinetic_classes.csv (+ .json) and the figure.
"""
from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

import common  # noqa: E402

import jaxcouette as jc  # noqa: E402
from jaxcouette import kinetic  # noqa: E402
from jaxcouette.couette_classes import COUETTE_CLASSES  # noqa: E402
from jaxcouette.plotting import new_figure  # noqa: E402
from jaxcouette.metadata import machine_line  # noqa: E402

ALPHA = 0.5


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ratios", default="1,1.5,2,3,5")
    ap.add_argument("--speeds", default="2,5,8,12,16,20,28")
    ap.add_argument("--length", type=float, default=8.0)
    ap.add_argument("--cells", type=int, default=80)
    ap.add_argument("--vx", type=int, default=32)
    ap.add_argument("--vy", type=int, default=32)
    ap.add_argument("--out", default="docs/kinetic_classes.png")
    ap.add_argument("--plot-only", action="store_true", help="redraw from benchmarks/results/kinetic_classes.csv")
    args = ap.parse_args()
    print(machine_line(), flush=True)
    ratios = [float(v) for v in args.ratios.split(",")]
    speeds = [float(v) for v in args.speeds.split(",")]
    if args.plot_only:
        import csv

        with open("benchmarks/results/kinetic_classes.csv") as f:
            rows = [{k: (int(float(v)) if k in ("couette_class", "sweeps") else float(v)) for k, v in r.items()}
                    for r in csv.DictReader(f)]
        plot(rows, sorted({w["ratio"] for w in rows}), sorted({w["wall_speed"] for w in rows}), args.out)
        return
    disc = kinetic.Discretisation(cells=args.cells, vx=args.vx, vy=args.vy)
    rows = []
    for R in ratios:
        r = kinetic.solve_couette(alpha=ALPHA, wall_speed=speeds, length=args.length, mass_ratio=2.0,
                                  wall_temperature_lower=1.0, wall_temperature_upper=R, discretisation=disc,
                                  error_estimate=False)
        codes = r.couette_class()
        th_g = np.asarray(jc.solve_gas(jnp.asarray(r.a), alpha=ALPHA, errors="nan").gamma)
        th_c = np.asarray(jc.solve_impurity(jnp.asarray(r.a), alpha=ALPHA, mass_ratio=2.0, errors="nan").chi)
        for i, U in enumerate(speeds):
            f = r.fields
            s_star = f["T_slope"][i] / (2 * f["gamma"][i])
            row = dict(ratio=R, wall_speed=U, a=float(f["a"][i]), gamma=float(f["gamma"][i]),
                       chi=float(np.asarray(f["chi"])[i]), T_slope=float(f["T_slope"][i]), s_star=float(s_star),
                       s_lower=float(f["s_lower"][i]), s_upper=float(f["s_upper"][i]), couette_class=int(codes[i]),
                       gamma_theory=float(th_g[i]), chi_theory=float(th_c[i]),
                       sweeps=int(r.info["iterations"][i]))
            rows.append(row)
            print(f"  T+/T- = {R:g}, U_w = {U:5.1f}: a = {row['a']:.4f}, gamma = {row['gamma']:+.5f} "
                  f"(theory {row['gamma_theory']:+.5f}), chi = {row['chi']:.4f} (theory {row['chi_theory']:.4f}), "
                  f"s* = {row['s_star']:+.3g} in [{row['s_lower']:.3g}, {row['s_upper']:.3g}] -> class "
                  f"{row['couette_class']}", flush=True)
    common.write_rows(rows, "benchmarks/results/kinetic_classes.csv", length=args.length, disc=disc.to_dict())
    print("\nclass map (rows: T+/T-, columns: U_w = " + ", ".join(f"{u:g}" for u in speeds) + ")")
    for R in ratios:
        print(f"  {R:4g}: " + " ".join(str(w["couette_class"]) for w in rows if w["ratio"] == R))
    for c, name in enumerate(COUETTE_CLASSES):
        print(f"  {c}: {name}")
    plot(rows, ratios, speeds, args.out)


def plot(rows, ratios, speeds, out):
    cp = jc.critical_point(alpha=ALPHA)
    fig = new_figure((14, 4.6))
    ax0, ax1, ax2 = fig.subplots(1, 3)
    colors = ["tab:red", "salmon", "tab:blue", "lightskyblue", "gray", "k"]
    short = ["γ>0, max inside", "γ>0, max outside", "γ<0, min inside", "γ<0, min outside", "γ=0 uniform",
             "γ=0 linear"]
    for c in range(6):
        pts = [w for w in rows if w["couette_class"] == c]
        if pts:
            ax0.scatter([w["wall_speed"] for w in pts], [w["ratio"] for w in pts], s=90, color=colors[c],
                        marker="s", label=f"{c}: {short[c]}", edgecolor="k", lw=0.5)
    # the γ = 0 line (a = a_th) between the speeds where γ changes sign
    for R in ratios:
        ws = [w for w in rows if w["ratio"] == R]
        for w0, w1 in zip(ws[:-1], ws[1:]):
            if w0["gamma"] * w1["gamma"] < 0:
                u = w0["wall_speed"] + (w1["wall_speed"] - w0["wall_speed"]) * w0["gamma"] / (w0["gamma"] - w1["gamma"])
                ax0.plot([u], [R], "k|", ms=14, mew=2)
    ax0.set_xlabel(r"$U_w$ (wall speed; lower wall at $T_{w-}=1$)")
    ax0.set_ylabel(r"$T_{w+}/T_{w-}$ (upper over lower wall temperature)")
    ax0.set_yticks(ratios)
    ax0.set_yticklabels([f"{r:g}" for r in ratios])
    ax0.set_ylim(min(ratios) - 0.4, max(ratios) + 1.6)
    ax0.set_xlim(0, max(speeds) * 1.05)
    ax0.set_title(r"Couette classes, $\alpha=0.5$, length 8 (|: $\gamma=0$)")
    ax0.legend(fontsize=7, loc="upper center", ncol=2, frameon=True)
    a = np.linspace(float(cp.a_c) * 1.0005, max(w["a"] for w in rows) * 1.02, 200)
    g = np.asarray(jc.solve_gas(jnp.asarray(a), alpha=ALPHA).gamma)
    ch = np.asarray(jc.solve_impurity(jnp.asarray(a), alpha=ALPHA, mass_ratio=2.0).chi)
    for ax, key, th, lab in ((ax1, "gamma", g, r"$\gamma$"), (ax2, "chi", ch, r"$\chi$ ($\mu=2$)")):
        ax.plot(a ** 2, th, "k-", lw=1.5, label="bulk theory")
        for R, mk in zip(ratios, "osd^v<>"):
            ws = [w for w in rows if w["ratio"] == R]
            ax.plot([w["a"] ** 2 for w in ws], [w[key] for w in ws], mk, ms=6, mfc="none",
                    label=rf"solver, $T_{{w+}}/T_{{w-}}={R:g}$")
        ax.axvline(float(cp.a_th) ** 2, color="gray", ls="--", lw=1)
        ax.axvline(float(cp.a_c) ** 2, color="gray", ls=":", lw=1)
        tr = ax.get_xaxis_transform()
        ax.text(float(cp.a_th) ** 2, 0.97, r" $a_{\rm th}^2$", transform=tr, va="top", color="dimgray")
        ax.text(float(cp.a_c) ** 2, 0.97, r"$a_c^2$ ", transform=tr, va="top", ha="right", color="dimgray")
        ax.set_xlabel(r"$a^2$")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    ax1.axhline(0, color="gray", lw=0.6)
    ax1.set_title(r"$\gamma(a)$ for every wall asymmetry")
    ax2.set_title(r"$\chi(a)$ for every wall asymmetry")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

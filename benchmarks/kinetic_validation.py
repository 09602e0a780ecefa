"""Validation of the kinetic solver (issue 26) against the exact bulk theory and the DSMC.

* ``--widths``: channels of increasing width at fixed shear rate (targets a ≈ 0.82, 1.2, 1.6): for
  every length the wall speed is found by a vmap-ed scan and log interpolation; the bulk γ, η*, N,
  χ (μ = 2) are compared with the theory at the measured a (jc.solve_gas / jc.solve_impurity): the
  table says how wide a channel must be for 1 % and 0.1 %. At fixed length a saturates as U_w
  grows, so every a > a_th has a widest channel (reported as unreachable beyond). The centre
  distribution of the widest channel of the first target is compared with jc.velocity_marginal.
* ``--dsmc``: the six states of the seed figures (jaxcouette/figures.py DSMC_RUNS) against the shipped
  DSMC data set (jaxcouette/data/dsmc_cache.json): solver − DSMC in units of the DSMC's error bar.

    python benchmarks/kinetic_validation.py [--widths] [--dsmc [--from-cache]] [--plan "0.82:6,8,12;1.2:3,4,5"]
"""
from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

import common  # noqa: E402

import jaxcouette as jc  # noqa: E402
from jaxcouette import figures, kinetic  # noqa: E402
from jaxcouette.metadata import machine_line  # noqa: E402

ALPHA = 0.5


def disc_for(L, cells_per_unit, vx, vy, cells=None):
    """The grid of a channel of length L: ``cells`` cells if given (one compiled program for every
    length: compiles take minutes on a loaded machine), else ``cells_per_unit`` per unit length."""
    K = cells or max(48, int(round(cells_per_unit * L / 4)) * 4)
    return kinetic.Discretisation(cells=K, vx=vx, vy=vy, max_iter=20000)


def theory(a):
    g = jc.solve_gas(jnp.asarray(a), alpha=ALPHA)
    i = jc.solve_impurity(jnp.asarray(a), alpha=ALPHA, mass_ratio=2.0)
    return {k: np.asarray(getattr(g, k)) for k in ("gamma", "eta", "N", "M", "Pyy")} | {"chi": np.asarray(i.chi)}


def widths(plan, cells_per_unit, vx, vy, scan, cells=None):
    """For every (target a, lengths) of ``plan``: at each length the wall speed giving the target
    (a vmap-ed scan over ``scan`` wall speeds, then the log-interpolated one), and the deviations
    of the bulk γ, η*, N, χ (μ = 2) from the theory at the measured a. A target above the largest a
    the scan reaches at that length is reported as unreachable (a saturates as U_w grows at fixed
    length: a bulk with γ > 0 is at most O(γ^{-1/2}) mean free paths wide, docs/theory.md §3)."""
    rows = []
    widest = None
    for t, lengths in plan:
        for L in lengths:
            d = disc_for(L, cells_per_unit, vx, vy, cells)
            r0 = kinetic.solve_couette(alpha=ALPHA, wall_speed=list(scan), length=L, mass_ratio=2.0, discretisation=d,
                                       error_estimate=False)
            a0 = np.asarray(r0.a)
            if not a0.min() <= t <= a0.max():
                print(f"  a -> {t}: L = {L:g}: unreachable with U_w in [{min(scan):g}, {max(scan):g}] "
                      f"(a from {a0.min():.3f} to {a0.max():.3f})", flush=True)
                rows.append(dict(target=t, length=L, mean_free_paths=L / 2 ** 0.5, reachable=False,
                                 a_max=float(a0.max())))
                continue
            order = np.argsort(a0)
            U1 = float(np.exp(np.interp(t, a0[order], np.log(np.asarray(scan)[order]))))
            r = kinetic.solve_couette(alpha=ALPHA, wall_speed=U1, length=L, mass_ratio=2.0, discretisation=d,
                                      error_estimate=True)
            th = theory(np.asarray([r.a]))
            prof = r.profile()
            row = dict(target=t, length=L, mean_free_paths=L / 2 ** 0.5, reachable=True, wall_speed=U1, cells=d.cells,
                       a=float(r.a), sweeps=int(r.info["iterations"][0]),
                       T_centre_over_wall=float(np.max(prof["T"])))
            for k in ("gamma", "eta", "N", "M", "chi"):
                v, e, tv = float(getattr(r, k)), float(getattr(r, k + "_err")), float(th[k][0])
                row[k], row[k + "_err"], row[k + "_theory"], row[k + "_dev"] = v, e, tv, v / tv - 1
            rows.append(row)
            print(f"  a -> {t}: L = {L:g} ({L / 2 ** 0.5:.1f} mfp), U_w = {U1:.2f}, a = {row['a']:.4f}, "
                  f"T_max/T_w = {row['T_centre_over_wall']:.2f}: "
                  + ", ".join(f"{k} {row[k + '_dev']:+.2e} (±{abs(row[k + '_err'] / row[k]):.0e})"
                              for k in ("gamma", "eta", "N", "chi")), flush=True)
            if widest is None or (t == plan[0][0] and L > widest[0]):
                widest = (L, r)
    print("\n| target a | length (mfp) | U_w | a | T_max/T_w | γ/γ_th − 1 | η* | N | χ (μ = 2) | disc. err γ |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for w in rows:
        if not w["reachable"]:
            print(f"| {w['target']} | {w['length']:g} ({w['mean_free_paths']:.1f}) | — | max {w['a_max']:.3f} | | | | | | |")
            continue
        print(f"| {w['target']} | {w['length']:g} ({w['mean_free_paths']:.1f}) | {w['wall_speed']:.1f} | {w['a']:.4f} | "
              f"{w['T_centre_over_wall']:.2f} | {w['gamma_dev']:+.2e} | {w['eta_dev']:+.2e} | {w['N_dev']:+.2e} | "
              f"{w['chi_dev']:+.2e} | {abs(w['gamma_err'] / w['gamma']):.0e} |")
    for t, _ in plan:
        for tol in (1e-2, 1e-3):
            ok = [w["length"] for w in rows if w["target"] == t and w["reachable"] and
                  max(abs(w[k + "_dev"]) for k in ("gamma", "eta", "N", "chi")) <= tol]
            print(f"  a ≈ {t}: all of γ, η*, N, χ within {tol:g} of the theory from length "
                  f"{min(ok) if ok else '(none of those solved)'}")
    dist = {}
    if widest is not None:
        L, r = widest
        for comp in ("x", "y"):
            c, phi = r.marginal(0.0, component=comp)
            keep = np.abs(c) < 4
            thv = np.asarray(jc.velocity_marginal(jnp.asarray(c[keep]), component=comp, a=float(r.a), alpha=ALPHA))
            dist[comp] = float(np.max(np.abs(phi[keep] - thv)) / np.max(thv))
            print(f"  centre marginal phi_{comp} at length {L:g}, a = {float(r.a):.4f}: max |solver - theory| / max "
                  f"= {dist[comp]:.2e}")
    return rows, dist


def dsmc_states(cells, vx, vy, from_cache=False):
    """Solver vs the shipped DSMC data at the six figure states: solved here, or read from the
    shipped kinetic-solver lines (``from_cache``: their "dsmc_channels" line contains the six states)."""
    pts = json.loads(figures.CACHE_FILE.read_text())["points"]
    runs = [tuple(r) for r in figures.DSMC_RUNS]
    keys = ("a", "gamma", "eta", "N", "M", "chi", "eta1", "N1", "M1")
    if from_cache:
        lines, _ = figures.load_kinetic_lines()
        kin = {(p["U_w"], p["L_sim"], p["mu"]): p for p in lines["dsmc_channels"]}

        def value(i, j, k):
            return kin[runs[i] + (float(figures.MASS_RATIOS[j]),)][k]
    else:
        d = kinetic.Discretisation(cells=cells, vx=vx, vy=vy)
        r = kinetic.solve_couette(alpha=ALPHA, wall_speed=[u for u, _ in runs], length=[L for _, L in runs],
                                  mass_ratio=list(figures.MASS_RATIOS), discretisation=d, error_estimate=True)

        def value(i, j, k):
            v = np.asarray(getattr(r, k))[i]
            return float(v[j]) if v.ndim else float(v)
    rows = []
    print("\n| U_w, L | μ | " + " | ".join(keys) + " |")
    print("|---|---|" + "---|" * len(keys))
    for p in pts:
        i = runs.index((p["U_w"], p["L_sim"]))
        j = list(figures.MASS_RATIOS).index(p["mu"])
        row = dict(U_w=p["U_w"], L_sim=p["L_sim"], mu=p["mu"])
        cells_ = []
        for k in keys:
            v = value(i, j, k)
            row[k], row[k + "_dsmc"], row[k + "_dsmc_err"] = v, p[k], p[k + "_err"]
            row[k + "_pull"] = (p[k] - v) / p[k + "_err"]
            cells_.append(f"{v:.4g} vs {p[k]:.4g}±{p[k + '_err']:.2g} ({row[k + '_pull']:+.1f}σ)")
        rows.append(row)
        print(f"| {p['U_w']:g}, {p['L_sim']:g} | {p['mu']:g} | " + " | ".join(cells_) + " |")
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--widths", action="store_true")
    ap.add_argument("--dsmc", action="store_true")
    ap.add_argument("--from-cache", action="store_true",
                    help="with --dsmc: the solver values of the shipped kinetic-solver lines (no solve)")
    ap.add_argument("--plan", default="0.82:6,8,12,16,24;1.2:3,4,5,6,7;1.6:2.5,3,3.5,4",
                    help="target a and its lengths: 't:L1,L2,...;t:...'")
    ap.add_argument("--scan", default="10,20,40,80", help="wall speeds of the scan")
    ap.add_argument("--cells-per-unit", type=float, default=15.0)
    ap.add_argument("--cells", type=int, default=None, help="cells of every channel (in place of --cells-per-unit)")
    ap.add_argument("--vx", type=int, default=64)
    ap.add_argument("--vy", type=int, default=48)
    ap.add_argument("--widths-out", default="benchmarks/results/kinetic_widths.csv")
    args = ap.parse_args()
    print(machine_line(), flush=True)
    out = {}
    if args.widths:
        plan = [(float(t), [float(v) for v in Ls.split(",")]) for t, Ls in (p.split(":") for p in args.plan.split(";"))]
        rows, dist = widths(plan, args.cells_per_unit, args.vx, args.vy, [float(v) for v in args.scan.split(",")],
                            args.cells)
        common.write_rows(rows, args.widths_out, plan=args.plan, scan=args.scan,
                          cells_per_unit=args.cells_per_unit, cells=args.cells, distribution=dist, vx=args.vx, vy=args.vy)
        out["widths"] = rows
    if args.dsmc:
        rows = dsmc_states(100, args.vx, args.vy, from_cache=args.from_cache)
        common.write_rows(rows, "benchmarks/results/kinetic_vs_dsmc.csv", vx=args.vx, vy=args.vy)


if __name__ == "__main__":
    main()

"""Convergence of the Couette DSMC in Δt, L and particle number at the three validation states of
docs/theory.md §9.5 — B2 (γ > 0), A2 (near a_th), D (γ < 0) — and where the χ deficit near and below
a_th comes from.

Runs (gk, α = α12 = 0.5, μ = 2, 100 cells), each ensemble one compiled program:

* ``main``: 2×10⁴ particles/species; per state the base (Δt = 0.01, L of §9.5), Δt = 0.005 and
  0.02, and 2 L (U_w doubled too, so the shear rate stays near the base one): 12 members;
* ``n1e4``, ``n4e4``: the three base members with 10⁴ and 4×10⁴ particles/species;
* ``usf``: homogeneous Lees–Edwards box with the impurity at a_th (no walls: the theory's
  uniform state exactly, χ(a_th) = 1.5764773 of docs/theory.md §10.6);
* ``chi`` (the χ deficit near and below a_th): wider channels at about the same a — L_sim = 20
  and 30 with U_w chosen for a ≈ 0.64 (D) and ≈ 0.83 (A2) — and L_sim = 10 at a ≈ 0.70 (γ < 0
  but a small principal-value ambiguity); ``--chi-steps`` steps (long transients for L = 30).

All members run the same number of steps (so the Δt = 0.005 members cover half the time). Every
ensemble result is saved (``conv_<name>.npz``), so ``--analyse`` can re-measure with other bulk
windows without rerunning. The table compares with the theory at the measured a
(:func:`jaxcouette.dsmc.compare_with_theory`); ``dev`` = (DSMC − theory)/error of the difference.

    python benchmarks/dsmc_convergence.py [--steps 20000] [--out out/convergence]
    python benchmarks/dsmc_convergence.py --analyse --out out/convergence [--bulk 0.3 0.5 0.7]
"""
import argparse
import csv
import json
import os

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from jaxcouette import dsmc  # noqa: E402
from jaxcouette.metadata import machine_line, run_metadata  # noqa: E402

STATES = {"B2": (20.0, 8.0), "A2": (12.0, 10.0), "D": (7.0, 10.0)}  # (U_w, L_sim), docs/theory.md §9.5
# docs/theory.md §9.5 (4×10⁴ particles, 4×10⁴ steps): measured a and chi DSMC / theory
SPEC = {"B2": (1.0614, 1.620, 1.631), "A2": (0.8322, 1.544, 1.585), "D": (0.6434, 1.445, 1.529)}
CHI_USF = 1.5764773336  # docs/theory.md §10.6: χ at a_th (γ = 0), gk, α = α12 = 0.5, ω = 1, μ = 2
QUANT = ("gamma", "eta", "N", "Pyy", "kappa", "chi", "eta1", "N1")


CHI_MEMBERS = [("D", "L=20", 12.0, 20.0, 0.01), ("D", "L=20", 13.0, 20.0, 0.01),
               ("A2", "L=20", 27.0, 20.0, 0.01), ("D", "L=30", 18.0, 30.0, 0.01),
               ("A2", "L=30", 40.0, 30.0, 0.01), ("a~0.70", "L=10", 8.5, 10.0, 0.01)]


def members(kind):
    if kind == "chi":
        return list(CHI_MEMBERS)
    out = []
    for st, (U, L) in STATES.items():
        if kind == "main":
            out += [(st, "base", U, L, 0.01), (st, "dt=0.005", U, L, 0.005), (st, "dt=0.02", U, L, 0.02),
                    (st, "2L", 2 * U, 2 * L, 0.01)]
        else:
            out.append((st, "base", U, L, 0.01))
    return out


def run_all(args):
    plan = [("main", 20_000, args.steps), ("n1e4", 10_000, args.steps), ("n4e4", 40_000, args.steps),
            ("chi", 20_000, args.chi_steps)]
    for name, N, steps in plan:
        path = os.path.join(args.out, f"conv_{name}.npz")
        if os.path.exists(path):
            print(f"{path} exists, skipping")
            continue
        mem = members(name)
        scene, params = dsmc.couette(alpha=0.5, wall_speed=[m[2] for m in mem], length=[m[3] for m in mem],
                                     dt=[m[4] for m in mem], particles=N, mass_ratio=2.0)
        print(f"[convergence] {name}: {len(mem)} members x {N} particles/species, {steps} steps", flush=True)
        ck = path + ".ckpt"
        if os.path.exists(ck):  # an interrupted run: continue it
            r = dsmc.resume(ck, progress=True, checkpoint_every_seconds=600)
        else:
            r = dsmc.simulate(scene, params, key=args.key, steps=steps,
                              transient=(2 * steps) // 5 if name != "chi" else (5 * steps) // 9,
                              blocks=12, progress=True, checkpoint=ck, checkpoint_every_seconds=600)
        r.save(path)
        with open(path[:-4] + ".members.json", "w") as f:
            json.dump([list(m) for m in mem], f)
    path = os.path.join(args.out, "conv_usf.npz")
    if not os.path.exists(path):
        scene, params = dsmc.usf(alpha=0.5, shear_rate=0.765465545, particles=20_000, mass_ratio=2.0,
                                 dt=0.01, sample_every=2)
        r = dsmc.simulate(scene, params, key=args.key, steps=args.steps, transient=args.steps // 5,
                          blocks=12, progress=True)
        r.save(path)


def analyse(args):
    rows = []
    for name in ("main", "n1e4", "n4e4", "chi"):
        path = os.path.join(args.out, f"conv_{name}.npz")
        if not os.path.exists(path):
            continue
        r = dsmc.load_result(path)
        mem = json.load(open(path[:-4] + ".members.json"))
        N = r.scene.particles
        for bulk in args.bulk:
            m = dsmc.measure(r, bulk_fraction=bulk)
            c = dsmc.compare_with_theory(m)
            for i, (st, var, U, L, dt) in enumerate(mem):
                row = dict(ensemble=name, state=st, variant=var if name in ("main", "chi") else f"N={N}", U_w=U, L_sim=L,
                           dt=dt, particles=N, bulk=bulk, a=float(m.a[i]), a_err=float(m.a_err[i]),
                           chi_spread=float(np.reshape(m.chi_spread, (len(mem), -1))[i, 0]), p_spread=float(m.p_spread[i]))
                for k in QUANT:
                    sel = (i, 0) if np.ndim(c.measured[k]) == 2 else (i,)
                    row[k] = float(c.measured[k][sel])
                    row[k + "_th"] = float(c.theory[k][sel])
                    row[k + "_derr"] = float(c.difference_err[k][sel])
                rows.append(row)
    usf = None
    path = os.path.join(args.out, "conv_usf.npz")
    if os.path.exists(path):
        m = dsmc.measure(dsmc.load_result(path))
        one = lambda k: float(np.ravel(getattr(m, k))[0])  # noqa: E731  (scalar or (1,): one tracer)
        usf = dict(a=float(m.a), a_err=float(m.a_err), **{k: one(k) for k in ("chi", "chi_err", "eta1", "eta1_err",
                                                                                "N1", "N1_err")})
    print(machine_line())
    for bulk in args.bulk:
        print(f"\nbulk = central {bulk:g} of the channel; entries DSMC / theory at the measured a (dev in σ of the difference)")
        print(f"{'state':5s} {'variant':9s} {'a':>15s} " + " ".join(f"{k:>22s}" for k in ("gamma", "eta", "N", "chi", "N1")))
        for row in (r for r in rows if r["bulk"] == bulk):
            cells = [f"{row[k]:.4f}/{row[k + '_th']:.4f} ({(row[k] - row[k + '_th']) / row[k + '_derr']:+5.1f})"
                     for k in ("gamma", "eta", "N", "chi", "N1")]
            print(f"{row['state']:5s} {row['variant']:9s} {row['a']:.4f}±{row['a_err']:.4f} " + " ".join(f"{c:>22s}" for c in cells))
    print("docs/theory.md §9.5 (4e4 particles, 4e4 steps): " + "; ".join(
        f"{k}: a = {v[0]}, chi = {v[1]} / {v[2]}" for k, v in SPEC.items()))
    if usf:
        print(f"\nLees–Edwards USF with the impurity (no walls): a = {usf['a']:.4f} ± {usf['a_err']:.4f} "
              f"(a_th = 0.76547), chi = {usf['chi']:.4f} ± {usf['chi_err']:.4f} (theory {CHI_USF:.4f}), "
              f"eta1* = {usf['eta1']:.4f} ± {usf['eta1_err']:.4f} (0.6985), N1 = {usf['N1']:.4f} ± {usf['N1_err']:.4f} (0.7688)")
    os.makedirs(args.out, exist_ok=True)
    if rows:
        with open(os.path.join(args.out, "dsmc_convergence.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    with open(os.path.join(args.out, "dsmc_convergence.json"), "w") as f:
        json.dump(dict(run_metadata(states=STATES, bulk=args.bulk, steps=args.steps), usf=usf), f, indent=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--chi-steps", type=int, default=45_000)
    ap.add_argument("--key", type=int, default=5)
    ap.add_argument("--bulk", type=float, nargs="+", default=[0.5])
    ap.add_argument("--analyse", action="store_true")
    ap.add_argument("--out", default="out/convergence")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    if not args.analyse:
        run_all(args)
    analyse(args)


if __name__ == "__main__":
    main()

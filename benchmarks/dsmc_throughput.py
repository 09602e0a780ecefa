"""DSMC throughput: one system, single run vs ensemble of 4, one vs two (forced host) devices,
float64 vs float32 particles, the kinetic model (``bgk``) vs inelastic hard spheres
(``hard_spheres``: Bird's NTC, the same geometry); and (``--accuracy``) what float32 does to γ, η*, χ.

System: Couette B2 of THEORY.md §9.5 (gk, α = α12 = 0.5, μ = 2, L = 8, U_w = 20, 100 cells,
Δt = 0.01), ``--particles`` per species. Speed = particle-updates per second of all species and
members (:func:`jaxcouette.dsmc.throughput`: the compiled time loop as ``simulate`` runs it,
sampling every 5th step, compilation excluded). Every configuration runs in its own process (two
host devices need ``XLA_FLAGS=--xla_force_host_platform_device_count=2`` before jax starts) and
the configurations are measured in ``--rounds`` interleaved rounds, best round kept (the machine
may be shared). Writes ``dsmc_throughput.csv`` (+ ``.json`` with settings, versions, machine).

    python benchmarks/dsmc_throughput.py [--particles 20000] [--steps 400] [--rounds 2]
    python benchmarks/dsmc_throughput.py --accuracy [--steps 10000]   # float32 vs float64 at B2
"""
import argparse
import csv
import json
import os
import subprocess
import sys

CONFIGS = [  # (ensemble, devices, precision, collisions)
    (1, 1, "float64", "bgk"), (4, 1, "float64", "bgk"), (4, 2, "float64", "bgk"),
    (1, 1, "float32", "bgk"), (4, 1, "float32", "bgk"), (4, 2, "float32", "bgk"),
    (1, 1, "float64", "hard_spheres"), (4, 1, "float64", "hard_spheres"),
    (1, 1, "float32", "hard_spheres"),
]


def setup(particles, ensemble, precision, key_offset=0, collisions="bgk"):
    from jaxcouette import dsmc

    E = ensemble
    return dsmc.couette(alpha=0.5, wall_speed=[20.0] * E if E > 1 else 20.0, length=8.0, particles=particles,
                        mass_ratio=2.0, precision=precision, collisions=collisions)


def one(cfg):
    """Measure one configuration in this process (XLA_FLAGS already set by the parent)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxcouette import dsmc

    scene, params = setup(cfg["particles"], cfg["ensemble"], cfg["precision"],
                          collisions=cfg.get("collisions", "bgk"))
    t = dsmc.throughput(scene, params, steps=cfg["steps"], devices=cfg["devices"] if cfg["devices"] > 1 else None)
    print(json.dumps(dict(cfg, updates_per_s=t.updates_per_s, ms_per_step=1e3 * t.seconds_per_step,
                          compile_s=t.compile_seconds)))


def accuracy(args):
    """float32 vs float64 at B2 (4-member ensembles, the same member keys): γ, η*, χ."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from jaxcouette import dsmc
    from jaxcouette.metadata import machine_line, run_metadata

    rows = []
    for prec in ("float64", "float32"):
        scene, params = setup(args.particles, 4, prec)
        r = dsmc.simulate(scene, params, key=3, steps=args.steps, transient=(3 * args.steps) // 8,
                          blocks=10, progress=True)
        m = dsmc.measure(r)
        for i in range(4):
            rows.append(dict(precision=prec, member=i, wall_s=r.wall_time,
                             **{k: float(np.ravel(getattr(m, k)[i])[0]) for k in
                                ("a", "a_err", "gamma", "gamma_err", "eta", "eta_err", "chi", "chi_err")}))
    print(machine_line())
    print(f"B2, {args.particles} particles/species, {args.steps} steps, 4 members per precision (same keys)")
    print(f"{'':9s} " + " ".join(f"{k:>17s}" for k in ("a", "gamma", "eta*", "chi")) + "   wall s")
    means = {}
    for prec in ("float64", "float32"):
        sel = [r for r in rows if r["precision"] == prec]
        means[prec] = {}
        cells = []
        for k in ("a", "gamma", "eta", "chi"):
            v = np.array([r[k] for r in sel])
            e = np.sqrt(np.sum(np.array([r[k + "_err"] for r in sel]) ** 2)) / len(sel)
            means[prec][k] = (v.mean(), e)
            cells.append(f"{v.mean():9.5f} ± {e:.5f}")
        print(f"{prec:9s} " + " ".join(cells) + f"   {sel[0]['wall_s']:.0f}")
    diff = []
    for k in ("a", "gamma", "eta", "chi"):
        (m64, e64), (m32, e32) = means["float64"][k], means["float32"][k]
        diff.append(f"{m32 - m64:+9.5f} ({(m32 - m64) / np.hypot(e64, e32):+.1f}σ)")
    print(f"{'32 − 64':9s} " + " ".join(f"{d:>17s}" for d in diff))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "dsmc_float32_accuracy.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(args.out, "dsmc_float32_accuracy.json"), "w") as f:
        json.dump(run_metadata(system="B2", particles=args.particles, steps=args.steps, members=4), f, indent=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=20_000, help="particles per species")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--accuracy", action="store_true", help="float32 vs float64 results at B2 instead")
    ap.add_argument("--collisions", default="all", choices=("all", "bgk", "hard_spheres"),
                    help="which operator's rows to measure")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--out", default="out")
    args = ap.parse_args()
    if args.one:
        return one(json.loads(args.one))
    if args.accuracy:
        return accuracy(args)
    best = {}
    for rnd in range(args.rounds):
        for E, D, prec, coll in CONFIGS:
            if args.collisions not in ("all", coll):
                continue
            cfg = dict(ensemble=E, devices=D, precision=prec, collisions=coll, particles=args.particles,
                       steps=args.steps)
            env = dict(os.environ)
            if D > 1:
                env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={D}"
            out = subprocess.run([sys.executable, __file__, "--one", json.dumps(cfg)], env=env,
                                 capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
            r = json.loads(out)
            k = (E, D, prec, coll)
            if k not in best or r["updates_per_s"] > best[k]["updates_per_s"]:
                best[k] = r
            print(f"round {rnd + 1}: {coll}, ensemble {E}, {D} device(s), {prec}: "
                  f"{r['updates_per_s']:.3g} updates/s",
                  flush=True)
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxcouette.metadata import machine_line, run_metadata

    print("\n" + machine_line())
    print(f"B2 system, {args.particles} particles per species (gas + impurity), {args.steps} timed steps, "
          f"best of {args.rounds} interleaved rounds")
    cores = os.cpu_count() or 1
    print(f"{'collisions':>12s} {'ensemble':>8s} {'devices':>7s} {'precision':>9s} {'updates/s':>10s} "
          f"{'per core':>9s} {'ms/step':>8s} {'vs single f64':>13s} {'compile s':>9s}   ({cores} cores)")
    rows = []
    for E, D, prec, coll in CONFIGS:
        if (E, D, prec, coll) not in best:
            continue
        r = best[(E, D, prec, coll)]
        base = best.get((1, 1, "float64", coll), r)["updates_per_s"]
        r["speedup"] = r["updates_per_s"] / base
        r["updates_per_s_per_core"] = r["updates_per_s"] / cores
        rows.append(r)
        print(f"{coll:>12s} {E:8d} {D:7d} {prec:>9s} {r['updates_per_s']:10.3g} {r['updates_per_s_per_core']:9.3g} "
              f"{r['ms_per_step']:8.2f} {r['speedup']:13.2f} {r['compile_s']:9.1f}")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "dsmc_throughput.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(args.out, "dsmc_throughput.json"), "w") as f:
        json.dump(run_metadata(system="B2", particles=args.particles, steps=args.steps, rounds=args.rounds), f,
                  indent=1)


if __name__ == "__main__":
    main()
